"""Compiled kernels of the spline core (numba, cached to disk).

Pure functions on the per-span power-basis tables of :mod:`aerospline.spline.basis`:
coeffs (n_spans, d+1, 2) are the u^k coefficients of a curve on span s, u = tau - breaks[s].
Preconditions are stated, not checked: callers hold validated data.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Gauss-Legendre nodes on [0, 1] and weights (sum 1), 3 points (App. B, Eq. B.1).
GL3_X = np.array([0.5 - 0.5 * np.sqrt(3 / 5), 0.5, 0.5 + 0.5 * np.sqrt(3 / 5)])
GL3_W = np.array([5 / 18, 8 / 18, 5 / 18])

# Gauss-Kronrod 7-15 on [0, 1]: K15 weights, and the G7 weights on the same nodes (0 on the
# Kronrod-only nodes). The G7 value is kept; |K15 - G7| bounds its error.
_xk = np.array([0.991455371120812639, 0.949107912342758525, 0.864864423359769073,
                0.741531185599394440, 0.586087235467691130, 0.405845151377397167,
                0.207784955007898468, 0.0])
_wk = np.array([0.022935322010529225, 0.063092092629978553, 0.104790010322250184,
                0.140653259715525919, 0.169004726639267903, 0.190350578064785410,
                0.204432940075298892, 0.209482141084727828])
_wg = np.array([0.0, 0.129484966168869693, 0.0, 0.279705391489276668, 0.0,
                0.381830050505118945, 0.0, 0.417959183673469388])
GK15_X = 0.5 * (np.concatenate([-_xk[:-1], [0.0], _xk[:-1][::-1]]) + 1.0)
GK15_WK = 0.5 * np.concatenate([_wk[:-1], [_wk[-1]], _wk[:-1][::-1]])
GK15_WG = 0.5 * np.concatenate([_wg[:-1], [_wg[-1]], _wg[:-1][::-1]])
G7_X = GK15_X[1::2].copy()
G7_W = GK15_WG[1::2].copy()


@njit(cache=True, inline="always")
def find_span(breaks, tau):
    """Span s with breaks[s] <= tau < breaks[s+1], clamped to the first and last span.

    Guesses the span as if the breaks were uniform (exact for the clamped uniform knots of
    App. A, so no data-dependent branch is taken) and walks from there for other knots.
    """
    n = breaks.size - 1
    b0 = breaks[0]
    bn = breaks[n]
    if tau <= b0:
        return 0
    if tau >= bn:
        return n - 1
    s = int((tau - b0) * (n / (bn - b0)))
    if s > n - 1:
        s = n - 1
    while s > 0 and tau < breaks[s]:
        s -= 1
    while s < n - 1 and tau >= breaks[s + 1]:
        s += 1
    return s


@njit(cache=True, inline="always")
def _is_uniform(breaks):
    """Whether the breaks are equally spaced (to rounding), so the span is one division."""
    n = breaks.size - 1
    h = (breaks[n] - breaks[0]) / n
    for i in range(1, n):
        if abs(breaks[i] - (breaks[0] + i * h)) > 1e-12 * max(1.0, abs(breaks[n])):
            return False
    return True


@njit(cache=True, inline="always")
def _span_guess(breaks, tau, b0, scale, n, uniform):
    """find_span with the uniform-break guess precomputed by the caller (hot loops)."""
    s = int((tau - b0) * scale)
    s = min(max(s, 0), n - 1)
    if uniform:
        return s
    while s > 0 and tau < breaks[s]:
        s -= 1
    while s < n - 1 and tau >= breaks[s + 1]:
        s += 1
    return s


@njit(cache=True, inline="always")
def eval2_at(coeffs, breaks, tau):
    """Position, first and second derivative (x, y each) of a curve at one parameter (Horner)."""
    deg = coeffs.shape[1] - 1
    s = find_span(breaks, tau)
    u = tau - breaks[s]
    x0 = coeffs[s, deg, 0]
    y0 = coeffs[s, deg, 1]
    x1 = deg * coeffs[s, deg, 0]
    y1 = deg * coeffs[s, deg, 1]
    x2 = deg * (deg - 1) * coeffs[s, deg, 0]
    y2 = deg * (deg - 1) * coeffs[s, deg, 1]
    for p in range(deg - 1, -1, -1):
        x0 = x0 * u + coeffs[s, p, 0]
        y0 = y0 * u + coeffs[s, p, 1]
        if p >= 1:
            x1 = x1 * u + p * coeffs[s, p, 0]
            y1 = y1 * u + p * coeffs[s, p, 1]
        if p >= 2:
            x2 = x2 * u + p * (p - 1) * coeffs[s, p, 0]
            y2 = y2 * u + p * (p - 1) * coeffs[s, p, 1]
    return x0, y0, x1, y1, x2, y2


@njit(cache=True, error_model="numpy")
def eval_pp(coeffs, breaks, tau, nu_max, out):
    """out[l, k, :] = k-th derivative of the curve at tau[l], k = 0..nu_max (Horner)."""
    deg = coeffs.shape[1] - 1
    n = breaks.size - 1
    b0 = breaks[0]
    scale = n / (breaks[n] - b0)
    uniform = _is_uniform(breaks)
    for iq in range(tau.size):
        s = _span_guess(breaks, tau[iq], b0, scale, n, uniform)
        u = tau[iq] - breaks[s]
        if deg == 4 and nu_max == 4:  # the paper's quartic, unrolled
            for c in range(2):
                a0 = coeffs[s, 0, c]
                a1 = coeffs[s, 1, c]
                a2 = coeffs[s, 2, c]
                a3 = coeffs[s, 3, c]
                a4 = coeffs[s, 4, c]
                out[iq, 0, c] = (((a4 * u + a3) * u + a2) * u + a1) * u + a0
                out[iq, 1, c] = ((4.0 * a4 * u + 3.0 * a3) * u + 2.0 * a2) * u + a1
                out[iq, 2, c] = (12.0 * a4 * u + 6.0 * a3) * u + 2.0 * a2
                out[iq, 3, c] = 24.0 * a4 * u + 6.0 * a3
                out[iq, 4, c] = 24.0 * a4
            continue
        for k in range(nu_max + 1):
            x = 0.0
            y = 0.0
            for p in range(deg, k - 1, -1):
                f = 1.0
                for q in range(p - k + 1, p + 1):
                    f *= q
                x = x * u + f * coeffs[s, p, 0]
                y = y * u + f * coeffs[s, p, 1]
            out[iq, k, 0] = x
            out[iq, k, 1] = y


@njit(cache=True, error_model="numpy")
def eval_pos(coeffs, breaks, tau, out):
    """out[l, :] = position at tau[l] (Horner)."""
    deg = coeffs.shape[1] - 1
    n = breaks.size - 1
    b0 = breaks[0]
    scale = n / (breaks[n] - b0)
    uniform = _is_uniform(breaks)
    for iq in range(tau.size):
        s = _span_guess(breaks, tau[iq], b0, scale, n, uniform)
        u = tau[iq] - breaks[s]
        if deg == 4:  # the paper's quartic, unrolled
            out[iq, 0] = (((coeffs[s, 4, 0] * u + coeffs[s, 3, 0]) * u + coeffs[s, 2, 0]) * u
                          + coeffs[s, 1, 0]) * u + coeffs[s, 0, 0]
            out[iq, 1] = (((coeffs[s, 4, 1] * u + coeffs[s, 3, 1]) * u + coeffs[s, 2, 1]) * u
                          + coeffs[s, 1, 1]) * u + coeffs[s, 0, 1]
            continue
        x = coeffs[s, deg, 0]
        y = coeffs[s, deg, 1]
        for p in range(deg - 1, -1, -1):
            x = x * u + coeffs[s, p, 0]
            y = y * u + coeffs[s, p, 1]
        out[iq, 0] = x
        out[iq, 1] = y


@njit(cache=True)
def design_matrix(basis_coeffs, first, breaks, tau, nu, out):
    """out[iq, first[s] + j] = d^nu N_j/dtau^nu on span s at tau[iq] (out zeroed by caller)."""
    deg = basis_coeffs.shape[1] - 1
    for iq in range(tau.size):
        s = find_span(breaks, tau[iq])
        u = tau[iq] - breaks[s]
        for j in range(deg + 1):
            v = 0.0
            for p in range(deg, nu - 1, -1):
                f = 1.0
                for q in range(p - nu + 1, p + 1):
                    f *= q
                v = v * u + f * basis_coeffs[s, j, p]
            out[iq, first[s] + j] = v


@njit(cache=True, inline="always")
def speed_at(coeffs, s, u):
    """|r'(tau)| on span s at local parameter u (parametric speed, Eq. B.3)."""
    deg = coeffs.shape[1] - 1
    if deg == 4:  # unrolled for the paper's quartic
        x = ((4.0 * coeffs[s, 4, 0] * u + 3.0 * coeffs[s, 3, 0]) * u
             + 2.0 * coeffs[s, 2, 0]) * u + coeffs[s, 1, 0]
        y = ((4.0 * coeffs[s, 4, 1] * u + 3.0 * coeffs[s, 3, 1]) * u
             + 2.0 * coeffs[s, 2, 1]) * u + coeffs[s, 1, 1]
        return np.sqrt(x * x + y * y)
    x = deg * coeffs[s, deg, 0]
    y = deg * coeffs[s, deg, 1]
    for p in range(deg - 1, 0, -1):
        x = x * u + p * coeffs[s, p, 0]
        y = y * u + p * coeffs[s, p, 1]
    return np.sqrt(x * x + y * y)


