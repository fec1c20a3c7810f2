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

In wind (:func:`wind_span_bounds`, :func:`certify_in_wind`, :func:`check_in_wind`) the same
curve bounds are multiplied by bounds of the wind-triangle factors of
:func:`~aerospline.spline.feasibility.wind_flight_quantities` that hold for every wind in the
gust disc around the mean wind (docs/feasible-fit.md, "In wind").
"""

from __future__ import annotations

import math
from functools import lru_cache
from math import comb
from typing import NamedTuple

import numpy as np

from aerospline.errors import InputError
from aerospline.model.airframe import Airframe
from aerospline.spline import feasibility as fz
from aerospline.spline.trajectory import SplinePiece, Trajectory
from aerospline.units import G_MPS2

__all__ = ["SpanBounds", "WindSpanBounds", "bound_limits", "certify", "certify_in_wind",
           "check_in_wind", "span_bounds", "wind_bound_limits", "wind_factors",
           "wind_span_bounds"]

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


def _polys(a: np.ndarray):
    """q, c, N1 and N2 (power coefficients) of sub-intervals ``a`` (S, d+1, 2)."""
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
    return q, c, n1, n2


def _bounds_of(a: np.ndarray, speed_mps: float, lp: float, lda: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Upper bounds of |kappa|, |p|, |delta_a| on each sub-interval of power coefficients
    ``a`` (S, d+1, 2) in w in [0, 1]; inf where q's lower bound is not positive."""
    q, c, n1, n2 = _polys(a)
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


class WindFactors(NamedTuple):
    """Bounds of the wind-triangle factors of :func:`_wind_bounds_of` over every steady wind of
    magnitude <= w and every track angle theta (docs/feasible-fit.md, "In wind")."""

    vg_hi: float  #: V_g <= V + w
    g_hi: float  #: G = V_g^2 / r <= (V + w)^2 / V
    g_t: float  #: |dG / dtheta|
    g_tt: float  #: |d^2 G / dtheta^2|
    vg_t: float  #: |dV_g / dtheta|


def wind_factors(airspeed_mps: float, wind_mps: float) -> WindFactors:
    """Upper bounds of V_g, G and their theta-derivatives for winds |W| <= ``wind_mps`` < V.

    With w_a = W.T, w_c = W x T (w_a^2 + w_c^2 <= w^2), r = sqrt(V^2 - w_c^2) >= r_lo =
    sqrt(V^2 - w^2), V_g = w_a + r: G is largest in a tailwind (it decreases in w_c^2 at the
    largest w_a), and the derivatives (the formulas of
    :func:`~aerospline.spline.feasibility.wind_flight_quantities`) are bounded term by term
    with |w_a|, |w_c| <= w, |w_a w_c| <= w^2 / 2, r >= r_lo, V_g <= V + w.
    """
    v, w = float(airspeed_mps), float(wind_mps)
    if not 0.0 <= w < v:
        raise InputError(f"wind_mps: must be in [0, airspeed {v:g}) m/s, got {wind_mps!r}")
    r_lo = math.sqrt(v * v - w * w)
    vg = v + w
    r_t = w * w / (2.0 * r_lo)  # |r_theta| = |w_c w_a| / r
    r_tt = w * w / r_lo + w ** 4 / (4.0 * r_lo ** 3)
    vg_t = w * vg / r_lo  # |V_g,theta| = |w_c| V_g / r
    vg_tt = w + w * w / r_lo + w ** 4 / (4.0 * r_lo ** 3)
    g_t = vg * vg * w * (2.0 + w / r_lo) / (r_lo * r_lo)  # V_g^2 w_c (w_a / r - 2) / r^2
    g_tt = (2.0 * (vg_t * vg_t + vg * vg_tt) / r_lo + 4.0 * vg * vg_t * r_t / r_lo ** 2
            + vg * vg * r_tt / r_lo ** 2 + 2.0 * vg * vg * r_t * r_t / r_lo ** 3)
    return WindFactors(vg, vg * vg / v, g_t, g_tt, vg_t)


