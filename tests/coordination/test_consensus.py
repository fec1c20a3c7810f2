"""Tests of the PI consensus law on coordination states (docs/background.md Sec. 2.2-2.4)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aerospline.coordination.consensus import (
    ConsensusGains,
    consensus_step,
    disagreement,
    integrate,
    speed_command,
)
from aerospline.coordination.network import LossyNetwork, PerfectNetwork, ScheduleTopology
from aerospline.errors import InputError

V_D, V_MIN, V_MAX = 22.0, 17.0, 28.0
DT = 0.2


def fly_ideal(xi0, duration_s, network, *, gains=None, bias_mps=None):
    """xi of ideal vehicles that fly v_c exactly (xi_dot = (v_c + bias) / v_d), every tick."""
    gains = gains or ConsensusGains()
    xi = np.array(xi0, dtype=float)
    n = xi.size
    chi = np.ones(n)
    leader = np.arange(n) == 0
    bias = np.zeros(n) if bias_mps is None else np.asarray(bias_mps, float)
    zeros = np.zeros(n)
    hist, speeds, chis = [xi.copy()], [], []
    for k in range(int(round(duration_s / DT))):
        t = k * DT
        network.broadcast(t, xi, np.zeros((n, 2)), np.ones(n, bool))
        s = consensus_step(xi, network.estimates(t), chi, leader, np.full(n, V_D), zeros, zeros,
                           zeros, DT, gains, min_speed_mps=V_MIN, max_speed_mps=V_MAX,
                           k_l_per_s=0.5)
        chi = s.chi
        xi = xi + DT * (s.speed_command_mps + bias) / V_D
        hist.append(xi.copy())
        speeds.append(s.speed_command_mps)
        chis.append(chi.copy())
    return np.arange(len(hist)) * DT, np.array(hist), np.array(speeds), np.array(chis)


def linear_time_to(e0, threshold, gains):
    """Time for |e| of e'' + 2a e' + b e = 0 (e'(0) = -2a e0) to stay below threshold (scipy)."""
    a, b = gains.a_per_s, gains.b_per_s2
    sol = solve_ivp(lambda t, z: [z[1], -2 * a * z[1] - b * z[0]], (0, 400), [e0, -2 * a * e0],
                    max_step=0.05, rtol=1e-9, atol=1e-12)
    above = np.nonzero(np.abs(sol.y[0]) >= threshold)[0]
    return sol.t[above[-1] + 1]


def settle_time(t, e, threshold):
    above = np.nonzero(np.abs(e) >= threshold)[0]
    return t[above[-1] + 1] if above.size else 0.0


def test_disagreement_skips_unheard():
    """E_i sums only the neighbours heard; nobody heard gives E = 0."""
    est = np.array([[np.nan, 2.0, 4.0], [1.0, np.nan, np.nan], [np.nan] * 3])
    e, c = disagreement(np.array([3.0, 2.0, 5.0]), est)
    np.testing.assert_allclose(e, [1.0 + -1.0, 1.0, 0.0])
    assert c.tolist() == [2, 1, 0]


def test_unsaturated_two_vehicles_match_linear_prediction():
    """1 s apart, loss-free: |dxi| < 0.02 s within 20% of the e''+2ae'+be=0 prediction."""
    t, xi, v, _ = fly_ideal([0.0, 1.0], 250.0, PerfectNetwork(2))
    assert np.all((v > V_MIN) & (v < V_MAX)), "this case must stay unsaturated"
    ts = settle_time(t, xi[:, 0] - xi[:, 1], 0.02)
    ref = linear_time_to(-1.0, 0.02, ConsensusGains())
    assert ts == pytest.approx(ref, rel=0.2)


def test_five_seconds_apart_converge_and_leader_rate_is_one():
    """5 s apart: speeds saturate, |dxi| < 0.1 s within 60 s, the leader's xi_dot -> 1."""
    t, xi, v, _ = fly_ideal([0.0, 5.0], 300.0, PerfectNetwork(2))
    e = xi[:, 0] - xi[:, 1]
    assert settle_time(t, e, 0.1) < 60.0
    assert np.isclose(v.max(), V_MAX) and np.isclose(v.min(), V_MIN)
    assert np.all((v >= V_MIN - 1e-12) & (v <= V_MAX + 1e-12))
    # Removing 5 s needs at least 5 / ((v_max - v_min) / v_d) s at full speed difference.
    assert settle_time(t, e, 0.1) >= 5.0 / ((V_MAX - V_MIN) / V_D)
    rate = np.diff(xi[-50:, 0]) / DT
    np.testing.assert_allclose(rate, 1.0, atol=2e-3)


def test_integrator_removes_speed_bias():
    """A constant -1.5 m/s bias on a follower: zero steady error with b > 0, not with b = 0."""
    bias = [0.0, -1.5]
    _, xi_pi, _, _ = fly_ideal([0.0, 0.0], 400.0, PerfectNetwork(2), bias_mps=bias)
    _, xi_p, _, _ = fly_ideal([0.0, 0.0], 400.0, PerfectNetwork(2), bias_mps=bias,
                              gains=ConsensusGains(b_per_s2=0.0))
    assert abs(xi_pi[-1, 0] - xi_pi[-1, 1]) < 0.01
    steady_p = abs(xi_p[-1, 0] - xi_p[-1, 1])
    # Proportional only: 2 a e = bias / v_d at steady state.
    assert steady_p == pytest.approx(1.5 / V_D / (2 * 0.2), rel=0.05)


