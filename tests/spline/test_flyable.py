"""fit_feasible: leg by leg, failing legs re-fitted, infeasible legs named, cached legs reused."""

import math

import numpy as np
import pytest

from aerospline.errors import InfeasibleError
from aerospline.model import airframe_preset
from aerospline.model.airframe import Airframe
from aerospline.spline import flyable
from aerospline.spline.feasibility import check_feasibility
from aerospline.spline.fit import fit_path


def _arc_path(radius_m: float, step_m: float = 2.0) -> tuple[np.ndarray, int]:
    """A straight line, a 90 degree right turn of ``radius_m`` entered with a curvature step,
    a straight line: the fit must ramp the bank at the turn entry. Returns points and the
    index of the turn's middle (a break)."""
    a = np.c_[np.arange(0.0, 300.0, step_m), np.zeros(150)]
    t = np.linspace(0, math.pi / 2, int(radius_m * math.pi / 2 / step_m))[1:]
    arc = np.c_[300.0 + radius_m * np.sin(t), radius_m * (1 - np.cos(t))]
    end = arc[-1] + np.c_[np.zeros(150), np.arange(1, 151) * step_m]
    pts = np.vstack([a, arc, end])
    return pts, a.shape[0] + arc.shape[0] // 2


def test_legs_join_c2_and_match_a_whole_path_fit():
    """Fitted leg by leg, the trajectory is feasible, breaks exactly at the break point and is
    as close to the path as the one-pass fit of the whole path at the same tolerance."""
    af = airframe_preset("rascal")
    pts, brk = _arc_path(250.0)
    flyable.clear_fit_cache()
    fit, rep = flyable.fit_feasible(pts, af, [brk], require=True)
    assert rep.feasible
    assert check_feasibility(fit.trajectory, af).feasible
    assert brk in fit.break_indices
    whole = fit_path(pts, 2.0, speed_mps=af.speed_mps, breaks=[brk], lookahead=False,
                     end_frames=True)
    assert fit.max_deviation_m <= 2.0 + 1e-9
    assert abs(fit.max_deviation_m - whole.max_deviation_m) < 0.5
    for j in rep.junctions:
        assert abs(j.heading_jump_rad) < 1e-6 and abs(j.bank_jump_rad) < 1e-6


def test_a_leg_seen_before_comes_from_the_cache():
    af = airframe_preset("rascal")
    pts, brk = _arc_path(250.0)
    flyable.clear_fit_cache()
    a, _ = flyable.fit_feasible(pts, af, [brk])
    assert flyable.fit_stats().get("cache hits", 0) == 0
    b, _ = flyable.fit_feasible(pts, af, [brk])
    assert flyable.fit_stats()["cache hits"] == 2
    assert a.trajectory.pieces[0] is b.trajectory.pieces[0]


def test_a_leg_no_fit_makes_flyable_is_named():
    """A turn far tighter than the airframe's bank limit: no fit flies it, and with
    require=True the error names the vehicle and the leg instead of returning the fit."""
    af = Airframe("stiff", 20.0, 15.0, 25.0, math.radians(20), math.radians(10), 1.0)
    pts, brk = _arc_path(40.0)
    flyable.clear_fit_cache()
    fit, rep = flyable.fit_feasible(pts, af, [brk])
    assert not rep.feasible  # the old contract: the report says why
    assert flyable.fit_stats()["infeasible legs"] >= 1
    with pytest.raises(InfeasibleError, match=r"uav7 leg [01] \((start|L1) -> (L1|end)\)"):
        flyable.fit_feasible(pts, af, [brk], require=True, break_names=["L1"], name="uav7")


@pytest.mark.parametrize(("method", "first_label"), [
    (flyable.FitMethod.WITHIN_LIMITS, "certified fast fit"),
    (flyable.FitMethod.CHECKED, "fast fit, asked")])
def test_the_leg_holding_the_violation_is_the_one_named(method, first_label):
    """A straight first leg and a too-tight turn in the second: only the second is re-fitted
    (the first keeps its first fit) and the error names it."""
    af = airframe_preset("rascal")
    straight = np.c_[np.arange(-400.0, 0.0, 2.0), np.zeros(200)]
    pts, _ = _arc_path(60.0)
    path = np.vstack([straight, pts])
    brk = straight.shape[0]
    flyable.clear_fit_cache()
    fit, rep = flyable.fit_feasible(path, af, [brk], method=method)
    assert not rep.feasible
    stats = flyable.fit_stats()
    assert stats[first_label] == 1 and stats["infeasible legs"] == 1
    with pytest.raises(InfeasibleError, match=r"uav2 leg 1 \(T.L4 -> end\)"):
        flyable.fit_feasible(path, af, [brk], require=True, break_names=["T.L4"], name="uav2",
                             method=method)
