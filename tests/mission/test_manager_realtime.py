"""The mission logic over a fleet that flies in real time (mission.fleet.RealTimeFleet).

A stand-in for the aircraft over the link: the simulated fleet, with a clock that is the
mission time of the rows served so far plus the planner's time at time scale K (a planner
call advances it by K x a planning time the test sets). The manager must plan from the
predicted point as soon as a trigger comes and announce the new orders before their start
time; a plan that comes too late for its switch is redone from further ahead.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aerospline.io.mission_file import load_mission
from aerospline.mission import manager
from aerospline.mission.events import EventKind
from aerospline.mission.fleet import SimulatedFleet, real_time
from aerospline.mission.manager import ManagerConfig, TargetStatus, run_mission

SMALL = Path(__file__).resolve().parents[1] / "data" / "missions" / "small_search.yaml"
K = 20.0
DELIVERY_S = 3.0


class ClockedFleet(SimulatedFleet):
    """The simulated fleet on a clock: rows come as mission time passes; the planner's time
    passes too (``spend``)."""

    time_scale = K
    delivery_s = DELIVERY_S

    def __post_init__(self) -> None:
        super().__post_init__()
        self.clock_s = 0.0
        self.announced: list[tuple[float, float]] = []  # (mission time sent, start time)
        self.dispatched: list[float] = []

    def now_s(self) -> float:
        return self.clock_s

    def spend(self, wall_s: float) -> None:
        self.clock_s += K * wall_s

    def announce(self, orders) -> None:
        self.announced.append((self.clock_s, orders.start_s))
        self._announced = orders

    def dispatch(self, orders) -> None:
        self.dispatched.append(orders.start_s)
        super().dispatch(orders)

    def advance(self, until_s: float):
        # rows come as the clock runs: a call waits at most 1 mission s
        until_s = min(until_s, self.clock_s + 1.0)
        self.clock_s = max(self.clock_s, until_s)
        return super().advance(until_s)


@pytest.fixture(scope="module")
def small():
    return load_mission(SMALL)


def _fly(small, monkeypatch, plan_wall_s):
    """Run the mission over a ClockedFleet whose planner calls take ``plan_wall_s(i)``."""
    fleet = ClockedFleet(small, 0, 0.05)
    calls = []
    plan = manager._Flow.plan

    def timed_plan(self, *args, **kw):
        mp, _secs, target = plan(self, *args, **kw)
        secs = plan_wall_s(len(calls))
        calls.append(secs)
        fleet.spend(secs)
        return mp, secs, target

    monkeypatch.setattr(manager._Flow, "plan", timed_plan)
    res = run_mission(small, seed=0, config=ManagerConfig(), fleet=fleet)
    return res, fleet, calls


def test_real_time_fleet_gets_its_orders_before_their_start(small, monkeypatch):
    assert real_time(SimulatedFleet(small)) is None
    res, fleet, calls = _fly(small, monkeypatch, lambda i: 0.4)
    assert real_time(fleet) is fleet
    # every re-plan was sent ahead of its switch, by at least the delivery time
    assert len(fleet.announced) >= 2
    for sent_s, start_s in fleet.announced:
        assert start_s - sent_s >= DELIVERY_S - 1e-9
    # the orders dispatched after the first are exactly the ones announced
    assert fleet.dispatched[1:] == [s for _t, s in fleet.announced][:len(fleet.dispatched) - 1]
    retasked = [e for e in res.events if e.kind == EventKind.RETASKED]
    assert retasked and not any(e.data["late"] for e in retasked)
    # the look-ahead covers the planning time at time scale K plus the delivery
    assert all(e.data["look_ahead_s"] >= 1.25 * 0.4 * K + DELIVERY_S - 1e-6 for e in retasked)
    # re-planned from the predicted future point on the path
    assert {e.data["from"] for e in retasked} & {"future_point", "terminal_point", "current"}
    # the mission: the target is confirmed as in run, the flight follows its paths
    assert res.targets[0].status is TargetStatus.CONFIRMED
    assert res.metrics["cross_track_rms_m"] < 10.0
    # tracks are continuous across the switches (no jump where a phase was predicted)
    for tr in res.tracks.values():
        step = np.linalg.norm(np.diff(tr.pos_ne_m, axis=0), axis=1)
        assert step.max() < 5.0


def test_a_plan_too_late_for_its_switch_is_redone_from_further_ahead(small, monkeypatch):
    # the second planner call (the first re-plan) takes 1.5 wall s against an expected 0.4 s
    res, fleet, calls = _fly(small, monkeypatch, lambda i: 1.5 if i == 1 else 0.4)
    replans = [r for r in res.replans if r.trigger is not EventKind.PLANNED]
    assert len(calls) == 1 + len(replans) + 1  # the initial plan, the re-plans, one redone
    for sent_s, start_s in fleet.announced:
        assert start_s >= sent_s
    retasked = [e for e in res.events if e.kind == EventKind.RETASKED]
    assert not any(e.data["late"] for e in retasked)
    # the redone plan's look-ahead follows the 1.5 s measured
    assert max(e.data["look_ahead_s"] for e in retasked) >= 1.25 * 1.5 * K


def test_the_first_replan_look_ahead_follows_the_first_plan_time(small, monkeypatch):
    # the first plan took 2 s (kernels loaded before it), the first re-plan 1.8 s: its
    # look-ahead, estimated before any re-plan was timed, must cover it (no plan redone)
    warmed = []
    monkeypatch.setattr(manager, "warm_planner", lambda: warmed.append(len(warmed)) or 0.0)
    res, fleet, calls = _fly(small, monkeypatch, lambda i: 2.0 if i == 0 else 1.8)
    assert warmed == [0]  # the kernels are loaded before the first plan is timed
    replans = [r for r in res.replans if r.trigger is not EventKind.PLANNED]
    assert replans and len(calls) == 1 + len(replans)  # none redone
    retasked = [e for e in res.events if e.kind == EventKind.RETASKED]
    assert not any(e.data["late"] for e in retasked)
    assert retasked[0].data["look_ahead_s"] >= 1.25 * 2.0 * K + DELIVERY_S - 1e-6
    for sent_s, start_s in fleet.announced:
        assert start_s - sent_s >= DELIVERY_S - 1e-9
