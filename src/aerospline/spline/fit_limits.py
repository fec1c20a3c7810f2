"""A leg fitted within the airframe's limits: least squares with the limits as a constraint.

The least-squares fit (:mod:`aerospline.spline.fit`, App. C) minimises the distance to the
planner's path alone; between close sub-goals its curvature can wave, and the aileron, which
follows the second derivative of the curvature (Eq. 1 with Eqs. 11-13), exceeds its authority.
:func:`fit_leg_within_limits` solves the constrained problem

    minimise  sum_l |r(tau_l) - q_l|^2   over the free control points
    such that |kappa|, |p|, |delta_a| <= the airframe's limits on every knot span

by its Lagrangian with one multiplier on the roughness that drives the limits: the objective
becomes sum_l |r(tau_l) - q_l|^2 + lambda s int |r''''(tau)|^2 dtau (a quartic's fourth
derivative is constant on each span, so the integral is a sum of squares, and the problem stays
one linear solve), and lambda climbs a ladder from 0 until the proven bounds of
:func:`~aerospline.spline.bounds.span_bounds` hold on every span of the piece. ``s`` scales the
penalty to the data term (the ratio of their traces), so lambda is unit-free. Each piece keeps
its ends: the first three control points continue the previous piece C2 (or take the leg's start
frame), the last three give the path's own heading and curvature at the piece end (or the leg's
end frame), so the legs still join C2 exactly where the unconstrained fit put the junctions.
A larger lambda turns the leg's curvature wave into a ramp: the aircraft flies a slightly
wider, smoother line (the deviation from the planner's path is measured and returned).
"""

from __future__ import annotations

import time

import numpy as np

from aerospline.model.airframe import Airframe
from aerospline.spline.basis import design_matrix
from aerospline.spline.bounds import bound_limits, span_bounds
from aerospline.spline.fit import (
    DEVIATION_SPACING_M,
    FitResult,
    _c2_head,
    _distances,
    _distances_by_part,
    _frame_points,
    _path_frame,
    _summary,
    _tables,
    chord_parameters,
)
from aerospline.spline.knots import DEFAULT_CONTROL_POINTS, DEFAULT_DEGREE
from aerospline.spline.trajectory import SplinePiece, Trajectory

__all__ = ["PENALTY_WEIGHTS", "smoothed_piece", "fit_leg_within_limits"]

#: The ladder of multipliers lambda tried on each piece, smallest first (0: plain least squares).
PENALTY_WEIGHTS = (0.0, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)


def smoothed_piece(q: np.ndarray, head: np.ndarray, tail: np.ndarray, weight: float, *,
                   degree: int = DEFAULT_DEGREE,
                   n_control: int = DEFAULT_CONTROL_POINTS) -> SplinePiece | None:
    """Penalised least-squares piece through ``q`` with fixed end control points.

    Minimises sum_l |r(tau_l) - q_l|^2 + weight s sum_spans |r''''|^2 over control points
    k .. M - k' (chord parameters, Eqs. 15-16), where ``head`` (k, 2) fixes the first k and
    ``tail`` (k', 2, last first) the last k'; ``s`` = trace(data) / trace(penalty). None when
    the normal equations are singular (too few points for a plain fit at weight 0).
    """
    knots = _tables(degree, n_control)[0]
    tau = chord_parameters(q, float(knots[-1]))
    b = design_matrix(tau, knots, degree)
    n_head, n_tail = head.shape[0], tail.shape[0]
    ctrl = np.zeros((n_control, 2))
    ctrl[:n_head] = head
    ctrl[n_control - n_tail:] = tail[::-1]
    free = np.arange(n_head, n_control - n_tail)
    fixed = np.r_[np.arange(n_head), np.arange(n_control - n_tail, n_control)]
    bf = b[:, free]
    rhs = bf.T @ (q - b[:, fixed] @ ctrl[fixed])
    a = bf.T @ bf
    if weight > 0:
        mids = 0.5 * (np.arange(n_control - degree) + np.arange(1, n_control - degree + 1))
        d = design_matrix(mids, knots, degree, degree)  # r'''' on each span (constant there)
        r = d[:, free].T @ d[:, free]
        s = np.trace(a) / np.trace(r)
        a = a + weight * s * r
        rhs = rhs - weight * s * d[:, free].T @ (d[:, fixed] @ ctrl[fixed])
    try:
        ctrl[free] = np.linalg.solve(a, rhs)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(ctrl)):
        return None
    return SplinePiece._trusted(degree, knots, ctrl)


