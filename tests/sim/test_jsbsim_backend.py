"""JSBSim flight check: wrapper, wind handling, guidance kernels, a short flight."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from aerospline.errors import InfeasibleError, InputError
from aerospline.sim.autopilot import ScalarPath
from aerospline.sim.jsbsim_backend import (
    FT_M,
    FollowerKind,
    JSBSimAircraft,
    aircraft_config,
    closest_on_curve,
    fly_trajectory,
)
from aerospline.sim.path import PathTable
from aerospline.spline import SplinePiece, Trajectory, clamped_uniform_knots
from aerospline.units import wind_vector


def gentle_curve(speed_mps: float = 30.0, length_scale: float = 1.0) -> Trajectory:
    """A 12-point quartic piece, about 900 m with a turn of radius > 400 m."""
    n = np.linspace(0.0, 800.0, 12) * length_scale
    e = 120.0 * np.sin(np.linspace(0.0, np.pi, 12)) * length_scale
    cp = np.c_[n, e]
    return Trajectory.of([SplinePiece(4, clamped_uniform_knots(4, 12), cp)], speed_mps)


@pytest.fixture(scope="module")
def curve() -> Trajectory:
    return gentle_curve()


def test_banner_is_silenced(capfd):
    """Building the executive and loading the model prints nothing to stdout."""
    ac = JSBSimAircraft(aircraft_config("j3cub"))
    ac.close()
    out, _err = capfd.readouterr()
    assert out == ""


def test_wind_is_set_after_run_ic_and_ground_velocity_includes_it():
    """After reset the air velocity is the airspeed along the heading and the ground velocity adds
    the wind; JSBSim's wind holds the value written after run_ic()."""
    ac = JSBSimAircraft(aircraft_config("j3cub"))
    wind = wind_vector(5.0, math.radians(90.0))  # from the east: blows west
    ac.reset(pos_ne_m=(0.0, 0.0), altitude_m=300.0, heading_rad=0.0, airspeed_mps=30.0,
             pitch_rad=math.radians(2.0), wind_ne_mps=wind)
    assert ac.fdm["atmosphere/wind-east-fps"] * FT_M == pytest.approx(wind[1], abs=1e-9)
    s0 = ac.state()  # consistent before any step: air data already see the wind
    assert s0.time_s == 0.0
    assert s0.airspeed_mps == pytest.approx(30.0, abs=1e-6)
    assert abs(s0.beta_rad) < 1e-6
    ac.run(1)
    s = ac.state()
    np.testing.assert_allclose(s.vel_ne_mps, [30.0, -5.0], atol=0.3)
    assert s.airspeed_mps == pytest.approx(30.0, abs=0.3)
    assert abs(s.beta_rad) < math.radians(1.0)
    ac.close()


def test_position_map_matches_pymap3d():
    """The (north, east) map of JSBSim's geodetic position agrees with pymap3d's NED to 2 cm."""
    import pymap3d  # a required dependency: a missing one fails, not skips

    ac = JSBSimAircraft(aircraft_config("j3cub"))
    ac.reset(pos_ne_m=(1500.0, -2000.0), altitude_m=300.0, heading_rad=1.0, airspeed_mps=30.0,
             pitch_rad=0.03)
    s = ac.state()
    lat, lon = ac.fdm["position/lat-geod-deg"], ac.fdm["position/long-gc-deg"]
    n, e, _d = pymap3d.geodetic2ned(lat, lon, s.altitude_m, 0.0, 0.0, 300.0)
    np.testing.assert_allclose(s.pos_ne_m, [n, e], atol=0.02)
    np.testing.assert_allclose(s.pos_ne_m, [1500.0, -2000.0], atol=1e-6)
    ac.close()


def test_scalar_path_equals_path_table(curve):
    """ScalarPath.evaluate reproduces PathTable.evaluate at arbitrary arc lengths."""
    table = PathTable.from_trajectories([curve], spacing_m=1.0)
    sp = ScalarPath(table)
    s = np.linspace(-5.0, curve.length_m + 5.0, 37)
    pos, psi, kap = table.evaluate(s)
    got = np.array([sp.evaluate(float(v)) for v in s])
    np.testing.assert_allclose(got[:, :2], pos, atol=1e-9)
    np.testing.assert_allclose(got[:, 2], psi, atol=1e-12)
    np.testing.assert_allclose(got[:, 3], kap, atol=1e-12)


def test_closest_on_curve_matches_brute_force(curve):
    """Cross-track to the curve agrees with the distance to a 5 cm sampling of it."""
    rng = np.random.default_rng(3)
    s_true = rng.uniform(50, curve.length_m - 50, 40)
    base = curve.position_at_length(s_true)
    pts = base + rng.normal(0, 4.0, base.shape)
    s, cross = closest_on_curve(curve, pts, s_true + rng.normal(0, 3.0, s_true.size))
    dense = curve.position_at_length(np.linspace(0.0, curve.length_m, 20001))
    a, seg = dense[:-1], np.diff(dense, axis=0)
    rel = pts[:, None, :] - a[None, :, :]
    u = np.clip(np.sum(rel * seg, axis=2) / np.sum(seg * seg, axis=1), 0.0, 1.0)
    brute = np.min(np.linalg.norm(rel - u[:, :, None] * seg[None, :, :], axis=2), axis=1)
    np.testing.assert_allclose(np.abs(cross), brute, atol=1e-4)


