"""The re-tasking flow of the mission manager (Sec. 2), one branch per test.

Every test flies a variant of ``tests/data/missions/small_search.yaml`` (two Rascals, T1 present
next to its second location, T2 absent; a few seconds a run) at a fixed planner look-ahead, and
asserts the outcome of one branch of the flow: budgets of re-tasked vehicles, busy vehicles
kept to their terminal point, the fall-back home when no plan fits a budget, vehicles given
nothing, the mission time limit, locations dropped for budget, late plans, periodic sensor
looks, a loss during an orbit (the orbit handed over) and detections drawn with probability
below one.

On this mission at seed 0: uav1 reaches T1.L1 first (about 105 s) while uav2 still flies to
T1.L2, so uav1 is freed and uav2 re-tasked from its terminal point; uav2 passes T1 at about
137 s and, when it sees it, orbits it (about 178-208 s).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import aerospline.mission.manager as manager
import aerospline.mission.planner as planner
from aerospline.io.mission_file import load_mission
from aerospline.mission.events import EventKind
from aerospline.mission.manager import ManagerConfig, TargetStatus, run_mission
from aerospline.mission.spec import Fault, Location

SMALL = Path(__file__).resolve().parents[1] / "data" / "missions" / "small_search.yaml"
CFG = ManagerConfig(adaptive_latency=False)
R = dataclasses.replace


@pytest.fixture(scope="module")
def small():
    return load_mission(SMALL)


def with_detection_probability(mission, p):
    """The mission with every sensor's detection probability set to ``p``."""
    return R(mission, vehicles=tuple(R(v, sensor=R(v.sensor, detection_probability=p))
                                     for v in mission.vehicles))


def events(res, kind, vehicle=None):
    return [e for e in res.events if e.kind is kind and (vehicle is None or e.vehicle == vehicle)]


def covered_s(res, target, location_id):
    return dict(res.targets[res.mission.target_ids.index(target)].covered)[location_id]


class _PlannerSpy:
    """Wraps plan_mission: records each call's budgets and lets a test add planning time."""

    def __init__(self, monkeypatch, *, seconds_per_plan=None):
        self.calls = []
        real = planner.plan_mission
        self.clock = [0.0]

        def spy(mission, **kw):
            self.calls.append(dict(kw.get("budgets_s") or {}))
            out = real(mission, **kw)
            self.clock[0] += seconds_per_plan or 0.0
            return out

        monkeypatch.setattr(planner, "plan_mission", spy)
        if seconds_per_plan is not None:
            # the manager measures planning time with its module's clock: a fake one that only
            # moves while the planner runs, by exactly seconds_per_plan a call
            fake = SimpleNamespace(perf_counter=lambda: self.clock[0])
            monkeypatch.setattr(manager, "time", fake)


# -- 1. the budget of a re-tasked vehicle ------------------------------------------------------
def test_retasked_vehicles_get_what_is_left_of_their_budgets(small, monkeypatch):
    """Re-planned from the current or a future point, a vehicle's budget is its budget less the
    mission time at the switch; from its terminal point, less the time still to fly to it too.
    The planner receives exactly those budgets (the first plan the full ones)."""
    spy = _PlannerSpy(monkeypatch)
    res = run_mission(small, seed=0, config=CFG)
    full = {v.id: v.time_budget_s for v in small.vehicles}
    assert spy.calls[0] == full
    re = events(res, EventKind.RETASKED)
    assert {e.data["from"] for e in re} == {"current", "future_point", "terminal_point"}
    for e in re:
        left = full[e.vehicle] - e.data["switch_s"]
        if e.data["from"] == "terminal_point":
            # uav2 keeps flying to T1.L2 first: that time comes off its budget too
            assert e.vehicle == "uav2" and left - e.data["budget_s"] > 10.0
        else:
            assert e.data["budget_s"] == pytest.approx(left, abs=1e-9)
        assert any(c.get(e.vehicle) == pytest.approx(e.data["budget_s"], abs=1e-9)
                   for c in spy.calls[1:])
    for c in spy.calls[1:]:
        assert all(b < full[vid] - 100.0 for vid, b in c.items())