def _along_track_max(r1: np.ndarray, wind_ne_mps: np.ndarray, gust_mps: float) -> np.ndarray:
    """Upper bound of the along-track wind W'.T on each sub-interval, over every wind W' within
    ``gust_mps`` of ``wind_ne_mps``: r' is a non-negative combination of its Bernstein
    coefficients, so T lies in their angular sector; where that sector is narrower than a
    quarter turn each side of its mean, max W.T is |W| cos of the nearest angle to W's, else
    |W|. Plus the gust."""
    w_abs = float(np.hypot(*wind_ne_mps))
    out = np.full(r1.shape[0], w_abs + gust_mps)
    if w_abs == 0.0:
        return out
    bx, by = _bern(r1[:, :, 0]), _bern(r1[:, :, 1])
    mx, my = bx.sum(axis=1), by.sum(axis=1)
    rel = np.arctan2(mx[:, None] * by - my[:, None] * bx, mx[:, None] * bx + my[:, None] * by)
    lo, hi = rel.min(axis=1), rel.max(axis=1)
    ok = (lo > -0.5 * math.pi) & (hi < 0.5 * math.pi) & ((mx != 0) | (my != 0))
    to_wind = np.arctan2(mx * wind_ne_mps[1] - my * wind_ne_mps[0],
                         mx * wind_ne_mps[0] + my * wind_ne_mps[1])  # W's angle from the mean
    nearest = np.clip(to_wind, lo, hi)
    along = w_abs * np.cos(to_wind - nearest)
    return np.where(ok, along + gust_mps, out)


def _wind_bounds_of(a: np.ndarray, speed_mps: float, wind_ne_mps: np.ndarray, gust_mps: float,
                    lp: float, lda: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Upper bounds of |tan phi|, |kappa|, |p|, |delta_a| on each sub-interval ``a`` for a
    ground path flown at airspeed ``speed_mps`` in any steady wind within ``gust_mps`` of
    ``wind_ne_mps`` (docs/feasible-fit.md, "In wind"); inf where q's lower bound is not positive.

    With A = tan phi = (V / g) kappa G, the factors of :func:`wind_factors` for w = |W| + gust,
    and G_hi, V_g,hi from the sub-interval's largest along-track wind (:func:`_along_track_max`):

        |A|     <= (V / g) K G_hi
        |p|     <= |A_dot| <= V_g,hi (V / g) (K_s G_hi + K^2 G_t)
        |delta_a| L_da <= (V / g) (V_g,hi G_hi M / Q^(9/2) + R) + 2 f(A_hi) A_dot,hi^2

    K, K_s bound |kappa|, |kappa_s| as in still air; M bounds |V_g N2 - L_p q^(3/2) N1| over
    V_g in [V - w, V + w] and q^(3/2) in its range (bilinear: the corners decide); R bounds
    the terms of A_ddot - L_p A_dot that carry G_t, G_tt or V_g,theta.
    """
    q, c, n1, n2 = _polys(a)
    bq = _bern(q)
    q_lo = bq.min(axis=1)
    q_hi = bq.max(axis=1)
    ok = q_lo > 0.0
    q_lo = np.where(ok, q_lo, 1.0)
    q_hi = np.where(ok, q_hi, 1.0)
    kappa = np.abs(_bern(c)).max(axis=1) / q_lo ** 1.5
    k_s = np.abs(_bern(n1)).max(axis=1) / q_lo ** 3
    v = float(speed_mps)
    w = float(np.hypot(*wind_ne_mps)) + float(gust_mps)
    f = wind_factors(v, w)
    # G and V_g by the along-track wind: G = (w_a + R)^2 / R grows with w_a (V_g > 0) and is
    # convex in R = sqrt(V^2 - w_c^2) in [r_lo, V], so its ends bound it
    w_a = np.minimum(_along_track_max(_deriv(a), wind_ne_mps, gust_mps), w)
    r_lo = math.sqrt(v * v - w * w)
    g_hi = np.minimum(np.maximum((w_a + r_lo) ** 2 / r_lo, (w_a + v) ** 2 / v), f.g_hi)
    vg_hi = np.minimum(w_a + v, f.vg_hi)
    s = v / G_MPS2
    tan_bank = s * kappa * g_hi
    a_dot = vg_hi * s * (k_s * g_hi + kappa * kappa * f.g_t)
    m = np.zeros_like(q_lo)
    for vg in (np.full_like(q_lo, v - w), vg_hi):
        for sigma in (q_lo ** 1.5, q_hi ** 1.5):
            m = np.maximum(m, np.abs(_bern(_add(vg[:, None] * n2,
                                                -lp * sigma[:, None] * n1))).max(axis=1))
    rest = (vg_hi ** 2 * (3.0 * kappa * k_s * f.g_t + kappa ** 3 * f.g_tt)
            + vg_hi * kappa * f.vg_t * (k_s * g_hi + kappa * kappa * f.g_t)
            + abs(lp) * vg_hi * kappa * kappa * f.g_t)
    a_star = np.minimum(tan_bank, 1.0 / math.sqrt(3.0))
    ff = a_star / (1.0 + a_star ** 2) ** 2
    da = (s * (vg_hi * g_hi * m / q_lo ** 4.5 + rest) + 2.0 * ff * a_dot ** 2) / abs(lda)
    inf = np.full_like(q_lo, np.inf)
    return (np.where(ok, tan_bank, inf), np.where(ok, kappa, inf), np.where(ok, a_dot, inf),
            np.where(ok, da, inf))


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


def _span_table(pieces) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The spans of all pieces: their polynomial coefficients, parameter widths and
    (piece index, span start, span end) rows, in order."""
    pps = [p._pp for p in pieces]
    coeffs = np.concatenate([c for c, _ in pps])
    h = np.concatenate([np.diff(b) for _, b in pps])
    spans = np.concatenate([np.stack([np.full(b.size - 1, k), b[:-1], b[1:]], axis=1)
                            for k, (_, b) in enumerate(pps)])
    return coeffs, h, spans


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
    coeffs, h, spans = _span_table(pieces)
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
        max_ground_speed_mps=v, certified=True, n_certified_pieces=len(traj.pieces))


