"""Compiled kernels of the least-squares fit (App. C) and of the fidelity measure.

The fit kernel builds the normal equations N^T N P = N^T Q (Eq. C.5) straight from the per-span
power-basis tables of :mod:`aerospline.spline.basis` — one pass over the data, d+1 nonzero basis
values per point — without forming the dense matrix N (Eq. C.2), and solves the small banded SPD
system by a banded Cholesky factorisation. Preconditions are stated, not checked.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from aerospline.spline._kernels import eval2_at

#: Status codes of :func:`fit_lsq` (info[0] holds the span or control index).
OK = 0
TOO_FEW_POINTS = 1  # fewer than two distinct points
SPARSE_SPAN = 2  # info[0]: a knot span with fewer than min_per_span interior points
SINGULAR = 3  # info[0]: index of the control point whose pivot vanished
NOT_FINITE = 4  # info[0]: the first row holding NaN or inf


@njit(cache=True)
def fit_lsq(points, basis_coeffs, first, breaks, n_head, min_per_span, ctrl, tau, info,
            n_tail=1):
    """Least-squares control points with pinned ends (Eqs. 15-16, C.1-C.5).

    Parameters
    ----------
    points : (L+1, 2) float64, L >= 0
        Path points q_l (north, east), m. Consecutive duplicates are skipped here, and a NaN or
        inf is reported (NOT_FINITE), so callers need not check either.
    basis_coeffs, first, breaks
        Span tables of the knot vector (``basis.span_polynomials``).
    n_head : int >= 1
        Control points fixed at the start. ctrl[0] is set to q_0 here; rows 1..n_head-1 must be
        filled by the caller (C2 junction constraints).
    n_tail : int >= 1
        Control points fixed at the end: ctrl[M] is set to q_L here; rows M-n_tail+1..M-1 must
        be filled by the caller (end tangent and curvature constraints).
    min_per_span : int
        Interior data points each knot span must hold (the paper's precondition is 1).
    ctrl : (M+1, 2) float64
        Output control points, m (rows < n_head read as fixed values).
    tau : (L+1,) float64
        Work array; on return tau[:n_kept] are the chord parameters of the kept points.
    info : (3,) int64
        info[0] the offending span/control index, info[1] the number of kept points, info[2]
        the offending span's count of interior points.

    Returns
    -------
    int : OK, TOO_FEW_POINTS, SPARSE_SPAN, SINGULAR or NOT_FINITE.
    """
    n = points.shape[0]
    deg = basis_coeffs.shape[1] - 1
    n_ctrl = ctrl.shape[0]
    last = n_ctrl - 1
    tail0 = n_ctrl - n_tail  # first control point fixed at the end
    n_spans = breaks.size - 1
    tau_max = breaks[n_spans]
    for row in range(n):
        if not (np.isfinite(points[row, 0]) and np.isfinite(points[row, 1])):
            info[0] = row
            return NOT_FINITE
    ox = points[0, 0]
    oy = points[0, 1]
    # chord parameters (Eq. 15), skipping consecutive duplicates; keep[k] -> input row
    keep = np.empty(n, dtype=np.int64)
    keep[0] = 0
    tau[0] = 0.0
    nk = 1
    for row in range(1, n):
        dx = points[row, 0] - points[keep[nk - 1], 0]
        dy = points[row, 1] - points[keep[nk - 1], 1]
        d = np.sqrt(dx * dx + dy * dy)
        if d > 0.0:
            keep[nk] = row
            tau[nk] = tau[nk - 1] + d
            nk += 1
    info[1] = nk
    if nk < 2:
        return TOO_FEW_POINTS
    scale = tau_max / tau[nk - 1]  # Eq. 16 (total chord length = tau_L)
    for k in range(1, nk - 1):
        tau[k] *= scale
    tau[nk - 1] = tau_max
    # fixed control points, relative to q_0 so that large coordinates do not cancel
    c = np.zeros((n_ctrl, 2))
    for m in range(1, n_head):
        c[m, 0] = ctrl[m, 0] - ox
        c[m, 1] = ctrl[m, 1] - oy
    for m in range(tail0, last):
        c[m, 0] = ctrl[m, 0] - ox
        c[m, 1] = ctrl[m, 1] - oy
    c[last, 0] = points[keep[nk - 1], 0] - ox
    c[last, 1] = points[keep[nk - 1], 1] - oy
    a = np.zeros((n_ctrl, n_ctrl))
    r = np.zeros((n_ctrl, 2))
    counts = np.zeros(n_spans, dtype=np.int64)
    b = np.empty(deg + 1)
    s = 0
    for k in range(1, nk - 1):  # interior points q_1 .. q_{L-1} (Eq. C.1)
        t = tau[k]
        while s < n_spans - 1 and t >= breaks[s + 1]:
            s += 1
        counts[s] += 1
        u = t - breaks[s]
        f0 = first[s]
        qx = points[keep[k], 0] - ox
        qy = points[keep[k], 1] - oy
        for j in range(deg + 1):
            v = basis_coeffs[s, j, deg]
            for p in range(deg - 1, -1, -1):
                v = v * u + basis_coeffs[s, j, p]
            b[j] = v
            m = f0 + j
            if m < n_head or m >= tail0:  # Eq. C.3: move the fixed terms to the right side
                qx -= v * c[m, 0]
                qy -= v * c[m, 1]
        for j in range(deg + 1):
            m = f0 + j
            if m < n_head or m >= tail0:
                continue
            r[m, 0] += b[j] * qx
            r[m, 1] += b[j] * qy
            for i in range(j + 1):  # lower triangle of N^T N
                mi = f0 + i
                if mi >= n_head and mi < tail0:
                    a[m, mi] += b[j] * b[i]
    for sp in range(n_spans):
        if counts[sp] < min_per_span:
            info[0] = sp
            info[2] = counts[sp]
            return SPARSE_SPAN
    # banded Cholesky of the free block [n_head, last) (half bandwidth deg), in place
    for j in range(n_head, tail0):
        d0 = a[j, j]
        acc = d0
        for k in range(max(n_head, j - deg), j):
            acc -= a[j, k] * a[j, k]
        if not acc > 1e-12 * d0 or d0 == 0.0:
            info[0] = j
            return SINGULAR
        ljj = np.sqrt(acc)
        a[j, j] = ljj
        for i in range(j + 1, min(j + deg + 1, tail0)):
            acc = a[i, j]
            for k in range(max(n_head, i - deg), j):
                acc -= a[i, k] * a[j, k]
            a[i, j] = acc / ljj
    for col in range(2):  # L y = R, then L^T x = y
        for j in range(n_head, tail0):
            acc = r[j, col]
            for k in range(max(n_head, j - deg), j):
                acc -= a[j, k] * r[k, col]
            r[j, col] = acc / a[j, j]
        for j in range(tail0 - 1, n_head - 1, -1):
            acc = r[j, col]
            for i in range(j + 1, min(j + deg + 1, tail0)):
                acc -= a[i, j] * r[i, col]
            r[j, col] = acc / a[j, j]
    ctrl[0, 0] = ox
    ctrl[0, 1] = oy
    for m in range(n_head, tail0):
        ctrl[m, 0] = r[m, 0] + ox
        ctrl[m, 1] = r[m, 1] + oy
    ctrl[last, 0] = points[keep[nk - 1], 0]  # exactly q_L, not (q_L - q_0) + q_0
    ctrl[last, 1] = points[keep[nk - 1], 1]
    return OK


#: Position and first two derivatives at one parameter: the core kernel.
_eval2 = eval2_at


#: Samples per window of the branch-and-bound nearest searches below.
_WINDOW = 16


@njit(cache=True, inline="always")
def _seg_d2(qx, qy, poly, k):
    ax = poly[k, 0]
    ay = poly[k, 1]
    vx = poly[k + 1, 0] - ax
    vy = poly[k + 1, 1] - ay
    wx = qx - ax
    wy = qy - ay
    vv = vx * vx + vy * vy
    h = 0.0
    if vv > 0.0:
        h = min(max((wx * vx + wy * vy) / vv, 0.0), 1.0)
    ex = wx - h * vx
    ey = wy - h * vy
    return ex * ex + ey * ey


@njit(cache=True, inline="always")  # inlined: one compiled kernel per caller
def _nearest(qx, qy, pts, n, reach, segments, rep):
    """Index and squared distance of the item nearest to (qx, qy), exactly: of the first n
    samples ``pts[k]``, or (``segments``) of the n segments ``pts[k]``-``pts[k + 1]``.

    Branch and bound over windows of _WINDOW consecutive items: every item of a window lies
    within ``reach`` of the window's first point, so a window whose first point is farther than
    best + reach cannot hold the nearest one. ``rep`` (ceil(n / _WINDOW) long) is scratch.
    """
    nw = (n + _WINDOW - 1) // _WINDOW
    wbest = 0
    for w in range(nw):
        k = w * _WINDOW
        rep[w] = np.sqrt((pts[k, 0] - qx) ** 2 + (pts[k, 1] - qy) ** 2)
        if rep[w] < rep[wbest]:
            wbest = w
    best = np.inf
    kb = 0
    for sweep in range(2):
        for w in range(nw):
            if sweep == 0 and w != wbest:
                continue
            if sweep == 1 and (w == wbest or rep[w] - reach >= np.sqrt(best)):
                continue
            for k in range(w * _WINDOW, min(n, (w + 1) * _WINDOW)):
                if segments:
                    d2 = _seg_d2(qx, qy, pts, k)
                else:
                    d2 = (pts[k, 0] - qx) ** 2 + (pts[k, 1] - qy) ** 2
                if d2 < best:
                    best = d2
                    kb = k
    return kb, best


@njit(cache=True)
def _max_step(pos):
    h = 0.0
    for k in range(pos.shape[0] - 1):
        h = max(h, np.sqrt((pos[k + 1, 0] - pos[k, 0]) ** 2 + (pos[k + 1, 1] - pos[k, 1]) ** 2))
    return h


@njit(cache=True)
def project_points(coeffs, breaks, samp_tau, samp_pos, q, out_dist):
    """Distance from each point q[row] to the curve (closest point), m.

    The closest of the dense samples (samp_tau, samp_pos) — found exactly by branch and bound —
    starts a Newton iteration on (r(tau) - q) . r'(tau) = 0, kept inside the neighbouring
    sample intervals; the result is the smaller of the refined and the sampled distance, so it
    never exceeds the sampled one.
    """
    ns = samp_tau.size
    reach = (_WINDOW - 1) * _max_step(samp_pos) * (1.0 + 1e-12)
    rep = np.empty((ns + _WINDOW - 1) // _WINDOW)
    for row in range(q.shape[0]):
        qx = q[row, 0]
        qy = q[row, 1]
        kb, best = _nearest(qx, qy, samp_pos, ns, reach, False, rep)
        lo = samp_tau[max(kb - 1, 0)]
        hi = samp_tau[min(kb + 1, ns - 1)]
        t = samp_tau[kb]
        for _ in range(20):
            x, y, dx, dy, ddx, ddy = _eval2(coeffs, breaks, t)
            ex = x - qx
            ey = y - qy
            f = ex * dx + ey * dy
            fp = dx * dx + dy * dy + ex * ddx + ey * ddy
            if fp <= 0.0:
                break
            tn = min(max(t - f / fp, lo), hi)
            if abs(tn - t) <= 1e-13 * (1.0 + abs(t)):
                t = tn
                break
            t = tn
        x, y, dx, dy, ddx, ddy = _eval2(coeffs, breaks, t)
        d2 = (x - qx) ** 2 + (y - qy) ** 2
        out_dist[row] = np.sqrt(min(d2, best))


@njit(cache=True)
def distance_to_polyline(q, poly, out_dist):
    """Distance from each point q[row] to the polyline poly (nearest segment), m, exactly.

    Branch and bound over windows of _WINDOW segments (:func:`_nearest`).
    """
    nseg = poly.shape[0] - 1
    if nseg == 0:
        for row in range(q.shape[0]):
            out_dist[row] = np.sqrt((poly[0, 0] - q[row, 0]) ** 2 + (poly[0, 1] - q[row, 1]) ** 2)
        return
    reach = _WINDOW * _max_step(poly) * (1.0 + 1e-12)
    rep = np.empty((nseg + _WINDOW - 1) // _WINDOW)
    for row in range(q.shape[0]):
        out_dist[row] = np.sqrt(_nearest(q[row, 0], q[row, 1], poly, nseg, reach, True, rep)[1])
