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
    return _span_guess(breaks, tau, b0, n / (bn - b0), n, False)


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


@njit(cache=True, inline="always", error_model="numpy")
def _span_finder(breaks):
    """(b0, scale, n, uniform): what :func:`_span_guess` needs, hoisted out of a loop over
    parameters."""
    n = breaks.size - 1
    b0 = breaks[0]
    return b0, n / (breaks[n] - b0), n, _is_uniform(breaks)


@njit(cache=True, inline="always")
def horner_xy(coeffs, s, u):
    """Position (x, y) on span ``s`` at local parameter ``u`` (Horner)."""
    deg = coeffs.shape[1] - 1
    x = coeffs[s, deg, 0]
    y = coeffs[s, deg, 1]
    for p in range(deg - 1, -1, -1):
        x = x * u + coeffs[s, p, 0]
        y = y * u + coeffs[s, p, 1]
    return x, y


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
    b0, scale, n, uniform = _span_finder(breaks)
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
    b0, scale, n, uniform = _span_finder(breaks)
    for iq in range(tau.size):
        s = _span_guess(breaks, tau[iq], b0, scale, n, uniform)
        u = tau[iq] - breaks[s]
        if deg == 4:  # the paper's quartic, unrolled
            out[iq, 0] = (((coeffs[s, 4, 0] * u + coeffs[s, 3, 0]) * u + coeffs[s, 2, 0]) * u
                          + coeffs[s, 1, 0]) * u + coeffs[s, 0, 0]
            out[iq, 1] = (((coeffs[s, 4, 1] * u + coeffs[s, 3, 1]) * u + coeffs[s, 2, 1]) * u
                          + coeffs[s, 1, 1]) * u + coeffs[s, 0, 1]
            continue
        x, y = horner_xy(coeffs, s, u)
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


@njit(cache=True)
def length_table_paper(coeffs, breaks, work):
    """App. B as printed: 3-point Gauss per span; work (2 (n_spans + 1),) <- tau, s at knots."""
    cap = work.size // 2
    length_table(coeffs, breaks, 1, GL3_X, GL3_W, work[:cap], work[cap:])


#: Accurate knot table (``ArcLengthMode.ACCURATE``): the contract is a knot table within
#: ACCURATE_RTOL (1e-6) relative of scipy quad. Each adaptive sub-interval's 15-point Kronrod
#: value is accepted at half that (_ACCURATE_SUB_RTOL, a margin for where the estimate is
#: unlucky). |K15 - G7| is the error of the 7-point value; the 15-point one's error falls like
#: its 3/2 power (the power law of QUADPACK's estimate), so a sub-interval is accepted when
#: (|K15 - G7| / K15)^(3/2) <= _ACCURATE_SUB_RTOL. The law needs the rule to be asymptotic,
#: which it is not where the parametric speed varies strongly: where the speed at the nodes
#: has a squared coefficient of variation above ROUGH_CV2 (0.05: a speed rising linearly
#: 1 to 2.3 times), the strict |K15 - G7| <= _ACCURATE_SUB_RTOL K15 holds.
#: Measured against scipy quad (bench corpus of 1500 random-walk pieces, 60 planner-like ones,
#: zigzags and hairpins): at most 1.8e-7 on the whole length, 7.7e-7 at single knots (against
#: quad up to that knot). The earlier setting (law at 1e-6 up to a CV^2 of 0.2,
#: 5 bisections) reached 1.4e-4 on 8 of the 1500 random walks: a sharp speed dip inside a
#: span, where G7 and K15 differ by under 1e-4 but K15 is still off.
ACCURATE_RTOL = 1e-6
_ACCURATE_SUB_RTOL = 0.5 * ACCURATE_RTOL
ACCURATE_MAX_DEPTH = 7
_ACCURATE_GK_RTOL = _ACCURATE_SUB_RTOL ** (2.0 / 3.0)
ROUGH_CV2 = 0.05

