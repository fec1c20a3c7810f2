"""Separation: plan-time check and resolution at nominal timing, and the in-flight monitor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerospline.errors import InputError
from aerospline.mission.separation import (
    ResolutionKind,
    delayed_timing,
    plan_separation,
    required_horizontal_m,
    resolve_separation,
    route_around,
    track_separation,
)
from aerospline.model import airframe_preset
from aerospline.spline.flyable import fit_feasible

RASCAL = airframe_preset("rascal")
V = RASCAL.speed_mps
E, VERT = 50.0, 15.0
D = required_horizontal_m(E, speed_mps=V)  # 50 + 2 * 10 + 22 * 0.5 = 81 m
K = 1.0 - 0.5 * (1.0 - RASCAL.min_speed_mps / V)  # lower half of the Rascal's speed band


def _line(start, end, n=301):
    pts = np.linspace(start, end, n)
    fit, rep = fit_feasible(pts, RASCAL)
    assert rep.feasible
    return fit.trajectory


@pytest.fixture(scope="module")
def crossing():
    """A flies north through the origin, B east through it; both reach it at t = 1000 / V.

    Each route is its vehicle's only one: it goes through the vehicle's target (A: 600 m north,
    B: 600 m east), and the two cross at the same point at the same time at one altitude."""
    a = _line([-1000.0, 0.0], [1000.0, 0.0])
    b = _line([0.0, -1000.0], [0.0, 1000.0])
    return {"A": a, "B": b}, {"A": np.array([600.0, 0.0]), "B": np.array([0.0, 600.0])}


def test_required_distance_is_e_plus_two_rho_plus_v_delta():
    assert required_horizontal_m(50.0, path_error_m=5.0, timing_error_s=0.5,
                                 speed_mps=20.0) == 70.0
    with pytest.raises(InputError, match="path_error_m"):
        required_horizontal_m(50.0, path_error_m=-1.0, speed_mps=20.0)


def test_crossing_routes_conflict_at_the_crossing(crossing):
    trajs, _ = crossing
    rep = plan_separation(trajs, {"A": 120.0, "B": 120.0}, horizontal_m=E, vertical_m=VERT)
    (p,) = rep.pairs
    assert not rep.clear and not p.clear
    assert p.least_m < 1.0
    assert p.at_s == pytest.approx(1000.0 / V, abs=0.2)
    # closer than D = 81 m while each is within D / sqrt(2) of the crossing
    (c0, c1), = p.conflicts
    assert c1 - c0 == pytest.approx(2 * (D / math.sqrt(2)) / V, abs=0.6)


def test_vertical_separation_clears_a_pair(crossing):
    trajs, _ = crossing
    rep = plan_separation(trajs, {"A": 120.0, "B": 135.0}, horizontal_m=E, vertical_m=VERT)
    assert rep.clear and rep.pairs[0].least_m < 1.0 and rep.pairs[0].conflicts == ()
    rep = plan_separation(trajs, {"A": 120.0, "B": 134.0}, horizontal_m=E, vertical_m=VERT)
    assert not rep.clear


def test_without_time_the_crossing_takes_an_altitude_layer_if_allowed(crossing):
    trajs, _ = crossing
    alts = {"A": 120.0, "B": 120.0}
    res = resolve_separation(trajs, alts, horizontal_m=E, vertical_m=VERT, max_offset_s=0.0,
                             slow_factor=K, allow_layers=True)
    assert res.resolved
    (act,) = res.actions
    assert act.kind is ResolutionKind.ALTITUDE and act.altitude_change_m == VERT
    assert act.cost_m == VERT and res.altitudes_m[act.vehicle] == 135.0
    res = resolve_separation(trajs, alts, horizontal_m=E, vertical_m=VERT, max_offset_s=0.0,
                             slow_factor=K)
    assert not res.resolved and res.actions[0].kind is ResolutionKind.UNRESOLVED


def test_parallel_routes_far_apart_are_clear():
    trajs = {"A": _line([0.0, 0.0], [2000.0, 0.0]), "B": _line([0.0, 200.0], [2000.0, 200.0])}
    rep = plan_separation(trajs, {"A": 100.0, "B": 100.0}, horizontal_m=E, vertical_m=VERT)
    assert rep.clear and rep.pairs[0].least_m == pytest.approx(200.0, abs=0.5)


def test_track_monitor_reports_losses_with_pair_time_and_distance():
    t = np.arange(0.0, 100.0, 0.5)
    a = np.c_[V * t - 1000.0, np.zeros_like(t)]
    b = np.c_[np.zeros_like(t), V * t - 1000.0 + 30.0]  # B 30 m ahead: least 30 / sqrt 2
    c = np.c_[np.full_like(t, 5000.0), np.zeros_like(t)]
    c[:10] = np.nan  # not yet flying
    ts = track_separation(t, {"A": a, "B": b, "C": c}, horizontal_m=E, vertical_m=VERT)
    (loss,) = ts.losses
    assert loss.pair == ("A", "B")
    assert loss.distance_m == pytest.approx(30.0 / math.sqrt(2), abs=V * 0.5)
    t_least = (1000.0 - 15.0) / V
    assert loss.time_s == pytest.approx(t_least, abs=0.5)
    assert loss.start_s < t_least < loss.end_s
    assert ts.least_m[("A", "B")] == pytest.approx(loss.distance_m)
    assert ts.least_m[("A", "C")] == pytest.approx(5000.0 - (V * 99.5 - 1000.0))
    s = ts.summary()
    assert s["separation_losses"] == 1 and s["min_separation_A_B_m"] == loss.distance_m
    # at different altitudes the same geometry is no loss
    ts = track_separation(t, {"A": a, "B": b}, horizontal_m=E, vertical_m=VERT,
                          altitudes_m={"A": 100.0, "B": 120.0})
    assert ts.losses == () and ts.least_m[("A", "B")] < E


def test_bad_track_input_is_an_input_error():
    with pytest.raises(InputError, match="positions_ne_m"):
        track_separation([0.0, 1.0], {"A": np.zeros((3, 2))}, horizontal_m=E, vertical_m=VERT)
    with pytest.raises(InputError, match="time_s"):
        track_separation([1.0, 0.0], {"A": np.zeros((2, 2))}, horizontal_m=E, vertical_m=VERT)


# -- speed-profile delays (what the mission manager applies before every dispatch) -----------

def test_delayed_timing_is_late_by_the_delay_after_the_slow_stretch():
    s, t = np.array([0.0, 2200.0]), np.array([0.0, 100.0])
    s2, t2 = delayed_timing((s, t), 5.0, slow_factor=0.8)
    # slow (0.8 V) until 5 s late: nominal time 5 / (1 / 0.8 - 1) = 20 s, at 440 m
    assert np.interp(440.0, s2, t2) == pytest.approx(25.0)
    assert np.interp(1000.0, s2, t2) == pytest.approx(1000.0 / 22.0 + 5.0)
    assert np.interp(220.0, s2, t2) == pytest.approx(12.5)  # 0.8 x the speed before
    assert np.all(np.diff(t2) > 0) and s2[-1] == 2200.0
    with pytest.raises(InputError, match="slow_factor"):
        delayed_timing((s, t), 5.0, slow_factor=1.0)


def test_plan_check_follows_the_given_timing(crossing):
    trajs, _ = crossing
    alts = {"A": 120.0, "B": 120.0}
    lin = {v: (np.array([0.0, tr.length_m]), np.array([0.0, tr.duration_s]))
           for v, tr in trajs.items()}
    rep = plan_separation(trajs, alts, horizontal_m=E, vertical_m=VERT, timing=lin)
    assert rep.pairs[0].least_m < 1.0
    late = dict(lin, B=delayed_timing(lin["B"], 8.0, slow_factor=0.8))
    rep = plan_separation(trajs, alts, horizontal_m=E, vertical_m=VERT, timing=late)
    # B reaches the crossing 8 s late, flying at V again: V * 8 / sqrt(2) apart at least
    assert rep.clear and rep.pairs[0].least_m == pytest.approx(V * 8.0 / math.sqrt(2), rel=0.02)


def test_crossing_is_resolved_by_a_speed_profile_on_the_same_routes(crossing):
    trajs, targets = crossing
    k = K
    res = resolve_separation(trajs, {"A": 120.0, "B": 120.0}, horizontal_m=E, vertical_m=VERT,
                             slow_factor=k, max_offset_s=30.0)
    assert res.resolved and not res.before.clear
    (act,) = res.actions
    assert act.kind is ResolutionKind.SPEED and act.cost_m == 0.0
    assert act.cost_s == act.delay_s == res.delays_s[act.vehicle]
    assert res.after.pairs[0].least_m >= D
    assert res.start_s == {"A": 0.0, "B": 0.0}  # nobody waits: one flies slower
    s, t = res.timing[act.vehicle]
    assert t[-1] == pytest.approx(trajs[act.vehicle].duration_s + act.delay_s)
    # the routes are unchanged: each still passes its target, later by the delay
    for vid, tr in trajs.items():
        pts = tr.sample(2.0)[:, :2]
        assert np.min(np.linalg.norm(pts - targets[vid], axis=1)) < 2.0
    d = res.to_dict()
    assert d["resolved"] and d["actions"][0]["kind"] == "speed"
    # a fixed vehicle is not delayed; with both fixed the pair is left unresolved
    res = resolve_separation(trajs, {"A": 120.0, "B": 120.0}, horizontal_m=E, vertical_m=VERT,
                             slow_factor=k, max_offset_s=30.0, fixed={"A"})
    assert res.resolved and res.actions[0].vehicle == "B"
    res = resolve_separation(trajs, {"A": 120.0, "B": 120.0}, horizontal_m=E, vertical_m=VERT,
                             slow_factor=k, max_offset_s=30.0, fixed={"A", "B"})
    assert not res.resolved and res.actions[0].kind is ResolutionKind.UNRESOLVED


def test_a_conflict_too_early_to_slow_down_for_is_not_resolved_by_speed():
    """Crossing 5 s after the start: flying at 0.886 V builds up 0.6 s, far from 5.2 s."""
    trajs = {"A": _line([-110.0, 0.0], [1000.0, 0.0]), "B": _line([0.0, -110.0], [0.0, 1000.0])}
    res = resolve_separation(trajs, {"A": 120.0, "B": 120.0}, horizontal_m=E, vertical_m=VERT,
                             slow_factor=0.886, max_offset_s=30.0)
    assert not res.resolved and res.actions[0].kind is ResolutionKind.UNRESOLVED


def test_segment_table_flies_the_given_timing(crossing):
    """The coordination maps follow a speed profile given to the segment table: the slowed
    vehicle's desired speed is k V until it is late by the delay, then V."""
    from aerospline.coordination.segments import segment_table

    trajs, _ = crossing
    tr = [trajs["A"], trajs["B"]]
    lin = (np.array([0.0, tr[1].length_m]), np.array([0.0, tr[1].duration_s]))
    late = delayed_timing(lin, 6.0, slow_factor=0.8)
    table = segment_table(tr, [[], []], timing=[None, late], measure=False)
    maps = table.coordination_maps()
    assert table.boundaries_s[-1] == pytest.approx(tr[1].duration_s + 6.0)
    v_d = maps.desired_speed_mps
    t_mid = 0.5 * (maps.segment_start_s[:-1] + maps.segment_start_s[1:])
    slow = t_mid < 6.0 / 0.25 * 1.25 - 5.0  # well inside the slow stretch (30 s)
    assert np.allclose(v_d[1, slow], 0.8 * V, rtol=1e-3)
    assert np.allclose(v_d[1, t_mid > 35.0][:-1], V, rtol=1e-3)
    assert np.allclose(v_d[0, : int(np.sum(t_mid < tr[0].duration_s - 5.0))], V, rtol=1e-3)
    with pytest.raises(InputError, match=r"timing\[1\]"):
        segment_table(tr, [[], []], timing=[None, (lin[0] * 0.5, lin[1])], measure=False)


