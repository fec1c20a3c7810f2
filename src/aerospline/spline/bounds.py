"""Proven upper bounds of bank, roll rate and aileron along spline pieces (Sec. 6.1, Eqs. 11-13, 1).

:func:`~aerospline.spline.feasibility.check_feasibility` samples a trajectory and refines every
local maximum: exact peaks, at the cost of thousands of evaluations per piece. This module gives
the other half of the guarantee, a *certificate*: upper bounds of |kappa|, |p| and |delta_a| on
every knot span that hold for every parameter in it, computed from the control points alone.
When the bounds are within the airframe's limits the trajectory is feasible, proven, with no
sampling; when they are not, nothing is concluded (the exact check decides).

How the bounds are built (docs/feasible-fit.md)
------------------------------------------------
On each knot span (cut into ``n_sub`` equal sub-intervals, reparametrised to w in [0, 1]) the
piece is a quartic polynomial r(w). With q = r'.r', c = r' x r'' and their derivatives (the
notation of :func:`~aerospline.spline.feasibility.flight_quantities`), every quantity the limits
need is a polynomial over a power of q:

    kappa   = c / q^(3/2)                                            (Eq. 11)
    kappa_s = N1 / q^3,      N1 = c' q - 3/2 c q'
    kappa_ss = N2 / q^(9/2), N2 = c'' q^2 - 7/2 c' q' q - 3/2 c q'' q + 9/2 c q'^2

(kappa_s, kappa_ss: derivatives along the arc). A polynomial on [0, 1] lies within the range of
its Bernstein coefficients (the convex-hull property), so min q >= min of q's coefficients and
|N1| <= max |coefficient| of N1, and so on. Then, with a = V^2 kappa / g and cos^2(phi) <= 1,

    |p|       <= V^3 max|N1| / (g Q^3)                               (Eq. 13)
    |delta_a| <= (V^3 / g  M / Q^(9/2) + 2 f(a_max) (V^3 |kappa_s|_max / g)^2) / |L_da|   (Eq. 1)

where Q is the lower bound of q, M bounds |V N2 - L_p q^(3/2) N1| (linear in q^(3/2), so its
two Bernstein bounds at the ends of q^(3/2)'s range bound it), and f(a) = |a| / (1 + a^2)^2 is
bounded on [0, a_max]. The bounds tighten quadratically as the sub-intervals shrink.
"""

from __future__ import annotations

import math
from functools import lru_cache
from math import comb

import numpy as np

from aerospline.model.airframe import Airframe
from aerospline.spline import feasibility as fz
from aerospline.spline.trajectory import SplinePiece, Trajectory
from aerospline.units import G_MPS2

__all__ = ["SpanBounds", "bound_limits", "certify", "span_bounds"]

#: A bound counts as within its limit only below limit * (1 - CERTIFY_RTOL): slack for the
#: rounding of the polynomial products (relative errors of order 1e-13 here).
CERTIFY_RTOL = 1e-9
#: Sub-intervals per knot span of the first pass, and of the second pass on spans whose
#: first-pass bounds exceed a limit.
N_SUB_FIRST = 2
N_SUB_SECOND = 8


@lru_cache(maxsize=32)
def _bernstein_matrix(n: int) -> np.ndarray:
    """M with bern = power @ M.T for degree n on [0, 1]: b_j = sum_{i<=j} C(j,i)/C(n,i) a_i."""
    m = np.zeros((n + 1, n + 1))
    for j in range(n + 1):
        for i in range(j + 1):
            m[j, i] = comb(j, i) / comb(n, i)
    m.setflags(write=False)
    return m


def _bern(a: np.ndarray) -> np.ndarray:
    """Bernstein coefficients (S, n+1) on [0, 1] of power coefficients (S, n+1)."""
    return a @ _bernstein_matrix(a.shape[1] - 1).T