# -- 2. a busy vehicle keeps its sub-goals to its terminal point --------------------------------
def test_a_busy_vehicle_keeps_its_sub_goals_of_the_current_target(small):
    """Sensors that never detect: uav1 completes its route (T1.L1) while uav2 still has T1.L2
    ahead. uav2 is busy: it keeps its path to T1.L2 and only what follows is re-planned (for
    the next target, T2, from that terminal point, with the time to it off its budget); uav1,
    freed, is re-planned from where it is."""
    res = run_mission(with_detection_probability(small, 0.0), seed=0, config=CFG)
    (freed,) = [e for e in events(res, EventKind.FREED) if e.data["reason"] == "route_complete"
                and e.vehicle == "uav1"]
    assert freed.time_s == pytest.approx(covered_s(res, "T1", "T1.L1"))
    re = {e.vehicle: e for e in events(res, EventKind.RETASKED) if e.data["trigger"] == "freed"}
    assert set(re) == {"uav1", "uav2"}
    assert re["uav1"].data["from"] == "current" and re["uav1"].data["target"] == "T2"
    busy = re["uav2"]
    assert busy.data["from"] == "terminal_point" and busy.data["target"] == "T2"
    assert all(g.startswith("T2.") for g in busy.data["sub_goals"])
    # T1.L2 is reached after the switch, by uav2 on the path it kept
    t_l2 = covered_s(res, "T1", "T1.L2")
    assert t_l2 > busy.data["switch_s"] + 10.0
    tr = res.tracks["uav2"]
    k = int(np.argmin(np.abs(tr.time_s - t_l2)))
    assert np.linalg.norm(tr.pos_ne_m[k] - small.targets[0].locations[1].path_ne_m[0]) < 25.0
    # its budget: what is left at the switch less the nominal time still to fly to T1.L2
    ahead_s = small.vehicle("uav2").time_budget_s - busy.data["switch_s"] - busy.data["budget_s"]
    assert ahead_s == pytest.approx(t_l2 - busy.data["switch_s"], rel=0.25)
    assert res.targets[0].status is TargetStatus.ABANDONED


# -- 3. the fall-back home when no plan fits a budget ---------------------------------------
def test_a_budget_too_short_to_get_home_sends_the_vehicle_home_anyway(small, monkeypatch):
    """uav2 (budget 340 s) orbits T1 for 120 s: after the confirmation, about 38 s are left and
    the way home takes far longer, so the planner finds no route within the budget
    (InfeasibleError). The manager plans the way home without a budget limit, and uav2 flies
    home, finishing after its budget (the row shows the budget used)."""
    t1 = R(small.targets[0], confirm_orbit_s=120.0)
    vs = (small.vehicles[0], R(small.vehicles[1], time_budget_s=340.0))
    spy = _PlannerSpy(monkeypatch)
    res = run_mission(R(small, targets=(t1, small.targets[1]), vehicles=vs), seed=0, config=CFG)
    assert res.targets[0].status is TargetStatus.CONFIRMED
    (conf,) = events(res, EventKind.CONFIRMED)
    (home,) = [e for e in events(res, EventKind.RETASKED, "uav2") if e.data["trigger"] ==
               "confirmed"]
    assert home.data["target"] is None and home.data["sub_goals"] == []
    assert home.data["budget_s"] == pytest.approx(340.0 - home.data["switch_s"])
    assert home.data["budget_s"] < 60.0
    # the planner was asked with that budget, then once more with no limit for the way home
    i = next(k for k, c in enumerate(spy.calls) if c.get("uav2") == home.data["budget_s"])
    assert spy.calls[i + 1] == {"uav2": 1e6}
    (fin,) = events(res, EventKind.FINISHED, "uav2")
    assert fin.data["reason"] == "home" and fin.time_s > 340.0 > conf.time_s
    assert np.hypot(fin.data["north_m"] + 1200.0, fin.data["east_m"] + 900.0) < 30.0
    assert res.tracks["uav2"].time_s[-1] > 340.0


