"""Tests of the multi-vehicle coordinated simulation (docs/background.md Sec. 1-2)."""

import math

import numpy as np
import pytest

from aerospline.coordination.consensus import ConsensusGains
from aerospline.coordination.maps import coordination_maps
from aerospline.coordination.network import LossyNetwork
from aerospline.errors import InputError
from aerospline.model import airframe_preset
from aerospline.sim.follower import FollowerKind
from aerospline.sim.simulate import (
    Engine,
    SimConfig,
    WindModel,
    maps_from_pieces,
    simulate_team,
)
from aerospline.spline import Trajectory
from aerospline.units import wind_vector

from ._paths import hairpin, line_piece

LEG_M, R_M = 1500.0, 200.0
V1 = 21.0
# 6 m/s from the north-east keeps every leg's airspeed demand (ground speed 21-22 m/s on
# north/south legs) inside the Rascal band [17, 28] m/s; 8 m/s would not (28.2 m/s upwind).
WIND_MPS = 6.0


@pytest.fixture(scope="module")
def rascal():
    """The Rascal preset (22 m/s, band 17-28 m/s)."""
    return airframe_preset("rascal")


@pytest.fixture(scope="module")
def team(rascal):
    """Two hairpins of equal segment durations: 22 m/s and a 21/22-scaled copy at 21 m/s."""
    v0, v1 = rascal.speed_mps, V1
    a = hairpin(v0, leg_m=LEG_M, radius_m=R_M)
    s = v1 / v0
    b = hairpin(v1, leg_m=LEG_M * s, radius_m=R_M * s)
    return [a, b]


def ne_wind(speed_mps=WIND_MPS, gust_mps=1.5):
    """Wind FROM the north-east, with gusts."""
    w = wind_vector(speed_mps, math.radians(45.0))
    return WindModel(mean_ne_mps=(float(w[0]), float(w[1])), gust_std_mps=gust_mps)


def test_engines_agree(team, rascal):
    """The compiled engine reproduces the numpy reference engine built on model.rk4_step."""
    kw = dict(wind=ne_wind(), config=SimConfig(max_duration_s=60.0, seed=4),
              initial_length_m=[0.0, 40.0])
    a = simulate_team(team, rascal, engine=Engine.COMPILED, **kw)
    b = simulate_team(team, rascal, engine=Engine.NUMPY, **kw)
    np.testing.assert_allclose(a.pos_ne_m, b.pos_ne_m, atol=1e-6)
    np.testing.assert_allclose(a.xi_s, b.xi_s, atol=1e-8)
    np.testing.assert_allclose(a.speed_command_mps, b.speed_command_mps, atol=1e-8)


@pytest.mark.parametrize("engine", [Engine.COMPILED, Engine.NUMPY])
def test_a_run_continues_the_gust_it_is_given(team, rascal, engine):
    """initial_gust_ne_mps is the gust of the first step and decays as the Gauss-Markov model
    says (no noise: std 0), it is logged per step, and it moves the aircraft: the same run
    from calm flies elsewhere. A phase of a mission starts from the gust where the last one
    was cut (SimulatedFleet)."""
    g0 = np.array([[2.0, -1.0], [-1.5, 0.5]])
    wind = WindModel(mean_ne_mps=(3.0, 0.0), gust_std_mps=0.0, gust_time_constant_s=8.0)
    cfg = SimConfig(max_duration_s=20.0)
    a = simulate_team(team, rascal, wind=wind, config=cfg, initial_gust_ne_mps=g0,
                      engine=engine)
    k = np.arange(a.time_s.size)
    decay = math.exp(-cfg.dt_s / wind.gust_time_constant_s)
    np.testing.assert_allclose(a.gust_ne_mps, g0[None] * decay ** k[:, None, None], rtol=1e-9)
    b = simulate_team(team, rascal, wind=wind, config=cfg, engine=engine)
    assert np.all(b.gust_ne_mps == 0.0)
    assert np.max(np.hypot(*(a.pos_ne_m[-1] - b.pos_ne_m[-1]).T)) > 1.0
    with pytest.raises(InputError, match="initial_gust_ne_mps"):
        simulate_team(team, rascal, wind=wind, config=cfg, initial_gust_ne_mps=[1.0, 2.0])


def test_maps_from_pieces_checks_durations(team, rascal):
    """Pieces of unequal durations across the team are refused, naming the vehicle."""
    m = maps_from_pieces(team)
    np.testing.assert_allclose(m.desired_speed_mps[1], V1, rtol=1e-6)
    other = Trajectory.of([line_piece((0, 0), 0.0, 500.0)], 22.0)
    with pytest.raises(InputError, match=r"trajectories\[1\]"):
        maps_from_pieces([team[0], other])


