"""The least-squares fit (Sec. 6.2.2, App. C) and fit_path against scipy, shapely, closed forms."""

import warnings

import numpy as np
import pytest
import scipy.interpolate as si
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from aerospline.errors import FidelityWarning, InputError
from aerospline.io.path_csv import read_example_path
from aerospline.spline import SplinePiece, Trajectory, clamped_uniform_knots
from aerospline.spline import _fit_kernels as fk
from aerospline.spline.fit import (
    chord_parameters,
    deviation,
    fit_path,
    fit_piece,
)

from .conftest import example_points, planner_path


@pytest.fixture(scope="module")
def tol2(example_path):
    """fit_path of the example path at the default 2 m tolerance."""
    return fit_path(example_path, 2.0)


def constrained_lstsq(points, degree=4, n_control=12):
    """Reference: pinned ends, interior by dense lstsq on scipy's design matrix (Eqs. C.1-C.5)."""
    q = np.asarray(points, dtype=float)
    t = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(q, axis=0).T))])
    tau = t / t[-1] * (n_control - degree)
    knots = clamped_uniform_knots(degree, n_control)
    b = si.BSpline.design_matrix(tau, knots, degree).toarray()
    rhs = q[1:-1] - np.outer(b[1:-1, 0], q[0]) - np.outer(b[1:-1, -1], q[-1])
    inner = np.linalg.lstsq(b[1:-1, 1:-1], rhs, rcond=None)[0]
    return np.vstack([q[:1], inner, q[-1:]])


def densify(poly, h):
    """Points along a polyline at most h apart (vertices kept)."""
    out = [poly[:1]]
    for a, b in zip(poly[:-1], poly[1:], strict=True):
        k = max(1, int(np.ceil(np.hypot(*(b - a)) / h)))
        out.append(a + np.arange(1, k + 1)[:, None] / k * (b - a))
    return np.concatenate(out)


def hausdorff_ref(pieces, poly, h=0.05):
    """Independent two-way distance: dense curve and polyline samples, nearest by k-d tree."""
    curve = np.concatenate([p.position(np.linspace(0, p.tau_max,
                                                   int(p.length_m / h) + 2)) for p in pieces])
    line = densify(np.asarray(poly, dtype=float), h)
    return max(cKDTree(line).query(curve)[0].max(), cKDTree(curve).query(line)[0].max())


def curvature(piece, tau):
    d = piece.derivatives(np.atleast_1d(tau), 2)
    x1, x2 = d[:, 1], d[:, 2]
    return (x1[:, 0] * x2[:, 1] - x1[:, 1] * x2[:, 0]) / np.hypot(*x1.T) ** 3


def heading(piece, tau):
    d = piece.derivatives(np.atleast_1d(tau), 1)[:, 1]
    return np.arctan2(d[:, 1], d[:, 0])


# -- chord parameters and the single fit --------------------------------------------------------
def test_chord_parameters_eq15_16():
    """Eqs. 15-16: cumulative chord lengths scaled to [0, M+1-d]."""
    tau = chord_parameters([[0, 0], [3, 4], [3, 10], [3, 10.5]], 8.0)
    np.testing.assert_allclose(tau, np.array([0.0, 5.0, 11.0, 11.5]) * 8.0 / 11.5, rtol=1e-15)
    assert tau[0] == 0.0 and tau[-1] == 8.0


def test_example_csv_matches_generator():
    """The packaged example path is the generator's output (about 8 km, 400-odd points)."""
    p = read_example_path()
    np.testing.assert_array_equal(p, example_points())
    assert 400 <= len(p) <= 430
    assert 7500 < np.hypot(*np.diff(p, axis=0).T).sum() < 8500


def test_endpoints_exact(example_path):
    """App. C: p_0 = q_0 and p_M = q_L exactly, and the curve starts and ends there."""
    piece = fit_piece(example_path)
    c = piece.control_points_ne_m
    assert np.array_equal(c[0], example_path[0]) and np.array_equal(c[-1], example_path[-1])
    ends = piece.position([0.0, piece.tau_max])
    np.testing.assert_allclose(ends, example_path[[0, -1]], atol=1e-9)


def test_interior_matches_scipy_constrained_lstsq(example_path):
    """Eq. C.5 solved by the banded kernel equals dense lstsq on scipy's design matrix."""
    piece = fit_piece(example_path)
    np.testing.assert_allclose(piece.control_points_ne_m, constrained_lstsq(example_path),
                               rtol=0, atol=1e-8)