# -- 4. a vehicle the planner gives nothing ------------------------------------------------------
def test_a_vehicle_left_out_of_a_new_plan_finishes_with_nothing_to_do(small):
    """Without goals, a vehicle with no sub-goal has nothing to fly: uav1, freed at T1.L1 while
    uav2 keeps T1.L2 and takes T2.L1, is missing from the new plan and finishes there and
    then ("nothing_to_do"); uav2 flies on, confirms T1 and ends where its plan ends."""
    vs = tuple(R(v, goal_ne_m=None) for v in small.vehicles)
    res = run_mission(R(small, vehicles=vs), seed=0, config=CFG)
    (re1,) = events(res, EventKind.RETASKED, "uav1")
    assert re1.data["sub_goals"] == [] and re1.data["trigger"] == "freed"
    (fin1,) = events(res, EventKind.FINISHED, "uav1")
    assert fin1.data["reason"] == "nothing_to_do" and fin1.time_s == re1.data["switch_s"]
    assert res.tracks["uav1"].time_s[-1] <= fin1.time_s
    assert np.hypot(fin1.data["north_m"] - 800.0, fin1.data["east_m"] + 800.0) < 30.0
    (fin2,) = events(res, EventKind.FINISHED, "uav2")
    assert fin2.data["reason"] == "end_of_plan" and fin2.time_s > fin1.time_s + 100.0
    assert res.targets[0].status is TargetStatus.CONFIRMED and res.targets[0].vehicle == "uav2"


# -- 5. the mission time limit ----------------------------------------------------------------
def test_the_mission_time_limit_stops_everyone_and_leaves_targets_not_found(small):
    """max_mission_s = 120 s (T1 is seen at about 137 s): both vehicles are stopped at 120 s
    (finished, "mission_time_limit"), their tracks end there, no target is detected and both
    end NOT_FOUND."""
    res = run_mission(small, seed=0,
                      config=ManagerConfig(adaptive_latency=False, max_mission_s=120.0))
    fin = events(res, EventKind.FINISHED)
    assert sorted(e.vehicle for e in fin) == ["uav1", "uav2"]
    for e in fin:
        assert e.data["reason"] == "mission_time_limit"
        assert e.time_s == pytest.approx(120.0, abs=1e-6)
        assert res.tracks[e.vehicle].time_s[-1] == pytest.approx(120.0, abs=1e-6)
    assert not res.detections
    assert [t.status for t in res.targets] == [TargetStatus.NOT_FOUND] * 2
    assert res.row()["success"] is False


# -- 6. locations dropped for budget -------------------------------------------------------------
def test_locations_out_of_budget_are_dropped_and_their_target_abandoned(small):
    """Budgets of 300 s: T1.L3 (far north-east) and T2.L1 fit no vehicle's budget. The
    planner leaves them unassigned; each target is abandoned once its other locations are
    covered, with those listed as unreachable."""
    t1 = R(small.targets[0],
           locations=small.targets[0].locations + (Location.point([1250.0, 1250.0]),))
    vs = tuple(R(v, time_budget_s=300.0) for v in small.vehicles)
    m = with_detection_probability(R(small, targets=(t1, small.targets[1]), vehicles=vs), 0.0)
    res = run_mission(m, seed=0, config=CFG)
    ab = {e.data["target"]: e for e in events(res, EventKind.TARGET_ABANDONED)}
    assert ab["T1"].data == {"target": "T1", "covered": ["T1.L1", "T1.L2"],
                             "unreachable": ["T1.L3"]}
    assert ab["T2"].data == {"target": "T2", "covered": [], "unreachable": ["T2.L1"]}
    assert ab["T1"].time_s == pytest.approx(covered_s(res, "T1", "T1.L2"))
    assert [t.status for t in res.targets] == [TargetStatus.ABANDONED] * 2
    for v in m.vehicles:
        assert res.tracks[v.id].time_s[-1] <= v.time_budget_s
    assert all(not e.data["sub_goals"] for e in events(res, EventKind.RETASKED))


