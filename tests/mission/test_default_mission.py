"""The embedded default mission flown by the manager, with its outcome asserted (Sec. 2)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from aerospline.io.mission_file import default_mission
from aerospline.mission.events import EventKind
from aerospline.mission.manager import ManagerConfig, TargetStatus, run_mission


@pytest.fixture(scope="module")
def result(flown_at_seed_0):
    """The default mission at seed 0 with a fixed planner look-ahead (reproducible; flown once
    per session, tests/conftest.py)."""
    return flown_at_seed_0("default")


def test_every_present_target_is_confirmed(result):
    """All three targets are detected, orbited and confirmed, each by one vehicle."""
    assert result.error is None
    assert [t.status for t in result.targets] == [TargetStatus.CONFIRMED] * 3
    for t in result.targets:
        assert t.detected_s < t.confirmed_s <= result.end_s
    assert result.row()["success"] is True


def test_routes_are_completed_and_vehicles_re_tasked_from_both_kinds_of_start(result):
    """A vehicle that reaches its last sub-goal is freed (route complete) and re-tasked from its
    current pose; one still busy with sub-goals is re-tasked from its terminal point."""
    freed = [e for e in result.events if e.kind is EventKind.FREED]
    assert any(e.data["reason"] == "route_complete" for e in freed)
    assert any(e.data["reason"] == "orbit_complete" for e in freed)
    starts = {e.data["from"] for e in result.events if e.kind is EventKind.RETASKED}
    assert {"current", "terminal_point", "future_point"} <= starts


def test_every_vehicle_finishes_within_its_budget(result):
    """Each vehicle ends with a finished event, having flown no longer than its budget."""
    fin = {e.vehicle for e in result.events if e.kind is EventKind.FINISHED}
    assert fin == set(result.mission.vehicle_ids)
    for v in result.mission.vehicles:
        assert result.tracks[v.id].time_s[-1] <= v.time_budget_s + 1e-6


def test_coordination_and_path_following_figures_are_bounded(result):
    """Arrival spread within the 0.5 s coordination bound; cross-track RMS within 3 m."""
    m = result.metrics
    assert m["arrival_spread_max_s"] <= 0.5
    assert m["cross_track_rms_m"] <= 3.0


#: The issue's path-following targets after capture (docs/wind.md, bench/track_bench.py).
CROSS_TRACK_MAX_M = 5.0
CROSS_TRACK_RMS_M = 1.5
MISSIONS = sorted((Path(__file__).resolve().parents[1] / "data" / "missions").iterdir())


def _assert_path_following(res):
    """Cross-track after capture (every phase, orbits and the legs after them included) within
    the targets, the flown bank never above each vehicle's phi_max, every target confirmed."""
    m = res.metrics
    assert res.error is None
    assert m["cross_track_max_m"] <= CROSS_TRACK_MAX_M
    assert m["cross_track_rms_m"] <= CROSS_TRACK_RMS_M
    # the metric counts from capture in each phase: recount it from the tracks themselves
    for v in res.mission.vehicles:
        tr = res.tracks[v.id]
        assert float(np.max(np.abs(tr.bank_rad))) <= v.airframe.max_bank_rad + 1e-9
        for ph in np.unique(tr.phase):
            y = np.abs(tr.cross_track_m[tr.phase == ph])
            cap = np.nonzero(y < 5.0)[0]
            if cap.size:
                assert float(np.max(y[cap[0]:])) <= CROSS_TRACK_MAX_M
    assert all(t.status is TargetStatus.CONFIRMED for t in res.targets if t.present)


def test_default_mission_is_flown_within_the_cross_track_targets_in_its_wind(result):
    """6 m/s wind with 1.5 m/s gusts: max <= 5 m and RMS <= 1.5 m after capture, bank within
    phi_max, all three targets confirmed (before routes started with the flown curvature and
    gusts carried over phase switches: max 31.8 m, RMS 2.26 m)."""
    _assert_path_following(result)


@pytest.mark.parametrize("path", MISSIONS, ids=lambda p: p.name)
def test_test_missions_are_flown_within_the_cross_track_targets(path, flown_at_seed_0):
    """Every mission under tests/data/missions: the same targets."""
    res = flown_at_seed_0(path.name)
    _assert_path_following(res)
    assert math.isfinite(res.metrics["cross_track_max_m"])


