"""Arc length and its inverse (App. B) against scipy.integrate.quad."""

import numpy as np
import pytest
import scipy.integrate as sq
import scipy.interpolate as si
from hypothesis import given, settings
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


def quad_length_to(ctrl, tau, t=T, degree=4):
    """Arc length from the start to ``tau`` by scipy quad, span by span."""
    d = si.BSpline(t, ctrl, degree).derivative()
    spans = np.unique(t)
    total = 0.0
    for a, b in zip(spans[:-1], spans[1:], strict=True):
        if tau <= a:
            break
        total += sq.quad(lambda x: float(np.hypot(*d(x))), a, min(b, tau), epsabs=0,
                         epsrel=1e-13, limit=400)[0]
    return total


def random_walk_piece(seed, step_m=300.0):
    return SplinePiece(4, T, np.cumsum(np.random.default_rng(seed).normal(size=(12, 2))
                                       * step_m, axis=0))


@pytest.mark.parametrize("seed", range(3))
def test_knot_table_within_1e6_of_quad_at_every_knot(seed):
    """The accurate knot table is within 1e-6 relative of quad at every knot, and beats PAPER."""
    piece = lsq_piece(planner_like_path(seed=seed))
    c, b = piece._pp
    table = arclength.length_table(c, b)
    paper = arclength.length_table(c, b, ArcLengthMode.PAPER)
    at_knots = np.isin(table.sub_tau, b)
    np.testing.assert_array_equal(table.sub_tau[at_knots], b)
    ref = np.array([quad_length_to(piece.control_points_ne_m, x) for x in b])
    assert np.abs(table.sub_len[at_knots] - ref).max() <= 1e-6 * ref[-1]
    assert abs(table.total_m - ref[-1]) < abs(paper.total_m - ref[-1])


@pytest.mark.parametrize("n_queries", [5, 200])  # the fine-table path and the inverse table
@pytest.mark.parametrize("seed", range(4))
def test_inverse_meets_contract_against_quad(seed, n_queries):
    """|s(tau(s)) - s| <= INVERSE_TOL_M with s(tau) from scipy quad, on random pieces."""
    piece = random_walk_piece(seed) if seed % 2 else lsq_piece(planner_like_path(seed=seed))
    rng = np.random.default_rng(seed)
    s = rng.uniform(0, piece.length_m, n_queries)
    tau = piece.param_at_length(s)
    pick = rng.choice(n_queries, 5, replace=False)
    ref = np.array([quad_length_to(piece.control_points_ne_m, tau[i]) for i in pick])
    assert np.abs(ref - s[pick]).max() <= arclength.INVERSE_TOL_M


def test_piece_length_is_quad_length_and_table_total():
    """A piece's length agrees with quad to 1e-9 relative and with its own s(tau_max) exactly."""
    for piece in (lsq_piece(planner_like_path(seed=4)), random_walk_piece(7)):
        ref = quad_length(piece.control_points_ne_m)
        assert piece.length_m == pytest.approx(ref, rel=1e-9)
        assert piece.length_at([piece.tau_max])[0] == piece.length_m
        assert piece.length_table.total_m == piece.length_m


@settings(deadline=None, max_examples=20)
@given(st.integers(0, 2**32 - 1))
def test_small_and_large_batches_agree(seed):
    """Inverting one length or a batch of them gives the same s(tau) to 2 tol / 10."""
    piece = random_walk_piece(seed)
    s = np.random.default_rng(seed).uniform(0, piece.length_m, 64)
    big = piece.param_at_length(s)
    small = np.concatenate([piece.param_at_length(s[i:i + 1]) for i in range(8)])
    tol = 0.2 * arclength.INVERSE_TOL_M
    assert np.abs(piece.length_at(big) - s).max() <= 0.1 * arclength.INVERSE_TOL_M
    assert np.abs(piece.length_at(small) - piece.length_at(big[:8])).max() <= tol


def test_inverse_clamps_and_handles_zero_length():
    """Lengths outside [0, L] clamp to the ends; a zero-length piece gives finite parameters."""
    piece = lsq_piece(planner_like_path(seed=5))
    for n in (4, 60):  # the fine-table path and the inverse table
        s = np.r_[-5.0, 0.0, piece.length_m, piece.length_m + 9.0, np.zeros(n - 4)]
        tau = piece.param_at_length(s)
        assert tau[0] == 0.0 and tau[1] == 0.0 and tau[2] == 8.0 and tau[3] == 8.0
    dot = SplinePiece(4, T, np.ones((12, 2)) * 3.0)  # length 0 up to rounding
    assert dot.length_m <= 1e-12
    for n in (3, 60):
        tau = dot.param_at_length(np.linspace(-1, 1, n))
        assert np.all(np.isfinite(tau)) and np.all((tau >= 0) & (tau <= 8)) and tau[0] == 0


def test_near_cusp_piece_meets_contract():
    """A piece whose parametric speed nearly vanishes still inverts within the tolerance."""
    x = np.r_[np.linspace(0, 500, 6), np.linspace(500, 0, 6)]
    y = np.r_[np.zeros(6), np.full(6, 20.0)]
    piece = SplinePiece(4, T, np.c_[x, y])  # a hairpin: fast, near stop, back
    s = np.linspace(0, piece.length_m, 97)
    tau = piece.param_at_length(s)
    assert np.all(np.diff(tau) >= 0)
    for i in (10, 40, 48, 49, 50, 60, 90):
        ref = quad_length_to(piece.control_points_ne_m, tau[i])
        assert abs(ref - s[i]) <= arclength.INVERSE_TOL_M


@pytest.mark.parametrize("width_m", [0.1, 1.0, 10.0])  # 0.1: two near-stops in one span
def test_knot_table_within_1e6_of_quad_on_zigzags(width_m):
    """Near-stops of the parametric speed (a zigzag) keep the accurate mode within 1e-6 of quad."""
    x = np.array([0, 100, 0, 100, 0, 100, 0, 100, 0, 100, 0, 100.0])
    piece = SplinePiece(4, T, np.c_[x, np.linspace(0, width_m, 12)])
    c, b = piece._pp
    ref = quad_length(piece.control_points_ne_m)
    assert abs(arclength.length_table(c, b).total_m - ref) <= 1e-6 * ref
    assert abs(piece.length_m - ref) <= 1e-9 * ref


@pytest.mark.parametrize("seed", [32, 128, 1413])
def test_knot_table_within_1e6_of_quad_on_sharp_speed_dips(seed):
    """Random walks with a sharp speed dip inside a span (once off by up to 1.4e-4) stay in 1e-6."""
    piece = random_walk_piece(seed)
    c, b = piece._pp
    ref = quad_length(piece.control_points_ne_m)
    assert abs(arclength.length_table(c, b).total_m - ref) <= 1e-6 * ref


@pytest.mark.parametrize("seed", [374, 852])
def test_fine_table_and_inverse_across_near_cusps(seed):
    """Near-cusps (speed 1e-4 of its peak, between samples) keep s(tau) and tau(s) within 1e-7 m."""
    piece = random_walk_piece(seed)  # was off by 1.2e-5 m before spans were cut at near-stops
    assert abs(piece.length_m - quad_length(piece.control_points_ne_m)) <= arclength.INVERSE_TOL_M
    s = np.linspace(0.0, piece.length_m, 13)[1:-1]
    tau = piece.param_at_length(s)
    ref = np.array([quad_length_to(piece.control_points_ne_m, t) for t in tau])
    assert np.abs(ref - s).max() <= arclength.INVERSE_TOL_M
