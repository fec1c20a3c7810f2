"""Arc length and its inverse (App. B) against scipy.integrate.quad."""

import numpy as np
import pytest
import scipy.integrate as sq
import scipy.interpolate as si
from hypothesis import given
from hypothesis import strategies as st

from aerospline.spline import (
    ArcLengthMode,
    SplinePiece,
    Trajectory,
    arclength,
    clamped_uniform_knots,
)

from ..conftest import planner_like_path

T = clamped_uniform_knots()


def quad_length(ctrl, t=T, degree=4):
    d = si.BSpline(t, ctrl, degree).derivative()
    spans = np.unique(t)
    return sum(sq.quad(lambda x: float(np.hypot(*d(x))), a, b, epsabs=0, epsrel=1e-13,
                       limit=400)[0] for a, b in zip(spans[:-1], spans[1:], strict=True))


def lsq_piece(points):
    d = np.r_[0, np.cumsum(np.hypot(*np.diff(points, axis=0).T))]
    return SplinePiece(4, T, si.make_lsq_spline(d / d[-1] * 8, points, T, 4).c)


def test_straight_line_length_exact():
    """A straight line's arc length is its chord in both modes."""
    p = np.c_[np.linspace(0, 1100, 12), np.linspace(0, 500, 12)]
    piece = SplinePiece(4, T, p)
    c, b = piece._pp
    for mode in ArcLengthMode:
        assert arclength.length_table(c, b, mode).total_m == pytest.approx(np.hypot(1100, 500),
                                                                           rel=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_accurate_mode_within_1e6_of_quad(seed):
    """The accurate (default) mode is within 1e-6 relative of scipy's quad."""
    piece = lsq_piece(planner_like_path(seed=seed))
    ref = quad_length(piece.control_points_ne_m)
    assert abs(piece.length_m - ref) <= 1e-6 * ref


def test_paper_mode_is_the_three_point_rule():
    """PAPER mode equals a 3-point Gauss-Legendre sum per knot span computed with scipy."""
    piece = lsq_piece(planner_like_path(seed=1))
    d = si.BSpline(T, piece.control_points_ne_m, 4).derivative()
    x, w = np.polynomial.legendre.leggauss(3)
    ref = sum(0.5 * (w * np.hypot(*d(a + 0.5 * (x + 1)).T)).sum() for a in range(8))
    c, b = piece._pp
    assert arclength.length_table(c, b, ArcLengthMode.PAPER).total_m == pytest.approx(ref,
                                                                                      rel=1e-13)


@given(st.integers(0, 2**32 - 1))
def test_monotone_and_inverse(seed):
    """s(tau) is monotone, tau(s(tau)) = tau and |s(tau(s)) - s| <= 1e-6 m."""
    p = np.cumsum(np.random.default_rng(seed).normal(size=(12, 2)) * 300, axis=0)
    piece = SplinePiece(4, T, p)
    tau = np.linspace(0, 8, 401)
    s = piece.length_at(tau)
    assert np.all(np.diff(s) >= -1e-9)
    assert s[0] == 0 and s[-1] == pytest.approx(piece.length_m, abs=1e-9)
    q = np.linspace(0, piece.length_m, 1001)
    assert np.abs(piece.length_at(piece.param_at_length(q)) - q).max() <= 1e-6
    back = piece.param_at_length(s)
    moving = np.gradient(s) > 1e-6  # where the curve has parametric speed
    assert np.abs(back - tau)[moving].max() <= 1e-6


def test_additive_over_pieces():
    """A trajectory's length is the sum of its pieces' and time maps to length by V."""
    a = lsq_piece(planner_like_path(seed=2)[:200])
    pts = planner_like_path(seed=2)[199:]
    b = lsq_piece(pts)
    traj = Trajectory((a, b), 22.0)
    assert traj.length_m == pytest.approx(a.length_m + b.length_m)
    assert traj.duration_s == pytest.approx(traj.length_m / 22.0)
    np.testing.assert_allclose(traj.position_at_time([0.0]), a.position([0.0]), atol=1e-9)
    np.testing.assert_allclose(traj.position_at_length([traj.length_m]), b.position([8.0]),
                               atol=1e-6)