class WindSpanBounds(NamedTuple):
    """Upper bounds on each knot span, in every steady wind within the gust margin of the mean
    wind (``wind_mps`` = |W| + gust bounds their magnitude):
    arrays (n_spans,) of |tan phi|, |kappa| (1/m), |p| and |delta_a| (rad/s), and the breaks
    (n_spans, 3) as in :class:`SpanBounds`."""

    tan_bank: np.ndarray
    curvature_per_m: np.ndarray
    roll_rate_radps: np.ndarray
    aileron_radps: np.ndarray
    breaks: np.ndarray
    wind_mps: float


def wind_bound_limits(airframe: Airframe) -> np.ndarray:
    """The values |tan phi|, |p| and |delta_a| bounds must not exceed (less CERTIFY_RTOL)."""
    return np.array([math.tan(airframe.max_bank_rad), airframe.max_roll_rate_radps,
                     airframe.max_aileron_radps]) * (1.0 - CERTIFY_RTOL)


def wind_span_bounds(pieces, airframe: Airframe, wind_ne_mps, gust_mps: float = 0.0,
                     speed_mps: float | None = None, *, n_sub: int = N_SUB_FIRST,
                     refine: bool = True) -> WindSpanBounds:
    """Upper bounds of |tan phi|, |kappa|, |p|, |delta_a| on every knot span of the ground path
    ``pieces`` flown at constant airspeed in any steady wind W' with |W' - W| <= ``gust_mps``.

    Parameters
    ----------
    pieces : SplinePiece or sequence of SplinePiece
        The ground path; spans of all pieces are bounded in one batch.
    airframe : Airframe
        L_p, L_delta_a (Eq. 1) and, with ``refine``, the limits.
    wind_ne_mps : (2,)
        Mean wind W (north, east), m/s, the direction it blows TO.
    gust_mps : float
        Gust margin, m/s: every wind within it of W is covered; |W| + gust must be below V.
        (W = 0 with gust w: every wind of magnitude <= w.)
    speed_mps : float, optional
        Airspeed V, m/s; default the airframe's.
    n_sub, refine
        As in :func:`span_bounds`.

    Returns
    -------
    WindSpanBounds
        Each value is >= the quantity's magnitude everywhere on its span, for every wind in
        the gust disc around W (inf at a possible cusp).
    """
    if isinstance(pieces, SplinePiece):
        pieces = (pieces,)
    v = float(airframe.speed_mps if speed_mps is None else speed_mps)
    w_vec = fz._wind_array(wind_ne_mps)
    gust = float(gust_mps)
    w = float(np.hypot(*w_vec)) + gust
    lp, lda = airframe.roll_damping_per_s, airframe.roll_control_per_s
    coeffs, h, spans = _span_table(pieces)
    n_spans = coeffs.shape[0]
    out = [b.reshape(n_spans, n_sub).max(axis=1)
           for b in _wind_bounds_of(_subintervals(coeffs, h, n_sub), v, w_vec, gust, lp, lda)]
    if refine and N_SUB_SECOND > n_sub:
        lim = wind_bound_limits(airframe)
        bad = np.flatnonzero(np.any(np.stack([out[0], out[2], out[3]], axis=1) > lim, axis=1))
        if bad.size:
            tight = _wind_bounds_of(_subintervals(coeffs[bad], h[bad], N_SUB_SECOND), v,
                                    w_vec, gust, lp, lda)
            for k in range(4):
                out[k][bad] = np.minimum(out[k][bad],
                                         tight[k].reshape(bad.size, N_SUB_SECOND).max(axis=1))
    return WindSpanBounds(out[0], out[1], out[2], out[3], spans, w)


