"""Compiled kernels of spline subdivision (Sec. 6.3, App. D) and its error measure.

Same conventions as :mod:`aerospline.spline._kernels`: a curve is given by its per-span power
coefficients ``coeffs`` (n_spans, d+1, 2) in u = tau - breaks[s], plus ``breaks``; its arc-length
table by ``sub_tau``, ``sub_len`` and the Gauss rule ``gx``, ``gw``. Preconditions are stated,
not checked: the orchestration in :mod:`aerospline.spline.subdivision` holds validated data.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from aerospline.spline._kernels import eval_pp, find_span, gauss_integral, speed_at


@njit(cache=True, inline="always")
def _param_at_length(coeffs, breaks, sub_tau, sub_len, gx, gw, tol_m, target, guess):
    """Scalar tau with s(tau) = target (Eq. B.3): Newton bounded in its sub-interval.

    ``guess`` < 0 starts from linear interpolation in the table; otherwise from guess if it
    lies in the bracket (warm start for monotone sequences of lengths).
    """
    n = sub_tau.size - 1
    target = min(max(target, 0.0), sub_len[n])
    k = find_span(sub_len, target)
    lo = sub_tau[k]
    hi = sub_tau[k + 1]
    s = find_span(breaks, 0.5 * (lo + hi))
    u_base = lo - breaks[s]
    ds = sub_len[k + 1] - sub_len[k]
    if lo < guess < hi:
        t = guess
    else:
        t = lo + (hi - lo) * ((target - sub_len[k]) / ds if ds > 0 else 0.0)
    f_prev = np.inf
    for _ in range(100):
        f = sub_len[k] + gauss_integral(coeffs, s, u_base, t - breaks[s], gx, gw) - target
        if abs(f) <= tol_m or hi - lo <= 1e-15:
            break
        if f > 0:
            hi = t
        else:
            lo = t
        sp = speed_at(coeffs, s, t - breaks[s])
        tn = t - f / sp if sp > 0 else 0.5 * (lo + hi)
        if not (lo < tn < hi) or abs(f) > 0.5 * f_prev:
            tn = 0.5 * (lo + hi)
        f_prev = abs(f)
        t = tn
    return t


@njit(cache=True, inline="always")
def _position(coeffs, breaks, tau):
    """Curve position (x, y) at one parameter (Horner)."""
    deg = coeffs.shape[1] - 1
    s = find_span(breaks, tau)
    u = tau - breaks[s]
    x = coeffs[s, deg, 0]
    y = coeffs[s, deg, 1]
    for p in range(deg - 1, -1, -1):
        x = x * u + coeffs[s, p, 0]
        y = y * u + coeffs[s, p, 1]
    return x, y


@njit(cache=True)
def subdivide_kernel(coeffs, breaks, sub_tau, sub_len, gx, gw, tol_m, cut_len_m, frac, op,
                     n_deriv, by_length, u_range, out):
    """Control points of the two parts of a curve cut at arc length ``cut_len_m`` (App. D).

    Parameters
    ----------
    frac : (K,)
        Sample positions as fractions of each part, in parameter (``by_length`` False, the
        paper) or in arc length (``by_length`` True).
    op : (n_ctrl, K + 2 * n_deriv)
        Linear operator from one part's data to its control points: columns 0..K-1 multiply
        the K samples, then (n_deriv = 3) position, first and second derivative at the part's
        start and at its end, expressed in the new parameter (range ``u_range``).
    out : (2, n_ctrl, 2)
        Control points of part 1 (0 .. cut) and part 2 (cut .. end), m.

    Returns tau_cut, the original parameter at the cut.
    """
    n = sub_tau.size - 1
    total = sub_len[n]
    tau_cut = _param_at_length(coeffs, breaks, sub_tau, sub_len, gx, gw, tol_m, cut_len_m, -1.0)
    k_s = frac.size
    n_ctrl = op.shape[0]
    data = np.empty((k_s + 2 * n_deriv, 2))
    der = np.empty((1, 3, 2))
    tau1 = np.empty(1)
    for part in range(2):
        if part == 0:
            ta, tb, sa, sb = sub_tau[0], tau_cut, 0.0, cut_len_m
        else:
            ta, tb, sa, sb = tau_cut, sub_tau[n], cut_len_m, total
        guess = -1.0
        for j in range(k_s):
            if by_length:
                t = _param_at_length(coeffs, breaks, sub_tau, sub_len, gx, gw, tol_m,
                                     sa + (sb - sa) * frac[j], guess)
                guess = t
            else:
                t = ta + (tb - ta) * frac[j]
            x, y = _position(coeffs, breaks, t)
            data[j, 0] = x
            data[j, 1] = y
        if n_deriv > 0:
            for e in range(2):
                tau1[0] = ta if e == 0 else tb
                eval_pp(coeffs, breaks, tau1, 2, der)
                row = k_s + 3 * e
                data[row, 0] = der[0, 0, 0]
                data[row, 1] = der[0, 0, 1]
                d1x, d1y = der[0, 1, 0], der[0, 1, 1]
                d2x, d2y = der[0, 2, 0], der[0, 2, 1]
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
                data[row + 1, 0] = d1x * h
                data[row + 1, 1] = d1y * h
                data[row + 2, 0] = d2x * h * h
                data[row + 2, 1] = d2y * h * h
        for i in range(n_ctrl):
            x = 0.0
            y = 0.0
            for j in range(data.shape[0]):
                x += op[i, j] * data[j, 0]
                y += op[i, j] * data[j, 1]
            out[part, i, 0] = x
            out[part, i, 1] = y
    return tau_cut


@njit(cache=True, inline="always")
def _foot_distance(coeffs, breaks, px, py, lo, hi):
    """Distance from (px, py) to the curve on [lo, hi] by golden-section on |r(t) - p|^2."""
    g = 0.6180339887498949
    a, b = lo, hi
    c = b - g * (b - a)
    d = a + g * (b - a)
    x, y = _position(coeffs, breaks, c)
    fc = (x - px) ** 2 + (y - py) ** 2
    x, y = _position(coeffs, breaks, d)
    fd = (x - px) ** 2 + (y - py) ** 2
    for _ in range(60):
        if b - a <= 1e-13 * (1.0 + abs(b)):
            break
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            x, y = _position(coeffs, breaks, c)
            fc = (x - px) ** 2 + (y - py) ** 2
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            x, y = _position(coeffs, breaks, d)
            fd = (x - px) ** 2 + (y - py) ** 2
    best = min(fc, fd)
    for t in (lo, hi):  # the bracket's ends (the curve's own ends at the restriction)
        x, y = _position(coeffs, breaks, t)
        best = min(best, (x - px) ** 2 + (y - py) ** 2)
    return np.sqrt(best)


@njit(cache=True, inline="always")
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
        xb[j], yb[j] = _position(coeffs_b, breaks_b, tb[j])
    n = ta.size
    dist = np.empty(n)
    for i in range(n):
        px, py = _position(coeffs_a, breaks_a, ta[i])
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
        x, y = _position(coeffs_a, breaks_a, c)
        fc = _distance_to(coeffs_b, breaks_b, tb, xb, yb, x, y)
        x, y = _position(coeffs_a, breaks_a, d)
        fd = _distance_to(coeffs_b, breaks_b, tb, xb, yb, x, y)
        for _ in range(40):
            if b - a <= 1e-12 * (1.0 + abs(b)):
                break
            if fc > fd:
                b, d, fd = d, c, fc
                c = b - g * (b - a)
                x, y = _position(coeffs_a, breaks_a, c)
                fc = _distance_to(coeffs_b, breaks_b, tb, xb, yb, x, y)
            else:
                a, c, fc = c, d, fd
                d = a + g * (b - a)
                x, y = _position(coeffs_a, breaks_a, d)
                fd = _distance_to(coeffs_b, breaks_b, tb, xb, yb, x, y)
        if fc > best:
            best = fc
            best_t = c
        if fd > best:
            best = fd
            best_t = d
    return best, best_t