# -- 7. a late plan is redone from further ahead -----------------------------------------------
def test_a_plan_later_than_its_look_ahead_is_redone_from_further_ahead(small, monkeypatch):
    """Adaptive look-ahead, a planner that takes 5 s (a fake clock): the freed trigger's plan
    from 1 s ahead is late, so it is planned again from 1.25 x 5 s ahead, which is in time; the
    next trigger (the detection) then uses that look-ahead from the start."""
    spy = _PlannerSpy(monkeypatch, seconds_per_plan=5.0)
    res = run_mission(small, seed=0, config=ManagerConfig(adaptive_latency=True))
    freed = next(e for e in events(res, EventKind.FREED) if e.data["reason"] == "route_complete")
    assert freed.vehicle == "uav1"
    rp = res.replans
    assert [r.trigger for r in rp[:3]] == [EventKind.PLANNED, EventKind.FREED,
                                           EventKind.DETECTED]
    assert rp[1].time_s == pytest.approx(freed.time_s)
    assert rp[1].latency_budget_s == pytest.approx(6.25, abs=1e-6)
    assert rp[1].switch_s == pytest.approx(freed.time_s + 6.25, abs=1e-6)
    assert rp[1].planning_s == 5.0
    assert rp[2].latency_budget_s == pytest.approx(6.25, abs=1e-6)
    # planned twice for the freed trigger (1 s, then 6.25 s ahead), once for the detection
    assert len(spy.calls) >= 4
    assert spy.calls[1] != spy.calls[2]  # the second plan starts later: less budget left
    for e in events(res, EventKind.RETASKED):
        assert e.data["late"] is False and e.data["look_ahead_s"] == pytest.approx(6.25)
    (det,) = events(res, EventKind.DETECTED)
    re = [e for e in events(res, EventKind.RETASKED) if e.data["trigger"] == "detected"]
    assert re and re[0].time_s == pytest.approx(det.time_s + 6.25, abs=1e-6)


# -- 8. periodic sensor looks ------------------------------------------------------------------
class _LookSpy:
    """Records (mission time, vehicle id) of every detection draw the manager makes.

    The manager draws one number of its generator per sensor look (and for nothing else): a
    proxy of that generator records the draws, with the time of the event being acted on.
    """

    def __init__(self, monkeypatch):
        self.draws = []
        now = {}
        spy = self
        act, init = manager._Scan.act, manager._Flow.__init__

        class Rng:
            def __init__(self, inner):
                self.inner = inner

            def random(self):
                spy.draws.append(now["at"])
                return self.inner.random()

        def act_spy(scan, res, tl, order, kind, i, pay):
            now["at"] = (scan.t0 + tl, scan.fl[i].spec.id)
            return act(scan, res, tl, order, kind, i, pay)

        def init_spy(flow, *a, **kw):
            init(flow, *a, **kw)
            flow.rng = Rng(flow.rng)

        monkeypatch.setattr(manager._Scan, "act", act_spy)
        monkeypatch.setattr(manager._Flow, "__init__", init_spy)


def _passes(times, gap_s):
    """Split sorted times into runs whose steps are at most gap_s."""
    out = [[times[0]]]
    for t in times[1:]:
        (out[-1].append(t) if t - out[-1][-1] <= gap_s else out.append([t]))
    return out


def test_periodic_looks_come_every_interval_and_never_see_with_probability_zero(small,
                                                                                 monkeypatch):
    """look_interval_s = 2 s, probability 0: uav2 looks at T1 on entering the footprint and
    exactly every 2 s while inside, also across a switch while inside (uav1 lost at 141 s:
    the looks go on on schedule, no extra look at the switch), and never detects it; T1 ends
    undetected (abandoned or not found, as far as the team's routes got)."""
    spy = _LookSpy(monkeypatch)
    m = R(with_detection_probability(small, 0.0), faults=(Fault("uav1", 141.0),))
    res = run_mission(m, seed=0, config=ManagerConfig(adaptive_latency=False,
                                                      look_interval_s=2.0))
    assert not res.detections and not events(res, EventKind.DETECTED)
    assert res.targets[0].status in (TargetStatus.ABANDONED, TargetStatus.NOT_FOUND)
    assert events(res, EventKind.VEHICLE_LOST)[0].time_s == 141.0
    t = sorted(tt for tt, vid in spy.draws if vid == "uav2")
    assert len(t) >= 5 and t[0] < 141.0 < t[-1]  # looks before and after the switch
    # every pass through the footprint looks every 2 s, one of them across the switch
    passes = _passes(t, 2.0 + 1e-6)
    for one_pass in passes:
        np.testing.assert_allclose(np.diff(one_pass), 2.0, atol=1e-6)
    assert any(p[0] < 141.0 < p[-1] for p in passes)
    # the first look at entry into the footprint; looks go on until T1 is resolved (abandoned
    # when uav2 covers T1.L2, its last location)
    tr = res.tracks["uav2"]
    inside = np.linalg.norm(tr.pos_ne_m - small.targets[0].true_location_ne_m, axis=1) <= 150.0
    assert t[0] == pytest.approx(tr.time_s[inside][0], abs=1e-6)
    ab = [e for e in events(res, EventKind.TARGET_ABANDONED) if e.data["target"] == "T1"]
    if ab:  # looks stop when T1 is resolved
        assert 0.0 <= ab[0].time_s - t[-1] < 2.0
    else:  # not found: the looks go on as long as uav2 is inside the footprint
        assert 0.0 <= tr.time_s[inside][-1] - t[-1] < 2.0 + 1e-6