#: Fine table of a piece (s(tau) and its inverse): every span starts as 2**FINE_MIN_DEPTH equal
#: sub-intervals, each bisected until |K15 - G7| <= FINE_ATOL_M (so the 7-point partial integral
#: inside any sub-interval is that accurate), at most FINE_MAX_DEPTH times.
FINE_MIN_DEPTH = 2
FINE_MAX_DEPTH = 8
FINE_ATOL_M = 1e-8
#: Header length of a fine table (see :func:`fine_table`).
FINE_HEADER = 4

# The rules padded to a multiple of four nodes with zero weights: the vectorized sums then run
# in whole AVX2 lanes with no scalar remainder (about 40 % faster per rule).
_GK16_X = np.append(GK15_X, 0.5)
_GK16_WK = np.append(GK15_WK, 0.0)
_GK16_WG = np.append(GK15_WG, 0.0)
_G8_X = np.append(G7_X, 0.5)
_G8_W = np.append(G7_W, 0.0)
_INV_POW2 = 0.5 ** np.arange(64.0)  # exact: h / 2**d as a product

# reassociation lets LLVM vectorize the 15-node sums (2.2 against 5 ns per node); no NaN or
# inf assumptions, so a degenerate curve still gives IEEE results
_FAST = {"reassoc", "contract", "nsz"}


@njit(cache=True, inline="always")
def _quartic_velocity(coeffs, s):
    """Coefficients of r' on span s of a quartic, x then y, lowest power first (hoisted out of
    the quadrature loops so they vectorize)."""
    return (coeffs[s, 1, 0], 2.0 * coeffs[s, 2, 0], 3.0 * coeffs[s, 3, 0], 4.0 * coeffs[s, 4, 0],
            coeffs[s, 1, 1], 2.0 * coeffs[s, 2, 1], 3.0 * coeffs[s, 3, 1], 4.0 * coeffs[s, 4, 1])


@njit(cache=True, inline="always")
def _gk15(coeffs, s, u0, h):
    """(K15, G7) integrals of |r'| over local [u0, u0 + h] of span s, and the squared
    coefficient of variation of |r'| under the K15 weights (a roughness measure; sums only, so
    the loop stays vectorized)."""
    kr = 0.0
    ga = 0.0
    m2 = 0.0
    if coeffs.shape[1] == 5:  # the paper's quartic: r' is a cubic, coefficients hoisted
        a1x, a2x, a3x, a4x, a1y, a2y, a3y, a4y = _quartic_velocity(coeffs, s)
        for j in range(16):
            u = u0 + h * _GK16_X[j]
            x = ((a4x * u + a3x) * u + a2x) * u + a1x
            y = ((a4y * u + a3y) * u + a2y) * u + a1y
            v = np.sqrt(x * x + y * y)
            kr += _GK16_WK[j] * v
            ga += _GK16_WG[j] * v
            m2 += _GK16_WK[j] * v * v
    else:
        for j in range(15):
            v = speed_at(coeffs, s, u0 + h * GK15_X[j])
            kr += GK15_WK[j] * v
            ga += GK15_WG[j] * v
            m2 += GK15_WK[j] * v * v
    cv2 = m2 / (kr * kr) - 1.0 if kr > 0.0 else 0.0  # the K15 weights sum to 1
    return kr * h, ga * h, cv2


@njit(cache=True, inline="always")
def _g7(coeffs, s, u0, u1):
    """7-point Gauss integral of |r'| over local [u0, u1] of span s."""
    h = u1 - u0
    acc = 0.0
    if coeffs.shape[1] == 5:
        a1x, a2x, a3x, a4x, a1y, a2y, a3y, a4y = _quartic_velocity(coeffs, s)
        for j in range(8):
            u = u0 + h * _G8_X[j]
            x = ((a4x * u + a3x) * u + a2x) * u + a1x
            y = ((a4y * u + a3y) * u + a2y) * u + a1y
            acc += _G8_W[j] * np.sqrt(x * x + y * y)
    else:
        for j in range(7):
            acc += G7_W[j] * speed_at(coeffs, s, u0 + h * G7_X[j])
    return acc * h