def _junctions_in_winds(traj: Trajectory, airframe: Airframe, winds) -> list:
    """Junction jumps of ``traj`` in each steady wind of ``winds`` (the exact check's
    :func:`~aerospline.spline.feasibility._junctions`, all junctions of one wind in one batch)."""
    n = len(traj.pieces) - 1
    if n <= 0:
        return [[] for _ in winds]
    da = np.concatenate([p.derivatives([p.tau_max], 4) for p in traj.pieces[:-1]])
    db = np.concatenate([p.derivatives([p.tau_min], 4) for p in traj.pieces[1:]])
    gap = np.hypot(*(db[:, 0] - da[:, 0]).T)
    at = traj.piece_start_m[1:]
    v, lp, lda = traj.speed_mps, airframe.roll_damping_per_s, airframe.roll_control_per_s
    out = []
    for wk in winds:
        both = fz.flight_quantities(np.concatenate([da, db]), v, roll_damping_per_s=lp,
                                    roll_control_per_s=lda, wind_ne_mps=wk)
        head = fz.wrap_pi(both.heading_rad[n:] - both.heading_rad[:n])
        bank = both.bank_rad[n:] - both.bank_rad[:n]
        rate = both.roll_rate_radps[n:] - both.roll_rate_radps[:n]
        out.append([fz.JunctionJump(index=k, at_m=float(at[k]), gap_m=float(gap[k]),
                                    heading_jump_rad=float(head[k]),
                                    bank_jump_rad=float(bank[k]),
                                    roll_rate_jump_radps=float(rate[k])) for k in range(n)])
    return out


def _gust_winds(w_vec: np.ndarray, gust_mps: float) -> list[np.ndarray]:
    """The winds the exact check samples: the mean wind, then the gust circle around it."""
    winds = [w_vec]
    if gust_mps > 0:
        base = math.atan2(w_vec[1], w_vec[0]) if w_vec.any() else 0.0
        winds += [w_vec + gust_mps * np.array([math.cos(a), math.sin(a)])
                  for a in base + 2 * math.pi * np.arange(fz.N_GUST_DIRECTIONS)
                  / fz.N_GUST_DIRECTIONS]
    return winds


class _PieceBounds(NamedTuple):
    vals: np.ndarray  # (n_pieces, 3) bounds of |tan phi|, |p|, |delta_a| per piece
    at_m: np.ndarray  # (n_pieces, 3) where along the trajectory each is held (span start)
    kappa: np.ndarray  # (n_pieces,) bound of |kappa|
    proven: np.ndarray  # (n_pieces,) bool: all three within the limits
    junctions: list  # per wind of _gust_winds: the junction jumps
    junctions_ok: bool
    wind_mps: float


