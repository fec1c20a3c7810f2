"""Compiled kernels of spline subdivision (Sec. 6.3, App. D) and its error measure.

Same conventions as :mod:`aerospline.spline._kernels`: a curve is given by its per-span power
coefficients ``coeffs`` (n_spans, d+1, 2) in u = tau - breaks[s], plus ``breaks``; its arc
length by the rows of its fine table (:func:`aerospline.spline._kernels.fine_table`).
Preconditions are stated, not checked: the orchestration in :mod:`aerospline.spline.subdivision`
holds validated data.
Only the cut's helpers are inlined at numba level; inlining the distance helpers multiplied
the first-call compile time of :func:`max_distance` tenfold (64 s against 7 s).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from aerospline.spline._kernels import (
    _FAST,
    FINE_HEADER,
    eval2_at,
    find_span,
    fine_param_at_length,
    horner_xy,
)


@njit(cache=True, inline="always")
def _position(coeffs, breaks, tau):
    """Curve position (x, y) at one parameter (Horner)."""
    s = find_span(breaks, tau)
    return horner_xy(coeffs, s, tau - breaks[s])


#: Position and first two derivatives at one parameter: the core kernel.
_derivs2 = eval2_at


@njit(cache=True, fastmath=_FAST)
def subdivide_kernel(coeffs, breaks, n, total, tau, slen, speed, spans, bucket, tol_m, cut_len_m,
                     frac, op, n_deriv, by_length, u_range, out):
    """Control points of the two parts of a curve cut at arc length ``cut_len_m`` (App. D).

    Parameters
    ----------
    n, total, tau, slen, speed, spans, bucket
        The rows of the curve's fine arc-length table (``_kernels._fine_rows``).
    frac : (K,)
        Sample positions as fractions of each part (increasing), in parameter (``by_length``
        False, the paper) or in arc length (``by_length`` True).
    op : (n_ctrl, K + 2 * n_deriv)
        Linear operator from one part's data to its control points: columns 0..K-1 multiply
        the K samples, then (n_deriv = 3) position, first and second derivative at the part's
        start and at its end, expressed in the new parameter (range ``u_range``).
    out : (2, n_ctrl, 2)
        Control points of part 1 (0 .. cut) and part 2 (cut .. end), m.

    Returns tau_cut, the original parameter at the cut.
    """
    tau_cut = fine_param_at_length(coeffs, breaks, n, total, tau, slen, speed, spans, bucket,
                                   cut_len_m, tol_m)
    k_s = frac.size
    n_col = op.shape[1]
    n_spans = breaks.size - 1
    deg = coeffs.shape[1] - 1
    data = np.empty((2, n_col))  # one part's samples and end data, x row and y row
    for part in range(2):
        if part == 0:
            ta, tb, sa, sb = tau[0], tau_cut, 0.0, cut_len_m
        else:
            ta, tb, sa, sb = tau_cut, tau[n], cut_len_m, total
        sp = find_span(breaks, ta)  # the samples increase: their span only moves forward
        for j in range(k_s):
            if by_length and frac[j] == 0.0:
                t = ta  # the part's ends are the cut itself: no second solve, no gap
            elif by_length and frac[j] == 1.0:
                t = tb
            elif by_length:
                t = fine_param_at_length(coeffs, breaks, n, total, tau, slen, speed, spans,
                                         bucket, sa + (sb - sa) * frac[j], tol_m)
            else:
                t = ta + (tb - ta) * frac[j]
            while sp < n_spans - 1 and t >= breaks[sp + 1]:
                sp += 1
            u = t - breaks[sp]
            if deg == 4:  # the paper's quartic, unrolled
                x = ((((coeffs[sp, 4, 0] * u + coeffs[sp, 3, 0]) * u + coeffs[sp, 2, 0]) * u
                      + coeffs[sp, 1, 0]) * u + coeffs[sp, 0, 0])
                y = ((((coeffs[sp, 4, 1] * u + coeffs[sp, 3, 1]) * u + coeffs[sp, 2, 1]) * u
                      + coeffs[sp, 1, 1]) * u + coeffs[sp, 0, 1])
            else:
                x = coeffs[sp, deg, 0]
                y = coeffs[sp, deg, 1]
                for q in range(deg):
                    x = x * u + coeffs[sp, deg - 1 - q, 0]
                    y = y * u + coeffs[sp, deg - 1 - q, 1]
            data[0, j] = x
            data[1, j] = y
        if n_deriv > 0:
            for e in range(2):
                x0, y0, d1x, d1y, d2x, d2y = _derivs2(coeffs, breaks, ta if e == 0 else tb)
                if by_length:
                    # by arc length: r_s = r'/|r'|, r_ss = (r'' - r_s (r_s.r''))/|r'|^2
                    h = (sb - sa) / u_range
                    sig = np.sqrt(d1x * d1x + d1y * d1y)
                    tx, ty = d1x / sig, d1y / sig
                    a = tx * d2x + ty * d2y
                    d2x = (d2x - a * tx) / (sig * sig)
                    d2y = (d2y - a * ty) / (sig * sig)
                    d1x, d1y = tx, ty
                else:
                    h = (tb - ta) / u_range
                col = k_s + 3 * e
                data[0, col], data[1, col] = x0, y0
                data[0, col + 1], data[1, col + 1] = d1x * h, d1y * h
                data[0, col + 2], data[1, col + 2] = d2x * h * h, d2y * h * h
        for i in range(op.shape[0]):  # reassociated sums: vectorized dot products
            x = 0.0
            y = 0.0
            for j in range(n_col):
                x += op[i, j] * data[0, j]
                y += op[i, j] * data[1, j]
            out[part, i, 0] = x
            out[part, i, 1] = y
    return tau_cut


@njit(cache=True)
def _point(coeffs, breaks, tau):
    """:func:`_position` as a plain call: the distance kernels stay quick to compile."""
    return _position(coeffs, breaks, tau)


@njit(cache=True)
def _foot_distance(coeffs, breaks, px, py, lo, hi):
    """Distance from (px, py) to the curve on [lo, hi] by golden-section on |r(t) - p|^2."""
    g = 0.6180339887498949
    a, b = lo, hi
    c = b - g * (b - a)
    d = a + g * (b - a)
    x, y = _point(coeffs, breaks, c)
    fc = (x - px) ** 2 + (y - py) ** 2
    x, y = _point(coeffs, breaks, d)
    fd = (x - px) ** 2 + (y - py) ** 2
    for _ in range(60):
        if b - a <= 1e-13 * (1.0 + abs(b)):
            break
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            x, y = _point(coeffs, breaks, c)
            fc = (x - px) ** 2 + (y - py) ** 2
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            x, y = _point(coeffs, breaks, d)
            fd = (x - px) ** 2 + (y - py) ** 2
    best = min(fc, fd)
    for t in (lo, hi):  # the bracket's ends (the curve's own ends at the restriction)
        x, y = _point(coeffs, breaks, t)
        best = min(best, (x - px) ** 2 + (y - py) ** 2)
    return np.sqrt(best)


@njit(cache=True)
def _distance_to(coeffs_b, breaks_b, tb, xb, yb, px, py):
    """Distance from p to curve B: nearest dense sample, then golden refinement around it."""
    m = tb.size
    jbest = 0
    dbest = np.inf
    for j in range(m):
        dd = (xb[j] - px) ** 2 + (yb[j] - py) ** 2
        if dd < dbest:
            dbest = dd
            jbest = j
    lo = tb[max(jbest - 1, 0)]
    hi = tb[min(jbest + 1, m - 1)]
    return _foot_distance(coeffs_b, breaks_b, px, py, lo, hi)


@njit(cache=True)
def max_distance(coeffs_a, breaks_a, ta, coeffs_b, breaks_b, tb):
    """Max over curve A (parameters ``ta``, dense, increasing) of the distance to curve B.

    Curve B is restricted to [tb[0], tb[-1]] and densely sampled at ``tb``. Every local
    maximum of the sampled distance is refined by golden-section search between its
    neighbours, so the result is the true maximum up to the refinement tolerance unless a
    peak falls entirely between two samples. Returns (max distance m, parameter on A).
    """
    m = tb.size
    xb = np.empty(m)
    yb = np.empty(m)
    for j in range(m):
        xb[j], yb[j] = _point(coeffs_b, breaks_b, tb[j])
    n = ta.size
    dist = np.empty(n)
    for i in range(n):
        px, py = _point(coeffs_a, breaks_a, ta[i])
        dist[i] = _distance_to(coeffs_b, breaks_b, tb, xb, yb, px, py)
    best = 0.0
    best_t = ta[0]
    g = 0.6180339887498949
    for i in range(n):
        left = dist[i - 1] if i > 0 else -1.0
        right = dist[i + 1] if i < n - 1 else -1.0
        if dist[i] > best:
            best = dist[i]
            best_t = ta[i]
        if not (dist[i] >= left and dist[i] >= right):
            continue
        a = ta[max(i - 1, 0)]
        b = ta[min(i + 1, n - 1)]
        c = b - g * (b - a)
        d = a + g * (b - a)
        x, y = _point(coeffs_a, breaks_a, c)
        fc = _distance_to(coeffs_b, breaks_b, tb, xb, yb, x, y)
        x, y = _point(coeffs_a, breaks_a, d)
        fd = _distance_to(coeffs_b, breaks_b, tb, xb, yb, x, y)
        for _ in range(40):
            if b - a <= 1e-12 * (1.0 + abs(b)):
                break
            if fc > fd:
                b, d, fd = d, c, fc
                c = b - g * (b - a)
                x, y = _point(coeffs_a, breaks_a, c)
                fc = _distance_to(coeffs_b, breaks_b, tb, xb, yb, x, y)
            else:
                a, c, fc = c, d, fd
                d = a + g * (b - a)
                x, y = _point(coeffs_a, breaks_a, d)
                fd = _distance_to(coeffs_b, breaks_b, tb, xb, yb, x, y)
        if fc > best:
            best = fc
            best_t = c
        if fd > best:
            best = fd
            best_t = d
    return best, best_t


#: Header length of a packed subdivision buffer (see :func:`pack`).
HEADER = 8


def pack(coeffs, breaks, fine, tol_m, frac, op, n_deriv, by_length, u_range):
    """All arguments of :func:`subdivide_kernel` but the cut in one float64 buffer.

    ``fine`` is the curve's packed fine table, ``op`` the (n_ctrl, K + 2 n_deriv) operator.
    One array argument instead of many: the dispatcher's per-argument
    type check is most of the cost of a microsecond kernel call.
    """
    head = np.zeros(HEADER)
    head[:8] = (breaks.size - 1, coeffs.shape[1] - 1, fine.size, op.shape[0], frac.size,
                n_deriv, float(by_length), u_range)
    return np.concatenate([head, [tol_m], coeffs.ravel(), breaks, fine, frac,
                           op.ravel()])


@njit(cache=True)
def subdivide_packed(buf, cut_len_m, out):
    """:func:`subdivide_kernel` on a buffer made by :func:`pack`; fills out (2, n_ctrl, 2).

    ``out`` comes from the caller: boxing an array allocated here costs more than the cut.
    """
    n_spans = int(buf[0])
    deg = int(buf[1])
    n_fine = int(buf[2])
    n_ctrl = int(buf[3])
    k_s = int(buf[4])
    n_deriv = int(buf[5])
    tol_m = buf[HEADER]
    o = HEADER + 1
    coeffs = buf[o:o + n_spans * (deg + 1) * 2].reshape((n_spans, deg + 1, 2))
    o += n_spans * (deg + 1) * 2
    breaks = buf[o:o + n_spans + 1]
    o += n_spans + 1
    fine = buf[o:o + n_fine]
    o += n_fine
    frac = buf[o:o + k_s]
    o += k_s
    n_col = k_s + 2 * n_deriv
    op = buf[o:o + n_ctrl * n_col].reshape((n_ctrl, n_col))
    cap = int(fine[2])
    f = FINE_HEADER
    return subdivide_kernel(coeffs, breaks, int(fine[0]), fine[1], fine[f:f + cap],
                            fine[f + cap:f + 2 * cap], fine[f + 2 * cap:f + 3 * cap],
                            fine[f + 3 * cap:f + 4 * cap], fine[f + 4 * cap:f + 5 * cap], tol_m,
                            cut_len_m, frac, op, n_deriv, buf[6] != 0.0, buf[7], out)