def test_periodic_looks_detect_at_a_look_and_later_looks_see_more(small, monkeypatch):
    """Probability 0.3, looks every 2 s, seeds 0-3: each detection happens at one of the looks
    (entry + a whole number of intervals), some after the first look of their pass, and more
    often than with one look per pass (same seeds)."""
    spy = _LookSpy(monkeypatch)
    m = with_detection_probability(small, 0.3)
    later, periodic, per_pass = 0, 0, 0
    for seed in range(4):
        spy.draws.clear()
        res = run_mission(m, seed=seed, config=ManagerConfig(adaptive_latency=False,
                                                             look_interval_s=2.0))
        for d in res.detections:
            t = sorted(tt for tt, vid in spy.draws if vid == d.vehicle)
            pas = next(p for p in _passes(t, 2.0 + 1e-6) if p[0] <= d.time_s <= p[-1])
            assert d.time_s == pas[-1]  # the look that saw it was the last one
            k = (d.time_s - pas[0]) / 2.0
            assert k == pytest.approx(round(k), abs=1e-6)
            later += k >= 1
        periodic += len(res.detections)
        once = run_mission(m, seed=seed, config=CFG)
        per_pass += len(once.detections)
    assert later >= 1
    assert periodic > per_pass


# -- 9. a vehicle lost during its orbit --------------------------------------------------------
def test_a_vehicle_lost_while_orbiting_hands_its_orbit_to_the_nearest_searcher(small):
    """uav2 detects T1 (about 137 s) and is lost at 190 s on its confirmation orbit: its orbit
    ends unconfirmed (end_s NaN), uav2 flies no further and never finishes; uav1, the only one
    still searching, takes the orbit over at the switch (an orbit_handed_over event), flies
    its own orbit about the detected position and confirms T1, then is re-planned for T2."""
    res = run_mission(R(small, faults=(Fault("uav2", 190.0),)), seed=0, config=CFG)
    (det,) = res.detections
    first, second = res.orbits
    assert det.vehicle == first.vehicle == "uav2" and det.time_s < first.start_s < 190.0
    assert math.isnan(first.end_s)
    (lost,) = events(res, EventKind.VEHICLE_LOST)
    assert (lost.vehicle, lost.time_s) == ("uav2", 190.0)
    (hand,) = events(res, EventKind.ORBIT_HANDED_OVER)
    assert (hand.vehicle, hand.data) == ("uav1", {"target": "T1", "lost": "uav2"})
    assert 190.0 <= hand.time_s < 192.0
    assert second.vehicle == "uav1" and second.target == "T1"
    np.testing.assert_allclose(second.center_ne_m, first.center_ne_m)
    assert hand.time_s < second.start_s < second.end_s
    (conf,) = events(res, EventKind.CONFIRMED)
    assert conf.vehicle == "uav1" and conf.time_s == second.end_s
    assert conf.data["orbit_s"] >= small.targets[0].confirm_orbit_s - 1e-6
    assert not events(res, EventKind.FINISHED, "uav2")
    assert res.tracks["uav2"].time_s[-1] <= 190.0 + 1e-9
    assert res.lost == {"uav2": 190.0}
    t1, t2 = res.targets
    assert t1.status is TargetStatus.CONFIRMED and t1.confirmed_s == second.end_s
    re = [e for e in events(res, EventKind.RETASKED) if e.data["trigger"] == "confirmed"]
    assert [e.vehicle for e in re] == ["uav1"] and re[0].data["target"] == "T2"
    assert t2.status is TargetStatus.ABANDONED
    assert [e.data["reason"] for e in events(res, EventKind.FINISHED, "uav1")] == ["home"]
    assert res.row()["success"] is True


