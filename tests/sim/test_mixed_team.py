"""A mixed team: every aircraft flies its own airframe (speed band, bank and roll limits)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerospline.coordination.consensus import TEAM_GAINS
from aerospline.coordination.network import LossyNetwork
from aerospline.coordination.segments import segment_table
from aerospline.errors import InputError
from aerospline.model.airframe import airframe_preset
from aerospline.model.dynamics import rk4_step
from aerospline.sim.follower import RollLoopGains, roll_loop
from aerospline.sim.simulate import Engine, SimConfig, WindModel, simulate_team
from tests._plan_fixture import mixed_team_plan

BANK_MARGIN_RAD = math.radians(0.1)


@pytest.fixture(scope="module")
def team():
    plan = mixed_team_plan()
    afs = plan.airframes()
    trajs = plan.trajectories()
    wind = WindModel((3.0, -2.0), 0.5)
    table = segment_table(trajs, plan.sub_goal_pieces(), airframes=afs,
                          wind_ne_mps=wind.mean_ne_mps)
    return afs, trajs, table, wind


def _spread_at_segment_ends(res, table) -> list[float]:
    out = []
    for k, col in enumerate(table.map_segment_ends()):
        a = res.segment_arrival_s[table.vehicle_segments > k, col]
        a = a[np.isfinite(a)]
        if a.size >= 2:
            out.append(float(a.max() - a.min()))
    return out


def test_fixture_is_mixed(team):
    afs, trajs, _table, _wind = team
    assert len({a.speed_mps for a in afs}) == 3
    assert len({a.max_bank_rad for a in afs}) == 2 and len({a.min_speed_mps for a in afs}) == 3
    assert len({a.roll_time_constant_s for a in afs}) == 3
    assert [t.speed_mps for t in trajs] == [a.speed_mps for a in afs]


@pytest.fixture(scope="module")
def flown(team):
    """The mixed team flown coordinated in wind, gusts and 20 % packet loss, two of them
    starting off their paths (25 m and 20 m across, 17 deg off the tangent) so that the bank
    and speed limits are reached."""
    afs, _trajs, table, wind = team
    start = np.array([[0.0, 0.0, 0.3, 25.0, 0.0], [0.0, 0.0, 0.3, 0.0, 400.0],
                      [0.0, 0.0, 0.3, 0.0, 780.0]])
    res = simulate_team(table.trajectories(), afs, maps=table.coordination_maps(),
                        network=LossyNetwork(3, drop_probability=0.2, rng=3), wind=wind,
                        config=SimConfig(seed=1, consensus_gains=TEAM_GAINS),
                        initial_states=start)
    return res


def test_each_aircraft_within_its_own_limits(team, flown):
    """Flown bank <= its phi_max + 0.1 deg; speed and speed command within its own band."""
    afs, _trajs, _table, _wind = team
    res = flown
    assert np.all(np.isfinite(res.finish_time_s))
    near_limit = []
    for i, af in enumerate(afs):
        act = res.active[:, i]
        bank = np.abs(res.bank_rad[act, i])
        assert bank.max() <= af.max_bank_rad + BANK_MARGIN_RAD, af.name
        near_limit.append(bank.max() >= af.max_bank_rad - math.radians(0.5))
        for x in (res.speed_mps[act, i], res.speed_command_mps[act, i]):
            assert x.min() >= af.min_speed_mps - 1e-9, af.name
            assert x.max() <= af.max_speed_mps + 1e-9, af.name
    # the bound is exercised: some aircraft flies at its bank limit, and the fast one's
    # speed stays above the slow ones' bands
    assert any(near_limit)
    assert res.speed_mps[res.active[:, 1], 1].min() > afs[0].max_speed_mps - 5.0


def test_arrival_spread_of_mixed_team(team, flown):
    """Equal-duration segments at mixed speeds: every segment end reached by two or more
    aircraft within 0.5 s."""
    _afs, _trajs, table, _wind = team
    spreads = _spread_at_segment_ends(flown, table)
    assert len(spreads) >= 3
    assert max(spreads) <= 0.5


def test_segment_lengths_in_the_ratio_of_speeds(team):
    """Without wind a segment's lengths are in the ratio of the speeds (Sec. 6.3:
    S2(tau_cut) = S1 V2 / V1)."""
    afs, trajs, _table, _wind = team
    plan = mixed_team_plan()
    table = segment_table(trajs, plan.sub_goal_pieces(), airframes=afs)
    lengths = table.segment_lengths_m
    speeds = table.speeds_mps
    checked = 0
    for k in range(table.n_segments):
        have = [i for i in range(3) if table.vehicle_segments[i] > k]
        for i in have[1:]:
            ratio = lengths[i][k] / lengths[have[0]][k]
            assert ratio == pytest.approx(speeds[i] / speeds[have[0]], rel=2e-3)
            checked += 1
    assert checked >= 4


def test_engines_agree_on_a_mixed_team(team):
    """The numpy reference engine flies the same per-vehicle parameters as the compiled one."""
    afs, _trajs, table, wind = team
    start = np.array([[0.0, 0.0, 0.3, 25.0, 0.0], [0.0, 0.0, 0.3, 0.0, 400.0],
                      [0.0, 0.0, -0.2, 0.0, 780.0]])
    kw = dict(maps=table.coordination_maps(), wind=wind, initial_states=start,
              config=SimConfig(seed=2, max_duration_s=15.0, consensus_gains=TEAM_GAINS))
    a = simulate_team(table.trajectories(), afs, engine=Engine.COMPILED, **kw)
    b = simulate_team(table.trajectories(), afs, engine=Engine.NUMPY, **kw)
    np.testing.assert_allclose(a.pos_ne_m, b.pos_ne_m, atol=1e-6)
    np.testing.assert_allclose(a.bank_rad, b.bank_rad, atol=1e-9)
    np.testing.assert_allclose(a.speed_command_mps, b.speed_command_mps, atol=1e-9)


def test_one_airframe_means_a_homogeneous_team(team):
    """One Airframe is shorthand for the same airframe on every vehicle."""
    _afs, _trajs, table, wind = team
    rascal = airframe_preset("rascal")
    trajs = table.trajectories()
    kw = dict(maps=table.coordination_maps(), wind=wind,
              config=SimConfig(seed=2, max_duration_s=10.0))
    a = simulate_team(trajs, rascal, **kw)
    b = simulate_team(trajs, [rascal] * 3, **kw)
    np.testing.assert_array_equal(a.pos_ne_m, b.pos_ne_m)
    with pytest.raises(InputError, match="airframes: must be an Airframe or one Airframe per"):
        simulate_team(trajs, [rascal] * 2, **kw)
    with pytest.raises(InputError, match="airframes: must be"):
        segment_table(trajs, [(), (), ()], airframes=["rascal"] * 3)


@pytest.mark.parametrize("name", ["rascal", "j3cub", "slow"])
@pytest.mark.parametrize("phi0_sign", [0.0, -1.0])
def test_roll_loop_never_passes_the_bank_limit(name, phi0_sign):
    """A full-scale bank command (from wings level, and from the opposite limit) is flown to
    phi_max without overshoot: the loop's envelope, not the command's clip, keeps it there."""
    afs = {a.name: a for a in mixed_team_plan().airframes()}
    af = afs[name] if name in afs else airframe_preset(name)
    gains = RollLoopGains()
    dt = 0.05
    state = np.array([[0.0, phi0_sign * af.max_bank_rad, 0.0, 0.0, 0.0]])
    peak = 0.0
    for _ in range(int(8.0 / dt)):
        da = roll_loop(np.array([af.max_bank_rad]), state[:, 1], state[:, 0], af, gains)
        state = rk4_step(state, da, dt, af)
        peak = max(peak, float(state[0, 1]))
    assert peak <= af.max_bank_rad + 1e-3 * BANK_MARGIN_RAD
    assert state[0, 1] == pytest.approx(af.max_bank_rad, abs=math.radians(0.3))