def _mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Product of batched power-basis polynomials (S, na) x (S, nb) -> (S, na + nb - 1)."""
    out = np.zeros((a.shape[0], a.shape[1] + b.shape[1] - 1))
    for i in range(a.shape[1]):
        out[:, i:i + b.shape[1]] += a[:, i:i + 1] * b
    return out


def _add(*terms: np.ndarray) -> np.ndarray:
    n = max(t.shape[1] for t in terms)
    out = np.zeros((terms[0].shape[0], n))
    for t in terms:
        out[:, :t.shape[1]] += t
    return out


def _deriv(a: np.ndarray) -> np.ndarray:
    """Power coefficients of the derivative, (S, n+1, 2) -> (S, n, 2)."""
    k = np.arange(1, a.shape[1], dtype=float)
    return a[:, 1:] * k[None, :, None]


def _subintervals(coeffs: np.ndarray, h: np.ndarray, n_sub: int) -> np.ndarray:
    """Power coefficients (S * n_sub, d+1, 2) of each span's sub-intervals in w in [0, 1].

    Span s holds r(u) = sum a_i u^i, u = tau - tau_s in [0, h_s]; sub-interval k is
    u = u0 + dl w with u0 = k h_s / n_sub, dl = h_s / n_sub (a Taylor shift and a scaling).
    """
    d = coeffs.shape[1] - 1
    k = np.arange(n_sub)
    u0 = (k[None, :] * h[:, None] / n_sub).ravel()  # (S * n_sub,)
    dl = np.repeat(h / n_sub, n_sub)
    a = np.repeat(coeffs, n_sub, axis=0)  # (S * n_sub, d+1, 2)
    out = np.zeros_like(a)
    for j in range(d + 1):  # new coefficient j = dl^j sum_{i>=j} C(i, j) u0^(i-j) a_i
        acc = np.zeros((a.shape[0], 2))
        for i in range(j, d + 1):
            acc += comb(i, j) * (u0 ** (i - j))[:, None] * a[:, i]
        out[:, j] = acc * (dl ** j)[:, None]
    return out


def _bounds_of(a: np.ndarray, speed_mps: float, lp: float, lda: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Upper bounds of |kappa|, |p|, |delta_a| on each sub-interval of power coefficients
    ``a`` (S, d+1, 2) in w in [0, 1]; inf where q's lower bound is not positive."""
    r1 = _deriv(a)
    r2 = _deriv(r1)
    r3 = _deriv(r2)
    r4 = _deriv(r3)

    def x(r):
        return r[:, :, 0]

    def y(r):
        return r[:, :, 1]

    def dot(u, v):
        return _add(_mul(x(u), x(v)), _mul(y(u), y(v)))

    def cross(u, v):
        return _add(_mul(x(u), y(v)), -_mul(y(u), x(v)))

    q = dot(r1, r1)
    q1 = 2.0 * dot(r1, r2)
    q2 = 2.0 * _add(dot(r2, r2), dot(r1, r3))
    c = cross(r1, r2)
    c1 = cross(r1, r3)
    c2 = _add(cross(r2, r3), cross(r1, r4))
    n1 = _add(_mul(c1, q), -1.5 * _mul(c, q1))
    qq = _mul(q, q)
    n2 = _add(_mul(c2, qq), -3.5 * _mul(_mul(c1, q1), q), -1.5 * _mul(_mul(c, q2), q),
              4.5 * _mul(c, _mul(q1, q1)))
    bq = _bern(q)
    q_lo = bq.min(axis=1)
    q_hi = bq.max(axis=1)
    ok = q_lo > 0.0
    q_lo = np.where(ok, q_lo, 1.0)
    c_max = np.abs(_bern(c)).max(axis=1)
    n1_max = np.abs(_bern(n1)).max(axis=1)
    v = float(speed_mps)
    kappa = c_max / q_lo ** 1.5
    k_s = n1_max / q_lo ** 3
    p = v ** 3 * k_s / G_MPS2
    # |V N2 - L_p sigma N1| for sigma = q^(3/2) in [q_lo^1.5, q_hi^1.5]: linear in sigma
    m = np.zeros_like(q_lo)
    for sigma in (q_lo ** 1.5, np.where(ok, q_hi, 1.0) ** 1.5):
        m = np.maximum(m, np.abs(_bern(_add(v * n2, -lp * sigma[:, None] * n1))).max(axis=1))
    a_max = v * v * kappa / G_MPS2
    a_star = np.minimum(a_max, 1.0 / math.sqrt(3.0))
    f = a_star / (1.0 + a_star ** 2) ** 2  # max of |a| / (1 + a^2)^2 on [0, a_max]
    da = (v ** 3 / G_MPS2 * m / q_lo ** 4.5 + 2.0 * f * p ** 2) / abs(lda)
    inf = np.full_like(q_lo, np.inf)
    return np.where(ok, kappa, inf), np.where(ok, p, inf), np.where(ok, da, inf)


class SpanBounds:
    """Upper bounds on each knot span of one piece: arrays (n_spans,) of |kappa| (1/m), |p|
    (rad/s) and |delta_a| (rad/s), and the spans' parameter breaks."""

    __slots__ = ("curvature_per_m", "roll_rate_radps", "aileron_radps", "breaks")

    def __init__(self, curvature_per_m, roll_rate_radps, aileron_radps, breaks):
        self.curvature_per_m = curvature_per_m
        self.roll_rate_radps = roll_rate_radps
        self.aileron_radps = aileron_radps
        self.breaks = breaks


def bound_limits(airframe: Airframe, speed_mps: float) -> np.ndarray:
    """The values the bounds of |kappa| (1/m), |p| and |delta_a| (rad/s) must not exceed at
    ``speed_mps``: the limits less :data:`CERTIFY_RTOL`."""
    kappa_lim = G_MPS2 * math.tan(airframe.max_bank_rad) / speed_mps ** 2
    return np.array([kappa_lim, airframe.max_roll_rate_radps, airframe.max_aileron_radps]) \
        * (1.0 - CERTIFY_RTOL)