@njit(cache=True, inline="always")
def gauss_integral(coeffs, s, u0, u1, gx, gw):
    """Integral of |r'| over local [u0, u1] of span s by Gauss-Legendre (Eq. B.1)."""
    h = u1 - u0
    acc = 0.0
    for j in range(gx.size):
        acc += gw[j] * speed_at(coeffs, s, u0 + h * gx[j])
    return acc * h


@njit(cache=True)
def length_table(coeffs, breaks, n_sub, gx, gw, sub_tau, sub_len):
    """Cumulative arc length at n_sub equal sub-intervals of every span (App. B).

    sub_tau and sub_len have n_spans * n_sub + 1 entries; sub_len[0] = 0.
    """
    n_spans = breaks.size - 1
    sub_tau[0] = breaks[0]
    sub_len[0] = 0.0
    k = 0
    for s in range(n_spans):
        h = (breaks[s + 1] - breaks[s]) / n_sub
        for m in range(n_sub):
            u0 = m * h
            k += 1
            sub_tau[k] = breaks[s] + u0 + h if m < n_sub - 1 else breaks[s + 1]
            sub_len[k] = sub_len[k - 1] + gauss_integral(coeffs, s, u0, u0 + h, gx, gw)


@njit(cache=True, inline="always")
def _length_at(coeffs, breaks, sub_tau, sub_len, k, tau, gx, gw):
    """Arc length at tau inside sub-interval k: table value plus the partial quadrature."""
    s = find_span(breaks, 0.5 * (sub_tau[k] + sub_tau[k + 1]))
    return sub_len[k] + gauss_integral(coeffs, s, sub_tau[k] - breaks[s], tau - breaks[s], gx, gw)