#: A span whose parametric speed dips below STOP_FRAC of its largest sampled value (a near-stop:
#: a sharp turn or a cusp of the curve) is cut at the dip before integrating. Across such a dip
#: |r'| behaves like |u - u_stop| and neither Gauss rule converges (G7 and K15 can agree to 1e-8
#: and both be off); on each side of the cut it is smooth.
STOP_FRAC = 0.1
#: The search runs in a span that needs more than this many bisections below the first level
#: (1 to 3 % of the spans of planner-like pieces; they mostly need none or one).
STOP_SEARCH_DEPTH = 2
#: Samples per span of the near-stop search (then Newton on d|r'|^2/du), and the most near-stops
#: cut per span (a quartic's |r'|^2 is a sextic: at most three interior minima).
_STOP_SAMPLES = 16
_MAX_STOPS = 3
MAX_PARTS_PER_SPAN = _MAX_STOPS + 1


@njit(cache=True, inline="always")
def _speed_sq_slope(coeffs, s, u):
    """|r'|^2, r'.r'' and |r''|^2 + r'.r''' on span s at local u (the near-stop Newton)."""
    deg = coeffs.shape[1] - 1
    x1 = 0.0
    y1 = 0.0
    x2 = 0.0
    y2 = 0.0
    x3 = 0.0
    y3 = 0.0
    for p in range(deg, 0, -1):
        x1 = x1 * u + p * coeffs[s, p, 0]
        y1 = y1 * u + p * coeffs[s, p, 1]
        if p >= 2:
            x2 = x2 * u + p * (p - 1) * coeffs[s, p, 0]
            y2 = y2 * u + p * (p - 1) * coeffs[s, p, 1]
        if p >= 3:
            x3 = x3 * u + p * (p - 1) * (p - 2) * coeffs[s, p, 0]
            y3 = y3 * u + p * (p - 1) * (p - 2) * coeffs[s, p, 1]
    return x1 * x1 + y1 * y1, x1 * x2 + y1 * y2, x2 * x2 + y2 * y2 + x1 * x3 + y1 * y3


@njit(cache=True)
def _refine_stop(coeffs, s, lo, hi):
    """The minimum of |r'|^2 on span s inside [lo, hi], where r'.r'' goes from - to +: Newton on
    r'.r'' (half the slope of |r'|^2), bisection where a step leaves the bracket."""
    u = 0.5 * (lo + hi)
    for _ in range(60):
        _, g, dg = _speed_sq_slope(coeffs, s, u)
        if g < 0.0:
            lo = u
        else:
            hi = u
        u_new = u - g / dg if dg > 0.0 else 0.5 * (lo + hi)
        if not (lo < u_new < hi):
            u_new = 0.5 * (lo + hi)
        done = abs(u_new - u) <= 1e-15 * (1.0 + abs(u)) or hi - lo <= 1e-15 * (1.0 + abs(u))
        u = u_new
        if done:
            break
    return u


@njit(cache=True)
def _speed_stops(coeffs, s, h_span, cuts):
    """Near-stops of span s: local minima of |r'| inside (0, h_span) below STOP_FRAC times its
    largest sampled value. Writes their local parameters in increasing order to ``cuts`` (the
    first ones if there are more than it holds) and returns their count."""
    step = h_span / _STOP_SAMPLES
    p_max = 0.0
    for j in range(_STOP_SAMPLES + 1):
        p_max = max(p_max, _speed_sq_slope(coeffs, s, j * step)[0])
    if p_max <= 0.0:
        return 0
    n = 0
    g_prev = _speed_sq_slope(coeffs, s, 0.0)[1]
    for j in range(1, _STOP_SAMPLES + 1):
        g = _speed_sq_slope(coeffs, s, j * step)[1]
        if g_prev < 0.0 <= g:  # |r'|^2 falls then rises inside this sample interval
            u = _refine_stop(coeffs, s, (j - 1) * step, j * step)
            if (0.0 < u < h_span and n < cuts.size
                    and _speed_sq_slope(coeffs, s, u)[0] <= STOP_FRAC * STOP_FRAC * p_max):
                cuts[n] = u
                n += 1
        g_prev = g
    return n


