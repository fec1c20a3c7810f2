"""The airframe model (Sec. 3, Eqs. 1-5)."""

import math

import numpy as np
import pytest

from aerospline.errors import InputError
from aerospline.model import Airframe, airframe_preset, rk4_step, simulate
from aerospline.units import G_MPS2


@pytest.fixture
def rascal():
    return airframe_preset("rascal")


def test_rascal_preset(rascal):
    """The Rascal-class preset: 22 m/s, 30 deg, 45 deg/s, 1 s roll time constant."""
    assert rascal.speed_mps == 22.0
    assert rascal.max_bank_rad == pytest.approx(math.radians(30))
    assert rascal.roll_damping_per_s == -1.0
    r_min = 22.0**2 / (G_MPS2 * math.tan(math.radians(30)))
    assert rascal.min_turn_radius_m == pytest.approx(r_min)


def test_unknown_preset_lists_presets():
    """An unknown preset name is an InputError that lists the presets."""
    with pytest.raises(InputError, match="rascal"):
        airframe_preset("cessna")


@pytest.mark.parametrize("field,value", [
    ("speed_mps", float("nan")), ("speed_mps", -1.0), ("max_bank_rad", math.radians(85)),
    ("min_speed_mps", 30.0), ("roll_time_constant_s", 0.0), ("max_roll_rate_radps", float("inf")),
])
def test_bad_airframe_fields(rascal, field, value):
    """Every airframe field is checked and named in the error."""
    from dataclasses import replace

    with pytest.raises(InputError, match=field):
        replace(rascal, **{field: value})


def test_steady_turn_radius(rascal):
    """At constant bank phi the model flies a circle of radius V^2 / (g tan phi) (Eqs. 3-5)."""
    phi = math.radians(20)
    state = np.array([0.0, phi, 0.0, 0.0, 0.0])
    dt, n = 0.01, 3000
    pts = [state[3:]]
    for _ in range(n):
        state = rk4_step(state, 0.0, dt, rascal)
        pts.append(state[3:])
    pts = np.array(pts)
    r = rascal.speed_mps**2 / (G_MPS2 * math.tan(phi))
    centre = np.array([0.0, r])  # positive bank turns right: centre to the east
    np.testing.assert_allclose(np.hypot(*(pts - centre).T), r, rtol=1e-6)


def test_roll_time_constant(rascal):
    """A held aileron gives roll rate delta_a (1 - exp(-t / T)) (Eq. 1)."""
    t, x = simulate(np.zeros(5), lambda t, s: 0.5, 3.0, 0.001, rascal)
    np.testing.assert_allclose(x[:, 0], 0.5 * (1 - np.exp(-t / 1.0)), atol=1e-9)


def test_wind_drifts_the_track(rascal):
    """Wind adds to the air-relative velocity (Eqs. 4-5 with wind)."""
    s = rk4_step(np.zeros(5), 0.0, 10.0, rascal, wind_ne_mps=(0.0, 5.0))
    np.testing.assert_allclose(s[3:], [220.0, 50.0], atol=1e-9)


def test_custom_airframe_derives_control_derivative():
    """Without L_delta_a the aileron is a roll-rate command: L_delta_a = -L_p."""
    a = Airframe("x", 20.0, 15.0, 25.0, math.radians(25), math.radians(40), 2.0)
    assert a.roll_control_per_s == 0.5
    assert a.max_aileron_radps == pytest.approx(math.radians(40))
