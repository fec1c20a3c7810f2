"""Arc length along a spline piece and its inverse (App. B, Eqs. B.1-B.3).

Two quadrature modes:

* ``ArcLengthMode.PAPER`` — 3-point Gauss-Legendre per knot span, as App. B does.
* ``ArcLengthMode.ACCURATE`` (default) — 5-point Gauss-Legendre on 4 equal sub-intervals of each
  span: error below 1e-6 relative to ``scipy.integrate.quad`` on planner-like curves.

The inverse, the parameter at a given arc length, is Newton's method bounded inside the
sub-interval that holds the length (Eq. B.3), with bisection as a fallback.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from aerospline.spline import _kernels


class ArcLengthMode(enum.Enum):
    """Quadrature used for the arc-length table."""

    PAPER = "paper"  # 3-point Gauss per span (App. B)
    ACCURATE = "accurate"  # 5-point Gauss on 4 sub-intervals per span


_RULES = {
    ArcLengthMode.PAPER: (1, _kernels.GL3_X, _kernels.GL3_W),
    ArcLengthMode.ACCURATE: (4, _kernels.GL5_X, _kernels.GL5_W),
}

#: Newton stops when |s(tau) - s| is below this, m.
INVERSE_TOL_M = 1e-9


@dataclass(frozen=True)
class LengthTable:
    """Cumulative arc length at sub-interval boundaries of a piece.

    ``sub_tau`` (n+1,) parameters and ``sub_len`` (n+1,) arc lengths in m; with PAPER mode the
    boundaries are the knots themselves.
    """

    sub_tau: np.ndarray
    sub_len: np.ndarray
    mode: ArcLengthMode

    @property
    def total_m(self) -> float:
        return float(self.sub_len[-1])


def length_table(coeffs_pp: np.ndarray, breaks: np.ndarray,
                 mode: ArcLengthMode = ArcLengthMode.ACCURATE) -> LengthTable:
    """Arc length at every knot (and sub-knot) of a piece from its span coefficients (Eq. B.1)."""
    n_sub, gx, gw = _RULES[mode]
    n = (breaks.size - 1) * n_sub + 1
    sub_tau = np.empty(n)
    sub_len = np.empty(n)
    _kernels.length_table(coeffs_pp, breaks, n_sub, gx, gw, sub_tau, sub_len)
    return LengthTable(sub_tau, sub_len, mode)


def lengths_at(coeffs_pp, breaks, table: LengthTable, tau) -> np.ndarray:
    """Arc length s(tau), m, for parameters ``tau`` (clamped to the piece's range)."""
    _, gx, gw = _RULES[table.mode]
    tau = np.ascontiguousarray(tau, dtype=float).ravel()
    out = np.empty(tau.size)
    _kernels.lengths_at(coeffs_pp, breaks, table.sub_tau, table.sub_len, tau, gx, gw, out)
    return out


def params_at_lengths(coeffs_pp, breaks, table: LengthTable, lengths_m) -> np.ndarray:
    """Parameter tau(s) for arc lengths ``lengths_m`` (clamped to [0, total]) by Eq. B.3."""
    _, gx, gw = _RULES[table.mode]
    s = np.ascontiguousarray(lengths_m, dtype=float).ravel()
    out = np.empty(s.size)
    _kernels.params_at_lengths(coeffs_pp, breaks, table.sub_tau, table.sub_len, s, gx, gw,
                               INVERSE_TOL_M, out)
    return out