@njit(cache=True, inline="always")
def _adaptive(coeffs, breaks, rtol, rtol_rough, atol, min_depth, max_depth, sub_tau, sub_len,
              spans, store_span):
    """Cumulative arc length on adaptively bisected sub-intervals of every span (App. B).

    Each span starts as 2**min_depth equal sub-intervals; a sub-interval's length is its K15
    value, accepted when |K15 - G7| <= max(rtol * K15, atol) or at ``max_depth`` bisections;
    ``rtol_rough`` replaces ``rtol`` where the squared coefficient of variation of the speed at
    the nodes exceeds ROUGH_CV2 (a near-stop of the parametric speed, where the rule is not yet
    asymptotic). A span that needs more than STOP_SEARCH_DEPTH bisections below the first level
    is searched for near-stops (:func:`_speed_stops`); if it has any, it starts again with the
    parts between them bisected on their own.
    Writes boundaries to sub_tau/sub_len (sub_len[0] = 0) and, if ``store_span``, the span of
    each sub-interval to ``spans``; returns the count of boundaries, or -1 if sub_tau is too short.
    """
    n_spans = breaks.size - 1
    cap = sub_tau.size
    sub_tau[0] = breaks[0]
    sub_len[0] = 0.0
    k = 0
    acc = 0.0
    first = 1 << min_depth
    # the first level of every span in one branch-free pass, so that the rules overlap in the
    # pipeline instead of waiting on each accept-or-split decision (15 % faster)
    first_kg = np.empty((n_spans * first, 3))
    for s in range(n_spans):
        h = (breaks[s + 1] - breaks[s]) * _INV_POW2[min_depth]
        for i in range(first):
            kr, ga, cv2 = _gk15(coeffs, s, i * h, h)
            first_kg[s * first + i, 0] = kr
            first_kg[s * first + i, 1] = ga
            first_kg[s * first + i, 2] = rtol if cv2 <= ROUGH_CV2 else rtol_rough
    cuts = np.empty(_MAX_STOPS + 2)  # part ends of a span: 0, its near-stops, its width
    for s in range(n_spans):
        h_span = breaks[s + 1] - breaks[s]
        k_span = k
        acc_span = acc
        searched = False
        n_parts = 1
        part = 0
        lo = 0.0
        width = h_span
        # depth-first walk of the dyadic sub-intervals lo + [i, i+1] * width / 2**d, no stack
        d = min_depth
        i = 0
        while True:
            h = width * _INV_POW2[d]
            u0 = lo + i * h
            if d == min_depth and n_parts == 1:
                kr = first_kg[s * first + i, 0]
                ga = first_kg[s * first + i, 1]
                lim = first_kg[s * first + i, 2]
            else:
                kr, ga, cv2 = _gk15(coeffs, s, u0, h)
                lim = rtol if cv2 <= ROUGH_CV2 else rtol_rough
            if d < max_depth and abs(kr - ga) > max(lim * kr, atol):
                if d - min_depth == STOP_SEARCH_DEPTH and not searched:
                    searched = True
                    n_stops = _speed_stops(coeffs, s, h_span, cuts[1:_MAX_STOPS + 1])
                    if n_stops > 0:  # start the span again, part by part
                        cuts[0] = 0.0
                        cuts[n_stops + 1] = h_span
                        n_parts = n_stops + 1
                        k = k_span
                        acc = acc_span
                        part = 0
                        lo = 0.0
                        width = cuts[1]
                        d = min_depth
                        i = 0
                        continue
                d += 1
                i *= 2
                continue
            k += 1
            if k >= cap:
                return -1
            acc += kr
            sub_tau[k] = breaks[s] + (u0 + h)
            sub_len[k] = acc
            if store_span:
                spans[k - 1] = s
            while d > min_depth and i & 1:  # a right half done: its parent is done
                i >>= 1
                d -= 1
            i += 1
            if d == min_depth and i == first:
                part += 1
                if part == n_parts:
                    break
                lo = cuts[part]
                width = cuts[part + 1] - lo
                d = min_depth
                i = 0
        sub_tau[k] = breaks[s + 1]
    return k + 1