def _piece_bounds(traj: Trajectory, airframe: Airframe, w_vec: np.ndarray,
                  gust_mps: float) -> _PieceBounds:
    v = traj.speed_mps
    w = float(np.hypot(*w_vec)) + float(gust_mps)
    b = wind_span_bounds(traj.pieces, airframe, w_vec, gust_mps, v)
    span_vals = np.stack([b.tan_bank, b.roll_rate_radps, b.aileron_radps], axis=1)
    n = len(traj.pieces)
    owner = b.breaks[:, 0].astype(int)
    vals = np.full((n, 3), -np.inf)
    at = np.zeros((n, 3))
    kappa = np.zeros(n)
    np.maximum.at(kappa, owner, b.curvature_per_m)
    for k in range(n):
        rows = np.flatnonzero(owner == k)
        i = rows[np.argmax(span_vals[rows], axis=0)]
        vals[k] = span_vals[i, np.arange(3)]
        at[k] = float(traj.piece_start_m[k]) + traj.pieces[k].length_at(b.breaks[i, 1])
    proven = np.all(vals <= wind_bound_limits(airframe), axis=1)
    per_wind = _junctions_in_winds(traj, airframe, _gust_winds(w_vec, gust_mps))
    ok = all(jj.gap_m <= fz.POSITION_JUMP_TOL_M
             and abs(jj.heading_jump_rad) <= fz.HEADING_JUMP_TOL_RAD
             and abs(jj.bank_jump_rad) <= fz.BANK_JUMP_TOL_RAD
             for jumps in per_wind for jj in jumps)
    return _PieceBounds(vals, at, kappa, proven, per_wind, ok, w)


def _wind_report(traj, airframe, w_vec, gust_mps, pb: _PieceBounds, checked: dict):
    """The report of ``traj`` in wind from the bounds of its proven pieces and the exact
    reports ``checked`` (piece index -> FeasibilityReport of that piece alone) of the others."""
    v = traj.speed_mps
    vals, at = pb.vals.copy(), pb.at_m.copy()
    kappa = pb.kappa.copy()
    violations, n_samples = [], 0
    vg_lo, vg_hi = (v - pb.wind_mps, v + pb.wind_mps) if not checked else (math.inf, -math.inf)
    for k, rep in checked.items():
        s0 = float(traj.piece_start_m[k])
        vals[k] = (math.tan(rep.max_bank_rad), rep.max_roll_rate_radps, rep.max_aileron_radps)
        at[k] = (s0 + rep.max_bank_at_m, s0 + rep.max_roll_rate_at_m, s0 + rep.max_aileron_at_m)
        kappa[k] = rep.max_curvature_per_m
        violations += [fz.Violation(x.kind, s0 + x.start_m, s0 + x.end_m, x.peak, x.limit)
                       for x in rep.violations]
        n_samples += rep.n_samples
    if checked:
        proven_any = len(checked) < len(traj.pieces)
        lo = [r.min_ground_speed_mps for r in checked.values()]
        hi = [r.max_ground_speed_mps for r in checked.values()]
        vg_lo = min(lo + ([v - pb.wind_mps] if proven_any else []))
        vg_hi = max(hi + ([v + pb.wind_mps] if proven_any else []))
    for jumps in pb.junctions:
        for jj in jumps:
            for kind, val, tol in ((fz.LimitKind.POSITION_JUMP, jj.gap_m,
                                    fz.POSITION_JUMP_TOL_M),
                                   (fz.LimitKind.HEADING_JUMP, abs(jj.heading_jump_rad),
                                    fz.HEADING_JUMP_TOL_RAD),
                                   (fz.LimitKind.BANK_JUMP, abs(jj.bank_jump_rad),
                                    fz.BANK_JUMP_TOL_RAD)):
                if not val <= tol:
                    violations.append(fz.Violation(kind, jj.at_m, jj.at_m, val, tol))
    violations = sorted(fz._merge(violations), key=lambda z: (z.start_m, z.kind.value))
    i = np.argmax(vals, axis=0)
    best = vals[i, np.arange(3)]
    kmax = float(np.max(kappa))
    return fz.FeasibilityReport(
        speed_mps=v, length_m=traj.length_m,
        max_bank_rad=math.atan(float(best[0])), max_bank_at_m=float(at[i[0], 0]),
        max_roll_rate_radps=float(best[1]), max_roll_rate_at_m=float(at[i[1], 1]),
        max_aileron_radps=float(best[2]), max_aileron_at_m=float(at[i[2], 2]),
        max_curvature_per_m=kmax, min_turn_radius_m=1.0 / kmax if kmax > 0 else math.inf,
        bank_limit_rad=airframe.max_bank_rad, roll_rate_limit_radps=airframe.max_roll_rate_radps,
        aileron_limit_radps=airframe.max_aileron_radps, violations=tuple(violations),
        junctions=tuple(pb.junctions[0]), feasible=not violations, n_samples=n_samples,
        wind_ne_mps=(float(w_vec[0]), float(w_vec[1])), gust_mps=float(gust_mps),
        min_ground_speed_mps=float(vg_lo), max_ground_speed_mps=float(vg_hi),
        certified=not checked, n_certified_pieces=len(traj.pieces) - len(checked))


