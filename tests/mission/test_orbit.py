"""Tests of the confirmation orbit (Sec. 2): feasible pieces on a circle of radius >= r_min."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aerospline.errors import InputError
from aerospline.mission.orbit import orbit_radius_m, plan_orbit
from aerospline.model import airframe_preset
from aerospline.spline.feasibility import check_feasibility

RASCAL = airframe_preset("rascal")
CENTER = np.array([500.0, 300.0])


def test_radius_rule():
    """R = max(r_min / 0.7, min(r_plan, 0.95 footprint)) and never below r_min."""
    r_min = RASCAL.min_turn_radius_m
    assert orbit_radius_m(RASCAL, planning_radius_m=170.0, footprint_radius_m=150.0) == \
        pytest.approx(142.5)
    assert orbit_radius_m(RASCAL, planning_radius_m=130.0, footprint_radius_m=400.0) == 130.0
    assert orbit_radius_m(RASCAL, planning_radius_m=170.0, footprint_radius_m=50.0) == \
        pytest.approx(r_min / 0.7)
    assert orbit_radius_m(RASCAL, planning_radius_m=1.0, footprint_radius_m=1.0) >= r_min


def test_orbit_pieces_are_feasible_and_on_the_circle():
    """The fitted orbit passes check_feasibility and its circle part stays within 2 m of R."""
    r = 140.0
    op = plan_orbit((0.0, 0.0, 0.3), CENTER, airframe=RASCAL, radius_m=r, orbit_s=60.0,
                    entry_radius_m=r)
    assert op.feasible and check_feasibility(op.trajectory, RASCAL).feasible
    assert op.trajectory.pieces[0].degree == 4 and op.trajectory.pieces[0].n_control == 12
    np.testing.assert_allclose(op.trajectory.position_at_length([0.0])[0], [0.0, 0.0], atol=1e-6)
    s = np.linspace(op.entry_length_m + 30.0, op.trajectory.length_m, 400)
    d = np.linalg.norm(op.trajectory.position_at_length(s) - CENTER, axis=1)
    assert np.max(np.abs(d - r)) <= op.fit_tolerance_m + 0.1
    # the confirmation part of the circle is V * orbit_s long (within the fit's tolerance)
    circle = op.confirm_length_m - op.entry_length_m
    assert circle == pytest.approx(RASCAL.speed_mps * 60.0, abs=30.0)
    assert op.trajectory.piece_start_m[op.confirm_piece + 1] == pytest.approx(op.confirm_length_m)


def test_direction_follows_the_side_of_the_target():
    """Target to the right of the heading: clockwise; to the left: counter-clockwise."""
    right = plan_orbit((0.0, 0.0, 0.0), [0.0, 400.0], airframe=RASCAL, radius_m=130.0,
                       orbit_s=10.0, entry_radius_m=130.0)
    left = plan_orbit((0.0, 0.0, 0.0), [0.0, -400.0], airframe=RASCAL, radius_m=130.0,
                      orbit_s=10.0, entry_radius_m=130.0)
    assert right.clockwise and not left.clockwise


def test_radius_below_r_min_is_refused():
    """A radius under the airframe's r_min is an InputError naming radius_m."""
    with pytest.raises(InputError, match="radius_m"):
        plan_orbit((0.0, 0.0, 0.0), CENTER, airframe=RASCAL, radius_m=50.0, orbit_s=30.0,
                   entry_radius_m=130.0)


@settings(deadline=None, max_examples=4)
@given(st.floats(-math.pi, math.pi), st.floats(0.0, 2 * math.pi), st.floats(60.0, 600.0))
def test_orbit_feasible_from_any_pose(psi, bearing, dist):
    """From any heading and range (inside or outside the circle) the orbit is feasible."""
    pose = (CENTER[0] - dist * math.cos(bearing), CENTER[1] - dist * math.sin(bearing), psi)
    op = plan_orbit(pose, CENTER, airframe=RASCAL, radius_m=135.0, orbit_s=20.0,
                    entry_radius_m=135.0)
    assert op.feasible
    assert op.radius_m >= RASCAL.min_turn_radius_m


def test_orbit_in_wind_is_an_ellipse_inside_the_radius_needing_less_bank():
    """In 6 m/s + 1.5 m/s gusts the ellipse orbit keeps within R of the target (the footprint)
    and needs less bank in that wind than the circle; both are checked in the wind."""
    from aerospline.mission.orbit import OrbitShape, orbit_axes_m, orbit_tan_bank
    from aerospline.units import wind_vector

    r, v = 142.5, RASCAL.speed_mps
    a, b = orbit_axes_m(r, v, 7.5)
    assert a == r and 0.85 * r < b < 0.92 * r
    circle, ellipse = orbit_tan_bank(r, r, v, 7.5), orbit_tan_bank(a, b, v, 7.5)
    assert circle == pytest.approx((v + 7.5) ** 2 / (9.80665 * r), rel=1e-4)
    assert math.degrees(math.atan(circle)) > 30.0 > math.degrees(math.atan(ellipse))
    w = wind_vector(6.0, math.radians(45.0))
    for pose in [(0.0, 0.0, 0.3), (-800.0, 300.0, -1.0)]:
        op = plan_orbit(pose, CENTER, airframe=RASCAL, radius_m=r, orbit_s=60.0,
                        entry_radius_m=170.8, wind_ne_mps=w, gust_mps=1.5,
                        shape=OrbitShape.ELLIPSE)
        circ = plan_orbit(pose, CENTER, airframe=RASCAL, radius_m=r, orbit_s=60.0,
                          entry_radius_m=170.8, wind_ne_mps=w, gust_mps=1.5)  # the default
        assert circ.feasibility.gust_mps == 1.5
        sc = np.linspace(circ.entry_length_m + 30.0, circ.trajectory.length_m, 400)
        dc = np.linalg.norm(circ.trajectory.position_at_length(sc) - CENTER, axis=1)
        assert np.max(np.abs(dc - r)) <= circ.fit_tolerance_m + 0.1
        assert op.feasibility.gust_mps == 1.5
        assert op.feasibility.wind_ne_mps == pytest.approx(tuple(w))
        s = np.linspace(op.entry_length_m + 30.0, op.trajectory.length_m, 400)
        d = np.linalg.norm(op.trajectory.position_at_length(s) - CENTER, axis=1)
        assert d.max() <= r + op.fit_tolerance_m + 0.1
        assert d.min() >= b - op.fit_tolerance_m - 0.1
        steady = check_feasibility(op.trajectory, RASCAL, wind_ne_mps=w)
        steady_circle = check_feasibility(circ.trajectory, RASCAL, wind_ne_mps=w)
        assert steady.feasible
        assert steady.max_bank_rad < steady_circle.max_bank_rad