@njit(cache=True, fastmath=_FAST)
def length_table_accurate(coeffs, breaks, work):
    """ACCURATE knot table: tau then s in the halves of ``work`` (2 cap,); returns the count of
    boundaries, -1 if cap is too small.

    Adaptive Gauss-Kronrod 7/15 per span, the 15-point value kept at half ``ACCURATE_RTOL``
    (:func:`_adaptive`).
    """
    cap = work.size // 2
    return _adaptive(coeffs, breaks, _ACCURATE_GK_RTOL, _ACCURATE_SUB_RTOL, 0.0, 0,
                     ACCURATE_MAX_DEPTH, work[:cap], work[cap:], work, False)


def fine_capacity(n_spans: int, full: bool) -> int:
    """Boundaries a fine table may need: a first guess, or the most FINE_MAX_DEPTH allows (in
    every part between near-stops)."""
    per_span = MAX_PARTS_PER_SPAN * 2**FINE_MAX_DEPTH if full else 4 * 2**FINE_MIN_DEPTH
    return n_spans * per_span + 1


@njit(cache=True, inline="always")
def _fill_buckets(starts, n, total, bucket):
    """Bucket index over arc length: bucket[j] is the last of the n intervals (ascending start
    lengths ``starts``) that starts at or before j * total / n."""
    k = 0
    for j in range(n):
        target = j * (total / n)
        while k < n - 1 and starts[k + 1] <= target:
            k += 1
        bucket[j] = k


@njit(cache=True, fastmath=_FAST)
def fine_table(coeffs, breaks, buf):
    """Fill the fine arc-length table of a curve into ``buf``; returns its boundary count n + 1.

    Layout, with cap = (buf.size - FINE_HEADER) // 5 and n sub-intervals:
    header [n, total_m, cap, 0]; then five rows of cap entries: tau_k, s_k (m), |r'(tau_k)|
    (m per unit tau) at the boundaries, the span of sub-interval k, and the bucket index
    (entry j: the sub-interval holding s = j * total / n). Returns -1 if cap is too small.
    """
    cap = (buf.size - FINE_HEADER) // 5
    o = FINE_HEADER
    tau = buf[o:o + cap]
    slen = buf[o + cap:o + 2 * cap]
    speed = buf[o + 2 * cap:o + 3 * cap]
    spans = buf[o + 3 * cap:o + 4 * cap]
    bucket = buf[o + 4 * cap:o + 5 * cap]
    m = _adaptive(coeffs, breaks, 0.0, 0.0, FINE_ATOL_M, FINE_MIN_DEPTH, FINE_MAX_DEPTH, tau, slen,
                  spans, True)
    if m < 0:
        return -1
    n = m - 1
    for k in range(m):
        s = int(spans[k]) if k < n else breaks.size - 2
        speed[k] = speed_at(coeffs, s, tau[k] - breaks[s])
    total = slen[n]
    _fill_buckets(slen, n, total, bucket)
    buf[0] = n
    buf[1] = total
    buf[2] = cap
    buf[3] = 0.0
    return m


@njit(cache=True, inline="always")
def _fine_rows(buf):
    cap = int(buf[2])
    o = FINE_HEADER
    return (int(buf[0]), buf[1], buf[o:o + cap], buf[o + cap:o + 2 * cap],
            buf[o + 2 * cap:o + 3 * cap], buf[o + 3 * cap:o + 4 * cap],
            buf[o + 4 * cap:o + 5 * cap])