def test_route_around_moves_the_path_sideways_and_keeps_its_marks():
    from aerospline.spline.trajectory import Mark

    pts = np.linspace([0.0, 0.0], [3000.0, 0.0], 751)
    fit, rep = fit_feasible(pts, RASCAL, breaks=(250, 625))
    tr = fit.trajectory
    ends = list(fit.break_indices[1:])
    tr = tr.with_marks([Mark(ends.index(250), "a"), Mark(ends.index(625), "b")])
    other = np.array([1700.0, 10.0])  # 10 m east of the path (to its right): go west
    new = route_around(tr, RASCAL, other, at_length_m=1700.0, radius_m=D, turn_radius_m=300.0)
    assert new is not None and new.speed_mps == tr.speed_mps
    p = new.sample(2.0)[:, :2]
    assert np.min(np.linalg.norm(p - other, axis=1)) >= D - 1.0
    assert np.min(p[:, 1]) == pytest.approx(-(D - 10.0), abs=1.0)
    for mk, at in zip(new.marks, ([1000.0, 0.0], [2500.0, 0.0]), strict=True):
        assert mk.label in ("a", "b")
        end = new.position_at_length([new.mark_length_m(mk)])[0]
        assert np.allclose(end, at, atol=1e-6)
    assert new.length_m > tr.length_m
    # a detour over a mark, or starting before the path, is refused
    assert route_around(tr, RASCAL, [2500.0, 0.0], at_length_m=2500.0, radius_m=D,
                        turn_radius_m=300.0) is None
    assert route_around(tr, RASCAL, [100.0, 0.0], at_length_m=100.0, radius_m=D,
                        turn_radius_m=300.0) is None