def test_alternating_disconnected_graphs_converge():
    """Graphs {0-1} and {1-2}, each disconnected, alternating every 5 s: the team converges."""
    a = np.zeros((3, 3), bool)
    a[0, 1] = a[1, 0] = True
    b = np.zeros((3, 3), bool)
    b[1, 2] = b[2, 1] = True
    net = LossyNetwork(3, topology=ScheduleTopology([0.0, 5.0], [a, b], period_s=10.0), rng=0)
    _, xi, _, _ = fly_ideal([0.0, 0.8, -0.6], 600.0, net)
    assert np.ptp(xi[-1]) < 0.05


def test_lossy_network_still_converges():
    """50% packet loss at 5 Hz: three vehicles still reach a spread below 0.1 s."""
    net = LossyNetwork(3, drop_probability=0.5, rng=3)
    _, xi, _, _ = fly_ideal([0.0, 3.0, -2.0], 400.0, net)
    assert np.ptp(xi[-1]) < 0.1


def test_total_loss_does_not_diverge():
    """100% loss: the leader flies u = 1, followers hold chi = 1, offsets stay constant."""
    net = LossyNetwork(3, drop_probability=1.0, rng=0)
    _, xi, v, chi = fly_ideal([0.0, 3.0, -2.0], 60.0, net)
    np.testing.assert_allclose(xi[-1] - xi[-1, 0], [0.0, 3.0, -2.0], atol=1e-9)
    np.testing.assert_allclose(v, V_D)
    np.testing.assert_allclose(chi[:, 1:], 1.0)


def test_anti_windup_freezes_and_clamps():
    """chi does not grow while v_c sits at v_max and stays in [v_min/v_d, v_max/v_d]."""
    g = ConsensusGains()
    chi = np.array([1.0, 1.2])
    e = np.array([-10.0, -10.0])  # pushes chi up
    frozen = integrate(chi, e, np.array([False, False]), np.array([1, 0]), np.full(2, V_D), DT,
                       g, min_speed_mps=V_MIN, max_speed_mps=V_MAX)
    assert frozen[0] == 1.0
    assert frozen[1] == pytest.approx(min(1.2 + 0.01 * DT * 10, V_MAX / V_D))
    clamped = integrate(np.array([1.27]), np.array([-100.0]), np.array([False]), np.array([0]),
                        np.array([V_D]), DT, g, min_speed_mps=V_MIN, max_speed_mps=V_MAX)
    assert clamped[0] == pytest.approx(V_MAX / V_D)


def test_speed_command_compensates_path_terms_and_wind():
    """v_c = (u v_d - K_l x_F)/cos psi_e, turned into airspeed with the wind, then saturated."""
    g = ConsensusGains()
    v, sat = speed_command(np.array([1.0, 1.0, 1.0, 3.0]), np.full(4, 20.0),
                           np.array([2.0, 0.0, 0.0, 0.0]), np.array([0.3, 0.0, 1.2, 0.0]),
                           np.zeros(4), min_speed_mps=10.0, max_speed_mps=30.0, k_l_per_s=0.5,
                           gains=g, wind_ne_mps=(np.array([0, -5.0, 0, 0]), np.zeros(4)))
    np.testing.assert_allclose(v[:3], [(20 - 1.0) / np.cos(0.3), 25.0, 20.0])
    assert v[3] == 30.0 and sat.tolist() == [0, 0, 0, 1]


def test_gains_validate():
    """Non-positive a is rejected with the field named."""
    with pytest.raises(InputError, match="a_per_s"):
        ConsensusGains(a_per_s=0.0)


def test_ground_speed_cap_and_rate_damping():
    """The ground-speed demand is capped for the turn ahead before it becomes an airspeed;
    the rate damping takes c (r - 1) off the rate command."""
    from aerospline.coordination.consensus import rate_command, speed_command

    g = ConsensusGains(a_per_s=0.8, b_per_s2=0.0625, rate_damping=1.5)
    kw = dict(min_speed_mps=np.array([17.0, 17.0]), max_speed_mps=np.array([28.0, 40.0]),
              k_l_per_s=0.0, gains=g)
    u, vd, z = np.array([1.2, 1.2]), np.array([22.0, 22.0]), np.zeros(2)
    free, _ = speed_command(u, vd, z, z, z, **kw)
    capped, sat = speed_command(u, vd, z, z, z, ground_speed_max_mps=np.array([np.inf, 24.0]),
                                **kw)
    np.testing.assert_allclose(free, [26.4, 26.4])
    np.testing.assert_allclose(capped, [26.4, 24.0])
    assert sat.tolist() == [0, 0]
    e = np.array([0.5, -0.5])
    u0 = rate_command(np.ones(2), e, np.array([True, False]), g)
    u1 = rate_command(np.ones(2), e, np.array([True, False]), g, np.array([1.1, 0.9]))
    np.testing.assert_allclose(u1 - u0, [-0.15, 0.15])
    with pytest.raises(InputError, match="consensus.rate_damping"):
        ConsensusGains(rate_damping=-1.0)