@njit(cache=True, inline="always")
def fine_length_at(coeffs, breaks, n, total, tau, slen, spans, t):
    """Arc length s(t), m, from the rows of a fine table: s_k plus the 7-point partial integral."""
    if t <= tau[0]:
        return 0.0
    if t >= tau[n]:
        return total
    lo = 0
    hi = n
    while hi - lo > 1:  # tau[lo] <= t < tau[hi]
        mid = (lo + hi) >> 1
        if tau[mid] <= t:
            lo = mid
        else:
            hi = mid
    s = int(spans[lo])
    return slen[lo] + _g7(coeffs, s, tau[lo] - breaks[s], t - breaks[s])


@njit(cache=True, inline="always")
def _speed_accel(coeffs, s, u):
    """|r'| and d|r'|/dtau = r'.r''/|r'| on span s at local parameter u."""
    v2, rr, _ = _speed_sq_slope(coeffs, s, u)
    v = np.sqrt(v2)
    return v, rr / v if v > 0.0 else 0.0


@njit(cache=True, inline="always")
def _hermite(lo, hi, ds, v0, v1):
    """Power coefficients (a1, a2, a3) in sigma of the cubic Hermite tau(s) on [lo, hi].

    tau = lo + a1 sigma + a2 sigma^2 + a3 sigma^3, sigma = (s - s_lo) / ds, with
    dtau/ds = 1 / |r'| (v0, v1) at both ends; linear where a speed vanishes.
    """
    w = hi - lo
    if v0 > 0.0 and v1 > 0.0:
        m0 = ds / v0
        m1 = ds / v1
        return m0, 3.0 * w - 2.0 * m0 - m1, m0 + m1 - 2.0 * w
    return w, 0.0, 0.0


@njit(cache=True, inline="always")
def _newton_once(coeffs, breaks, s, base_tau, base_s, lo, hi, target, t, tight):
    """One checked Newton step from ``t`` for s(tau) = target (Eq. B.3), then the safeguard.

    s(tau) = base_s + 7-point integral from base_tau. The guess is the answer when its residual
    is within ``tight``; the step is when its quadratic remainder 0.5 |d|r'|/dtau| dtau^2 is;
    otherwise (near a vanishing parametric speed) :func:`_param_bracketed` on [lo, hi].
    """
    b = breaks[s]
    u_base = base_tau - b
    f = base_s + _g7(coeffs, s, u_base, t - b) - target
    if abs(f) <= tight:
        return t
    v, dv = _speed_accel(coeffs, s, t - b)
    if v > 0.0:
        dt = -f / v
        tn = t + dt
        if lo <= tn <= hi and 0.5 * abs(dv) * dt * dt <= tight:
            return tn
    else:
        tn = lo
    if f > 0.0:
        hi = t
    else:
        lo = t
    start = tn if lo < tn < hi else 0.5 * (lo + hi)
    return _param_bracketed(coeffs, breaks, s, base_tau, base_s, lo, hi, target, start, tight)


@njit(cache=True, fastmath=_FAST)
def _param_bracketed(coeffs, breaks, s, base_tau, base_s, lo, hi, target, t, tol_m):
    """Newton-bisection for s(tau) = target on [lo, hi] of span s, start t.

    Every residual is base_s + the 7-point integral from the fixed ``base_tau`` (as
    :func:`fine_length_at` computes s), so the answer agrees with it to ``tol_m``.
    """
    b = breaks[s]
    u_base = base_tau - b
    f_prev = np.inf
    for _ in range(100):
        f = base_s + _g7(coeffs, s, u_base, t - b) - target
        if abs(f) <= tol_m or hi - lo <= 1e-15:
            break
        if f > 0:
            hi = t
        else:
            lo = t
        sp = speed_at(coeffs, s, t - b)
        tn = t - f / sp if sp > 0 else 0.5 * (lo + hi)
        # Newton slows near a vanishing parametric speed: bisect when it stops halving |f|
        if not (lo < tn < hi) or abs(f) > 0.5 * f_prev:
            tn = 0.5 * (lo + hi)
        f_prev = abs(f)
        t = tn
    return t


