"""B-spline basis functions and their derivatives (App. A, Eqs. A.2-A.6, B.4-B.5).

Two exact forms of the same basis:

* :func:`basis_matrix_form` — the paper's matrix recursion N = R_1 R_2 ... R_d (Eq. A.5) with the
  derivative matrices DR (Eqs. B.4-B.5). Scalar, slow, obviously right: the reference.
* :func:`span_polynomials` — per-span power-basis tables: on each non-empty knot span the d+1
  nonzero basis functions are polynomials in the local parameter u = tau - tau_span. The fast
  kernels evaluate curves from these tables (Horner), which is exactly the matrix form expanded.
"""

from __future__ import annotations

from functools import lru_cache
from math import factorial

import numpy as np
from numpy.polynomial import polynomial as npoly

from aerospline.spline import _kernels


def span_of(tau: float, knots: np.ndarray, degree: int) -> int:
    """Knot index i with knots[i] <= tau < knots[i+1] (last non-empty span at tau_max)."""
    t = knots
    n_ctrl = t.size - degree - 1
    if tau >= t[n_ctrl]:
        return n_ctrl - 1
    i = int(np.searchsorted(t, tau, side="right") - 1)
    return max(degree, min(i, n_ctrl - 1))


def basis_matrix_form(tau: float, knots, degree: int,
                      nu: int = 0) -> tuple[int, np.ndarray]:
    """Nonzero basis functions (or nu-th derivatives) at tau, matrix form (Eqs. A.3-A.6, B.4-B.5).

    Returns ``(i, values)`` where values[j] is the nu-th derivative of N_{i-d+j, d} at tau.
    Implements D^nu N_d = d!/(d-nu)! R_1 ... R_{d-nu} DR_{d-nu+1} ... DR_d.
    """
    t = np.asarray(knots, dtype=float)
    i = span_of(tau, t, degree)
    row = np.ones((1, 1))
    for k in range(1, degree + 1):
        m = np.zeros((k, k + 1))
        derivative = k > degree - nu
        for n in range(1, k + 1):  # Eq. A.6 (1-based row index n)
            hi, lo = t[i + n], t[i + n - k]
            den = hi - lo
            if den == 0.0:
                continue
            if derivative:  # Eq. B.5
                m[n - 1, n - 1], m[n - 1, n] = -1.0 / den, 1.0 / den
            else:
                m[n - 1, n - 1], m[n - 1, n] = (hi - tau) / den, (tau - lo) / den
        row = row @ m
    scale = factorial(degree) / factorial(degree - nu) if nu <= degree else 0.0
    return i, scale * row[0]


def breakpoints(knots: np.ndarray, degree: int) -> np.ndarray:
    """Distinct knot values bounding the non-empty spans, shape (n_spans + 1,)."""
    t = np.asarray(knots, dtype=float)
    n_ctrl = t.size - degree - 1
    return np.unique(t[degree:n_ctrl + 1])


def span_polynomials(knots, degree: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Power-basis tables of the basis on each non-empty span.

    Returns
    -------
    coeffs : (n_spans, d+1, d+1)
        coeffs[s, j, k] is the u^k coefficient of the j-th nonzero basis function on span s,
        u = tau - breaks[s].
    first : (n_spans,) int
        Index of the control point multiplied by basis function j = 0 on span s.
    breaks : (n_spans + 1,)
        Span boundaries.
    """
    # the knots' bytes as the cache key: hashing them is ~10x cheaper than a tuple of floats,
    # and every trial piece of a fit asks for the same table
    return _span_polynomials(np.ascontiguousarray(knots, dtype=float).tobytes(), int(degree))


@lru_cache(maxsize=128)
def _span_polynomials(knots: bytes, degree: int):
    t = np.frombuffer(knots, dtype=float)
    n_ctrl = t.size - degree - 1
    spans = [i for i in range(degree, n_ctrl) if t[i + 1] > t[i]]
    coeffs = np.zeros((len(spans), degree + 1, degree + 1))
    for s, i in enumerate(spans):
        a = t[i]
        # Cox-de Boor (Eq. A.2) on polynomials in u = tau - a; polys[j] is N_{i-k+j, k}.
        polys = [np.array([1.0])]
        for k in range(1, degree + 1):
            new = []
            for j in range(k + 1):
                r = i - k + j  # basis index N_{r,k}
                acc = np.zeros(1)
                if j >= 1:  # left term uses N_{r,k-1} = polys[j-1]
                    den = t[r + k] - t[r]
                    if den > 0:
                        acc = npoly.polyadd(acc, npoly.polymul([(a - t[r]) / den, 1.0 / den],
                                                               polys[j - 1]))
                if j <= k - 1:  # right term uses N_{r+1,k-1} = polys[j]
                    den = t[r + k + 1] - t[r + 1]
                    if den > 0:
                        acc = npoly.polyadd(acc, npoly.polymul([(t[r + k + 1] - a) / den,
                                                                -1.0 / den], polys[j]))
                new.append(acc)
            polys = new
        for j, p in enumerate(polys):
            coeffs[s, j, : p.size] = p
    first = np.array([i - degree for i in spans], dtype=np.int64)
    breaks = np.array([t[i] for i in spans] + [t[spans[-1] + 1]])
    for arr in (coeffs, first, breaks):
        arr.setflags(write=False)
    return coeffs, first, breaks


def curve_coefficients(control_ne: np.ndarray, knots, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-span power coefficients of a curve: (n_spans, d+1, 2), and its breaks."""
    coeffs, first, breaks = span_polynomials(knots, degree)
    idx = first[:, None] + np.arange(degree + 1)[None, :]  # (n_spans, d+1)
    ctrl = np.asarray(control_ne, dtype=float)[idx]  # (n_spans, d+1 basis, 2)
    return np.einsum("sjk,sjc->skc", coeffs, ctrl), breaks


def design_matrix(tau, knots, degree: int, nu: int = 0) -> np.ndarray:
    """Dense basis matrix B[l, m] = d^nu N_{m,d}/dtau^nu (tau_l), shape (n, n_control)."""
    coeffs, first, breaks = span_polynomials(knots, degree)
    n_ctrl = len(knots) - degree - 1
    tau = np.ascontiguousarray(tau, dtype=float).ravel()
    out = np.zeros((tau.size, n_ctrl))
    _kernels.design_matrix(np.ascontiguousarray(coeffs), first, breaks, tau, nu, out)
    return out


def evaluate(coeffs_pp: np.ndarray, breaks: np.ndarray, tau, nu_max: int = 0) -> np.ndarray:
    """Curve position and derivatives 1..nu_max at ``tau`` from per-span coefficients.

    Returns shape (n, nu_max + 1, 2): [:, 0] position (m), [:, k] k-th derivative (m per unit
    parameter^k).
    """
    tau = np.ascontiguousarray(tau, dtype=float).ravel()
    out = np.empty((tau.size, nu_max + 1, 2))
    _kernels.eval_pp(coeffs_pp, breaks, tau, nu_max, out)
    return out
