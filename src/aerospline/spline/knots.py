"""Clamped uniform knot vectors (App. A, Sec. 6.2.1)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from aerospline.errors import InputError

#: The paper's choices (Sec. 6.2.1): quartic (d >= 4 for a flat aileron input, Sec. 6.1), 12 points.
DEFAULT_DEGREE = 4
DEFAULT_CONTROL_POINTS = 12


def clamped_uniform_knots(degree: int = DEFAULT_DEGREE,
                          n_control: int = DEFAULT_CONTROL_POINTS) -> np.ndarray:
    """Clamped uniform knots for ``n_control`` = M+1 points of degree d (App. A).

    The first d+1 knots are 0, the last d+1 are M+1-d, integers between; M+d+2 knots in all.

    >>> clamped_uniform_knots(4, 12).tolist()
    [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 8.0, 8.0, 8.0, 8.0]
    >>> clamped_uniform_knots(4, 6).tolist()
    [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0]
    """
    return _knots(int(degree), int(n_control)).copy()


@lru_cache(maxsize=64)
def _knots(degree: int, n_control: int) -> np.ndarray:
    if not degree >= 1:
        raise InputError(f"degree: must be an integer >= 1, got {degree!r}")
    if not n_control >= degree + 1:
        raise InputError(
            f"control_points: must be >= degree + 1 = {degree + 1}, got {n_control!r}")
    tau_max = n_control - degree  # M + 1 - d
    inner = np.arange(1, tau_max, dtype=float)
    k = np.concatenate([np.zeros(degree + 1), inner, np.full(degree + 1, float(tau_max))])
    k.setflags(write=False)
    return k


def check_knots(knots, degree: int, n_control: int) -> np.ndarray:
    """Validate a knot vector for ``n_control`` points of ``degree``; returns it as floats."""
    t = np.asarray(knots, dtype=float)
    if t.ndim != 1 or t.size != n_control + degree + 1:
        raise InputError(f"knots: must have control_points + degree + 1 = "
                         f"{n_control + degree + 1} entries, got {t.size}")
    if not np.all(np.isfinite(t)):
        raise InputError(f"knots: must be finite, got {t.tolist()}")
    if np.any(np.diff(t) < 0):
        raise InputError(f"knots: must be non-decreasing, got {t.tolist()}")
    if not (np.all(t[: degree + 1] == t[0]) and np.all(t[-degree - 1:] == t[-1])):
        raise InputError(f"knots: must be clamped (first and last {degree + 1} equal), "
                         f"got {t.tolist()}")
    if t[-1] <= t[0]:
        raise InputError(f"knots: must span a non-empty range, got {t.tolist()}")
    return t
