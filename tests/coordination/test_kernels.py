"""The compiled coordination tick agrees with the numpy reference functions."""

from __future__ import annotations

import numpy as np
import pytest

from aerospline.coordination import _kernels as ck
from aerospline.coordination.consensus import ConsensusGains, consensus_step
from aerospline.coordination.maps import coordination_maps, coordination_state, desired_speed_at


@pytest.mark.parametrize("seed", range(20))
def test_states_and_speeds_match_the_maps(seed):
    """xi and v_d from the kernels equal maps.coordination_state / desired_speed_at, also
    before the start and past a vehicle's end."""
    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(1, 5)), int(rng.integers(1, 8))
    counts = rng.integers(1, k + 1, n)
    counts[0] = k
    lengths = [rng.uniform(100.0, 900.0, c) for c in counts]
    maps = coordination_maps(lengths, rng.uniform(10.0, 40.0, k))
    ell = rng.uniform(-50.0, 1.1 * maps.total_length_m.max(), n)
    xi, vd = np.empty(n), np.empty(n)
    args = ck.as_map_args(maps)
    ck.coordination_state(*args, ell, xi)
    np.testing.assert_allclose(xi, coordination_state(maps, ell), rtol=1e-14, atol=1e-12)
    ck.desired_speed(args[1], args[2], args[3], xi, vd)
    np.testing.assert_array_equal(vd, desired_speed_at(maps, xi))


@pytest.mark.parametrize("seed", range(30))
def test_consensus_tick_matches_consensus_step(seed):
    """Speed command, chi and neighbours heard equal consensus_step's, with unheard links,
    acquisition, saturation at both limits and wind."""
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(1, 6))
    xi = rng.uniform(0.0, 300.0, n)
    est = xi[None, :] + rng.normal(0.0, 3.0, (n, n))
    est[rng.random((n, n)) < 0.4] = np.nan
    np.fill_diagonal(est, np.nan)
    chi = rng.uniform(0.7, 1.3, n)
    leader = np.arange(n) == 0
    v_d = rng.uniform(18.0, 26.0, n)
    x_f = rng.normal(0.0, 20.0, n)
    psi_e = rng.uniform(-1.5, 1.5, n)
    course = rng.uniform(-np.pi, np.pi, n)
    wind = rng.normal(0.0, 5.0, 2)
    gains = ConsensusGains(a_per_s=0.5, b_per_s2=0.0625, rate_damping=1.0)
    rate = rng.uniform(0.8, 1.2, n)
    # each vehicle its own speed band
    lo = rng.uniform(15.0, 19.0, n)
    hi = lo + rng.uniform(8.0, 12.0, n)
    g_max = np.where(rng.random(n) < 0.5, np.inf, rng.uniform(15.0, 30.0, n))
    ref = consensus_step(xi, est, chi, leader, v_d, x_f, psi_e, course, 0.2, gains,
                         min_speed_mps=lo, max_speed_mps=hi, k_l_per_s=0.1,
                         wind_ne_mps=wind, ground_speed_max_mps=g_max, rate=rate)
    v, c, h = np.empty(n), np.empty(n), np.empty(n, np.int64)
    ck.consensus_tick(xi, est, chi, leader, v_d, x_f, psi_e, course, 0.2, gains.a_per_s,
                      gains.b_per_s2, gains.acquisition_angle_rad, lo, hi, 0.1, wind[0],
                      wind[1], g_max, rate, gains.rate_damping, v, c, h)
    np.testing.assert_allclose(v, ref.speed_command_mps, rtol=1e-13)
    np.testing.assert_allclose(c, ref.chi, rtol=1e-13)
    np.testing.assert_array_equal(h, ref.neighbours)