@pytest.mark.parametrize("follower", [FollowerKind.L1, FollowerKind.VIRTUAL_TARGET])
def test_short_flight_holds_the_curve_in_crosswind(curve, follower):
    """A 28 s flight in a 5 m/s crosswind stays within 1.5 m of the curve after a 10 s capture,
    holds altitude within 3 m and the planned airspeed within 1.5 m/s."""
    rec = fly_trajectory(curve, follower=follower, wind=wind_vector(5.0, math.radians(90.0)),
                         duration_s=28.0, capture_s=10.0)
    assert rec.flown_s == pytest.approx(28.0, abs=0.1)
    assert rec.cross_track_max_m < 1.5
    assert rec.altitude_error_max_m < 3.0
    assert rec.speed_error_max_mps < 1.5
    assert rec.max_bank_rad < math.radians(40.0)
    north = rec.column("north_m")
    assert north[-1] > 600.0  # it went somewhere: 28 s at about 30 m/s


def _tight_turn(airframe, speed_mps: float) -> Trajectory:
    """A straight, a half turn needing 2 deg less than the airframe's bank limit in calm air
    (more downwind, in the tests' 4 m/s wind: the command saturates) and a straight."""
    from aerospline.spline.fit import fit_path
    from tests._plan_fixture import turn_path

    bank = airframe.max_bank_rad - math.radians(2.0)
    radius = speed_mps**2 / (9.80665 * math.tan(bank))
    pts = turn_path((0.0, 0.0), 0.0, [("S", 150.0), ("T", radius, math.pi), ("S", 100.0)])
    return fit_path(pts, 1.0, speed_mps=speed_mps).trajectory


@pytest.mark.parametrize("preset, speed_mps", [("slow", 21.0), ("rascal", 22.0),
                                                ("j3cub", 30.0)])
def test_bank_envelope_holds_at_the_airframes_limit(preset, speed_mps):
    """Each airframe's own bank limit bounds the flown bank at every JSBSim step (+0.1 deg),
    also while the guidance saturates at it in a turn the tailwind makes tighter than the
    limit allows and the gusts push; the airspeed stays in the airframe's band and the
    aircraft stays near the curve."""
    from aerospline.model.airframe import Airframe, airframe_preset
    from aerospline.sim.simulate import WindModel

    af = (Airframe("slow", 21.0, 16.0, 26.0, math.radians(28.0), math.radians(35.0), 0.5)
          if preset == "slow" else airframe_preset(preset))
    rec = fly_trajectory(_tight_turn(af, speed_mps), config=aircraft_config("j3cub", airframe=af),
                         wind=WindModel((-4.0, 0.0), gust_std_mps=1.0), seed=0, capture_s=4.0)
    saturated = np.abs(rec.column("bank_cmd_rad")) >= af.max_bank_rad - 1e-9
    assert np.mean(saturated) > 0.05  # the envelope is exercised
    assert rec.max_bank_all_rad <= af.max_bank_rad + math.radians(0.1)
    assert af.min_speed_mps <= rec.airspeed_range_mps[0] <= rec.airspeed_range_mps[1] \
        <= af.max_speed_mps
    assert rec.cross_track_max_m < 8.0
    assert rec.arrival_s == pytest.approx(rec.flown_s)


def test_gusts_are_seeded_and_change_the_flight(curve):
    """Gusts (Gauss-Markov, seeded) make a flight differ from calm air and repeat per seed."""
    from aerospline.sim.simulate import WindModel

    w = WindModel((0.0, 3.0), gust_std_mps=1.5, gust_time_constant_s=4.0)
    a = fly_trajectory(curve, wind=w, duration_s=8.0, seed=1)
    b = fly_trajectory(curve, wind=w, duration_s=8.0, seed=1)
    c = fly_trajectory(curve, wind=(0.0, 3.0), duration_s=8.0)
    np.testing.assert_array_equal(a.samples, b.samples)
    assert not np.allclose(a.column("east_m"), c.column("east_m"), atol=1e-3)


def test_bad_inputs_raise_named_errors(curve, tmp_path):
    """Bad wind, altitude, duration and aircraft raise errors naming the field."""
    with pytest.raises(InputError, match="wind"):
        fly_trajectory(curve, wind=(1.0, 2.0, 3.0))
    with pytest.raises(InputError, match="wind"):
        fly_trajectory(curve, wind=(math.nan, 0.0))
    with pytest.raises(InfeasibleError, match="wind"):
        fly_trajectory(curve, wind=(25.0, 0.0))
    with pytest.raises(InputError, match="altitude_m"):
        fly_trajectory(curve, altitude_m=10.0)
    with pytest.raises(InputError, match="duration_s"):
        fly_trajectory(curve, duration_s=-1.0)
    with pytest.raises(InputError, match="aircraft"):
        aircraft_config("rascal", root_dir=str(tmp_path))
    with pytest.raises(InputError, match="aircraft"):
        JSBSimAircraft(aircraft_config("no_such_model_xyz"))


def test_package_imports_without_jsbsim():
    """The package, the fly CLI and the backend module import with jsbsim unavailable."""
    code = ("import sys; sys.modules['jsbsim'] = None\n"
            "import aerospline.cli, aerospline.cli.fly, aerospline.viz.fly\n"
            "import aerospline.sim.jsbsim_backend, aerospline.sim.autopilot\n"
            "from aerospline.cli import main\n"
            "assert main(['--help']) == 0\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
