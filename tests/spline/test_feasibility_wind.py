"""Feasibility in steady wind against an independent computation.

The reference below does not use the closed forms of ``wind_flight_quantities``: it samples the
ground path finely by arc length, solves the wind triangle for the ground speed at each sample,
builds the time stamps by integrating ds / V_g, takes the air velocity v_a = V_g T - W and
differentiates it numerically in time; the bank is then tan(phi) = (v_a x a_air) / (V_a g),
roll rate and aileron numerical time derivatives of phi (Eq. 1 for the aileron).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import make_lsq_spline
from scipy.special import fresnel

from aerospline.errors import InputError
from aerospline.model import airframe_preset
from aerospline.spline import SplinePiece, Trajectory, clamped_uniform_knots
from aerospline.spline.feasibility import (
    LimitKind,
    check_feasibility,
    flight_quantities,
    wind_flight_quantities,
)
from aerospline.units import G_MPS2, wind_vector

V = 22.0
KNOTS = clamped_uniform_knots()
WINDS = [(3.0, 0.0), (6.0, 45.0), (9.0, 200.0), (12.0, 300.0)]  # (speed m/s, from deg)


@pytest.fixture
def rascal():
    return airframe_preset("rascal")


def _lsq_piece(pts, u):
    return SplinePiece(4, KNOTS, make_lsq_spline(u, pts, KNOTS, k=4).c)


def circle_piece(radius_m, sweep_rad=2 * math.pi):
    th = np.linspace(0.0, sweep_rad, 4000)
    pts = np.c_[radius_m * np.sin(th), radius_m * (1.0 - np.cos(th))]
    return _lsq_piece(pts, th / sweep_rad * KNOTS[-1])


def clothoid_piece(length_m, c_per_m2):
    s = np.linspace(0.0, length_m, 4000)
    k = math.sqrt(math.pi / c_per_m2)
    fs, fc = fresnel(s / k)
    return _lsq_piece(np.c_[k * fc, k * fs], s / length_m * KNOTS[-1])


def reference_bank(piece: SplinePiece, va: float, wind: np.ndarray, n: int = 100001):
    """Independent bank along the ground path: wind triangle + numerical air acceleration.

    Returns arc length s, time t, tan(phi) at the samples (edges trimmed)."""
    tau = np.linspace(piece.tau_min, piece.tau_max, n)
    d = piece.derivatives(tau, 1)
    r = d[:, 0, :]
    seg = np.hypot(*np.diff(r, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    tan = d[:, 1, :] / np.linalg.norm(d[:, 1, :], axis=1)[:, None]  # unit tangent
    # wind triangle: |V_g T - W| = V_a, V_g > 0
    w_along = tan @ wind
    w_cross2 = wind @ wind - w_along**2
    vg = w_along + np.sqrt(va * va - w_cross2)
    t = np.concatenate([[0.0], np.cumsum(seg / (0.5 * (vg[1:] + vg[:-1])))])
    v_air = vg[:, None] * tan - wind
    a_air = np.gradient(v_air, t, axis=0)
    tan_phi = (v_air[:, 0] * a_air[:, 1] - v_air[:, 1] * a_air[:, 0]) / (va * G_MPS2)
    k = 50  # trim the one-sided differences at the ends
    return s[k:-k], t[k:-k], tan_phi[k:-k]


def _quantities_on(piece, tau, af, wind):
    return wind_flight_quantities(piece.derivatives(tau, 4), V, wind,
                                  roll_damping_per_s=af.roll_damping_per_s,
                                  roll_control_per_s=af.roll_control_per_s)


@pytest.mark.parametrize("speed_mps,from_deg", WINDS)
@pytest.mark.parametrize("shape", ["circle", "clothoid"])
def test_bank_in_wind_agrees_with_the_wind_triangle_within_1_percent(rascal, shape, speed_mps,
                                                                     from_deg):
    piece = circle_piece(250.0) if shape == "circle" else clothoid_piece(400.0, 2.5e-5)
    wind = wind_vector(speed_mps, math.radians(from_deg))
    _, _, tan_ref = reference_bank(piece, V, wind)
    bank_ref = np.arctan(np.abs(tan_ref))
    rep = check_feasibility(Trajectory((piece,), V), rascal, wind_ne_mps=wind)
    assert rep.max_bank_rad == pytest.approx(float(bank_ref.max()), rel=0.01)
    # pointwise along the path too, not only the maximum
    tau = np.linspace(piece.tau_min, piece.tau_max, 2001)[20:-20]
    q = _quantities_on(piece, tau, rascal, wind)
    s_ref, _, tan_ref2 = reference_bank(piece, V, wind)
    s_q = piece.length_at(tau)
    ref_at = np.interp(s_q, s_ref, tan_ref2)
    scale = float(np.max(np.abs(tan_ref2)))
    assert np.max(np.abs(q.tan_bank - ref_at)) <= 0.01 * scale
    # the wind changes the answer: still-air bank differs by more than the tolerance
    still = check_feasibility(Trajectory((piece,), V), rascal)
    assert abs(still.max_bank_rad - rep.max_bank_rad) > 0.01 * rep.max_bank_rad


def test_circle_downwind_bank_is_the_textbook_value(rascal):
    """On a circle the steepest bank is downwind: tan(phi) = (V + W)^2 / (g R)."""
    radius, w = 250.0, 8.0
    # half circle north -> east -> south: downwind (east) in the middle, crosswind at the ends
    rep = check_feasibility(Trajectory((circle_piece(radius, math.pi),), V), rascal,
                            wind_ne_mps=wind_vector(w, math.radians(270.0)))
    assert rep.max_bank_rad == pytest.approx(math.atan((V + w) ** 2 / (G_MPS2 * radius)),
                                             rel=1e-3)
    assert rep.max_ground_speed_mps == pytest.approx(V + w, rel=1e-4)
    assert rep.min_ground_speed_mps == pytest.approx(math.sqrt(V * V - w * w), rel=1e-3)


@pytest.mark.parametrize("speed_mps,from_deg", WINDS[1:3])
def test_roll_rate_and_aileron_match_numerical_time_derivatives(rascal, speed_mps, from_deg):
    piece = clothoid_piece(400.0, 2.5e-5)
    wind = wind_vector(speed_mps, math.radians(from_deg))
    s_ref, t_ref, tan_ref = reference_bank(piece, V, wind, n=20001)
    phi = np.arctan(tan_ref)
    p = np.gradient(phi, t_ref)
    p_dot = np.gradient(p, t_ref)
    da = (p_dot - rascal.roll_damping_per_s * p) / rascal.roll_control_per_s
    tau = np.linspace(piece.tau_min, piece.tau_max, 801)[40:-40]
    # the aileron steps at the knots (the fourth derivative jumps there): compare away from them
    knots_s = piece.length_at(np.unique(KNOTS))
    tau = tau[np.min(np.abs(piece.length_at(tau)[:, None] - knots_s[None, :]), axis=1) > 2.0]
    q = _quantities_on(piece, tau, rascal, wind).still
    s_q = piece.length_at(tau)
    for got, ref in ((q.roll_rate_radps, p), (q.aileron_radps, da)):
        ref_at = np.interp(s_q, s_ref, ref)
        assert np.max(np.abs(got - ref_at)) <= 0.01 * float(np.max(np.abs(ref)))


def test_zero_wind_is_exactly_the_still_air_check(rascal):
    traj = Trajectory((clothoid_piece(400.0, 2.5e-5), ), V)
    assert check_feasibility(traj, rascal, wind_ne_mps=(0.0, 0.0)) == check_feasibility(
        traj, rascal)
    # and the wind formulas themselves tend to the still-air ones
    piece = circle_piece(180.0)
    tau = np.linspace(0.1, 0.9, 50) * piece.tau_max
    d = piece.derivatives(tau, 4)
    kw = dict(roll_damping_per_s=rascal.roll_damping_per_s,
              roll_control_per_s=rascal.roll_control_per_s)
    still = flight_quantities(d, V, **kw)
    tiny = wind_flight_quantities(d, V, (1e-9, -1e-9), **kw).still
    for a, b in zip(still, tiny, strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-9)


def test_a_circle_fine_in_still_air_breaks_the_bank_limit_in_wind(rascal):
    """142.5 m was the Rascal orbit radius: 19.1 deg in calm air, 29.3 deg downwind in a steady
    6 m/s wind, 31.9 deg with the 1.5 m/s gust margin (tan phi = (V + W)^2 / (g R))."""
    traj = Trajectory((circle_piece(142.5, math.pi),), V)
    w = wind_vector(6.0, math.radians(270.0))  # downwind in the middle of the half circle
    calm = check_feasibility(traj, rascal)
    steady = check_feasibility(traj, rascal, wind_ne_mps=w)
    gusty = check_feasibility(traj, rascal, wind_ne_mps=w, gust_mps=1.5)
    assert calm.feasible and steady.feasible
    assert math.degrees(calm.max_bank_rad) == pytest.approx(19.1, abs=0.1)
    assert math.degrees(steady.max_bank_rad) == pytest.approx(29.3, abs=0.1)
    assert not gusty.feasible
    assert math.degrees(gusty.max_bank_rad) == pytest.approx(31.9, abs=0.1)
    bank = [v for v in gusty.violations if v.kind is LimitKind.BANK]
    assert len(bank) == 1
    # the interval is centred on the downwind point, a quarter of the way round the circle ...
    mid = 0.5 * (bank[0].start_m + bank[0].end_m)
    assert mid == pytest.approx(0.5 * traj.length_m, abs=2.0)
    # ... and its ends are where the gusty downwind bank crosses 30 deg: V_g^2 kappa V / (g r)
    # with the worst gust along the wind there


def test_gust_margin_is_the_worst_over_the_gust_circle(rascal):
    traj = Trajectory((circle_piece(250.0),), V)
    w = wind_vector(6.0, math.radians(45.0))
    gusty = check_feasibility(traj, rascal, wind_ne_mps=w, gust_mps=2.0)
    stronger = check_feasibility(traj, rascal, wind_ne_mps=w * (8.0 / 6.0))
    # on a full circle the worst gust is along the wind: the same as a 2 m/s stronger wind
    assert gusty.max_bank_rad == pytest.approx(stronger.max_bank_rad, rel=1e-9)
    assert gusty.gust_mps == 2.0
    assert gusty.max_bank_rad > check_feasibility(traj, rascal, wind_ne_mps=w).max_bank_rad


def test_wind_at_the_airspeed_is_infeasible_not_an_error(rascal):
    traj = Trajectory((clothoid_piece(400.0, 2.5e-5),), V)
    rep = check_feasibility(traj, rascal, wind_ne_mps=(0.0, 23.0))
    assert not rep.feasible
    assert LimitKind.WIND in {v.kind for v in rep.violations}


@pytest.mark.parametrize("bad", [(1.0,), (math.nan, 0.0), "north"])
def test_bad_wind_is_an_input_error(rascal, bad):
    traj = Trajectory((circle_piece(250.0),), V)
    with pytest.raises(InputError, match="wind_ne_mps"):
        check_feasibility(traj, rascal, wind_ne_mps=bad)


def test_bad_gust_is_an_input_error(rascal):
    traj = Trajectory((circle_piece(250.0),), V)
    with pytest.raises(InputError, match="gust_mps"):
        check_feasibility(traj, rascal, wind_ne_mps=(1.0, 0.0), gust_mps=-1.0)