@njit(cache=True)
def lengths_at(coeffs, breaks, sub_tau, sub_len, tau, gx, gw, out):
    """Arc length s(tau) for many tau (table + partial Gauss quadrature)."""
    n = sub_tau.size - 1
    for iq in range(tau.size):
        t = min(max(tau[iq], sub_tau[0]), sub_tau[n])
        k = find_span(sub_tau, t)
        out[iq] = _length_at(coeffs, breaks, sub_tau, sub_len, k, t, gx, gw)


@njit(cache=True, inline="always")
def param_at_length(coeffs, breaks, sub_tau, sub_len, gx, gw, tol_m, target, guess):
    """Scalar tau with s(tau) = target (Eq. B.3): Newton bounded in its sub-interval.

    The start is ``guess`` when it lies in the bracket (warm start for monotone sequences of
    lengths; pass a negative value otherwise), else a cubic Hermite guess of tau(s) on the
    sub-interval (dtau/ds = 1 / |r'| at its ends). Each residual is integrated from the
    sub-interval start, so the result agrees with :func:`lengths_at` to ``tol_m``; bisection
    is the safeguard. ``target`` is clamped to [0, total].
    """
    n = sub_tau.size - 1
    target = min(max(target, 0.0), sub_len[n])
    k = find_span(sub_len, target)
    lo = sub_tau[k]
    hi = sub_tau[k + 1]
    s = find_span(breaks, 0.5 * (lo + hi))
    u_base = lo - breaks[s]
    ds = sub_len[k + 1] - sub_len[k]
    sig = (target - sub_len[k]) / ds if ds > 0 else 0.0
    if lo < guess < hi:
        t = guess
    else:
        v0 = speed_at(coeffs, s, u_base)
        v1 = speed_at(coeffs, s, hi - breaks[s])
        t = lo + (hi - lo) * sig
        if v0 > 0 and v1 > 0:
            s2 = sig * sig
            s3 = s2 * sig
            th = ((2 * s3 - 3 * s2 + 1) * lo + (s3 - 2 * s2 + sig) * ds / v0
                  + (-2 * s3 + 3 * s2) * hi + (s3 - s2) * ds / v1)
            if lo <= th <= hi:
                t = th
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
        # Newton slows near a vanishing parametric speed: bisect when it stops halving |f|
        if not (lo < tn < hi) or abs(f) > 0.5 * f_prev:
            tn = 0.5 * (lo + hi)
        f_prev = abs(f)
        t = tn
    return t