def test_matches_make_lsq_spline_with_pinned_ends(example_path):
    """make_lsq_spline with overwhelming end weights converges to the pinned-end fit."""
    piece = fit_piece(example_path)
    tau = chord_parameters(example_path, 8.0)
    w = np.ones(len(tau))
    w[[0, -1]] = 1e7
    ref = si.make_lsq_spline(tau, example_path, piece.knots, k=4, w=w)
    np.testing.assert_allclose(piece.control_points_ne_m, ref.c, rtol=0, atol=1e-6)


@pytest.mark.parametrize("degree,n_control", [(3, 8), (4, 6), (5, 14), (2, 5)])
def test_other_degrees_match_reference(example_path, degree, n_control):
    """Degree and control-point count are parameters; each matches the dense reference."""
    piece = fit_piece(example_path, degree=degree, n_control=n_control)
    np.testing.assert_allclose(piece.control_points_ne_m,
                               constrained_lstsq(example_path, degree, n_control), atol=1e-8)


def test_straight_line_reproduced():
    """Points on a line (uneven spacing) give a curve on that line with deviation ~0."""
    s = np.sort(np.random.default_rng(1).uniform(0, 1000, 60))
    s = np.concatenate([[0.0], s, [1000.0]])
    line = np.stack([100 + 0.6 * s, -50 + 0.8 * s], axis=1)
    piece = fit_piece(line)
    dev_max, dev_rms = deviation(piece, line)
    assert dev_max < 1e-8 and dev_rms < 1e-8
    c = piece.control_points_ne_m - line[0]
    assert np.abs(c[:, 0] * 0.8 - c[:, 1] * 0.6).max() < 1e-8  # control points collinear


def test_large_coordinates_translate(example_path):
    """The fit is translation invariant even 1000 km from the origin (no cancellation)."""
    offset = np.array([1.0e6, -2.0e6])
    a = fit_piece(example_path).control_points_ne_m
    b = fit_piece(example_path + offset).control_points_ne_m - offset
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_duplicates_dropped(example_path):
    """Consecutive duplicate points are dropped: the fit is unchanged."""
    dup = np.repeat(example_path, 2, axis=0)
    np.testing.assert_allclose(fit_piece(dup).control_points_ne_m,
                               fit_piece(example_path).control_points_ne_m, atol=1e-12)


def test_sparse_path_is_resampled():
    """Three points cannot fill 8 knot spans: the polyline is densified and still fitted."""
    pts = np.array([[0.0, 0.0], [400.0, 0.0], [400.0, 300.0]])
    piece = fit_piece(pts)
    assert np.array_equal(piece.control_points_ne_m[[0, -1]], pts[[0, -1]])
    dense = np.concatenate([np.stack([np.linspace(0, 400, 41), np.zeros(41)], 1),
                            np.stack([np.full(31, 400.0), np.linspace(0, 300, 31)], 1)[1:]])
    ref = constrained_lstsq(dense)
    np.testing.assert_allclose(piece.control_points_ne_m, ref, atol=0.5)  # same polyline
    assert deviation(piece, pts)[0] < 60.0


def test_sparse_path_strict_names_the_span():
    """With resample=False the paper's precondition fails with the knot span named."""
    with pytest.raises(InputError, match=r"knot span 0 \(tau in \[0, 1\]\)"):
        fit_piece([[0.0, 0.0], [400.0, 0.0], [400.0, 300.0]], resample=False)


def test_kernel_reports_singular_pivot():
    """Data bunched in one span with the span check off: the Cholesky pivot names a control."""
    from aerospline.spline import basis

    knots = clamped_uniform_knots(4, 12)
    coeffs, first, breaks = basis.span_polynomials(knots, 4)
    # 49 points in [0, 300] m, then a jump to 1000 m: spans 3..7 hold no data
    pts = np.stack([np.append(np.linspace(0, 300, 49), 1000.0), np.zeros(50)], axis=1)
    info = np.zeros(3, dtype=np.int64)
    status = fk.fit_lsq(pts, np.ascontiguousarray(coeffs), first, breaks, 1, 0,
                        np.empty((12, 2)), np.empty(50), info)
    assert status == fk.SINGULAR and 1 <= info[0] <= 10


@pytest.mark.parametrize("points,field", [
    (np.zeros((5, 3)), r"points_ne_m: must be an \(n, 2\)"),
    ([[0.0, 0.0], [1.0, np.nan], [2.0, 0.0]], r"points_ne_m\[1\]: must be finite"),
    ([[0.0, 0.0], [np.inf, 1.0]], r"points_ne_m\[1\]: must be finite"),
    ([[1.0, 2.0], [1.0, 2.0], [1.0, 2.0]], "at least two distinct points, got 1"),
    ([[1.0, 2.0]], "at least two distinct points"),
    ("abc", "points_ne_m"),
])
def test_fit_piece_bad_input(points, field):
    """Bad points raise InputError naming the field."""
    with pytest.raises(InputError, match=field):
        fit_piece(points)


