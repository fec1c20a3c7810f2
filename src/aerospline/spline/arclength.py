"""Arc length along a spline piece and its inverse (App. B, Eqs. B.1-B.3).

Two quadrature modes:

* ``ArcLengthMode.PAPER`` — 3-point Gauss-Legendre per knot span, as App. B does.
* ``ArcLengthMode.ACCURATE`` (default) — adaptive Gauss-Kronrod 7/15: each span is bisected
  until the estimated error of every sub-interval is below half ``ACCURATE_RTOL``, and the
  sub-interval keeps the Kronrod value (the more accurate one: |K15 - G7| is the Gauss value's
  error, and the Kronrod value's is estimated by its 3/2 power where the speed varies little);
  error below 1e-6 relative to ``scipy.integrate.quad`` (measured at most 1.8e-7 of the
  length and 7.7e-7 at single knots on 1500 random-walk pieces, planner-like pieces, zigzags
  and hairpins).

Both adaptive tables first cut a span at its near-stops (local minima of the parametric speed
below a tenth of its peak: sharp turns and cusps), where |r'| has a kink that no Gauss rule
integrates well, and bisect the parts between them.

A spline piece keeps a finer table of its own (:func:`fine_table`): every span in at least four
sub-intervals, refined until the 7-point partial integral inside any sub-interval is good to
1e-8 m, with the parametric speed at the boundaries and a bucket index over arc length. Its
length and s(tau) come from it: the table value plus that partial integral. The inverse tau(s)
(Eq. B.3) finds the (sub-)interval holding s by the bucket index, starts from a cubic Hermite
guess of tau(s) (dtau/ds = 1 / |r'| at both ends) and takes one Newton step whose residual is
that same s(tau), accepted when its quadratic remainder is below INVERSE_TOL_M / 10; a
bracketed Newton-bisection loop is the fallback (near a vanishing parametric speed). Batches of
INVERSE_TABLE_MIN_QUERIES or more first build the piece's inverse table (:func:`inverse_table`,
four Hermite nodes per fine sub-interval, once), after which one query costs about 0.1 µs.
Measured: |s(tau(s)) - s| <= 1e-8 m against scipy quad on planner-like and random pieces.
"""

from __future__ import annotations

import enum

import numpy as np

from aerospline.errors import InputError
from aerospline.spline import _kernels


class ArcLengthMode(enum.Enum):
    """Quadrature used for the arc-length table."""

    PAPER = "paper"  # 3-point Gauss per span (App. B)
    ACCURATE = "accurate"  # adaptive Gauss-Kronrod 7/15 per span


_PAPER = ArcLengthMode.PAPER
_ACCURATE = ArcLengthMode.ACCURATE

#: The accurate table's contract: relative error against scipy quad; each adaptive sub-interval's
#: kept 15-point value is accepted at half of it, its error estimated as (|K15 - G7| / K15)^(3/2)
#: or |K15 - G7| where the speed varies strongly (see :mod:`aerospline.spline._kernels`).
ACCURATE_RTOL = _kernels.ACCURATE_RTOL
#: At most 2**ACCURATE_MAX_DEPTH sub-intervals per span (in each part between near-stops).
ACCURATE_MAX_DEPTH = _kernels.ACCURATE_MAX_DEPTH

#: The inverse's contract, m: |s(tau(s)) - s| <= INVERSE_TOL_M (the issue asks 1e-6 m); every
#: Newton exit is ten times tighter, which leaves the rest for the table and rule errors.
INVERSE_TOL_M = 1e-7

_new = object.__new__
_empty = np.empty


class LengthTable:
    """Cumulative arc length at sub-interval boundaries of a piece.

    ``sub_tau`` (n+1,) parameters and ``sub_len`` (n+1,) arc lengths in m, the two rows of
    ``table`` (2, n+1); with PAPER mode the boundaries are the knots themselves. Stored as one
    flat buffer (tau in the first half, s in the second), as the kernels fill it.
    """

    __slots__ = ("_work", "_n", "mode")

    def __init__(self, table: np.ndarray, mode: ArcLengthMode) -> None:
        table = np.asarray(table, dtype=float)
        self._work = np.ascontiguousarray(table).ravel()
        self._n = table.shape[1]
        self.mode = mode

    @property
    def table(self) -> np.ndarray:
        return self._work.reshape(2, -1)[:, :self._n]

    @property
    def sub_tau(self) -> np.ndarray:
        return self._work[:self._n]

    @property
    def sub_len(self) -> np.ndarray:
        cap = self._work.size >> 1
        return self._work[cap:cap + self._n]

    @property
    def total_m(self) -> float:
        return float(self._work[(self._work.size >> 1) + self._n - 1])

    def __repr__(self) -> str:
        return f"LengthTable({self._n} boundaries, {self.mode.value})"


def _table(work: np.ndarray, n: int, mode: ArcLengthMode) -> LengthTable:
    """Trusted constructor: ``work`` (2 cap,) holds tau then s, the first ``n`` of each valid."""
    obj = _new(LengthTable)
    obj._work = work
    obj._n = n
    obj.mode = mode
    return obj


