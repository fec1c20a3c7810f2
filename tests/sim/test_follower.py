"""Tests of the path followers and the roll loop (docs/background.md Sec. 1.4-1.6)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aerospline.model import airframe_preset
from aerospline.model.dynamics import rk4_step
from aerospline.sim.follower import (
    ApproachKind,
    FollowerKind,
    L1Gains,
    RollLoopGains,
    VirtualTargetGains,
    approach_angle,
    l1_distance,
    l1_lateral_accel,
    lyapunov,
    path_errors,
    roll_loop,
    virtual_target_law,
)
from aerospline.sim.simulate import SimConfig, simulate_team
from aerospline.spline import Trajectory
from aerospline.units import G_MPS2

from ._paths import circle, hairpin, line_piece


@pytest.fixture
def rascal():
    """The Rascal preset (22 m/s, 30 deg bank, 45 deg/s roll rate)."""
    return airframe_preset("rascal")


def offset_state(traj, lateral_m, psi_offset_rad=0.0):
    """Wings-level state at the path start displaced lateral_m to the right."""
    from aerospline.sim.path import path_frame

    p, psi, _ = path_frame(traj, [0.0])
    n = np.array([-np.sin(psi[0]), np.cos(psi[0])])
    q = p[0] + lateral_m * n
    return np.array([[0.0, 0.0, psi[0] + psi_offset_rad, q[0], q[1]]])


@settings(deadline=None, max_examples=40)
@given(st.floats(-2000, 2000).filter(lambda y: abs(y) > 1e-9),
       st.sampled_from(list(ApproachKind)))
def test_approach_angle_points_back_to_path(y, kind):
    """delta is odd, |delta| < pi/2 and y sin(delta(y)) < 0 for both shapes."""
    g = VirtualTargetGains(approach=kind)
    d, _ = approach_angle(np.array([y, -y]), g)
    assert abs(d[0]) < np.pi / 2 and d[0] == pytest.approx(-d[1])
    assert y * np.sin(d[0]) < 0


@pytest.mark.parametrize("kind", list(ApproachKind))
def test_approach_slope_matches_finite_difference(kind):
    """d delta / d y_F equals a central difference of delta."""
    g = VirtualTargetGains(approach=kind)
    y = np.array([-120.0, -3.0, 0.0, 7.0, 300.0])
    _, slope = approach_angle(y, g)
    h = 1e-4
    fd = (approach_angle(y + h, g)[0] - approach_angle(y - h, g)[0]) / (2 * h)
    np.testing.assert_allclose(slope, fd, rtol=1e-6, atol=1e-12)


def test_lyapunov_decreases_on_unsaturated_kinematics():
    """W_dot <= 0 on the error kinematics of Sec. 1.2 flown with the exact turn-rate command."""
    g = VirtualTargetGains()
    v, kappa, dt = 22.0, 1 / 250.0, 0.01
    # Errors integrated directly (Sec. 1.2) with r = r_c: a unicycle-on-path model.
    x, y, e = 30.0, -40.0, 0.4
    w_prev = float(lyapunov(x, y, e, g))
    for _ in range(6000):
        l_dot, r_c = virtual_target_law(np.array([x]), np.array([y]), np.array([e]),
                                        kappa, v, g)
        x += dt * (v * np.cos(e) - l_dot[0] * (1 - kappa * y))
        y += dt * (v * np.sin(e) - kappa * l_dot[0] * x)
        e += dt * (r_c[0] - kappa * l_dot[0])
        w = float(lyapunov(x, y, e, g))
        assert w <= w_prev + 1e-6
        w_prev = w
    assert abs(x) < 0.05 and abs(y) < 0.05


def test_path_errors_frame_signs():
    """N is T turned +90 deg: a point east of a northbound path is at y_F > 0."""
    x, y, e = path_errors(np.array([[10.0, 5.0]]), np.array([0.2]), np.zeros((1, 2)),
                          np.array([0.0]))
    assert (x[0], y[0], e[0]) == pytest.approx((10.0, 5.0, 0.2))
    x, y, _ = path_errors(np.array([[10.0, 5.0]]), np.array([0.0]), np.zeros((1, 2)),
                          np.array([np.pi / 2]))
    assert (x[0], y[0]) == pytest.approx((5.0, -10.0))


def test_straight_line_capture(rascal):
    """Straight line from 150 m off: l_dot -> V and |y_F| decays monotonically once aligned."""
    traj = Trajectory.of([line_piece((0.0, 0.0), 0.3, 4000.0)], rascal.speed_mps)
    res = simulate_team([traj], rascal, initial_states=offset_state(traj, 150.0),
                        config=SimConfig(max_duration_s=120.0))
    y = np.abs(res.cross_track_m[:, 0])
    t = res.time_s
    heading_err = np.abs(np.angle(np.exp(1j * (res.heading_rad[:, 0] - 0.3))))
    aligned = np.nonzero((heading_err < np.radians(10)) & (t > 5))[0][0]
    tail = y[aligned:]
    assert np.all(np.diff(tail[tail > 0.05]) <= 1e-6)
    assert res.metrics.capture_time_s[0] < 25.0
    l_rate = np.diff(res.length_m[:, 0]) / np.diff(t)
    assert l_rate[-100:] == pytest.approx(rascal.speed_mps, abs=1e-3)


@pytest.mark.parametrize("right", [True, False])
def test_circle_steady_state(rascal, right):
    """Circle R = 3 r_min: steady |y_F| < 0.5 m and bank = atan(V^2/(gR)) +- 0.5 deg."""
    r = 3 * rascal.min_turn_radius_m
    traj = circle(r, 2, rascal.speed_mps, right=right)
    res = simulate_team([traj], rascal, initial_states=offset_state(traj, 20.0))
    steady = res.time_s > 60.0
    assert np.max(np.abs(res.cross_track_m[steady, 0])) < 0.5
    bank = np.degrees(res.bank_rad[steady, 0])
    expect = math.degrees(math.atan(rascal.speed_mps**2 / (G_MPS2 * r)))
    assert np.all(np.abs(np.abs(bank) - expect) < 0.5)
    assert np.all(np.sign(bank) == (1 if right else -1))


@pytest.mark.parametrize("approach", list(ApproachKind))
def test_hairpin_default_gains(rascal, approach):
    """Sec. 1.5 hairpin from 150 m off: capture < 25 s, then |y_F| < 2.5 m at the kappa steps."""
    traj = hairpin(rascal.speed_mps)
    cfg = SimConfig(vt_gains=VirtualTargetGains(approach=approach))
    res = simulate_team([traj], rascal, initial_states=offset_state(traj, -150.0), config=cfg)
    m = res.metrics
    assert m.capture_time_s[0] < 25.0
    after = (res.time_s > m.capture_time_s[0] + 10.0) & res.active[:, 0]
    # Measured 1.7 m at 22 m/s (the digest's 0.7 m is for 20 m/s without the roll-rate limit).
    assert np.max(np.abs(res.cross_track_m[after, 0])) < 2.5
    assert np.max(np.abs(res.along_track_m[after, 0])) < 1.0


def test_l1_linearisation_has_period_and_damping():
    """Linearised on a straight line the L1 law has omega_n = 2 pi / T (+-10%) and damping zeta."""
    g = L1Gains()
    v = 22.0
    l1 = float(l1_distance(v, g))

    def accel(y, psi_e):
        along = np.sqrt(max(l1**2 - y**2, 0.0))
        pos = np.array([[0.0, y]])  # path along north, vehicle y east (right)
        vel = v * np.array([[np.cos(psi_e), np.sin(psi_e)]])
        ref = np.array([[along, 0.0]])
        return l1_lateral_accel(pos, vel, ref, np.array([y]), np.array([psi_e]),
                                np.array([0.0]), g)[0]

    h = 1e-4
    c_y = -(accel(h, 0.0) - accel(-h, 0.0)) / (2 * h)
    c_psi = -(accel(0.0, h) - accel(0.0, -h)) / (2 * h)
    omega = math.sqrt(c_y)  # y'' = a = -c_y y - (c_psi / V) y'
    zeta = c_psi / v / (2 * omega)
    assert omega == pytest.approx(2 * math.pi / g.period_s, rel=0.1)
    assert zeta == pytest.approx(g.damping, rel=0.1)


def test_l1_on_circle_tracks_with_bounded_offset(rascal):
    """L1 follows the R = 3 r_min circle with a small steady offset (its sin(eta) = L1/2R bias)."""
    r = 3 * rascal.min_turn_radius_m
    traj = circle(r, 2, rascal.speed_mps)
    res = simulate_team([traj], rascal, config=SimConfig(follower=FollowerKind.L1))
    steady = res.time_s > 60.0
    assert np.max(np.abs(res.cross_track_m[steady, 0])) < 5.0


def test_roll_loop_tracks_within_limits(rascal):
    """A 25 deg bank step is reached within 2 deg and |p| never exceeds p_max."""
    gains = RollLoopGains()
    state = np.zeros((1, 5))
    phi_c = np.radians(25.0)
    ps, phis = [], []
    for _ in range(400):
        da = roll_loop(np.array([phi_c]), state[:, 1], state[:, 0], rascal, gains)
        state = rk4_step(state, da, 0.01, rascal)
        ps.append(state[0, 0])
        phis.append(state[0, 1])
    assert abs(phis[-1] - phi_c) < np.radians(2.0)
    assert max(np.abs(ps)) <= rascal.max_roll_rate_radps + 1e-9
    assert max(phis) <= phi_c + np.radians(3.0)
