"""Least-squares B-spline fit of a planner's point path (Sec. 6.2.2, Eqs. 15-16, App. C).

* :func:`chord_parameters` — chord-length parameters scaled to [0, M+1-d] (Eqs. 15-16).
* :func:`fit_piece` — the paper's fit: first and last control points equal the first and last
  path points, the interior ones by least squares (Eqs. C.1-C.5).
* :func:`deviation` — fidelity: distance between the input polyline and the curve, m.
* :func:`fit_path` — precision on demand: the fewest consecutive pieces that each meet a
  tolerance, joined with position, heading and curvature continuous (C2 junctions).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from aerospline.errors import FidelityWarning, InputError
from aerospline.spline import _fit_kernels as _fk
from aerospline.spline import basis as _basis
from aerospline.spline.knots import DEFAULT_CONTROL_POINTS, DEFAULT_DEGREE, clamped_uniform_knots
from aerospline.spline.trajectory import SplinePiece, Trajectory

#: Interior data points every knot span must hold before the normal equations are solved. The
#: paper asks for one; with both ends pinned, one per span leaves fewer equations than unknowns
#: (8 spans, 10 interior control points), so two are required, and sparser paths are densified.
MIN_POINTS_PER_SPAN = 2
#: Points per span a sparse path is densified to (along its own segments, vertices kept).
_DENSIFY_PER_SPAN = 8
#: Default curve sample spacing of :func:`deviation`, m.
DEVIATION_SPACING_M = 2.0


# -- validation and parameters --------------------------------------------------------------
def _as_path(points_ne_m, field: str = "points_ne_m") -> np.ndarray:
    """Validated (n, 2) float array of finite points, consecutive duplicates dropped."""
    try:
        q = np.asarray(points_ne_m, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{field}: must be an (n, 2) array of numbers, got "
                         f"{type(points_ne_m).__name__}") from None
    if q.ndim != 2 or q.shape[1] != 2:
        raise InputError(f"{field}: must be an (n, 2) array (north_m, east_m), "
                         f"got shape {q.shape}")
    bad = ~np.isfinite(q)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise InputError(f"{field}[{row}, {col}]: must be finite, got {q[row, col]}")
    if q.shape[0] >= 2:
        keep = np.concatenate([[True], np.any(np.diff(q, axis=0) != 0.0, axis=1)])
        if not keep.all():
            q = q[keep]
    if q.shape[0] < 2:
        raise InputError(f"{field}: must hold at least two distinct points, "
                         f"got {q.shape[0]}")
    return np.ascontiguousarray(q)


def chord_parameters(points_ne_m, tau_max: float) -> np.ndarray:
    """Chord-length parameters of a point path, scaled to [0, tau_max] (Eqs. 15-16).

    tau_0 = 0, tau_l = tau_{l-1} + |q_l - q_{l-1}| (Eq. 15), then scaled by
    tau_max / tau_L (Eq. 16, with tau_max = M+1-d; the paper's "total chord length" is tau_L).

    Parameters
    ----------
    points_ne_m : (L+1, 2)
        Path points, m, with at least two distinct points.
    tau_max : float
        Upper end of the parameter range, > 0.

    Returns
    -------
    (L+1,) non-decreasing parameters, tau[0] = 0 and tau[-1] = tau_max exactly.

    >>> chord_parameters([[0, 0], [3, 4], [3, 10]], 8.0).tolist()
    [0.0, 3.6363636363636362, 8.0]
    """
    q = np.asarray(points_ne_m, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2 or q.shape[0] < 2:
        raise InputError(f"points_ne_m: must be an (n >= 2, 2) array, got shape {q.shape}")
    if not tau_max > 0:
        raise InputError(f"tau_max: must be > 0, got {tau_max!r}")
    tau = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(q, axis=0).T))])
    total = tau[-1]
    if not (np.isfinite(total) and total > 0):
        raise InputError(f"points_ne_m: must hold two distinct finite points, got total "
                         f"chord length {total}")
    tau *= tau_max / total
    tau[-1] = tau_max
    return tau


@lru_cache(maxsize=32)
def _tables(degree: int, n_control: int):
    """Knots, span tables and the inverse start-derivative matrix for (degree, n_control)."""
    knots = clamped_uniform_knots(degree, n_control)
    coeffs, first, breaks = _basis.span_polynomials(knots, degree)
    coeffs = np.ascontiguousarray(coeffs)
    n_head = min(3, degree, n_control - 1)  # C2 needs p_0..p_2 (degree >= 3 for curvature)
    # start[nu, m] = d^nu N_m / dtau^nu at tau = 0, m < n_head (lower triangular)
    start = np.stack([_basis.design_matrix([0.0], knots, degree, nu)[0, :n_head]
                      for nu in range(n_head)])
    # end[nu, m] = d^nu N_{M-m} / dtau^nu at tau_max, m < n_head (the same, mirrored)
    end = np.stack([_basis.design_matrix([knots[-1]], knots, degree, nu)[0, ::-1][:n_head]
                    for nu in range(n_head)])
    knots.setflags(write=False)
    return (knots, coeffs, first, breaks, np.linalg.inv(start),  # tiny, triangular, exact
            np.linalg.inv(end))


def densify_polyline(q: np.ndarray, max_spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The same polyline with points inserted so no segment exceeds ``max_spacing_m``.

    Each segment is cut into ceil(length / max_spacing_m) equal parts (at least one), the
    vertices kept exactly. Returns the dense points and the row of each original vertex in them.
    ``q`` is a trusted (n, 2) float array, ``max_spacing_m`` > 0.
    """
    seg = np.hypot(*np.diff(q, axis=0).T)
    parts = np.maximum(1, np.ceil(seg / max_spacing_m).astype(np.int64))
    rows = np.concatenate([[0], np.cumsum(parts)])
    # segment k contributes q[k] + h (q[k+1] - q[k]) for h = 1/parts .. 1
    seg_of = np.repeat(np.arange(seg.size), parts)
    h = (np.arange(rows[-1]) - rows[seg_of] + 1) / parts[seg_of]
    dense = q[seg_of] + h[:, None] * (q[seg_of + 1] - q[seg_of])
    dense[rows[1:] - 1] = q[1:]  # vertices exactly
    return np.ascontiguousarray(np.concatenate([q[:1], dense])), rows


# -- the fit ---------------------------------------------------------------------------------
def _solve(q: np.ndarray, degree: int, n_control: int, head: np.ndarray | None,
           tail: np.ndarray | None = None):
    """One kernel call; returns (status, info, control points).

    ``tail`` (k, 2), if given, fixes the last k control points, tail[0] the last one.
    """
    coeffs, first, breaks = _tables(degree, n_control)[1:4]
    ctrl = np.empty((n_control, 2))
    n_head = 1
    if head is not None:
        n_head = head.shape[0]
        ctrl[:n_head] = head
    n_tail = 1
    if tail is not None:
        n_tail = tail.shape[0]
        ctrl[n_control - n_tail:] = tail[::-1]
    tau = np.empty(q.shape[0])
    info = np.zeros(3, dtype=np.int64)
    status = _fk.fit_lsq(q, coeffs, first, breaks, n_head, MIN_POINTS_PER_SPAN, ctrl, tau, info,
                         n_tail)
    return status, info, ctrl


def _fit_piece_trusted(q: np.ndarray, degree: int = DEFAULT_DEGREE,
                       n_control: int = DEFAULT_CONTROL_POINTS,
                       head: np.ndarray | None = None,
                       tail: np.ndarray | None = None) -> SplinePiece:
    """:func:`fit_piece` without input checks.

    ``q`` is a C-contiguous (n >= 1, 2) float64 array (NaN/inf and too few distinct points
    still raise InputError: the kernel checks them at no cost);
    ``head`` (k, 2), if given, fixes control points 0..k-1 (head[0] must equal q[0]).
    A path too sparse for the knot spans is densified along its own segments and refitted.
    """
    status, info, ctrl = _solve(q, degree, n_control, head, tail)
    if status == _fk.SPARSE_SPAN or status == _fk.SINGULAR:  # too sparse: densify, refit
        length = float(np.hypot(*np.diff(q, axis=0).T).sum())
        n_spans = n_control - degree
        dense, _ = densify_polyline(q, length / (_DENSIFY_PER_SPAN * n_spans * max(1, degree - 2)))
        status, info, ctrl = _solve(dense, degree, n_control, head, tail)
    if status != _fk.OK:
        _raise_status(status, info, degree)
    knots = _tables(degree, n_control)[0]
    return SplinePiece._trusted(degree, knots, ctrl)


def _raise_status(status: int, info: np.ndarray, degree: int) -> None:
    if status == _fk.NOT_FINITE:
        raise InputError(f"points_ne_m[{info[0]}]: must be finite, got NaN or inf")
    if status == _fk.TOO_FEW_POINTS:
        raise InputError(f"points_ne_m: must hold at least two distinct points, got {info[1]}")
    if status == _fk.SPARSE_SPAN:
        s = int(info[0])
        raise InputError(f"points_ne_m: knot span {s} (tau in [{s}, {s + 1}]) must hold at "
                         f"least {MIN_POINTS_PER_SPAN} interior data points, got {info[2]}")
    m = int(info[0])  # N_m is supported on spans m-d .. m: name the first of them
    lo = max(0, m - degree)
    raise InputError(f"points_ne_m: the normal equations are singular at control point {m}; "
                     f"knot spans [{lo}, {m + 1}) must hold data points, got too few")


def fit_piece(points_ne_m, *, degree: int = DEFAULT_DEGREE,
              n_control: int = DEFAULT_CONTROL_POINTS, resample: bool = True) -> SplinePiece:
    """Least-squares B-spline fit of a point path with pinned ends (Sec. 6.2.2, App. C).

    Chord-length parameters (Eqs. 15-16) on the clamped uniform knots of ``degree`` and
    ``n_control`` points; p_0 = q_0 and p_M = q_L exactly (App. C); the interior control points
    solve the normal equations N^T N P = N^T Q (Eqs. C.1-C.5) by banded Cholesky.

    Parameters
    ----------
    points_ne_m : (L+1, 2)
        Path points (north, east), m; consecutive duplicates are dropped.
    degree, n_control : int
        Degree d (>= 1) and number of control points M+1 (>= d + 1).
    resample : bool
        Densify a path too sparse for the knot spans (default) instead of raising.

    Returns
    -------
    SplinePiece with ``n_control`` control points, m.

    Raises
    ------
    InputError
        Not (n, 2), NaN or inf, fewer than two distinct points. A path with fewer than
        ``MIN_POINTS_PER_SPAN`` points in some knot span is densified along its own segments
        (the polyline is unchanged) rather than refused; with ``resample=False`` it raises an
        InputError naming the knot span.

    >>> p = fit_piece([[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]])
    >>> p.control_points_ne_m[[0, -1]].tolist()
    [[0.0, 0.0], [100.0, 0.0]]
    >>> fit_piece([[1.0, 2.0], [1.0, 2.0]])
    Traceback (most recent call last):
    ...
    aerospline.errors.InputError: points_ne_m: must hold at least two distinct points, got 1
    """
    degree, n_control = _check_shape(degree, n_control)
    # shape only: the kernel reports NaN/inf and too few points, and drops duplicates itself
    try:
        q = np.ascontiguousarray(points_ne_m, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"points_ne_m: must be an (n, 2) array of numbers, got "
                         f"{type(points_ne_m).__name__}") from None
    if q.ndim != 2 or q.shape[1] != 2 or q.shape[0] == 0:
        raise InputError(f"points_ne_m: must be an (n, 2) array (north_m, east_m), "
                         f"got shape {q.shape}")
    if not resample:
        status, info, ctrl = _solve(q, degree, n_control, None)
        if status != _fk.OK:
            _raise_status(status, info, degree)
        return SplinePiece._trusted(degree, _tables(degree, n_control)[0], ctrl)
    return _fit_piece_trusted(q, degree, n_control)


def _check_shape(degree, n_control) -> tuple[int, int]:
    if not (isinstance(degree, (int, np.integer)) and degree >= 1):
        raise InputError(f"degree: must be an integer >= 1, got {degree!r}")
    if not (isinstance(n_control, (int, np.integer)) and n_control >= degree + 1):
        raise InputError(f"n_control: must be an integer >= degree + 1 = {degree + 1}, "
                         f"got {n_control!r}")
    return int(degree), int(n_control)


# -- fidelity --------------------------------------------------------------------------------
def _samples(piece: SplinePiece, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Curve samples equally spaced in parameter, length / ``spacing_m`` of them (at least 16
    per knot, at most 20 000). The length is the control polygon's, an upper bound of the arc
    length (a B-spline curve is never longer than its control polygon), so no arc-length table
    is built for a trial piece the fit may throw away."""
    poly_m = float(np.hypot(*np.diff(piece.control_points_ne_m, axis=0).T).sum())
    n = int(min(20000, max(16 * (piece.knots.size), np.ceil(poly_m / spacing_m) + 1)))
    tau = np.linspace(piece.tau_min, piece.tau_max, n)
    return tau, piece.position(tau)


def _piece_samples(pieces, spacing_m: float, samples=None) -> list:
    """The pieces' :func:`_samples` (``samples``, when the caller has them)."""
    return [_samples(p, spacing_m) for p in pieces] if samples is None else list(samples)


def _vertex_distances(pieces, q: np.ndarray, spacing_m: float, samples=None) -> np.ndarray:
    """Distance from each point of ``q`` to the nearest of ``pieces`` (exact foot points), m;
    of the vertices, a lower bound of the two-way deviation, enough to reject a fit.
    ``samples``: the pieces' :func:`_samples`, if the caller has them."""
    d = np.full(q.shape[0], np.inf)
    tmp = np.empty(q.shape[0])
    for p, (tau, pos) in zip(pieces, _piece_samples(pieces, spacing_m, samples), strict=True):
        c, b = p._pp
        _fk.project_points(c, b, tau, pos, q, tmp)
        np.minimum(d, tmp, out=d)
    return d


def _distances(pieces, q: np.ndarray, spacing_m: float, samples_in=None, vertex_d=None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Polyline points -> curve distances, curve samples -> polyline distances (m), and the
    rows of the vertices among the polyline points. ``samples_in``: the pieces'
    :func:`_samples`, if the caller has them; ``vertex_d``: the vertices' distances to the one
    piece (:func:`_vertex_distances` with the same samples), which are then not recomputed."""
    dense_q, rows = densify_polyline(q, spacing_m)
    samples_in = _piece_samples(pieces, spacing_m, samples_in)
    if vertex_d is not None and len(pieces) == 1:
        between = np.ones(dense_q.shape[0], dtype=bool)
        between[rows] = False
        d_q = np.empty(dense_q.shape[0])
        d_q[between] = _vertex_distances(pieces, np.ascontiguousarray(dense_q[between]),
                                         spacing_m, samples_in)
        d_q[rows] = vertex_d
    else:
        d_q = _vertex_distances(pieces, dense_q, spacing_m, samples_in)
    samples = [pos for _tau, pos in samples_in]
    curve = np.concatenate(samples)
    d_c = np.empty(curve.shape[0])
    _fk.distance_to_polyline(curve, q, d_c)
    return d_q, d_c, rows


def _box_distance(pts: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Distance from each point (m, 2) to each axis-aligned box (k, 4: n0, n1, e0, e1), (m, k)."""
    dn = np.maximum(np.maximum(boxes[None, :, 0] - pts[:, None, 0], 0.0),
                    pts[:, None, 0] - boxes[None, :, 1])
    de = np.maximum(np.maximum(boxes[None, :, 2] - pts[:, None, 1], 0.0),
                    pts[:, None, 1] - boxes[None, :, 3])
    return np.hypot(dn, de)


def _distances_by_part(pieces, q: np.ndarray, starts, spacing_m: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_distances` for a fitted path whose piece k was fitted to vertices
    starts[k]..starts[k+1], with the same (exact) result at a fraction of the cost.

    Each point is first measured against its own part (piece k for its polyline points, the
    polyline part k for its curve samples): an upper bound u of its distance. Another part can
    only be nearer if its bounding box lies within u of the point; those pairs alone are
    measured too, so the minimum over all parts is exact without projecting every point onto
    every piece (the O(pieces x points) work of :func:`_distances`).
    """
    if len(pieces) == 1:
        return _distances(pieces, q, spacing_m)
    dense_q, rows = densify_polyline(q, spacing_m)
    lo = rows[np.asarray(starts[:-1])]
    hi = rows[np.asarray(starts[1:])]
    d_q = np.full(dense_q.shape[0], np.inf)
    samples, boxes, own_c = [], [], []
    for k, p in enumerate(pieces):
        tau, pos = _samples(p, spacing_m)
        samples.append((tau, pos))
        step = float(np.hypot(*np.diff(pos, axis=0).T).max()) if pos.shape[0] > 1 else 0.0
        boxes.append([pos[:, 0].min() - step, pos[:, 0].max() + step,
                      pos[:, 1].min() - step, pos[:, 1].max() + step])
        c, b = p._pp
        sub = np.ascontiguousarray(dense_q[lo[k]:hi[k] + 1])
        tmp = np.empty(sub.shape[0])
        _fk.project_points(c, b, tau, pos, sub, tmp)
        np.minimum(d_q[lo[k]:hi[k] + 1], tmp, out=d_q[lo[k]:hi[k] + 1])
        own_c.append(np.full(pos.shape[0], k))
    owner = np.searchsorted(hi, np.arange(dense_q.shape[0]), side="left")
    near = _box_distance(dense_q, np.array(boxes)) < d_q[:, None]
    near[np.arange(dense_q.shape[0]), owner] = False
    for k in np.nonzero(near.any(axis=0))[0]:
        r = np.nonzero(near[:, k])[0]
        tau, pos = samples[k]
        c, b = pieces[k]._pp
        tmp = np.empty(r.size)
        _fk.project_points(c, b, tau, pos, np.ascontiguousarray(dense_q[r]), tmp)
        d_q[r] = np.minimum(d_q[r], tmp)
    # curve samples -> polyline: own part first, then the parts whose box is near enough
    curve = np.concatenate([pos for _, pos in samples])
    owner_c = np.concatenate(own_c)
    d_c = np.empty(curve.shape[0])
    parts = [np.ascontiguousarray(q[starts[k]:starts[k + 1] + 1]) for k in range(len(pieces))]
    off = 0
    for k, (_, pos) in enumerate(samples):
        _fk.distance_to_polyline(pos, parts[k], d_c[off:off + pos.shape[0]])
        off += pos.shape[0]
    pboxes = np.array([[v[:, 0].min(), v[:, 0].max(), v[:, 1].min(), v[:, 1].max()]
                       for v in parts])
    near = _box_distance(curve, pboxes) < d_c[:, None]
    near[np.arange(curve.shape[0]), owner_c] = False
    for k in np.nonzero(near.any(axis=0))[0]:
        r = np.nonzero(near[:, k])[0]
        tmp = np.empty(r.size)
        _fk.distance_to_polyline(np.ascontiguousarray(curve[r]), parts[k], tmp)
        d_c[r] = np.minimum(d_c[r], tmp)
    return d_q, d_c, rows


def deviation(piece_or_traj, points_ne_m, *, spacing_m: float = DEVIATION_SPACING_M,
              reject_above_m: float | None = None) -> tuple[float, float]:
    """Fidelity of a fitted curve to its input polyline: (max_m, rms_m).

    * ``max_m`` is the two-way (Hausdorff) distance between the polyline and the curve: the
      largest of (a) the distance from any polyline point — vertices and points along every
      segment at most ``spacing_m`` apart — to the closest point of the curve (found by dense
      sampling refined by Newton's method, so exact for those points), and (b) the exact
      distance to the polyline from curve samples equally spaced in parameter, length /
      spacing_m of them (at least 16 per knot). Part (b) is measured at samples, so it can
      underestimate by at most half the largest step between samples (distance is
      1-Lipschitz); in practice far less, since the curve is smooth.
    * ``rms_m`` is the root mean square of the input points' (vertices') distances to the curve.

    Parameters
    ----------
    piece_or_traj : SplinePiece or Trajectory
    points_ne_m : (n, 2)
        The input polyline, m.
    spacing_m : float
        Sample spacing, m (> 0).
    reject_above_m : float, optional
        When the vertices alone are farther than this from the curve, return at once with
        their largest distance (a lower bound of ``max_m``, enough to reject) and NaN RMS.

    >>> p = fit_piece([[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]])
    >>> [round(v, 9) for v in deviation(p, [[0.0, 0.0], [100.0, 0.0]])]
    [0.0, 0.0]
    """
    if not spacing_m > 0:
        raise InputError(f"spacing_m: must be > 0, got {spacing_m!r}")
    q = _as_path(points_ne_m)
    pieces = _pieces_of(piece_or_traj)
    if reject_above_m is not None:
        d_v = _vertex_distances(pieces, q, spacing_m)
        if d_v.max() > reject_above_m:
            return float(d_v.max()), float("nan")
    return _summary(*_distances(pieces, q, spacing_m))


def _summary(d_q, d_c, vertex_rows) -> tuple[float, float]:
    d_vertices = d_q[vertex_rows]
    return float(max(d_q.max(), d_c.max())), float(np.sqrt(np.mean(d_vertices ** 2)))


def _pieces_of(obj) -> tuple[SplinePiece, ...]:
    if isinstance(obj, SplinePiece):
        return (obj,)
    if isinstance(obj, Trajectory):
        return obj.pieces
    raise InputError(f"piece_or_traj: must be a SplinePiece or a Trajectory, "
                     f"got {type(obj).__name__}")


# -- precision on demand ---------------------------------------------------------------------
@dataclass(frozen=True)
class FitResult:
    """A fitted trajectory and its fidelity to the input path.

    Attributes
    ----------
    trajectory : Trajectory
        Consecutive pieces; junctions C2 (position, heading, curvature continuous).
    max_deviation_m, rms_deviation_m : float
        :func:`deviation` of the whole trajectory from the whole input polyline, m.
    piece_max_deviation_m : tuple of float
        Max deviation of each piece from its own part of the polyline, m.
    break_indices : tuple of int
        Index (into the de-duplicated input points) where each piece starts, then the last index.
    tolerance_m : float
        The tolerance asked for, m.
    tolerance_met : bool
        Whether every piece meets ``tolerance_m``.
    seconds : float
        Wall time of the fit, s.
    """

    trajectory: Trajectory
    max_deviation_m: float
    rms_deviation_m: float
    piece_max_deviation_m: tuple[float, ...]
    break_indices: tuple[int, ...]
    tolerance_m: float
    tolerance_met: bool
    seconds: float

    @property
    def n_pieces(self) -> int:
        return len(self.trajectory.pieces)


def _c2_head(prev: SplinePiece, sub: np.ndarray, degree: int, n_control: int) -> np.ndarray:
    """First control points of a piece continuing ``prev`` with C2 (position, r', r'').

    The new piece's parameter runs at its own chord speed v = L / tau_max, so the previous
    end derivatives are rescaled: r'_new = a r'_prev, r''_new = a^2 r''_prev with
    a = v / |r'_prev| — same point, heading and curvature (curvature is invariant under a
    linear change of parameter).
    """
    start_inv = _tables(degree, n_control)[4]
    n_head = start_inv.shape[0]
    d = prev.derivatives([prev.tau_max], n_head - 1)[0]  # (n_head, 2)
    length = float(np.hypot(*np.diff(sub, axis=0).T).sum())
    speed = float(np.hypot(*d[1])) if n_head > 1 else 1.0
    a = (length / (n_control - degree)) / speed if speed > 0 else 1.0
    target = d * (a ** np.arange(n_head))[:, None]
    target[0] = sub[0]
    head = start_inv @ target
    head[0] = sub[0]  # exact, not through the solve
    return head


def path_frame(q: np.ndarray, j: int, cum: np.ndarray | None = None):
    """Unit tangent and signed curvature (1/m, > 0 right) of a trusted polyline at vertex j,
    as :func:`fit_path` pins them at its breaks (the circle through points 10 m either side)."""
    return _path_frame(q, j, cum=cum)


def _path_frame(q: np.ndarray, j: int, reach_m: float = 10.0, cum: np.ndarray | None = None):
    """Unit tangent and signed curvature (1/m, > 0 right) of polyline ``q`` at vertex j.

    From the circle through the points about ``reach_m`` before and after j; ``cum`` is the
    cumulative chord length of ``q`` if the caller has it.
    """
    if cum is None:
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(q, axis=0).T))])
    if j == 0:  # the start: the circle through the first points ahead
        b = int(min(max(np.searchsorted(cum, 2 * reach_m), 2), q.shape[0] - 1))
        m = max(1, b // 2)
        p0, p1, p2 = q[0], q[m], q[b]
        t = p1 - p0
    else:
        a = int(np.searchsorted(cum, cum[j] - reach_m))
        b = int(min(np.searchsorted(cum, cum[j] + reach_m), q.shape[0] - 1))
        a = min(max(a, 0), j - 1)
        b = max(b, j + 1)
        p0, p1, p2 = q[a], q[j], q[b]
        t = p2 - p0
    t = t / np.hypot(*t)
    d1, d2 = p1 - p0, p2 - p1
    cross = d1[0] * d2[1] - d1[1] * d2[0]
    denom = np.hypot(*d1) * np.hypot(*d2) * np.hypot(*(p2 - p0))
    kappa = 2.0 * cross / denom if denom > 0 else 0.0
    return t, float(kappa)


def _frame_points(q: np.ndarray, tangent: np.ndarray, kappa: float, length: float,
                  degree: int, n_control: int, *, at_end: bool) -> np.ndarray:
    """Control points that give a piece end (``at_end``) or start position ``q``, heading and
    curvature: the last ones (last first) or the first ones (a C2 target).

    At the chord parameter speed a = L / tau_max: r' = a T and r'' = a^2 kappa N, with N the
    unit normal to the right (units.py: positive curvature turns right).
    """
    inv = _tables(degree, n_control)[5 if at_end else 4]
    n = inv.shape[0]
    a = length / (n_control - degree)
    normal = np.array([-tangent[1], tangent[0]])
    target = np.zeros((n, 2))
    target[0] = q
    if n > 1:
        target[1] = a * tangent
    if n > 2:
        target[2] = a * a * kappa * normal
    pts = inv @ target
    pts[0] = q
    return pts


class _Trial:
    """A trial piece of :func:`fit_path`: the piece, its part of the path, its curve samples,
    its vertices' distances (always measured) and the full two-way deviation (on demand)."""

    __slots__ = ("piece", "sub", "samples", "d_v", "full")

    def __init__(self, piece, sub, samples, d_v):
        self.piece, self.sub, self.samples, self.d_v = piece, sub, samples, d_v
        self.full = None

    @property
    def vertex_max_m(self) -> float:
        """Largest vertex distance: a lower bound of the deviation."""
        return float(self.d_v.max())

    def deviation_m(self, spacing_m: float) -> float:
        """The full two-way deviation (:func:`deviation`) of the piece from its part, m."""
        if self.full is None:
            d_q, d_c, _ = _distances((self.piece,), self.sub, spacing_m, self.samples, self.d_v)
            self.full = float(max(d_q.max(), d_c.max()))
        return self.full


def _trial_part(q: np.ndarray, i: int, j: int, prev, degree: int, n_control: int,
                spacing_m: float, end_frame=None, start_frame=None) -> _Trial:
    """Fit points i..j (C2 after ``prev``) and measure its vertices' distances."""
    sub = np.ascontiguousarray(q[i:j + 1])
    head = None if prev is None else _c2_head(prev, sub, degree, n_control)
    if head is None and start_frame is not None:
        length0 = float(np.hypot(*np.diff(sub, axis=0).T).sum())
        head = _frame_points(sub[0], start_frame[0], start_frame[1], length0, degree,
                             n_control, at_end=False)
    tail = None
    if end_frame is not None:
        length = float(np.hypot(*np.diff(sub, axis=0).T).sum())
        tail = _frame_points(sub[-1], end_frame[0], end_frame[1], length, degree, n_control,
                             at_end=True)
    piece = _fit_piece_trusted(sub, degree, n_control, head, tail)
    samples = (_samples(piece, spacing_m),)
    return _Trial(piece, sub, samples, _vertex_distances((piece,), sub, spacing_m, samples))


def _fit_part(q: np.ndarray, i: int, j: int, prev, degree: int, n_control: int,
              spacing_m: float, tol: float = np.inf, end_frame=None, start_frame=None):
    """Fit points i..j (C2 after ``prev``); returns (piece, max deviation from that part).

    When the vertices alone already deviate more than ``tol`` the returned deviation is that
    lower bound (enough to reject the piece, and much cheaper than the full measure).
    """
    t = _trial_part(q, i, j, prev, degree, n_control, spacing_m, end_frame, start_frame)
    if t.vertex_max_m > tol:
        return t.piece, t.vertex_max_m
    return t.piece, t.deviation_m(spacing_m)


def fit_path(points_ne_m, tolerance_m: float = 2.0, *, pieces: int | None = None,
             degree: int = DEFAULT_DEGREE, n_control: int = DEFAULT_CONTROL_POINTS,
             speed_mps: float = 22.0, breaks=(), lookahead: bool = True,
             end_frames: bool = False, start_frame=None, end_frame=None) -> FitResult:
    """Fit a long point path with consecutive C2-joined pieces meeting a tolerance.

    The first piece is the paper's fit (:func:`fit_piece`); each later piece starts at the
    previous one's end with its first three control points fixed by the previous end's first and
    second derivatives (rescaled to the new parameter speed), so position, heading and curvature
    are continuous; its last control point is the last point of its part of the path, the rest
    are least squares. Pieces break at input points.

    With ``pieces=None`` the break points are chosen greedily: each piece reaches as far along
    the path as it can while its deviation (:func:`deviation`, two-way) stays within
    ``tolerance_m`` (galloping then binary search over the end index). Greedy farthest reach
    gives the fewest pieces when feasibility is monotone in the end index, which holds in
    practice but is not guaranteed. With ``pieces=N`` the path is cut into N parts of about equal
    length and the tolerance is only reported.

    Parameters
    ----------
    points_ne_m : (n, 2)
        Path points (north, east), m; consecutive duplicates are dropped.
    tolerance_m : float
        Largest deviation allowed per piece, m (> 0).
    pieces : int, optional
        Force this many pieces (1 = the single paper-style fit).
    degree, n_control : int
        Degree and control points of every piece.
    speed_mps : float
        Speed of the trajectory, m/s.
    breaks : sequence of int
        Indices of input points where a piece must end (sub-goals): pieces never straddle
        them, and ``break_indices`` contains them (mapped to the de-duplicated points). Only
        with ``pieces=None``.
    end_frames : bool
        Give every piece end (not only the forced breaks) the path's own heading and
        curvature there: no end-effect of least squares at any junction, so no bank or roll
        spike; suits smooth paths (the planner's, curvature-smoothed), not polylines with
        corners.
    lookahead : bool
        Try backed-off break points that let the next piece reach farther (fewer pieces, about
        five times the fits); False takes each piece's farthest reach (faster, for long paths).
    start_frame, end_frame : (tangent (2,), curvature 1/m), optional
        Heading and curvature the first piece starts with and the last one ends with (default:
        the path's own at the start with ``end_frames``, else free; free at the end). A caller
        that fits a long path leg by leg passes the frames of the whole path at the leg ends, so
        that the legs join C2 (:func:`path_frame`).

    Returns
    -------
    FitResult

    Warns
    -----
    FidelityWarning
        When the tolerance cannot be met (greedy mode): some single segment of the path cannot
        be followed within it; that piece is kept and the result says ``tolerance_met=False``.
    """
    t0 = time.perf_counter()
    degree, n_control = _check_shape(degree, n_control)
    if not (isinstance(tolerance_m, (int, float, np.floating)) and np.isfinite(tolerance_m)
            and tolerance_m > 0):
        raise InputError(f"tolerance_m: must be a finite number > 0 (a spline cannot follow a "
                         f"polyline's corners exactly), got {tolerance_m!r}")
    if not (isinstance(speed_mps, (int, float, np.floating)) and np.isfinite(speed_mps)
            and speed_mps > 0):
        raise InputError(f"speed_mps: must be a finite number > 0, got {speed_mps!r}")
    raw_n = np.shape(points_ne_m)[0] if np.ndim(points_ne_m) == 2 else 0
    q = _as_path(points_ne_m)
    n = q.shape[0]
    must = _mapped_breaks(points_ne_m, breaks, raw_n, n)
    if must and pieces is not None:
        raise InputError(f"breaks: cannot be combined with pieces={pieces!r}, got {breaks!r}")
    if pieces is not None:
        if not (isinstance(pieces, (int, np.integer)) and 1 <= pieces <= n - 1):
            raise InputError(f"pieces: must be an integer in [1, {n - 1}] (one per segment at "
                             f"most), got {pieces!r}")
    spacing_m = DEVIATION_SPACING_M
    tol = float(tolerance_m)

    memo: dict = {}  # the look-ahead revisits fits; prev pieces stay alive in memo's values

    # with end_frames, a piece also takes the path's own heading and curvature at its end, so
    # that the end-effects of least squares put no bank or roll-rate spike at a junction
    cum_q = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(q, axis=0).T))])
    frames = {j: _path_frame(q, j, cum=cum_q) for j in must} if end_frames else {}

    # with end_frames the first piece also starts on the path's own heading and curvature
    start0 = _path_frame(q, 0, cum=cum_q) if end_frames else None
    if start_frame is not None:
        start0 = (np.asarray(start_frame[0], dtype=float), float(start_frame[1]))
    if end_frame is not None:
        frames[n - 1] = (np.asarray(end_frame[0], dtype=float), float(end_frame[1]))

    def frame(j):
        if j in frames or not end_frames or j >= n - 1:
            return frames.get(j)
        frames[j] = _path_frame(q, j, cum=cum_q)
        return frames[j]

    def trial(i, j, prev) -> _Trial:
        key = (i, j, id(prev))
        if key not in memo:
            memo[key] = (_trial_part(q, i, j, prev, degree, n_control, spacing_m, frame(j),
                                     start0 if prev is None and i == 0 else None), prev)
        return memo[key][0]

    def fit(i, j, prev):
        """(piece, deviation): the full measure, or the vertices' when they exceed tol."""
        t = trial(i, j, prev)
        if t.vertex_max_m > tol:
            return t.piece, t.vertex_max_m
        return t.piece, t.deviation_m(spacing_m)

    def fit_vertices(i, j, prev):
        """(piece, vertices' deviation): the search's cheap test (a lower bound)."""
        t = trial(i, j, prev)
        return t.piece, t.vertex_max_m

    out: list[SplinePiece] = []
    devs: list[float] = []
    starts = [0]
    if pieces is not None:
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(q, axis=0).T))])
        cuts = np.searchsorted(cum, np.linspace(0.0, cum[-1], int(pieces) + 1)[1:-1])
        idx = [0]
        for c in cuts:  # strictly increasing, leaving room for the remaining pieces
            idx.append(int(min(max(c, idx[-1] + 1), n - 1 - (int(pieces) - len(idx)))))
        idx.append(n - 1)
        for i, j in zip(idx[:-1], idx[1:], strict=True):
            piece, dev = fit(i, j, out[-1] if out else None)
            out.append(piece)
            devs.append(dev)
        starts = idx
    else:
        i = 0
        stops = sorted(set(must) | {n - 1})
        while i < n - 1:
            last = next(b for b in stops if b > i)
            if lookahead:
                j, res = _next_piece(fit, i, last, out[-1] if out else None, tol)
            else:
                res = fit(i, last, out[-1] if out else None)
                j = last
                if res[1] > tol:
                    hint = starts[-1] - starts[-2] if len(starts) >= 2 else None
                    prev = out[-1] if out else None
                    # search on the vertices' distances (a lower bound), then measure the
                    # end found in full; if it fails, search below it in full (usually the
                    # next end down passes: one more measure)
                    j, _ = _farthest(fit_vertices, i, last, prev, tol, hint)
                    res = fit(i, j, prev)
                    if res[1] > tol and j - i > 1:
                        j, res = _farthest(fit, i, j, prev, tol, j - i - 1)
                    if last - j < (j - i) // 2:
                        # a short stub would be left before the break: split evenly instead
                        mid = (i + last) // 2
                        r = fit(i, mid, out[-1] if out else None)
                        if r[1] <= tol:
                            j, res = mid, r
            out.append(res[0])
            devs.append(res[1])
            i = j
            starts.append(i)
    traj = Trajectory(tuple(out), float(speed_mps))
    max_m, rms_m = _summary(*_distances_by_part(traj.pieces, q, starts, spacing_m))
    met = bool(max(devs) <= tol)
    if pieces is None and not met:
        devs = [d if d <= tol else _fit_part(q, starts[k], starts[k + 1],
                                             out[k - 1] if k else None, degree, n_control,
                                             spacing_m, np.inf, frames.get(starts[k + 1]),
                                             start0 if k == 0 else None)[1]
                for k, d in enumerate(devs)]  # exact values where a bound was kept
        worst = int(np.argmax(devs))
        warnings.warn(FidelityWarning(
            f"tolerance_m: {tol} m cannot be met; piece {worst} (from point "
            f"{starts[worst]}) deviates {devs[worst]:.3f} m even on a single segment"),
            stacklevel=2)
    return FitResult(traj, max_m, rms_m, tuple(devs), tuple(int(s) for s in starts), tol, met,
                     time.perf_counter() - t0)


def _mapped_breaks(points_ne_m, breaks, raw_n: int, n: int) -> list[int]:
    """Break indices of the raw points mapped onto the de-duplicated ones (validated)."""
    out = []
    if breaks is None or len(breaks) == 0:
        return out
    q = np.asarray(points_ne_m, dtype=float)
    keep = np.concatenate([[True], np.any(np.diff(q, axis=0) != 0.0, axis=1)])
    new_index = np.cumsum(keep) - 1
    for k, b in enumerate(breaks):
        if not (isinstance(b, (int, np.integer)) and 0 <= b < raw_n):
            raise InputError(f"breaks[{k}]: must be a point index in [0, {raw_n - 1}], got {b!r}")
        m = int(new_index[b])
        if 0 < m < n - 1:
            out.append(m)
    return out


#: Backed-off end candidates the look-ahead tries, as fractions of the farthest reach.
_LOOKAHEAD_FRACTIONS = (0.9, 0.8, 0.7, 0.6, 0.5)


def _next_piece(fit, i: int, last: int, prev, tol: float):
    """End index and (piece, deviation) of the piece starting at point i, with look-ahead.

    A piece that reaches as far as it can ends at the edge of its tolerance, where its end
    derivatives — which the next piece inherits — are at their worst. So the farthest end and a
    few earlier ones are tried, and the end that lets the *next* piece reach farthest wins.
    Ties go to the later end — except when the next piece can reach the path's end, where the
    earliest such end wins, so the last piece is not left a short stub.
    """
    res = fit(i, last, prev)
    if res[1] <= tol:
        return last, res
    j_far, res_far = _farthest(fit, i, last, prev, tol)
    if res_far[1] > tol or j_far - i < 4:
        return j_far, res_far
    def rank(reach, j):
        return (reach, j if reach < last else -j)

    best = (_reach(fit, j_far, last, res_far[0], tol), j_far, res_far)
    tried = {j_far}
    for frac in _LOOKAHEAD_FRACTIONS:
        j = i + max(1, int(round(frac * (j_far - i))))
        if j in tried:
            continue
        tried.add(j)
        res = fit(i, j, prev)
        if res[1] > tol:
            continue
        reach = _reach(fit, j, last, res[0], tol)
        if rank(reach, j) > rank(best[0], best[1]):
            best = (reach, j, res)
    return best[1], best[2]


def _reach(fit, i: int, last: int, prev, tol: float) -> int:
    """How far a piece starting at point i (after ``prev``) can reach within ``tol``."""
    if fit(i, last, prev)[1] <= tol:
        return last
    j, res = _farthest(fit, i, last, prev, tol)
    return j if res[1] <= tol else i


def _farthest(fit, i: int, j_fail: int, prev, tol: float, hint: int | None = None):
    """Largest end index j in (i, j_fail) whose piece meets ``tol`` (gallop + bisection).

    ``hint``, a likely piece length in points (the previous piece's), starts the gallop there
    instead of at one point. Returns (j, (piece, deviation)); when even j = i + 1 fails, that
    piece is returned anyway (the caller warns).
    """
    if hint is not None and 2 <= hint and i + hint < j_fail:
        r = fit(i, i + hint, prev)
        if r[1] <= tol:  # gallop up from the hint
            good, res = i + hint, r
            step = max(2, hint // 2)
        else:
            j_fail = i + hint
            good = i + 1
            res = fit(i, good, prev)
            if res[1] > tol:
                return good, res
            step = 0  # the hint bounds the reach: bisect at once
    else:
        good = i + 1
        res = fit(i, good, prev)
        if res[1] > tol:
            return good, res
        step = 1  # i + 2, i + 4, i + 8, ...
    while step and good + step < j_fail:
        r = fit(i, good + step, prev)
        if r[1] > tol:
            j_fail = good + step
            break
        good, res = good + step, r
        step *= 2
    return _bisect(fit, i, good, res, j_fail, prev, tol)


#: Relative resolution of the farthest-reach bisection: a piece may end up to this share of its
#: length short of the farthest end that meets the tolerance.
_BISECT_RESOLUTION = 1.0 / 32.0


def _bisect(fit, i: int, good: int, res, j_fail: int, prev, tol: float):
    """Largest end in [good, j_fail) meeting ``tol``, given that good does and j_fail does not,
    to within :data:`_BISECT_RESOLUTION` of the piece's length in points (each step is a fit)."""
    while j_fail - good > max(1, int((good - i) * _BISECT_RESOLUTION)):
        mid = (good + j_fail) // 2
        r = fit(i, mid, prev)
        if r[1] <= tol:
            good, res = mid, r
        else:
            j_fail = mid
    return good, res


def warm_up_kernels() -> None:
    """Call every fit kernel once on a tiny path (the ``spline`` group of
    :mod:`aerospline.warmup`), so numba compiles or loads them now."""
    fit_path([[0.0, 0.0], [50.0, 10.0], [100.0, 0.0]], 1.0)