def test_a_loss_right_after_a_switch_is_acted_on():
    """uav2 lost at 400 s, 11 s after the T1 detection's switch: the loss is reported, its
    work goes to uav1, and every target is still confirmed (by uav1)."""
    import dataclasses

    from aerospline.mission.spec import Fault

    m = dataclasses.replace(default_mission(), faults=(Fault("uav2", 400.0),))
    res = run_mission(m, seed=0, config=ManagerConfig(adaptive_latency=False))
    assert res.lost == {"uav2": 400.0}
    lost = [e for e in res.events if e.kind is EventKind.VEHICLE_LOST]
    assert [(e.vehicle, e.time_s) for e in lost] == [("uav2", 400.0)]
    assert [t.status for t in res.targets] == [TargetStatus.CONFIRMED] * 3
    assert {t.vehicle for t in res.targets[1:]} == {"uav1"}
    assert res.tracks["uav2"].time_s[-1] <= 400.0 + 1e-9


class _RecordingFleet:
    """A fleet that passes everything to a SimulatedFleet and records the calls."""

    def __init__(self, inner):
        self.inner, self.calls = inner, []

    def dispatch(self, orders):
        self.calls.append(("dispatch", orders.start_s, orders.vehicle_ids))
        self.inner.dispatch(orders)

    def advance(self, until_s):
        self.calls.append(("advance", until_s))
        return self.inner.advance(until_s)


def test_the_manager_reaches_the_aircraft_only_through_its_fleet():
    """run_mission(fleet=...) flies through the given fleet: dispatches in time order, each
    followed by advances to later and later times, and the same outcome as the default."""
    from aerospline.mission.fleet import SimulatedFleet

    m = default_mission()
    fleet = _RecordingFleet(SimulatedFleet(m, seed=0, dt_s=0.05))
    res = run_mission(m, seed=0, config=ManagerConfig(adaptive_latency=False), fleet=fleet)
    starts = [c[1] for c in fleet.calls if c[0] == "dispatch"]
    assert len(starts) == res.metrics["phases"] and starts == sorted(starts)
    last, t_adv = -1.0, -1.0
    for c in fleet.calls:
        if c[0] == "dispatch":
            assert c[1] >= t_adv - 25.0  # a switch never lies before the rows acted on
            last, t_adv = c[1], c[1]
        else:
            assert c[1] > t_adv - 1e-9 and c[1] >= last
            t_adv = c[1]
    assert [t.status for t in res.targets] == [TargetStatus.CONFIRMED] * 3


def test_separation_is_monitored_over_the_flown_tracks(result):
    """The least distance between the two aircraft and every loss of the mission's horizontal
    separation are reported: one separation_loss event per loss, each closer than E."""
    row = result.row()
    sep = result.mission.separation
    losses = [e for e in result.events if e.kind is EventKind.SEPARATION_LOSS]
    assert row["separation_losses"] == len(losses)
    assert row["min_separation_m"] == row["min_separation_uav1_uav2_m"]
    for e in losses:
        assert e.data["pair"] == ["uav1", "uav2"]
        assert e.data["start_s"] <= e.data["time_s"] <= e.data["end_s"]
        assert e.data["distance_m"] < sep.horizontal_m
        assert row["min_separation_m"] <= e.data["distance_m"]
    # the least distance is the tracks' own: recompute it on the shared time grid
    a, b = result.tracks["uav1"], result.tracks["uav2"]
    common, ia, ib = np.intersect1d(np.rint(a.time_s / 0.05), np.rint(b.time_s / 0.05),
                                    return_indices=True)
    d = np.hypot(*(a.pos_ne_m[ia] - b.pos_ne_m[ib]).T)
    assert abs(d.min() - row["min_separation_m"]) < 1e-6


def test_aircraft_layered_in_altitude_lose_no_separation():
    """The same flight with uav2 a vertical minimum higher: no loss, the same least distance."""
    import dataclasses

    m = default_mission()
    up = m.altitude_m + m.separation.vertical_m
    vs = tuple(dataclasses.replace(v, altitude_m=up) if v.id == "uav2" else v
               for v in m.vehicles)
    res = run_mission(dataclasses.replace(m, vehicles=vs), seed=0,
                      config=ManagerConfig(adaptive_latency=False))
    assert res.row()["separation_losses"] == 0
    assert not [e for e in res.events if e.kind is EventKind.SEPARATION_LOSS]
    assert res.row()["min_separation_m"] < m.separation.horizontal_m
