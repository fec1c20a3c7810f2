"""Subdivision of a piece at an arc length (Sec. 6.3, App. D)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline, make_interp_spline
from scipy.spatial import cKDTree

from aerospline.errors import InputError
from aerospline.spline import SplinePiece, clamped_uniform_knots
from aerospline.spline import subdivision as sd
from aerospline.spline.fit import fit_piece

MODES = list(sd.SubdivisionMode)
SAMPLINGS = list(sd.Sampling)


def turning_path(lead_m: float, radius_m: float, turn_rad: float, tail_m: float,
                 spacing_m: float = 10.0) -> np.ndarray:
    """Points along a straight, a circular turn (positive = right) and a straight, (n, 2) m."""
    pts = [np.zeros(2)]
    psi = 0.0
    for kind, amount in (("line", lead_m), ("arc", turn_rad), ("line", tail_m)):
        length = amount if kind == "line" else abs(amount) * radius_m
        n = max(1, int(round(length / spacing_m)))
        for _ in range(n):
            if kind == "arc":
                psi += amount / n
            pts.append(pts[-1] + (length / n) * np.array([np.cos(psi), np.sin(psi)]))
    return np.array(pts)


@pytest.fixture(scope="module")
def turn_piece() -> SplinePiece:
    """A planner-like 12-point piece: 400 m, a 120 deg right turn of 150 m radius, 400 m."""
    return fit_piece(turning_path(400.0, 150.0, np.radians(120), 400.0))


def polyline_distance(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Distance from each point to a dense polyline: nearest vertex (scipy), then its segments."""
    _, j = cKDTree(vertices).query(points)
    best = np.full(len(points), np.inf)
    for k0 in (j - 1, j):
        k0 = np.clip(k0, 0, len(vertices) - 2)
        a, b = vertices[k0], vertices[k0 + 1]
        ab = b - a
        w = np.clip(np.einsum("ij,ij->i", points - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
        best = np.minimum(best, np.hypot(*(points - a - w[:, None] * ab).T))
    return best


def dense_hausdorff(a: SplinePiece, a_range, b: SplinePiece, b_range, n: int = 20001) -> float:
    """Independent check: Hausdorff distance of two curves sampled as dense polylines (scipy)."""
    pa = BSpline(a.knots, a.control_points_ne_m, a.degree)(np.linspace(*a_range, n))
    pb = BSpline(b.knots, b.control_points_ne_m, b.degree)(np.linspace(*b_range, n))
    return max(polyline_distance(pa, pb).max(), polyline_distance(pb, pa).max())


def test_app_d_parameters_are_the_papers():
    """The interpolation parameters are App. D's, and lie at the basis maxima (Fig. A.1)."""
    paper = [0, 0.3408, 0.872, 1.605, 2.5, 3.5, 4.5, 5.5, 6.395, 7.128, 7.6585, 8]
    knots = clamped_uniform_knots(4, 12)
    np.testing.assert_array_equal(sd.APP_D_PARAMS, paper)
    np.testing.assert_array_equal(sd.interpolation_params(knots, 4), paper)
    x = np.linspace(0, 8, 80001)
    argmax = [x[np.argmax(BSpline(knots, np.eye(12)[m], 4)(x))] for m in range(12)]
    np.testing.assert_allclose(argmax, paper, atol=2e-3)  # the paper rounds


def test_generic_knots_use_computed_basis_maxima():
    """Other knot vectors get the maxima of their own basis functions (cubic, 8 points)."""
    knots = clamped_uniform_knots(3, 8)
    u = sd.interpolation_params(knots, 3)
    x = np.linspace(0, knots[-1], 50001)
    argmax = [x[np.argmax(BSpline(knots, np.eye(8)[m], 3)(x))] for m in range(8)]
    np.testing.assert_allclose(u, argmax, atol=1e-4)


def test_paper_mode_equals_scipy_interpolation(turn_piece):
    """PAPER mode is App. D: scipy's make_interp_spline of 12 equal-parameter samples (Eq. D.4)."""
    cut = 0.37 * turn_piece.length_m
    tau_cut = turn_piece.param_at_length(cut)[0]
    ref = BSpline(turn_piece.knots, turn_piece.control_points_ne_m, 4)
    parts = sd.subdivide(turn_piece, cut, mode=sd.SubdivisionMode.PAPER,
                         sampling=sd.Sampling.PARAMETER)
    for part, (lo, hi) in zip(parts, [(0.0, tau_cut), (tau_cut, 8.0)], strict=True):
        q = ref(np.linspace(lo, hi, 12))
        expect = make_interp_spline(sd.APP_D_PARAMS, q, k=4, t=turn_piece.knots).c
        np.testing.assert_allclose(part.control_points_ne_m, expect, atol=1e-9)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("sampling", SAMPLINGS)
def test_straight_line_is_exact(mode, sampling):
    """A straight line subdivides exactly: on the line, lengths add up, no jumps."""
    s = np.array([0, 30, 90, 200, 260, 400, 480, 600, 700, 820, 900, 1000.0])  # uneven speed
    direction = np.array([np.cos(0.7), np.sin(0.7)])
    line = SplinePiece(4, clamped_uniform_knots(), 100.0 + s[:, None] * direction)
    cut = 0.3 * line.length_m
    parts = sd.subdivide(line, cut, mode=mode, sampling=sampling)
    err = sd.subdivision_error(line, cut, parts)
    assert err.max_m < 1e-6
    assert parts[0].length_m == pytest.approx(cut, abs=1e-6)
    assert parts[1].length_m == pytest.approx(line.length_m - cut, abs=1e-6)
    assert err.position_jump_m < 1e-9 and err.heading_jump_rad < 1e-9
    assert err.bank_jump_rad < 1e-9


def test_smooth_mode_is_c2_paper_mode_is_not(turn_piece):
    """SMOOTH keeps heading and bank continuous at the cut; PAPER (position only) does not."""
    cut = 0.45 * turn_piece.length_m
    smooth = sd.subdivision_error(turn_piece, cut, sd.subdivide(turn_piece, cut))
    paper = sd.subdivision_error(
        turn_piece, cut, sd.subdivide(turn_piece, cut, mode=sd.SubdivisionMode.PAPER))
    assert smooth.position_jump_m < 1e-9
    assert smooth.heading_jump_rad < 1e-9 and smooth.curvature_jump_1pm < 1e-10
    assert smooth.bank_jump_rad < 1e-9
    assert paper.position_jump_m < 1e-9  # both interpolate the cut point
    assert paper.heading_jump_rad > 1e-4 and paper.bank_jump_rad > 1e-4
    assert smooth.max_m < paper.max_m


def test_smooth_end_conditions_match_original(turn_piece):
    """SMOOTH parts start and end with the original's heading and curvature at the cut."""
    def heading_curvature(p, tau):
        d = p.derivatives([tau], 2)[0]
        (x1, y1), (x2, y2) = d[1], d[2]
        return np.arctan2(y1, x1), (x1 * y2 - y1 * x2) / np.hypot(x1, y1) ** 3
    cut = 0.6 * turn_piece.length_m
    tau_cut = turn_piece.param_at_length(cut)[0]
    a, b = sd.subdivide(turn_piece, cut)
    ref = heading_curvature(turn_piece, tau_cut)
    np.testing.assert_allclose(heading_curvature(a, 8.0), ref, atol=1e-10)
    np.testing.assert_allclose(heading_curvature(b, 0.0), ref, atol=1e-10)
    np.testing.assert_allclose(heading_curvature(a, 0.0), heading_curvature(turn_piece, 0.0),
                               atol=1e-10)


def test_error_matches_independent_dense_check(turn_piece):
    """The reported deviation equals scipy's dense-cloud Hausdorff distance to 1 mm."""
    cut = 0.55 * turn_piece.length_m
    tau_cut = turn_piece.param_at_length(cut)[0]
    for mode in MODES:
        parts = sd.subdivide(turn_piece, cut, mode=mode)
        err = sd.subdivision_error(turn_piece, cut, parts)
        for part, rng, dev in zip(parts, [(0, tau_cut), (tau_cut, 8)], err.max_deviation_m,
                                  strict=True):
            assert dev == pytest.approx(dense_hausdorff(part, (0, 8), turn_piece, rng),
                                        abs=1e-3)


def test_degree_three_piece_subdivides():
    """Other shapes (cubic, 8 points) cut on their own knots, C2 in SMOOTH mode."""
    knots = clamped_uniform_knots(3, 8)
    ctrl = np.c_[np.linspace(0, 700, 8), 80 * np.sin(np.linspace(0, 3, 8))]
    piece = SplinePiece(3, knots, ctrl)
    parts = sd.subdivide(piece, 250.0)
    assert all(p.degree == 3 and p.knots is piece.knots for p in parts)
    err = sd.subdivision_error(piece, 250.0, parts)
    assert err.heading_jump_rad < 1e-9 and err.bank_jump_rad < 1e-9


@settings(deadline=None, max_examples=12)
@given(lead=st.floats(50, 600), radius=st.floats(120, 400),
       turn=st.floats(-2.6, 2.6).filter(lambda t: abs(t) > 0.2), tail=st.floats(50, 600),
       frac=st.floats(0.08, 0.92), mode=st.sampled_from(MODES),
       sampling=st.sampled_from(SAMPLINGS))
def test_subdivision_keeps_the_curve(lead, radius, turn, tail, frac, mode, sampling):
    """Each part stays within its reported error of the original part; lengths add up."""
    piece = fit_piece(turning_path(lead, radius, turn, tail))
    cut = frac * piece.length_m
    tau_cut = piece.param_at_length(cut)[0]
    parts = sd.subdivide(piece, cut, mode=mode, sampling=sampling)
    err = sd.subdivision_error(piece, cut, parts)
    for part, rng, dev in zip(parts, [(0, tau_cut), (tau_cut, 8)], err.max_deviation_m,
                              strict=True):
        assert dense_hausdorff(part, (0, 8), piece, rng, n=8001) <= dev + 1e-3
    total = parts[0].length_m + parts[1].length_m
    assert total == pytest.approx(piece.length_m, rel=2e-3)
    assert err.position_jump_m < 1e-6


@pytest.mark.parametrize("cut, field", [
    (0.0, "cut_length_m"), (-5.0, "cut_length_m"), (1e9, "cut_length_m"),
    (float("nan"), "cut_length_m"), ("100", "cut_length_m"), (True, "cut_length_m"),
])
def test_bad_cut_is_rejected(turn_piece, cut, field):
    """A cut outside (0, length) or not a number raises InputError naming cut_length_m."""
    with pytest.raises(InputError, match=field):
        sd.subdivide(turn_piece, cut)


def test_bad_arguments_are_rejected(turn_piece):
    """A non-piece, a string mode or sampling raise InputError naming the argument."""
    with pytest.raises(InputError, match="piece"):
        sd.subdivide(np.zeros((12, 2)), 10.0)
    with pytest.raises(InputError, match="mode"):
        sd.subdivide(turn_piece, 10.0, mode="smooth")
    with pytest.raises(InputError, match="sampling"):
        sd.subdivide(turn_piece, 10.0, sampling="parameter")
    with pytest.raises(InputError, match="speed_mps"):
        sd.subdivision_error(turn_piece, 10.0, sd.subdivide(turn_piece, 10.0), speed_mps=0.0)