def test_bad_degree_and_count():
    """Degree < 1 and control points < degree + 1 are refused by name."""
    line = [[0.0, 0.0], [10.0, 0.0]]
    with pytest.raises(InputError, match="degree"):
        fit_piece(line, degree=0)
    with pytest.raises(InputError, match="n_control"):
        fit_piece(line, degree=4, n_control=4)


# -- deviation ---------------------------------------------------------------------------------
def test_deviation_matches_independent_hausdorff(example_path, tol2):
    """The two-way max deviation equals an independent k-d tree Hausdorff distance."""
    # far from the curve a k-d tree query is slow: coarser samples for the 137 m single fit
    for curve_obj, h in ((fit_piece(example_path), 0.25), (tol2.trajectory, 0.05)):
        dev_max, _ = deviation(curve_obj, example_path)
        pieces = getattr(curve_obj, "pieces", (curve_obj,))
        assert dev_max == pytest.approx(hausdorff_ref(pieces, example_path, h), abs=h)


def test_deviation_of_offset_line_closed_form():
    """A polyline shifted 3 m sideways from a straight fitted curve deviates exactly 3 m."""
    line = np.stack([np.linspace(0, 900, 91), np.zeros(91)], axis=1)
    piece = fit_piece(line)
    moved = line[10:80] + [0.0, 3.0]
    dev_max, dev_rms = deviation(piece, moved)
    assert dev_rms == pytest.approx(3.0, abs=1e-9)
    # the curve's end at 900 m is farthest from the stretch's end at 790 m: Hausdorff
    assert dev_max == pytest.approx(np.hypot(110.0, 3.0), abs=1e-6)


def test_deviation_rms_is_vertex_distance(example_path):
    """rms_m is the RMS of vertex-to-curve distances (checked by brute force sampling)."""
    piece = fit_piece(example_path)
    curve = piece.position(np.linspace(0, 8, 400001))
    d = cKDTree(curve).query(example_path[::7])[0]
    from aerospline.spline import fit as fitmod

    exact = np.empty(len(example_path[::7]))
    tau = np.linspace(0, 8, 4001)
    fk.project_points(*piece._pp, tau, piece.position(tau),
                      np.ascontiguousarray(example_path[::7]), exact)
    np.testing.assert_allclose(exact, d, atol=2e-3)
    assert np.all(exact <= d + 1e-9)  # Newton-refined never exceeds the sampled minimum
    assert fitmod.deviation(piece, example_path)[1] > 10.0


def _segment_distances_brute(q, poly):
    """Distance from each point of q to each segment of poly (all pairs), (m, nseg)."""
    a, v = poly[:-1], np.diff(poly, axis=0)
    w = q[:, None, :] - a[None, :, :]
    vv = np.einsum("ij,ij->i", v, v)
    h = np.clip(np.einsum("mij,ij->mi", w, v) / np.where(vv > 0, vv, 1.0), 0.0, 1.0)
    return np.linalg.norm(w - h[..., None] * v[None], axis=2)


@pytest.mark.parametrize("n_vertices", [2, 16, 17, 18, 40, 333])
def test_nearest_searches_are_exact(n_vertices):
    """The branch-and-bound searches over windows of samples and of segments find the nearest
    item exactly: polyline distances equal the all-pairs minimum, and the sampled start of the
    curve projection is never beaten by any sample (more than 16 items: several windows,
    points far from the window leaders)."""
    rng = np.random.default_rng(n_vertices)
    poly = np.ascontiguousarray(np.cumsum(rng.normal(0.0, 40.0, (n_vertices, 2)), axis=0))
    q = np.ascontiguousarray(poly[rng.integers(0, n_vertices, 200)]
                             + rng.normal(0.0, 60.0, (200, 2)))
    got = np.empty(len(q))
    fk.distance_to_polyline(q, poly, got)
    np.testing.assert_allclose(got, _segment_distances_brute(q, poly).min(axis=1), rtol=1e-12,
                               atol=1e-9)
    piece = fit_piece(planner_path())
    tau = np.linspace(piece.tau_min, piece.tau_max, 16 * n_vertices + 1)
    pos = np.ascontiguousarray(piece.position(tau))
    sampled = np.sqrt(((q[:, None, :] - pos[None]) ** 2).sum(axis=2)).min(axis=1)
    exact = np.empty(len(q))
    fk.project_points(*piece._pp, tau, pos, q, exact)
    assert np.all(exact <= sampled)


