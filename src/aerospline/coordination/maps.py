"""Coordination maps eta_i and coordination states xi_i for equal-duration segments (Sec. 5).

Keller's segmentation (Sec. 2, 6.3; docs/background.md §2.1): every vehicle's path is cut into
segments k = 0..K-1 that share one nominal duration ``T_k`` across the team. The desired speed
of vehicle i is then piecewise constant, ``v_d,i,k = L_i,k / T_k``, its nominal progress
``l_d,i(t_d)`` is piecewise linear, and the coordination map is its inverse

    eta_i(l) = sum_{k' < k} T_k' + (l - l_i,k^start) / v_d,i,k        (l in segment k)

The coordination state ``xi_i = eta_i(l_i)`` is the mission time (s) at which vehicle i's virtual
target was *supposed* to be where it is now. A vehicle that finishes early (fewer segments than the
team) keeps its last desired speed past its end, so xi keeps running at ``l_dot / v_d``.

Notes
-----
Xargay et al., JGCD 36(2), 2013 (the paper's Ref. 6/10) define eta_i on the normalised abscissa
l' = l / l_f; using l in metres is the same map up to that scaling.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from aerospline.errors import InfeasibleError, InputError


@dataclass(frozen=True)
class CoordinationMaps:
    """Piecewise-linear coordination maps for ``n`` vehicles over ``K`` common segments.

    Build with :func:`coordination_maps` (checked); the fields are plain arrays.

    Attributes
    ----------
    segment_durations_s : array (K,)
        Nominal duration T_k of each segment, s (> 0), common to the team.
    segment_lengths_m : array (n, K)
        Length L_i,k of vehicle i's segment k, m; 0 for segments after the vehicle's last one.
    n_segments : array (n,) int
        Number of segments K_i each vehicle flies (K_i <= K, segments 0..K_i-1).
    """

    segment_durations_s: np.ndarray
    segment_lengths_m: np.ndarray
    n_segments: np.ndarray

    @property
    def n_vehicles(self) -> int:
        return self.segment_lengths_m.shape[0]

    @cached_property
    def segment_start_s(self) -> np.ndarray:
        """Mission time at the start of each segment plus the end, shape (K+1,), s."""
        return np.concatenate([[0.0], np.cumsum(self.segment_durations_s)])

    @cached_property
    def cumulative_length_m(self) -> np.ndarray:
        """Arc length at the start of each segment plus the end, shape (n, K+1), m."""
        z = np.zeros((self.n_vehicles, 1))
        return np.concatenate([z, np.cumsum(self.segment_lengths_m, axis=1)], axis=1)

    @cached_property
    def desired_speed_mps(self) -> np.ndarray:
        """v_d,i,k = L_i,k / T_k, shape (n, K), m/s; NaN after a vehicle's last segment."""
        v = self.segment_lengths_m / self.segment_durations_s[None, :]
        k = np.arange(self.segment_durations_s.size)[None, :]
        return np.where(k < self.n_segments[:, None], v, np.nan)

    @property
    def total_length_m(self) -> np.ndarray:
        """l_f,i, shape (n,), m."""
        return self.segment_lengths_m.sum(axis=1)

    @property
    def end_time_s(self) -> np.ndarray:
        """Nominal mission time at which each vehicle finishes, shape (n,), s."""
        return self.segment_start_s[self.n_segments]

    @cached_property
    def _speed_filled(self) -> np.ndarray:
        # Past its last segment a vehicle keeps its last desired speed (see module notes).
        v = self.desired_speed_mps
        last = v[np.arange(self.n_vehicles), self.n_segments - 1]
        return np.where(np.isnan(v), last[:, None], v)