@njit(cache=True, fastmath=_FAST)
def fine_param_at_length(coeffs, breaks, n, total, tau, slen, speed, spans, bucket, target,
                         tol_m):
    """Scalar tau with s(tau) = target from the rows of a fine table (Eq. B.3).

    For single queries (a cut): the bucket index finds the sub-interval, a cubic Hermite guess
    of tau(s) on it starts :func:`_newton_once`. ``target`` is clamped to [0, total]; every
    exit has |s(tau) - target| <= tol_m / 10 with s as :func:`fine_length_at` computes it.
    """
    if not target > 0.0 or n <= 0:
        return tau[0]
    if target >= total:
        return tau[n]
    j = min(int(target * (n / total)), n - 1)
    k = int(bucket[j])
    while k < n - 1 and slen[k + 1] <= target:
        k += 1
    lo = tau[k]
    hi = tau[k + 1]
    ds = slen[k + 1] - slen[k]
    if not ds > 0.0:
        return lo
    sig = (target - slen[k]) / ds
    a1, a2, a3 = _hermite(lo, hi, ds, speed[k], speed[k + 1])
    t = min(max(lo + ((a3 * sig + a2) * sig + a1) * sig, lo), hi)
    return _newton_once(coeffs, breaks, int(spans[k]), lo, slen[k], lo, hi, target, t,
                        0.1 * tol_m)


@njit(cache=True, fastmath=_FAST)
def fine_params_at_lengths(coeffs, breaks, buf, lengths, tol_m, out):
    """out[i] = tau(lengths[i]) from a fine table (:func:`fine_param_at_length`)."""
    n, total, tau, slen, speed, spans, bucket = _fine_rows(buf)
    for i in range(lengths.size):
        out[i] = fine_param_at_length(coeffs, breaks, n, total, tau, slen, speed, spans, bucket,
                                      lengths[i], tol_m)


@njit(cache=True, fastmath=_FAST)
def fine_lengths_at(coeffs, breaks, buf, tau, out):
    """out[i] = s(tau[i]), m (:func:`fine_length_at`)."""
    n, total, tab_tau, slen, speed, spans, bucket = _fine_rows(buf)
    for i in range(tau.size):
        out[i] = fine_length_at(coeffs, breaks, n, total, tab_tau, slen, spans, tau[i])


# -- the inverse table: Hermite nodes inside the fine table's sub-intervals -----------------------
#: Node intervals per fine sub-interval (1/16 of a knot span at least): on planner-like pieces
#: one Newton step from the Hermite guess then meets the tolerance for about 99 % of queries.
INVERSE_NODES = 4
#: Rows of an inverse table (see :func:`inverse_table`).
INVERSE_ROWS = 11


@njit(cache=True, inline="always")
def _inverse_rows(buf, cap):
    """The INVERSE_ROWS row views of a packed inverse table (layout: :func:`inverse_table`)."""
    o = FINE_HEADER
    return (buf[o:o + cap], buf[o + cap:o + 2 * cap], buf[o + 2 * cap:o + 3 * cap],
            buf[o + 3 * cap:o + 4 * cap], buf[o + 4 * cap:o + 5 * cap],
            buf[o + 5 * cap:o + 6 * cap], buf[o + 6 * cap:o + 7 * cap],
            buf[o + 7 * cap:o + 8 * cap], buf[o + 8 * cap:o + 9 * cap],
            buf[o + 9 * cap:o + 10 * cap], buf[o + 10 * cap:o + 11 * cap])


