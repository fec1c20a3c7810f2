"""Compiled twins of the coordination tick (Sec. 5; docs/background.md §2).

The simulator runs one coordination tick every 0.2 s for the whole team; with a handful of
vehicles, numpy's per-call overhead dominates the reference functions of
:mod:`aerospline.coordination.maps` and :mod:`aerospline.coordination.consensus` (about 300 µs a
tick). These kernels do the same arithmetic in one compiled call each, on the same arrays.
The numpy functions stay the reference: tests/coordination/test_kernels.py checks that both
agree to rounding on random inputs. Preconditions are stated, not checked.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def coordination_state(cum_m, start_s, speed_filled, n_seg, ell_m, out_s):
    """xi_i = eta_i(l_i) for each vehicle (maps.coordination_state), into ``out_s`` (n,).

    cum_m (n, K+1): cumulative segment lengths; start_s (K+1,): segment start times;
    speed_filled (n, K): desired speeds, the last one repeated past a vehicle's end;
    n_seg (n,) int: segments per vehicle; ell_m (n,): arc lengths.
    """
    n, kp1 = cum_m.shape
    for i in range(n):
        k = 0
        for j in range(1, kp1 - 1):
            if cum_m[i, j] <= ell_m[i]:
                k += 1
        k = min(k, n_seg[i] - 1)
        out_s[i] = start_s[k] + (ell_m[i] - cum_m[i, k]) / speed_filled[i, k]


@njit(cache=True)
def desired_speed(start_s, speed_filled, n_seg, xi_s, out_mps):
    """v_d,i(xi_i) for each vehicle (maps.desired_speed_at), into ``out_mps`` (n,)."""
    n = xi_s.size
    kp1 = start_s.size
    for i in range(n):
        k = 0
        for j in range(1, kp1 - 1):
            if start_s[j] <= xi_s[i]:
                k += 1
        k = min(k, n_seg[i] - 1)
        out_mps[i] = speed_filled[i, k]


@njit(cache=True)
def consensus_tick(xi_s, est_s, chi, is_leader, v_d, x_f_m, psi_e_rad, course_rad, dt_s,
                   a_per_s, b_per_s2, acquisition_rad, v_min, v_max, k_l_per_s, wind_n,
                   wind_e, ground_max, rate, rate_damping, out_v, out_chi, out_heard):
    """One consensus tick (consensus.consensus_step): speed command, new chi, neighbours heard.

    est_s (n, n): receiver i's estimate of xi_j, NaN where unheard; v_min, v_max (n,): each
    vehicle's speed band; ground_max (n,): the ground-speed cap of the path ahead (inf: none).
    rate (n,): own measured xi rates, damped with ``rate_damping``. Outputs (n,) each.
    """
    n = xi_s.size
    for i in range(n):
        e = 0.0
        count = 0
        for j in range(n):
            if math.isfinite(est_s[i, j]):
                e += xi_s[i] - est_s[i, j]
                count += 1
        base = 1.0 if is_leader[i] else chi[i]
        u = base - a_per_s * e - rate_damping * (rate[i] - 1.0)
        # speed_command
        if abs(psi_e_rad[i]) > acquisition_rad:
            ground = u * v_d[i]
        else:
            ground = (u * v_d[i] - k_l_per_s * x_f_m[i]) / math.cos(psi_e_rad[i])
        ground = min(max(ground, 0.0), ground_max[i])
        an = ground * math.cos(course_rad[i]) - wind_n
        ae = ground * math.sin(course_rad[i]) - wind_e
        air = math.hypot(an, ae)
        lo, hi = v_min[i], v_max[i]
        sat = 1 if air > hi else (-1 if air < lo else 0)
        out_v[i] = min(max(air, lo), hi)
        # integrate, with anti-windup
        if is_leader[i]:
            out_chi[i] = 1.0
        else:
            d = -b_per_s2 * dt_s * e
            frozen = (sat > 0 and d > 0) or (sat < 0 and d < 0)
            new = chi[i] if frozen else chi[i] + d
            out_chi[i] = min(max(new, lo / v_d[i]), hi / v_d[i])
        out_heard[i] = count


def as_map_args(maps) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The contiguous arrays of a CoordinationMaps that the kernels read."""
    return (np.ascontiguousarray(maps.cumulative_length_m, dtype=float),
            np.ascontiguousarray(maps.segment_start_s, dtype=float),
            np.ascontiguousarray(maps._speed_filled, dtype=float),
            np.ascontiguousarray(maps.n_segments, dtype=np.int64))