def certify_in_wind(traj: Trajectory, airframe: Airframe, wind_ne_mps, gust_mps: float = 0.0):
    """A :class:`~aerospline.spline.feasibility.FeasibilityReport` proving the ground path
    ``traj`` feasible at its airspeed in the steady wind ``wind_ne_mps`` with gust margin
    ``gust_mps``, or None when the bounds do not prove it.

    The bounds of :func:`wind_span_bounds` cover every steady wind of magnitude <= |W| +
    gust, a superset of the winds :func:`~aerospline.spline.feasibility.check_feasibility`
    samples (the mean wind and the gust circle around it). The report's maxima are those
    bounds (``certified=True``, ``n_samples=0``), its ground speeds the bounds V -/+ w;
    junctions are checked exactly in the same winds as the exact check. A None says nothing
    about feasibility: the exact check decides then.
    """
    v = traj.speed_mps
    w_vec = fz._wind_array(wind_ne_mps)
    w = float(np.hypot(*w_vec)) + float(gust_mps)
    if not (airframe.min_speed_mps <= v <= airframe.max_speed_mps and w < v):
        return None
    pb = _piece_bounds(traj, airframe, w_vec, gust_mps)
    if not (pb.junctions_ok and pb.proven.all()):
        return None
    return _wind_report(traj, airframe, w_vec, gust_mps, pb, {})


def check_in_wind(traj: Trajectory, airframe: Airframe, wind_ne_mps,
                  gust_mps: float = 0.0):
    """The feasibility of ``traj`` in wind with gusts: proven by bounds piece by piece, the
    pieces the bounds do not prove checked exactly.

    Gives the verdict of :func:`~aerospline.spline.feasibility.check_feasibility` (same winds,
    same limits, same junction tolerances) at a fraction of the cost: each piece whose
    :func:`wind_span_bounds` are within the limits is feasible for every wind of magnitude <=
    |W| + gust; each other piece is checked on its own by ``check_feasibility`` (its junctions
    are checked with all the others, exactly). The report's
    :attr:`~aerospline.spline.feasibility.FeasibilityReport.n_certified_pieces` says how many
    pieces the bounds proved; ``certified`` is True when that is all of them. Its maxima are
    the larger of the proven pieces' bounds and the checked pieces' exact peaks (an upper bound
    of the true maximum either way), its ground-speed range includes V -/+ w when a piece was
    proven. Outside the speed band or with a wind at or above the airspeed, the whole
    trajectory goes to the exact check.
    """
    v = traj.speed_mps
    w_vec = fz._wind_array(wind_ne_mps)
    w = float(np.hypot(*w_vec)) + float(gust_mps)
    if not (airframe.min_speed_mps <= v <= airframe.max_speed_mps and w < v):
        return fz.check_feasibility(traj, airframe, wind_ne_mps=w_vec, gust_mps=gust_mps)
    pb = _piece_bounds(traj, airframe, w_vec, gust_mps)
    checked = {int(k): fz.check_feasibility(Trajectory((traj.pieces[k],), v), airframe,
                                            wind_ne_mps=w_vec, gust_mps=gust_mps)
               for k in np.flatnonzero(~pb.proven)}
    return _wind_report(traj, airframe, w_vec, gust_mps, pb, checked)