def span_bounds(pieces, airframe: Airframe, speed_mps: float | None = None, *,
                n_sub: int = N_SUB_FIRST, refine: bool = True) -> SpanBounds:
    """Upper bounds of |kappa|, |p| and |delta_a| on every knot span of ``pieces`` (Eqs. 11-13, 1).

    Parameters
    ----------
    pieces : SplinePiece or sequence of SplinePiece
        The spans of all pieces are bounded in one batch, in order.
    airframe : Airframe
        L_p and L_delta_a of Eq. 1; with ``refine``, also the limits that decide which spans
        the second pass tightens.
    speed_mps : float, optional
        Constant speed V (still air), m/s; default the airframe's.
    n_sub : int
        Sub-intervals per span of the first pass (each bound is the largest over them).
    refine : bool
        Recompute the spans whose bounds exceed a limit with :data:`N_SUB_SECOND`
        sub-intervals (tighter; a bound only ever decreases).

    Returns
    -------
    SpanBounds
        Arrays over the spans of all pieces; each value is >= the quantity's magnitude
        everywhere on its span (inf at a possible cusp, where the lower bound of |r'|^2 is not
        positive). ``breaks`` is (n_spans, 3): piece index, span start and end parameter.
    """
    if isinstance(pieces, SplinePiece):
        pieces = (pieces,)
    v = float(airframe.speed_mps if speed_mps is None else speed_mps)
    lp, lda = airframe.roll_damping_per_s, airframe.roll_control_per_s
    pps = [p._pp for p in pieces]
    coeffs = np.concatenate([c for c, _ in pps])
    h = np.concatenate([np.diff(b) for _, b in pps])
    spans = np.concatenate([np.stack([np.full(b.size - 1, k), b[:-1], b[1:]], axis=1)
                            for k, (_, b) in enumerate(pps)])
    n_spans = coeffs.shape[0]
    out = [b.reshape(n_spans, n_sub).max(axis=1)
           for b in _bounds_of(_subintervals(coeffs, h, n_sub), v, lp, lda)]
    if refine and N_SUB_SECOND > n_sub:
        lim = bound_limits(airframe, v)
        bad = np.flatnonzero(np.any(np.stack(out, axis=1) > lim, axis=1))
        if bad.size:
            tight = _bounds_of(_subintervals(coeffs[bad], h[bad], N_SUB_SECOND), v, lp, lda)
            for k in range(3):
                out[k][bad] = np.minimum(out[k][bad],
                                         tight[k].reshape(bad.size, N_SUB_SECOND).max(axis=1))
    return SpanBounds(out[0], out[1], out[2], spans)


def certify(traj_or_piece: Trajectory | SplinePiece, airframe: Airframe):
    """A :class:`~aerospline.spline.feasibility.FeasibilityReport` proving the trajectory
    feasible in still air from :func:`span_bounds`, or None when the bounds do not prove it.

    The report's maxima are the proven upper bounds (``certified=True``, ``n_samples=0``), each
    at the start of the span that holds it; junctions (position, heading and bank jumps) and the
    speed band are checked exactly as :func:`~aerospline.spline.feasibility.check_feasibility`
    checks them. A None says nothing about feasibility: the exact check decides then.
    """
    traj = traj_or_piece if isinstance(traj_or_piece, Trajectory) else \
        Trajectory((traj_or_piece,), airframe.speed_mps)
    v = traj.speed_mps
    if not airframe.min_speed_mps <= v <= airframe.max_speed_mps:
        return None
    lim = bound_limits(airframe, v)
    b = span_bounds(traj.pieces, airframe, v)
    vals = np.stack([b.curvature_per_m, b.roll_rate_radps, b.aileron_radps], axis=1)
    if not np.all(vals <= lim):
        return None
    i = np.argmax(vals, axis=0)
    best = vals[i, np.arange(3)]
    best_at = [float(traj.piece_start_m[int(b.breaks[k, 0])])
               + float(traj.pieces[int(b.breaks[k, 0])].length_at([b.breaks[k, 1]])[0])
               for k in i]
    m = fz._Model(v, airframe.roll_damping_per_s, airframe.roll_control_per_s, None)
    junctions = fz._junctions(traj, m)
    for jj in junctions:
        if not (jj.gap_m <= fz.POSITION_JUMP_TOL_M
                and abs(jj.heading_jump_rad) <= fz.HEADING_JUMP_TOL_RAD
                and abs(jj.bank_jump_rad) <= fz.BANK_JUMP_TOL_RAD):
            return None
    return fz.FeasibilityReport(
        speed_mps=v, length_m=traj.length_m,
        max_bank_rad=math.atan(v * v * best[0] / G_MPS2), max_bank_at_m=best_at[0],
        max_roll_rate_radps=float(best[1]), max_roll_rate_at_m=best_at[1],
        max_aileron_radps=float(best[2]), max_aileron_at_m=best_at[2],
        max_curvature_per_m=float(best[0]),
        min_turn_radius_m=1.0 / best[0] if best[0] > 0 else math.inf,
        bank_limit_rad=airframe.max_bank_rad, roll_rate_limit_radps=airframe.max_roll_rate_radps,
        aileron_limit_radps=airframe.max_aileron_radps, violations=(),
        junctions=tuple(junctions), feasible=True, n_samples=0, min_ground_speed_mps=v,
        max_ground_speed_mps=v, certified=True)
