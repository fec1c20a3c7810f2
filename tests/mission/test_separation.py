"""Separation: plan-time check and resolution at nominal timing, and the in-flight monitor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerospline.errors import InputError
from aerospline.mission.separation import (
    ResolutionKind,
    plan_separation,
    required_horizontal_m,
    resolve_separation,
    track_separation,
)
from aerospline.model import airframe_preset
from aerospline.spline.flyable import fit_feasible

RASCAL = airframe_preset("rascal")
V = RASCAL.speed_mps
E, VERT = 50.0, 15.0
D = required_horizontal_m(E, speed_mps=V)  # 50 + 2 * 10 + 22 * 0.5 = 81 m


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


def test_crossing_is_resolved_by_a_start_offset_and_targets_stay_covered(crossing):
    trajs, targets = crossing
    res = resolve_separation(trajs, {"A": 120.0, "B": 120.0}, horizontal_m=E, vertical_m=VERT)
    assert res.resolved and not res.before.clear
    (act,) = res.actions
    assert act.kind is ResolutionKind.TIMING
    # perpendicular crossing at equal speeds: least distance V * delay / sqrt(2) >= D
    need = D * math.sqrt(2) / V
    assert need <= act.start_offset_s < need + 1.0 + 1e-9
    assert act.cost_s == act.start_offset_s and act.cost_m == pytest.approx(V * act.cost_s)
    assert res.after.pairs[0].least_m >= D
    assert res.start_s[act.vehicle] == act.start_offset_s
    # the routes are unchanged: each still passes its target, later by the offset
    for vid, tr in trajs.items():
        pts = tr.sample(2.0)[:, :2]
        assert np.min(np.linalg.norm(pts - targets[vid], axis=1)) < 2.0
    d = res.to_dict()
    assert d["resolved"] and d["actions"][0]["kind"] == "timing"


def test_without_time_the_crossing_takes_an_altitude_layer_if_allowed(crossing):
    trajs, _ = crossing
    alts = {"A": 120.0, "B": 120.0}
    res = resolve_separation(trajs, alts, horizontal_m=E, vertical_m=VERT, max_offset_s=0.0,
                             allow_layers=True)
    assert res.resolved
    (act,) = res.actions
    assert act.kind is ResolutionKind.ALTITUDE and act.altitude_change_m == VERT
    assert act.cost_m == VERT and res.altitudes_m[act.vehicle] == 135.0
    res = resolve_separation(trajs, alts, horizontal_m=E, vertical_m=VERT, max_offset_s=0.0)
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