def coordination_maps(segment_lengths_m: Sequence, segment_durations_s, *,
                      min_speed_mps: float | None = None,
                      max_speed_mps: float | None = None,
                      rtol: float = 1e-9) -> CoordinationMaps:
    """Coordination maps from per-vehicle segment lengths and common segment durations.

    Parameters
    ----------
    segment_lengths_m : sequence of n arrays (K_i,)
        Each vehicle's segment lengths, m (> 0); K_i <= K (a vehicle may drop out early).
    segment_durations_s : array (K,)
        Common nominal segment durations T_k, s (> 0).
    min_speed_mps, max_speed_mps : float, optional
        If given, every desired speed L_i,k / T_k must lie in the band (relative slack ``rtol``);
        otherwise :class:`InfeasibleError`.

    Returns
    -------
    CoordinationMaps

    >>> m = coordination_maps([[200.0, 300.0], [400.0]], [10.0, 15.0])
    >>> m.desired_speed_mps.tolist()
    [[20.0, 20.0], [40.0, nan]]
    >>> coordination_state(m, np.array([250.0, 400.0])).tolist()
    [12.5, 10.0]
    """
    t = np.asarray(segment_durations_s, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise InputError(f"segment_durations_s: must be a non-empty 1-D array, got shape {t.shape}")
    if not np.all(t > 0) or not np.all(np.isfinite(t)):
        raise InputError(f"segment_durations_s: must be finite and > 0, got {t.tolist()}")
    if len(segment_lengths_m) == 0:
        raise InputError("segment_lengths_m: must hold at least one vehicle, got none")
    n, k_all = len(segment_lengths_m), t.size
    lengths = np.zeros((n, k_all))
    counts = np.zeros(n, dtype=np.int64)
    for i, row in enumerate(segment_lengths_m):
        r = np.asarray(row, dtype=float).ravel()
        if not 1 <= r.size <= k_all:
            raise InputError(f"segment_lengths_m[{i}]: must hold 1..{k_all} segments, "
                             f"got {r.size}")
        if not (np.all(np.isfinite(r)) and np.all(r > 0)):
            raise InputError(f"segment_lengths_m[{i}]: must be finite and > 0, got {r.tolist()}")
        lengths[i, : r.size] = r
        counts[i] = r.size
    maps = CoordinationMaps(t, lengths, counts)
    v = maps.desired_speed_mps
    for bound, bad in ((min_speed_mps, v < (min_speed_mps or 0) * (1 - rtol)),
                       (max_speed_mps, v > (max_speed_mps or np.inf) * (1 + rtol))):
        if bound is not None and np.any(bad):
            i, k = np.argwhere(bad)[0]
            raise InfeasibleError(
                f"segment_lengths_m[{i}][{k}]: desired speed {v[i, k]:.3f} m/s "
                f"({lengths[i, k]:.1f} m in {t[k]:.2f} s) must lie in "
                f"[{min_speed_mps}, {max_speed_mps}] m/s")
    return maps


def segment_index(maps: CoordinationMaps, length_m) -> np.ndarray:
    """Segment k holding each vehicle's arc length, shape (n,) or (m, n) int (clamped to
    0..K_i-1): ``length_m`` is one length per vehicle, or m rows of them (a log).

    A vehicle past its end reports its last segment.
    """
    ell = np.asarray(length_m, dtype=float)
    inner = maps.cumulative_length_m[:, 1:-1]
    if ell.ndim == 1:
        k = np.sum(inner <= ell[:, None], axis=1)
    else:
        k = np.empty(ell.shape, dtype=np.int64)
        for i in range(maps.n_vehicles):  # inner[i] is non-decreasing
            k[:, i] = np.searchsorted(inner[i], ell[:, i], side="right")
    return np.minimum(k, maps.n_segments - 1)


def coordination_state(maps: CoordinationMaps, length_m) -> np.ndarray:
    """xi_i = eta_i(l_i), the coordination state of each vehicle, shape (n,), s.

    Parameters
    ----------
    length_m : array (n,) or (m, n)
        Virtual-target arc length l_i along vehicle i's path, m (or m rows of them: xi has the
        same shape). Negative lengths and lengths past the end extrapolate linearly with the
        first / last desired speed.
    """
    ell = np.asarray(length_m, dtype=float)
    k = segment_index(maps, ell)
    rows = np.arange(maps.n_vehicles)
    start_l = maps.cumulative_length_m[rows, k]
    start_t = maps.segment_start_s[k]
    return start_t + (ell - start_l) / maps._speed_filled[rows, k]


def desired_speed_at(maps: CoordinationMaps, xi_s) -> np.ndarray:
    """v_d,i(xi_i): each vehicle's desired speed at its coordination state, shape (n,), m/s.

    Mission times before 0 use the first segment; after a vehicle's end, its last segment.
    """
    xi = np.asarray(xi_s, dtype=float)
    inner = maps.segment_start_s[1:-1]
    k = np.sum(inner[None, :] <= xi[:, None], axis=1)
    k = np.minimum(k, maps.n_segments - 1)
    return maps._speed_filled[np.arange(maps.n_vehicles), k]


def nominal_length_at(maps: CoordinationMaps, time_s) -> np.ndarray:
    """l_d,i(t_d): nominal progress of every vehicle at mission time(s), shape (n,) or (n, m), m.

    The inverse of :func:`coordination_state`; clamped to [0, l_f,i].

    >>> m = coordination_maps([[200.0, 300.0]], [10.0, 15.0])
    >>> nominal_length_at(m, [5.0, 12.5, 99.0]).tolist()
    [[100.0, 250.0, 500.0]]
    """
    t = np.asarray(time_s, dtype=float)
    tt = np.clip(np.atleast_1d(t), 0.0, None)
    ts = maps.segment_start_s
    out = np.empty((maps.n_vehicles, tt.size))
    for i in range(maps.n_vehicles):
        kk = maps.n_segments[i]
        out[i] = np.interp(tt, ts[: kk + 1], maps.cumulative_length_m[i, : kk + 1])
    return out[:, 0] if t.ndim == 0 else out


def segment_progress(maps: CoordinationMaps, length_m) -> tuple[np.ndarray, np.ndarray]:
    """Segment index and normalised progress tau' in [0, 1] within it (Fig. 12), each (n,)."""
    ell = np.asarray(length_m, dtype=float)
    k = segment_index(maps, ell)
    rows = np.arange(maps.n_vehicles)
    start = maps.cumulative_length_m[rows, k]
    frac = (ell - start) / maps.segment_lengths_m[rows, k]
    return k, np.clip(frac, 0.0, 1.0)