def test_two_vehicles_converge_with_expected_damping(team, rascal):
    """1 s apart, no wind: xi_1 - xi_2 settles below 0.05 s as the linear PI loop predicts."""
    res = simulate_team(team, rascal, initial_length_m=[0.0, 1.0 * V1])
    t = res.time_s
    e = res.xi_s[:, 0] - res.xi_s[:, 1]
    assert e[0] == pytest.approx(-1.0, abs=1e-9)
    above = np.nonzero(np.abs(e) >= 0.05)[0]
    settle = t[above[-1] + 1]
    # Linear prediction of e'' + 2a e' + b e = 0 with the default gains (zeta = 2, w = 0.1).
    g = ConsensusGains()
    lam = -g.a_per_s + math.sqrt(g.a_per_s**2 - g.b_per_s2)  # slow pole, 1/s
    lam_f = -g.a_per_s - math.sqrt(g.a_per_s**2 - g.b_per_s2)
    # e(t) = c1 e^{lam t} + c2 e^{lam_f t}, e(0) = -1, e'(0) = -2a e(0).
    c1 = (2 * g.a_per_s * 1.0 + lam_f * 1.0) / (lam - lam_f) * -1.0
    c2 = -1.0 - c1
    tt = np.linspace(0, 300, 30001)
    ee = c1 * np.exp(lam * tt) + c2 * np.exp(lam_f * tt)
    pred = tt[np.nonzero(np.abs(ee) >= 0.05)[0][-1] + 1]
    assert settle == pytest.approx(pred, rel=0.3)
    assert abs(e[res.active.all(axis=1)][-1]) < 0.02
    leader_rate = np.diff(res.xi_s[-400:-200, 0]) / np.diff(t[-400:-200])
    np.testing.assert_allclose(leader_rate, 1.0, atol=0.02)


def test_wind_gusts_and_packet_loss_meet_targets(team, rascal):
    """6 m/s from NE, 1.5 m/s gusts, 30% loss, 3 s apart: the coordination targets after capture."""
    net = LossyNetwork(2, drop_probability=0.3, rng=11)
    res = simulate_team(team, rascal, network=net, wind=ne_wind(),
                        config=SimConfig(seed=11), initial_length_m=[0.0, 3.0 * V1])
    m = res.metrics
    assert m.cross_track_rms_m <= 3.0
    assert m.cross_track_max_m <= 15.0
    assert m.arrival_spread_s[-1] <= 0.5
    assert np.all(res.speed_command_mps[res.active] >= rascal.min_speed_mps - 1e-9)
    assert np.all(res.speed_command_mps[res.active] <= rascal.max_speed_mps + 1e-9)
    assert np.all(np.abs(res.bank_rad) <= rascal.max_bank_rad + math.radians(1.0))
    assert np.all(np.isfinite(res.finish_time_s))
    assert net.delivered.sum() < 0.8 * net.sent.sum()


def test_without_coordination_the_offset_stays(team, rascal):
    """With coordination off, a 3 s initial offset persists to the end (spread > 2 s)."""
    res = simulate_team(team, rascal, wind=ne_wind(), initial_length_m=[0.0, 3.0 * V1],
                        config=SimConfig(coordinate=False, seed=11))
    assert res.metrics.arrival_spread_s[-1] > 2.0


def test_l1_follower_in_the_same_simulator(team, rascal):
    """The L1 baseline flies the same mission in wind, coordinated, within loose bounds."""
    res = simulate_team(team, rascal, wind=ne_wind(),
                        config=SimConfig(follower=FollowerKind.L1, seed=2))
    m = res.metrics
    assert m.cross_track_max_m < 30.0
    assert m.arrival_spread_s[-1] < 1.0


def test_vehicle_that_finishes_early_drops_out(rascal):
    """A vehicle with fewer segments finishes early, reported with time and position."""
    v = rascal.speed_mps
    a = Trajectory.of([line_piece((0, 0), 0.0, 660.0), line_piece((660, 0), 0.0, 440.0)], v)
    b = Trajectory.of([line_piece((0, 300), 0.0, 660.0)], v)
    maps = coordination_maps([[660.0, 440.0], [660.0]], [30.0, 20.0])
    res = simulate_team([a, b], rascal, maps=maps)
    assert res.finish_time_s[1] == pytest.approx(30.0, abs=0.2)
    assert res.finish_time_s[0] == pytest.approx(50.0, abs=0.2)
    np.testing.assert_allclose(res.finish_pos_ne_m[1], [660.0, 300.0], atol=1.5)
    assert not res.active[-1].any() and res.active[int(40 / 0.05), 0]
    assert np.isnan(res.metrics.arrival_spread_s[1])
    assert res.metrics.arrival_spread_s[0] < 0.05


def test_metrics_dict_is_plain_json(team, rascal):
    """as_dict gives plain floats and lists (NaN as None)."""
    import json

    res = simulate_team(team[:1], rascal, config=SimConfig(max_duration_s=20.0))
    d = res.metrics.as_dict()
    json.dumps(d)
    assert d["coordination_error_max_s"] is None
    assert res.pos_ne_m.shape == (res.time_s.size, 1, 2)