# -- 10. detections with probability below one, across seeds ------------------------------------
def _consistent(res, m):
    """Each outcome agrees with the events, detections, orbits and tracks of its run."""
    by_id = {t.id: t for t in m.targets}
    for t in res.targets:
        dets = [d for d in res.detections if d.target == t.target]
        ev = [e for e in events(res, EventKind.DETECTED) if e.data["target"] == t.target]
        conf = [e for e in events(res, EventKind.CONFIRMED) if e.data["target"] == t.target]
        assert len(dets) == len(ev) <= 1
        if t.status in (TargetStatus.CONFIRMED, TargetStatus.DETECTED):
            assert t.present and len(dets) == 1 and dets[0].vehicle == t.vehicle
            assert t.detected_s == dets[0].time_s == ev[0].time_s
            (o,) = [o for o in res.orbits if o.target == t.target]
            assert o.vehicle == t.vehicle and t.detected_s < o.start_s
            # seen from inside the footprint
            assert dets[0].range_m <= m.vehicle(t.vehicle).sensor.footprint_radius_m + 1e-9
            assert np.linalg.norm(dets[0].vehicle_ne_m - by_id[t.target].true_location_ne_m) \
                == pytest.approx(dets[0].range_m)
        else:
            assert not dets and t.vehicle is None and math.isnan(t.detected_s)
        if t.status is TargetStatus.CONFIRMED:
            assert len(conf) == 1 and conf[0].vehicle == t.vehicle
            assert t.detected_s < t.confirmed_s == conf[0].time_s == o.end_s
            assert o.end_s - o.start_s == pytest.approx(by_id[t.target].confirm_orbit_s,
                                                        rel=0.25)
        else:
            assert not conf and math.isnan(t.confirmed_s)
        if t.status is TargetStatus.ABANDONED:
            assert len(t.covered) == len(by_id[t.target].locations)
    # every vehicle finishes once, within its budget here
    for v in m.vehicles:
        assert len(events(res, EventKind.FINISHED, v.id)) == 1
        assert res.tracks[v.id].time_s[-1] <= v.time_budget_s
    assert res.row()["success"] is all(
        t.status is TargetStatus.CONFIRMED for t in res.targets if t.present)


def test_detection_probability_half_outcomes_differ_by_seed_and_each_is_consistent(small):
    """Probability 0.5, one look per pass, seeds 0-3: T1 is confirmed on some seeds and, seen
    by no look, abandoned on others; each run's outcome is consistent with its records."""
    m = with_detection_probability(small, 0.5)
    outcomes = {}
    for seed in range(4):
        res = run_mission(m, seed=seed, config=CFG)
        _consistent(res, m)
        outcomes[seed] = res.targets[0].status
        assert res.targets[1].status is TargetStatus.ABANDONED  # T2 is absent
    assert set(outcomes.values()) == {TargetStatus.CONFIRMED, TargetStatus.ABANDONED}


# -- 11. a team search that stops at its time limit says so -------------------------------------
def test_a_plan_whose_team_search_stopped_at_its_limit_is_reported(small, monkeypatch):
    """The first plan's team search reports that it stopped at its time limit: its events, its
    Replan and the row's count say so; the later plans, which did not, say not."""
    real = planner.plan_mission
    calls = []

    def first_stops(mission, **kw):
        mp = real(mission, **kw)
        calls.append(mp)
        mp.stats["search_stopped_at_limit"] = len(calls) == 1
        return mp

    monkeypatch.setattr(planner, "plan_mission", first_stops)
    res = run_mission(small, seed=0, config=CFG)
    assert len(calls) >= 2
    assert [r.search_stopped_at_limit for r in res.replans] == [True] + [False] * (len(calls) - 1)
    assert all(e.data["search_stopped_at_limit"] for e in events(res, EventKind.PLANNED))
    assert not any(e.data["search_stopped_at_limit"] for e in events(res, EventKind.RETASKED))
    assert res.row()["replans_search_stopped"] == 1