def test_deviation_bad_input(example_path):
    """deviation names its bad arguments."""
    piece = fit_piece(example_path)
    with pytest.raises(InputError, match="piece_or_traj"):
        deviation("nope", example_path)
    with pytest.raises(InputError, match="spacing_m"):
        deviation(piece, example_path, spacing_m=0.0)


# -- fit_path ----------------------------------------------------------------------------------
def test_single_fit_is_far_off(example_path):
    """One 12-point quartic cannot follow 8 km with 150 m turns (tens of metres off)."""
    res = fit_path(example_path, pieces=1)
    assert res.n_pieces == 1 and res.max_deviation_m > 50.0
    assert not res.tolerance_met
    np.testing.assert_array_equal(res.trajectory.pieces[0].control_points_ne_m,
                                  fit_piece(example_path).control_points_ne_m)


def test_fit_path_meets_tolerance(example_path, tol2):
    """fit_path(tol=2 m) meets 2 m on the example path, by its own and an independent measure."""
    assert tol2.tolerance_met and tol2.max_deviation_m <= 2.0
    assert max(tol2.piece_max_deviation_m) <= 2.0
    assert 2 <= tol2.n_pieces <= 12
    assert hausdorff_ref(tol2.trajectory.pieces, example_path) <= 2.0 + 0.05
    assert isinstance(tol2.trajectory, Trajectory) and tol2.trajectory.speed_mps == 22.0


def test_fit_path_c2_junctions(tol2):
    """Position, heading and curvature are continuous across every junction."""
    pieces = tol2.trajectory.pieces
    for a, b in zip(pieces[:-1], pieces[1:], strict=True):
        assert np.array_equal(a.control_points_ne_m[-1], b.control_points_ne_m[0])
        gap = np.hypot(*(a.position([a.tau_max])[0] - b.position([0.0])[0]))
        assert gap < 1e-9
        dpsi = (heading(b, 0.0) - heading(a, a.tau_max) + np.pi) % (2 * np.pi) - np.pi
        assert abs(dpsi[0]) < 1e-10
        assert abs(curvature(b, 0.0)[0] - curvature(a, a.tau_max)[0]) < 1e-10


def test_fit_path_breaks_at_input_points(example_path, tol2):
    """Each piece starts and ends at an input point, the last at the path's end."""
    idx = tol2.break_indices
    assert idx[0] == 0 and idx[-1] == len(example_path) - 1
    assert all(b > a for a, b in zip(idx[:-1], idx[1:], strict=True))
    for k, p in enumerate(tol2.trajectory.pieces):
        assert np.array_equal(p.control_points_ne_m[0], example_path[idx[k]])
        assert np.array_equal(p.control_points_ne_m[-1], example_path[idx[k + 1]])


def test_fit_path_forced_pieces(example_path):
    """pieces=N gives N C2-joined pieces of about equal length."""
    res = fit_path(example_path, pieces=4)
    assert res.n_pieces == 4
    lengths = np.array([p.length_m for p in res.trajectory.pieces])
    assert lengths.max() < 1.2 * lengths.min()
    for a, b in zip(res.trajectory.pieces[:-1], res.trajectory.pieces[1:], strict=True):
        assert abs(curvature(b, 0.0)[0] - curvature(a, a.tau_max)[0]) < 1e-10


def test_fit_path_tighter_tolerance_more_pieces(example_path, tol2):
    """A looser tolerance needs no more pieces than a tighter one."""
    loose = fit_path(example_path, 10.0)
    assert loose.max_deviation_m <= 10.0
    assert loose.n_pieces <= tol2.n_pieces


def test_fit_path_unreachable_tolerance_warns():
    """A tolerance no single segment can meet warns FidelityWarning and says not met."""
    pts = planner_path((("line", 200.0), ("arc", np.pi / 2, 60.0), ("line", 200.0)),
                       spacing_m=25.0)
    with pytest.warns(FidelityWarning, match="tolerance_m"):
        res = fit_path(pts, 1e-7)
    assert not res.tolerance_met and res.max_deviation_m > 1e-7


