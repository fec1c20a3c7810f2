"""Arc length along a spline piece and its inverse (App. B, Eqs. B.1-B.3).

Two quadrature modes:

* ``ArcLengthMode.PAPER`` — 3-point Gauss-Legendre per knot span, as App. B does.
* ``ArcLengthMode.ACCURATE`` (default) — adaptive Gauss-Kronrod: each span is bisected until the
  7-point Gauss value of every sub-interval agrees with the 15-point Kronrod value within
  ``ACCURATE_RTOL``; error below 1e-6 relative to ``scipy.integrate.quad``.

The inverse, the parameter at a given arc length, is Newton's method bounded inside the
sub-interval that holds the length (Eq. B.3), with bisection as a fallback.
"""

from __future__ import annotations

import enum

import numpy as np

from aerospline.spline import _kernels


class ArcLengthMode(enum.Enum):
    """Quadrature used for the arc-length table."""

    PAPER = "paper"  # 3-point Gauss per span (App. B)
    ACCURATE = "accurate"  # 5-point Gauss on 4 sub-intervals per span


# Rule used for partial integrals from a table boundary to tau (the same rule as the table's).
_RULES = {
    ArcLengthMode.PAPER: (_kernels.GL3_X, _kernels.GL3_W),
    ArcLengthMode.ACCURATE: (_kernels.G7_X, _kernels.G7_W),
}

#: Relative tolerance of each adaptive sub-interval (|K15 - G7| / G7). The estimate is
#: pessimistic: measured errors are 1e-8 to 2e-7 of scipy quad on planner-like pieces, and
#: at this value the accurate table costs 1.8-1.9x the 3-point one (the issue asks < 2x).
ACCURATE_RTOL = 1e-6
#: At most 2**ACCURATE_MAX_DEPTH sub-intervals per span.
ACCURATE_MAX_DEPTH = 5

#: Newton stops when |s(tau) - s| is below this, m (the contract is 1e-6 m; quadrature
#: rounding on a 10 km piece is about 1e-9 m, so a tighter stop would only spin).
INVERSE_TOL_M = 1e-7


class LengthTable:
    """Cumulative arc length at sub-interval boundaries of a piece.

    ``sub_tau`` (n+1,) parameters and ``sub_len`` (n+1,) arc lengths in m, the two rows of
    ``table`` (2, n+1); with PAPER mode the boundaries are the knots themselves.
    """

    __slots__ = ("table", "mode")

    def __init__(self, table: np.ndarray, mode: ArcLengthMode) -> None:
        self.table = table
        self.mode = mode

    @property
    def sub_tau(self) -> np.ndarray:
        return self.table[0]

    @property
    def sub_len(self) -> np.ndarray:
        return self.table[1]

    @property
    def total_m(self) -> float:
        return float(self.table[1, -1])

    def __repr__(self) -> str:
        return f"LengthTable({self.table.shape[1]} boundaries, {self.mode.value})"


def length_table(coeffs_pp: np.ndarray, breaks: np.ndarray,
                 mode: ArcLengthMode = ArcLengthMode.ACCURATE) -> LengthTable:
    """Arc length at every knot (and sub-knot) of a piece from its span coefficients (Eq. B.1)."""
    n_spans = breaks.size - 1
    if mode is ArcLengthMode.PAPER:
        work = np.empty((2, n_spans + 1))
        _kernels.length_table_paper(coeffs_pp, breaks, work)
        return LengthTable(work, mode)
    work = np.empty((2, n_spans * 2**ACCURATE_MAX_DEPTH + 1))
    used = _kernels.length_table_accurate(coeffs_pp, breaks, ACCURATE_RTOL, ACCURATE_MAX_DEPTH,
                                          work)
    return LengthTable(work[:, :used], mode)


def lengths_at(coeffs_pp, breaks, table: LengthTable, tau) -> np.ndarray:
    """Arc length s(tau), m, for parameters ``tau`` (clamped to the piece's range)."""
    gx, gw = _RULES[table.mode]
    tau = np.ascontiguousarray(tau, dtype=float).ravel()
    out = np.empty(tau.size)
    _kernels.lengths_at(coeffs_pp, breaks, table.sub_tau, table.sub_len, tau, gx, gw, out)
    return out


def params_at_lengths(coeffs_pp, breaks, table: LengthTable, lengths_m) -> np.ndarray:
    """Parameter tau(s) for arc lengths ``lengths_m`` (clamped to [0, total]) by Eq. B.3."""
    gx, gw = _RULES[table.mode]
    s = np.ascontiguousarray(lengths_m, dtype=float).ravel()
    out = np.empty(s.size)
    _kernels.params_at_lengths(coeffs_pp, breaks, table.sub_tau, table.sub_len, s, gx, gw,
                               INVERSE_TOL_M, out)
    return out