@njit(cache=True)
def params_at_lengths(coeffs, breaks, sub_tau, sub_len, lengths, gx, gw, tol_m, out):
    """Parameter tau with s(tau) = length for many lengths (:func:`param_at_length`)."""
    for iq in range(lengths.size):
        out[iq] = param_at_length(coeffs, breaks, sub_tau, sub_len, gx, gw, tol_m,
                                  lengths[iq], -1.0)


@njit(cache=True)
def length_table_paper(coeffs, breaks, work):
    """App. B as printed: 3-point Gauss per span; work (2, n_spans + 1) <- (tau, s) at knots."""
    length_table(coeffs, breaks, 1, GL3_X, GL3_W, work[0], work[1])


@njit(cache=True)
def length_table_accurate(coeffs, breaks, rtol, max_depth, work):
    """:func:`length_table_adaptive` writing (tau, s) rows of ``work``; returns the count."""
    return length_table_adaptive(coeffs, breaks, rtol, max_depth, work[0], work[1])


@njit(cache=True)
def length_table_adaptive(coeffs, breaks, rtol, max_depth, sub_tau, sub_len):
    """Cumulative arc length on adaptively bisected sub-intervals of every span (App. B).

    Each sub-interval's length is the 7-point Gauss value, accepted when it agrees with the
    15-point Kronrod value within ``rtol`` (relative) or at ``max_depth`` bisections.
    sub_tau/sub_len need n_spans * 2**max_depth + 1 entries; returns the count used.
    """
    n_spans = breaks.size - 1
    sub_tau[0] = breaks[0]
    sub_len[0] = 0.0
    k = 0
    stack_u0 = np.empty(max_depth + 2)
    stack_u1 = np.empty(max_depth + 2)
    stack_d = np.empty(max_depth + 2, dtype=np.int64)
    for s in range(n_spans):
        top = 0
        stack_u0[0] = 0.0
        stack_u1[0] = breaks[s + 1] - breaks[s]
        stack_d[0] = 0
        while top >= 0:
            u0 = stack_u0[top]
            u1 = stack_u1[top]
            d = stack_d[top]
            top -= 1
            h = u1 - u0
            kr = 0.0
            ga = 0.0
            for j in range(GK15_X.size):
                v = speed_at(coeffs, s, u0 + h * GK15_X[j])
                kr += GK15_WK[j] * v
                ga += GK15_WG[j] * v
            kr *= h
            ga *= h
            if d >= max_depth or abs(kr - ga) <= rtol * max(kr, 1e-300):
                k += 1
                sub_tau[k] = breaks[s] + u1
                sub_len[k] = sub_len[k - 1] + ga
            else:  # right half below left half so that the left is taken first
                mid = 0.5 * (u0 + u1)
                top += 1
                stack_u0[top] = mid
                stack_u1[top] = u1
                stack_d[top] = d + 1
                top += 1
                stack_u0[top] = u0
                stack_u1[top] = mid
                stack_d[top] = d + 1
        sub_tau[k] = breaks[s + 1]
    return k + 1