def _certified(piece: SplinePiece, airframe: Airframe, speed_mps: float) -> bool:
    b = span_bounds(piece, airframe, speed_mps)
    lim = bound_limits(airframe, speed_mps)
    return bool(np.all(b.curvature_per_m <= lim[0]) and np.all(b.roll_rate_radps <= lim[1])
                and np.all(b.aileron_radps <= lim[2]))


def fit_leg_within_limits(q: np.ndarray, starts, start_frame, end_frame, airframe: Airframe,
                          speed_mps: float, tolerance_m: float, max_deviation_m: float, *,
                          degree: int = DEFAULT_DEGREE,
                          n_control: int = DEFAULT_CONTROL_POINTS
                          ) -> tuple[FitResult | None, float]:
    """Fit the leg ``q`` piece by piece, each piece the smallest multiplier of
    :data:`PENALTY_WEIGHTS` whose proven bounds are within the airframe's limits.

    Parameters
    ----------
    q : (n, 2)
        The leg's points (de-duplicated), m.
    starts : sequence of int
        Where the pieces start in ``q``, then its last index (the junctions of the leg's
        unconstrained fit, kept).
    start_frame, end_frame : (tangent (2,), curvature 1/m) or None
        The leg's end frames (None at the start: the path's own; at the end: free, only the
        end point pinned, as the unconstrained fit leaves it).
    airframe : Airframe
        The limits, at ``speed_mps`` (still air).
    tolerance_m : float
        The tolerance asked for (reported as met or not), m.
    max_deviation_m : float
        A piece farther than this from its part of the path is refused, m.

    Returns
    -------
    (FitResult or None, float)
        The fit (None when some piece reaches no certified weight within ``max_deviation_m``)
        and the largest multiplier it used.
    """
    t0 = time.perf_counter()
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(q, axis=0).T))])
    starts = [int(s) for s in starts]
    pieces: list[SplinePiece] = []
    devs: list[float] = []
    top = 0.0
    for k, (i, j) in enumerate(zip(starts[:-1], starts[1:], strict=True)):
        sub = np.ascontiguousarray(q[i:j + 1])
        length = float(cum[j] - cum[i])
        if pieces:
            head = _c2_head(pieces[-1], sub, degree, n_control)
        else:
            t, kap = start_frame if start_frame is not None else _path_frame(q, 0, cum=cum)
            head = _frame_points(sub[0], np.asarray(t, float), float(kap), length, degree,
                                 n_control, at_end=False)
        last = k == len(starts) - 2
        if last and end_frame is None:
            tail = sub[-1:]  # the path's end: only its point is pinned
        else:
            t, kap = end_frame if last else _path_frame(q, j, cum=cum)
            tail = _frame_points(sub[-1], np.asarray(t, float), float(kap), length, degree,
                                 n_control, at_end=True)
        for w in PENALTY_WEIGHTS:
            piece = smoothed_piece(sub, head, tail, w, degree=degree, n_control=n_control)
            if piece is None:
                continue
            d_q, d_c, _ = _distances((piece,), sub, DEVIATION_SPACING_M)
            dev = float(max(d_q.max(), d_c.max()))
            if dev > max_deviation_m:
                return None, w  # smoother only moves farther from the path
            if _certified(piece, airframe, speed_mps):
                pieces.append(piece)
                devs.append(dev)
                top = max(top, w)
                break
        else:
            return None, PENALTY_WEIGHTS[-1]
    traj = Trajectory(tuple(pieces), float(speed_mps))
    dev_max, dev_rms = _summary(*_distances_by_part(traj.pieces, q, starts, DEVIATION_SPACING_M))
    return FitResult(traj, dev_max, dev_rms, tuple(devs), tuple(starts), float(tolerance_m),
                     bool(max(devs) <= tolerance_m), time.perf_counter() - t0), top