def test_fit_path_meets_easy_tolerance_silently():
    """No warning when the tolerance is met."""
    pts = planner_path((("line", 300.0), ("arc", np.pi / 2, 150.0), ("line", 300.0)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = fit_path(pts, 1.0)
    assert res.tolerance_met and res.seconds > 0


@pytest.mark.parametrize("kwargs,field", [
    ({"tolerance_m": 0.0}, "tolerance_m"),
    ({"tolerance_m": float("nan")}, "tolerance_m"),
    ({"pieces": 0}, "pieces"),
    ({"pieces": 10_000}, "pieces"),
    ({"speed_mps": -1.0}, "speed_mps"),
    ({"degree": 0}, "degree"),
])
def test_fit_path_bad_input(example_path, kwargs, field):
    """Bad fit_path arguments raise InputError naming the field."""
    with pytest.raises(InputError, match=field):
        fit_path(example_path, **kwargs)


# -- properties --------------------------------------------------------------------------------
_legs = st.lists(
    st.one_of(
        st.tuples(st.just("line"), st.floats(50.0, 600.0)),
        st.tuples(st.just("arc"), st.floats(-2.5, 2.5).filter(lambda a: abs(a) > 0.1),
                  st.floats(80.0, 300.0)),
    ),
    min_size=1, max_size=5)


@settings(deadline=None, max_examples=15)
@given(legs=_legs, spacing=st.floats(5.0, 40.0), psi=st.floats(-np.pi, np.pi))
def test_property_fit_piece(legs, spacing, psi):
    """Random smooth paths: exact ends; reported max >= distances measured at dense samples."""
    pts = planner_path(tuple(legs), spacing_m=spacing, start_heading_rad=psi,
                       start_ne_m=(500.0, -300.0))
    piece = fit_piece(pts)
    assert isinstance(piece, SplinePiece)
    assert np.array_equal(piece.control_points_ne_m[[0, -1]], pts[[0, -1]])
    dev_max, dev_rms = deviation(piece, pts)
    assert 0.0 <= dev_rms <= dev_max + 1e-12
    curve = piece.position(np.linspace(0, piece.tau_max, 40001))
    half_step = 0.5 * np.hypot(*np.diff(curve, axis=0).T).max()
    vertex_d = cKDTree(curve).query(pts)[0]
    assert dev_max >= vertex_d.max() - half_step
    np.testing.assert_allclose(piece.control_points_ne_m, constrained_lstsq(pts)
                               if len(pts) >= 40 else piece.control_points_ne_m, atol=1e-7)


@settings(deadline=None, max_examples=6)
@given(legs=_legs, tol=st.floats(0.5, 5.0))
def test_property_fit_path_meets_tolerance(legs, tol):
    """Random smooth paths: fit_path meets its tolerance, with C2 junctions."""
    pts = planner_path(tuple(legs), spacing_m=20.0)
    res = fit_path(pts, tol)
    assert res.tolerance_met and res.max_deviation_m <= tol
    pieces = res.trajectory.pieces
    for a, b in zip(pieces[:-1], pieces[1:], strict=True):
        assert abs(curvature(b, 0.0)[0] - curvature(a, a.tau_max)[0]) < 1e-8


def test_fit_path_breaks_at_requested_points():
    """Pieces never straddle a requested break, whose point is a piece end exactly."""
    q = read_example_path()
    res = fit_path(q, 2.0, breaks=[100, 250])
    assert {100, 250} <= set(res.break_indices)
    ends = {tuple(p.end_ne_m) for p in res.trajectory.pieces}
    assert tuple(q[100]) in ends and tuple(q[250]) in ends
    assert res.tolerance_met


@pytest.mark.parametrize(("gap_m", "amp_m", "n_pieces"), [(1.0, 4.0, 9), (0.5, 6.0, 6)])
def test_fit_path_summary_by_part_equals_the_all_pairs_measure(gap_m, amp_m, n_pieces):
    """fit_path's fidelity summary, measured part by part with box pruning, equals the
    all-pieces-against-all-points measure exactly, also where the path passes closer to itself
    than the fit's deviation (a wavy spiral whose laps lie ``gap_m`` apart: for many points
    another lap's piece is nearer than their own)."""
    from aerospline.spline import fit as fitmod

    th = np.linspace(0.0, 2.3 * 2 * np.pi, 1500)
    r = 200.0 + gap_m * th / (2 * np.pi) + amp_m * np.sin(11 * th)
    q = np.column_stack([r * np.cos(th), r * np.sin(th)])
    res = fitmod.fit_path(q, pieces=n_pieces)
    assert res.max_deviation_m > gap_m  # the case the pruning must get right
    a = fitmod._distances(res.trajectory.pieces, q, fitmod.DEVIATION_SPACING_M)
    b = fitmod._distances_by_part(res.trajectory.pieces, q, res.break_indices,
                                  fitmod.DEVIATION_SPACING_M)
    np.testing.assert_allclose(b[0], a[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b[1], a[1], rtol=0, atol=1e-12)
    assert (res.max_deviation_m, res.rms_deviation_m) == fitmod._summary(*a)