@njit(cache=True, fastmath=_FAST)
def inverse_table(coeffs, breaks, fine, buf):
    """Fill the inverse table of a curve from its fine table ``fine``; returns the node count.

    Each fine sub-interval [tau_k, tau_k+1] is cut into INVERSE_NODES equal node intervals;
    s at the nodes is s_k plus the 7-point integral from tau_k (the residual of the queries
    uses the same sum). Layout, cap = (buf.size - FINE_HEADER) // INVERSE_ROWS, m nodes:
    header [m, total_m, m / total_m, cap]; rows of cap entries: s at the node's start, 1 / ds,
    Hermite coefficients a0 (= lo), a1, a2, a3 of tau(sigma), hi, the fine sub-interval's
    tau_k and s_k, its span, and the bucket index (entry j: the node holding j * total / m).
    """
    n, total, tau, slen, speed, spans, bucket = _fine_rows(fine)
    cap = (buf.size - FINE_HEADER) // INVERSE_ROWS
    r_s0, r_ids, r_a0, r_a1, r_a2, r_a3, r_hi, r_bt, r_bs, r_sp, r_bk = _inverse_rows(buf, cap)
    m = 0
    for k in range(n):
        s = int(spans[k])
        b = breaks[s]
        lo_k = tau[k]
        w = (tau[k + 1] - lo_k) / INVERSE_NODES
        t0 = lo_k
        s_0 = slen[k]
        v_0 = speed[k]
        for i in range(INVERSE_NODES):
            if i == INVERSE_NODES - 1:
                t1 = tau[k + 1]
                s_1 = slen[k + 1]
                v_1 = speed[k + 1]
            else:
                t1 = lo_k + (i + 1) * w
                s_1 = slen[k] + _g7(coeffs, s, lo_k - b, t1 - b)
                v_1 = speed_at(coeffs, s, t1 - b)
            ds = s_1 - s_0
            a1, a2, a3 = _hermite(t0, t1, ds, v_0, v_1)
            r_s0[m] = s_0
            r_ids[m] = 1.0 / ds if ds > 0.0 else 0.0
            r_a0[m] = t0
            r_a1[m] = a1
            r_a2[m] = a2
            r_a3[m] = a3
            r_hi[m] = t1
            r_bt[m] = lo_k
            r_bs[m] = slen[k]
            r_sp[m] = s
            m += 1
            t0, s_0, v_0 = t1, s_1, v_1
    _fill_buckets(r_s0, m, total, r_bk)
    buf[0] = m
    buf[1] = total
    buf[2] = m / total if total > 0.0 else 0.0
    buf[3] = cap
    return m


@njit(cache=True, fastmath=_FAST)
def inverse_params_at_lengths(coeffs, breaks, buf, lengths, tol_m, out):
    """out[i] = tau(lengths[i]) from an inverse table (Eq. B.3), lengths clamped to [0, total].

    Per query: the bucket index and a short walk find the node, the cubic Hermite guess of
    tau(s) on it starts one checked Newton step (:func:`_newton_once`). Every exit has
    |s(tau) - s| <= tol_m / 10, s(tau) as :func:`fine_length_at` computes it.
    """
    m = int(buf[0])
    total = buf[1]
    scale = buf[2]
    cap = int(buf[3])
    r_s0, r_ids, r_a0, r_a1, r_a2, r_a3, r_hi, r_bt, r_bs, r_sp, r_bk = _inverse_rows(buf, cap)
    tight = 0.1 * tol_m
    for i in range(lengths.size):
        target = lengths[i]
        if not target > 0.0 or m <= 0:
            out[i] = r_a0[0]
            continue
        if target >= total:
            out[i] = r_hi[m - 1]
            continue
        k = int(r_bk[min(int(target * scale), m - 1)])
        while k < m - 1 and r_s0[k + 1] <= target:
            k += 1
        lo = r_a0[k]
        hi = r_hi[k]
        sig = (target - r_s0[k]) * r_ids[k]
        t = min(max(lo + ((r_a3[k] * sig + r_a2[k]) * sig + r_a1[k]) * sig, lo), hi)
        out[i] = _newton_once(coeffs, breaks, int(r_sp[k]), r_bt[k], r_bs[k], lo, hi, target,
                              t, tight)