def length_table(coeffs_pp: np.ndarray, breaks: np.ndarray,
                 mode: ArcLengthMode = _ACCURATE) -> LengthTable:
    """Arc length at every knot (and sub-knot) of a piece from its span coefficients (Eq. B.1).

    ``coeffs_pp`` (n_spans, d+1, 2) and ``breaks`` (n_spans+1,) are the span tables of
    :func:`aerospline.spline.basis.curve_coefficients` (C-contiguous float64, trusted).
    """
    # this call is timed in microseconds: flat buffers, the trusted constructor inlined
    if mode is _ACCURATE:
        # room for four sub-intervals per span first (planner pieces use one or two), the
        # most ACCURATE_MAX_DEPTH allows if that is short
        work = _empty(8 * breaks.size - 6)
        used = _accurate_kernel(coeffs_pp, breaks, work)
        if used < 0:
            per_span = _kernels.MAX_PARTS_PER_SPAN * 2**ACCURATE_MAX_DEPTH
            work = _empty(2 * ((breaks.size - 1) * per_span + 1))
            used = _accurate_kernel(coeffs_pp, breaks, work)
    elif mode is _PAPER:
        work = _empty(2 * breaks.size)
        _paper_kernel(coeffs_pp, breaks, work)
        used = breaks.size
    else:
        raise InputError(f"mode: must be an ArcLengthMode, got {mode!r}")
    obj = _new(LengthTable)
    obj._work = work
    obj._n = used
    obj.mode = mode
    return obj


_accurate_kernel = _kernels.length_table_accurate
_paper_kernel = _kernels.length_table_paper


# -- the fine table of a piece ----------------------------------------------------------------
def fine_table(coeffs_pp: np.ndarray, breaks: np.ndarray) -> np.ndarray:
    """The packed fine arc-length table of a piece (layout: :func:`_kernels.fine_table`).

    Every span in at least 2**FINE_MIN_DEPTH sub-intervals, each bisected until
    |K15 - G7| <= FINE_ATOL_M; holds s at the boundaries (15-point Kronrod sums), |r'| there,
    each sub-interval's span and a bucket index over arc length.
    """
    n_spans = breaks.size - 1
    buf = _empty(_kernels.FINE_HEADER + 5 * _kernels.fine_capacity(n_spans, False))
    if _kernels.fine_table(coeffs_pp, breaks, buf) < 0:
        buf = _empty(_kernels.FINE_HEADER + 5 * _kernels.fine_capacity(n_spans, True))
        _kernels.fine_table(coeffs_pp, breaks, buf)
    return buf


def fine_total_m(buf: np.ndarray) -> float:
    """Arc length of the whole piece from its fine table, m."""
    return float(buf[1])


def fine_length_table(buf: np.ndarray) -> LengthTable:
    """The (tau, s) boundaries of a fine table as an ACCURATE-mode :class:`LengthTable`."""
    n, cap, o = int(buf[0]), int(buf[2]), _kernels.FINE_HEADER
    work = np.concatenate([buf[o:o + n + 1], buf[o + cap:o + cap + n + 1]])
    return _table(work, n + 1, _ACCURATE)


def _pointwise(kernel, coeffs_pp, breaks, table: np.ndarray, values, *args) -> np.ndarray:
    """One value per input: ``kernel(coeffs, breaks, table, values, *args, out)`` on the
    flattened float64 ``values``."""
    x = np.ascontiguousarray(values, dtype=float).ravel()
    out = _empty(x.size)
    kernel(coeffs_pp, breaks, table, x, *args, out)
    return out


def fine_lengths_at(coeffs_pp, breaks, buf: np.ndarray, tau) -> np.ndarray:
    """Arc length s(tau), m, for parameters ``tau`` (clamped to the piece's range)."""
    return _pointwise(_kernels.fine_lengths_at, coeffs_pp, breaks, buf, tau)


def fine_params_at_lengths(coeffs_pp, breaks, buf: np.ndarray, lengths_m) -> np.ndarray:
    """Parameter tau(s) from the fine table alone (a few queries; no inverse table to build).

    |s(tau(s)) - s| <= INVERSE_TOL_M / 10, s(tau) as :func:`fine_lengths_at` computes it.
    """
    return _pointwise(_kernels.fine_params_at_lengths, coeffs_pp, breaks, buf, lengths_m,
                      INVERSE_TOL_M)


#: Batches at least this large build a piece's inverse table (about 10 µs, once), smaller ones
#: invert on the fine table (about 0.3 µs a query against 0.1 µs).
INVERSE_TABLE_MIN_QUERIES = 48


def inverse_table(coeffs_pp: np.ndarray, breaks: np.ndarray, fine: np.ndarray) -> np.ndarray:
    """The packed inverse table of a piece from its fine table (layout:
    :func:`_kernels.inverse_table`): INVERSE_NODES Hermite nodes per fine sub-interval."""
    n = int(fine[0])
    buf = _empty(_kernels.FINE_HEADER + _kernels.INVERSE_ROWS * n * _kernels.INVERSE_NODES)
    _kernels.inverse_table(coeffs_pp, breaks, fine, buf)
    return buf


def inverse_params_at_lengths(coeffs_pp, breaks, inverse: np.ndarray, lengths_m) -> np.ndarray:
    """Parameter tau(s) for arc lengths ``lengths_m`` (clamped to [0, total]) by Eq. B.3.

    |s(tau(s)) - s| <= INVERSE_TOL_M / 10, s(tau) as :func:`fine_lengths_at` computes it.
    """
    return _pointwise(_kernels.inverse_params_at_lengths, coeffs_pp, breaks, inverse, lengths_m,
                      INVERSE_TOL_M)
