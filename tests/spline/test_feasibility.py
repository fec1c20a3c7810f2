"""Feasibility along the flat outputs (Sec. 6.1, Eqs. 9-13, Eq. 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline, make_lsq_spline
from scipy.optimize import brentq, minimize_scalar
from scipy.special import fresnel

from aerospline.errors import InputError
from aerospline.model import airframe_preset, simulate
from aerospline.spline import SplinePiece, Trajectory, clamped_uniform_knots
from aerospline.spline.feasibility import (
    BANK_JUMP_TOL_RAD,
    LimitKind,
    check_feasibility,
    flight_quantities,
)
from aerospline.units import G_MPS2

V = 22.0
KNOTS = clamped_uniform_knots()


@pytest.fixture
def rascal():
    """The Rascal-class preset: 22 m/s, 30 deg, 45 deg/s, tau 1 s."""
    return airframe_preset("rascal")


def _lsq_piece(pts: np.ndarray, u: np.ndarray) -> SplinePiece:
    """12-point quartic least-squares fit by scipy (independent of aerospline's fit)."""
    return SplinePiece(4, KNOTS, make_lsq_spline(u, pts, KNOTS, k=4).c)


def circle_piece(radius_m: float, sweep_rad: float = math.pi, *, right: bool = True):
    """Arc starting at the origin heading north, turning right (east) or left."""
    th = np.linspace(0.0, sweep_rad, 2000)
    sign = 1.0 if right else -1.0
    pts = np.c_[radius_m * np.sin(th), sign * radius_m * (1.0 - np.cos(th))]
    return _lsq_piece(pts, th / sweep_rad * KNOTS[-1])


def clothoid_piece(length_m: float, c_per_m2: float):
    """Clothoid kappa(s) = c s from the origin heading north, turning right (Fresnel integrals)."""
    s = np.linspace(0.0, length_m, 4000)
    k = math.sqrt(math.pi / c_per_m2)
    fs, fc = fresnel(s / k)  # scipy: S(z) = int sin(pi t^2 / 2), C(z) likewise
    pts = np.c_[k * fc, k * fs]  # heading theta = c s^2 / 2
    return _lsq_piece(pts, s / length_m * KNOTS[-1])


def _quantities(piece, tau, rascal, v=V):
    return flight_quantities(piece.derivatives(tau, 4), v,
                             roll_damping_per_s=rascal.roll_damping_per_s,
                             roll_control_per_s=rascal.roll_control_per_s)


# -- closed forms ---------------------------------------------------------------------------

def test_straight_line_has_zero_bank_roll_and_aileron(rascal):
    """A straight line with unevenly spaced control points: bank, roll rate, aileron all 0."""
    x = np.cumsum(np.r_[0.0, np.linspace(30.0, 150.0, 11)])
    cp = np.c_[x, 0.5 * x]
    rep = check_feasibility(SplinePiece(4, KNOTS, cp), rascal)
    assert rep.feasible and not rep.violations
    assert rep.max_bank_rad < 1e-12
    assert rep.max_roll_rate_radps < 1e-12
    assert rep.max_aileron_radps < 1e-12
    assert rep.min_turn_radius_m > 1e9


@pytest.mark.parametrize("radius_m", [120.0, 200.0, 500.0])
def test_circle_bank_is_atan_v2_over_gr(rascal, radius_m):
    """A near-circle: max bank = atan(V^2 / (g r)) (Eq. 12) to the fit's 1e-3 fidelity."""
    rep = check_feasibility(circle_piece(radius_m), rascal)
    expect = math.atan(V**2 / (G_MPS2 * radius_m))
    assert rep.max_bank_rad == pytest.approx(expect, rel=1e-3)
    assert rep.min_turn_radius_m == pytest.approx(radius_m, rel=1e-3)
    assert rep.max_roll_rate_radps < math.radians(0.5)  # constant bank: roll rate ~ 0
    assert rep.feasible


def test_bank_sign_follows_the_frame(rascal):
    """Positive bank turns right (heading increases clockwise); a left turn banks negative."""
    tau = np.linspace(1.0, 7.0, 13)
    right = _quantities(circle_piece(200.0, right=True), tau, rascal)
    left = _quantities(circle_piece(200.0, right=False), tau, rascal)
    assert np.all(right.bank_rad > 0) and np.all(left.bank_rad < 0)
    assert np.all(np.diff(np.unwrap(right.heading_rad)) > 0)
    # Eq. 3: psi_dot = g tan(phi) / V equals V kappa
    np.testing.assert_allclose(G_MPS2 * np.tan(right.bank_rad) / V,
                               V * right.curvature_per_m, rtol=1e-12)


def test_clothoid_roll_rate_matches_closed_form(rascal):
    """Clothoid kappa = c s: p = V^3 c cos^2(phi) / g (Eq. 13) along the interior."""
    length_m, c = 200.0, 1.0 / 45_000.0
    piece = clothoid_piece(length_m, c)
    s = np.linspace(20.0, 180.0, 33)
    q = _quantities(piece, piece.param_at_length(s), rascal)
    np.testing.assert_allclose(q.curvature_per_m, c * s, rtol=1e-3)  # the fit's fidelity
    phi = np.arctan(V**2 * c * s / G_MPS2)
    np.testing.assert_allclose(q.roll_rate_radps, V**3 * c * np.cos(phi) ** 2 / G_MPS2,
                               rtol=5e-3)


def test_clothoid_bank_violation_starts_where_the_limit_is_reached(rascal):
    """kappa = c s crosses g tan(phi_max)/V^2 at s* = kappa_max / c; the interval starts there."""
    length_m, c = 150.0, 1.0 / 12_000.0
    rep = check_feasibility(clothoid_piece(length_m, c), rascal)
    bank = [v for v in rep.violations if v.kind is LimitKind.BANK]
    assert len(bank) == 1 and not rep.feasible
    s_star = G_MPS2 * math.tan(rascal.max_bank_rad) / V**2 / c
    assert bank[0].start_m == pytest.approx(s_star, abs=0.05)
    assert bank[0].end_m == pytest.approx(rep.length_m, abs=1e-6)
    assert bank[0].peak == pytest.approx(math.atan(V**2 * c * length_m / G_MPS2), rel=1e-3)


def test_clothoid_roll_rate_and_aileron_violations_match_closed_forms(rascal):
    """Steep clothoid: p = A cos^2 phi and delta_a = p_dot + p exceed their limits from s = 0.

    A = V^3 c / g, p_dot = -2 A^2 tan(phi) cos^4(phi); with tau = 1 s and L_delta_a = -L_p = 1
    Eq. 1 gives delta_a = p_dot + p. Each interval ends at its closed-form crossing.
    """
    length_m, c = 30.0, 1.0 / 1000.0
    rep = check_feasibility(clothoid_piece(length_m, c), rascal)
    roll = [v for v in rep.violations if v.kind is LimitKind.ROLL_RATE]
    ail = [v for v in rep.violations if v.kind is LimitKind.AILERON]
    assert len(roll) == 1 and len(ail) == 1
    a = V**3 * c / G_MPS2
    s_end = math.sqrt(a / rascal.max_roll_rate_radps - 1.0) * G_MPS2 / (V**2 * c)
    assert roll[0].start_m == pytest.approx(0.0, abs=1e-9)
    assert roll[0].end_m == pytest.approx(s_end, rel=2e-3)
    assert roll[0].peak == pytest.approx(a, rel=2e-3)

    def aileron_minus_limit(phi):
        cos = math.cos(phi)
        return a * cos**2 - 2 * a * a * math.tan(phi) * cos**4 - rascal.max_aileron_radps

    phi_end = brentq(aileron_minus_limit, 0.0, 0.5)
    assert ail[0].start_m == pytest.approx(0.0, abs=1e-9)
    assert ail[0].end_m == pytest.approx(G_MPS2 * math.tan(phi_end) / (V**2 * c), rel=5e-3)
    assert ail[0].peak == pytest.approx(a, rel=2e-3)


# -- independent references ------------------------------------------------------------------

def _paper_reference(cp: np.ndarray, tau: np.ndarray, v: float):
    """kappa, phi, p by scipy BSpline and the paper's time-derivative forms (Eqs. 11-13).

    tau_dot = V / |r'|; x_dot = r' tau_dot, x_ddot = r'' tau_dot^2 + r' tau_ddot, ...
    Eq. 13 is used in its exact time-derivative form; where the paper prints (x_dd x_dd + y_dd y_dd)
    the derivative of Eq. 12 gives (x_d x_dd + y_d y_dd), which vanishes at constant speed.
    """
    b = BSpline(KNOTS, cp, 4)
    r1, r2, r3 = (b(tau, nu=k) for k in (1, 2, 3))
    w = np.hypot(r1[:, 0], r1[:, 1])
    d12 = np.sum(r1 * r2, axis=1)
    g0 = v / w
    g1 = -v * d12 / w**3
    g2 = -v * (np.sum(r2 * r2, axis=1) + np.sum(r1 * r3, axis=1)) / w**3 + 3 * v * d12**2 / w**5
    td, tdd, tddd = g0, g1 * g0, (g2 * g0 + g1**2) * g0
    xd = r1 * td[:, None]
    xdd = r2 * (td**2)[:, None] + r1 * tdd[:, None]
    xddd = r3 * (td**3)[:, None] + 3 * r2 * (td * tdd)[:, None] + r1 * tddd[:, None]
    n = xd[:, 0] * xdd[:, 1] - xd[:, 1] * xdd[:, 0]
    sp2 = xd[:, 0] ** 2 + xd[:, 1] ** 2
    kappa = n / sp2**1.5  # Eq. 11
    arg = n / (G_MPS2 * np.sqrt(sp2))
    phi = np.arctan(arg)  # Eq. 12
    p = (1 / (1 + arg**2)) * (1 / (G_MPS2 * np.sqrt(sp2))) * (
        -n * np.sum(xd * xdd, axis=1) / sp2 - xd[:, 1] * xddd[:, 0] + xd[:, 0] * xddd[:, 1])
    return kappa, phi, p, td


def _wavy_control_points(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(60.0, 140.0, 12)) - 100.0
    y = rng.uniform(-80.0, 80.0, 12)
    return np.c_[x, y]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kernel_matches_scipy_and_the_papers_time_derivatives(rascal, seed):
    """kappa, phi, p (Eqs. 11-13) and delta_a (Eq. 1, by differencing p) against scipy."""
    cp = _wavy_control_points(seed)
    piece = SplinePiece(4, KNOTS, cp)
    tau = np.linspace(0.05, 7.95, 157)
    tau = tau[np.abs(tau - np.round(tau)) > 1e-3]  # delta_a jumps at knots, as r'''' does
    q = _quantities(piece, tau, rascal)
    kappa, phi, p, td = _paper_reference(cp, tau, V)
    np.testing.assert_allclose(q.curvature_per_m, kappa, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(q.bank_rad, phi, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(q.roll_rate_radps, p, rtol=1e-8, atol=1e-12)
    h = 1e-5  # central difference of p in tau, times tau_dot: p_dot (spans are C3 inside)
    dp = (_paper_reference(cp, tau + h, V)[2] - _paper_reference(cp, tau - h, V)[2]) / (2 * h)
    aileron = (dp * td - rascal.roll_damping_per_s * p) / rascal.roll_control_per_s
    np.testing.assert_allclose(q.aileron_radps, aileron, rtol=1e-5, atol=1e-8)


def test_aileron_command_flies_the_spline_through_eqs_1_to_5(rascal):
    """Feeding delta_a(t) into Eqs. 1-5 from the kernel's initial state retraces the curve."""
    piece = SplinePiece(4, KNOTS, _wavy_control_points(3) * [1.0, 2.5])
    duration_s, dt, n_sub = 20.0, 0.005, 64
    # the aileron held over each step is its mean there: delta_a jumps at knots
    t_sub = (np.arange(int(duration_s / dt) + 1)[:, None]
             + (np.arange(n_sub) + 0.5)[None, :] / n_sub) * dt
    da = _quantities(piece, piece.param_at_length(V * t_sub.ravel()), rascal).aileron_radps
    da = da.reshape(t_sub.shape).mean(axis=1)
    q0 = _quantities(piece, [0.0], rascal)
    x0 = [q0.roll_rate_radps[0], q0.bank_rad[0], q0.heading_rad[0], *piece.start_ne_m]
    t, states = simulate(np.array(x0), lambda tk, _s: da[int(round(tk / dt))], duration_s, dt,
                         rascal)
    q = _quantities(piece, piece.param_at_length(V * t), rascal)
    assert np.max(np.abs(states[:, 1] - q.bank_rad)) < 1e-5
    assert np.max(np.abs(states[:, 0] - q.roll_rate_radps)) < 1e-5
    err = np.hypot(*(states[:, 3:5] - piece.position_at_length(V * t)).T)
    assert np.max(err) < 1e-3, np.max(err)


# -- peak refinement -------------------------------------------------------------------------

def _abs3(piece, tau, rascal) -> np.ndarray:
    q = _quantities(piece, np.atleast_1d(tau), rascal)
    return np.abs(np.stack([q.curvature_per_m, q.roll_rate_radps, q.aileron_radps], axis=1))


def _dense_max(piece, rascal, per_span: int, *, polish: bool = False) -> np.ndarray:
    """Max |kappa|, |p|, |delta_a| on a uniform grid per span (one-sided limits at the knots).

    With ``polish`` each span's grid maximum is polished by scipy's bounded Brent search.
    """
    best = np.zeros(3)
    for a, b in zip(KNOTS[4:12], KNOTS[5:13], strict=True):
        t = np.linspace(a, np.nextafter(b, a), per_span + 1)
        f = _abs3(piece, t, rascal)
        best = np.maximum(best, f.max(axis=0))
        if polish:
            for j, i in enumerate(np.argmax(f, axis=0)):
                lo, hi = t[max(i - 1, 0)], t[min(i + 1, t.size - 1)]
                res = minimize_scalar(lambda x, j=j: -_abs3(piece, x, rascal)[0, j],
                                      bounds=(lo, hi), method="bounded",
                                      options={"xatol": 1e-12})
                best[j] = max(best[j], -res.fun)
    return best


def _sharp_corner_piece() -> SplinePiece:
    x = np.array([0, 100, 200, 300, 400, 500, 507, 499, 400, 300, 200, 100], float)
    y = np.array([0, 0, 0, 0, 0, 0, 1.0, 6.5, 6, 6, 6, 6], float)
    return SplinePiece(4, KNOTS, np.c_[x, y])


def test_refinement_recovers_a_peak_the_coarse_grid_misses(rascal):
    """With 4 samples per span the grid misses the roll-rate peak by >15%; refinement finds it."""
    piece = _sharp_corner_piece()
    grid = _dense_max(piece, rascal, 4)
    ref = _dense_max(piece, rascal, 20_000, polish=True)
    rep = check_feasibility(piece, rascal, samples_per_span=4, max_spacing_m=math.inf)
    got = np.array([rep.max_curvature_per_m, rep.max_roll_rate_radps, rep.max_aileron_radps])
    assert grid[1] < 0.85 * ref[1] and grid[0] < 0.95 * ref[0]
    # the dense grid is a lower bound; the refined maximum sits on or just above it
    np.testing.assert_array_less(ref * (1 - 1e-12), got)
    np.testing.assert_allclose(got, ref, rtol=1e-8)


@settings(deadline=None, max_examples=10)
@given(seed=st.integers(0, 10_000))
def test_refined_maxima_match_a_dense_reference(seed):
    """Default sampling + refinement agrees with a 20 000-per-span grid to 1e-9 relative."""
    rascal = airframe_preset("rascal")
    piece = SplinePiece(4, KNOTS, _wavy_control_points(seed))
    ref = _dense_max(piece, rascal, 20_000, polish=True)
    rep = check_feasibility(piece, rascal)
    got = np.array([rep.max_curvature_per_m, rep.max_roll_rate_radps, rep.max_aileron_radps])
    np.testing.assert_array_less(ref * (1 - 1e-12), got)
    np.testing.assert_allclose(got, ref, rtol=1e-9)


# -- junctions, speed, degenerate curves ------------------------------------------------------

def _split_line(n_pieces: int = 2):
    pieces = []
    for k in range(n_pieces):
        x = 1000.0 * k + np.linspace(0.0, 1000.0, 12)
        pieces.append(SplinePiece(4, KNOTS, np.c_[x, np.zeros(12)]))
    return pieces


def test_continuous_junctions_report_zero_jumps(rascal):
    """Collinear straight pieces: junction jumps are zero and the trajectory is feasible."""
    rep = check_feasibility(Trajectory(tuple(_split_line(3)), V), rascal)
    assert len(rep.junctions) == 2 and rep.feasible
    for j in rep.junctions:
        assert j.gap_m < 1e-12 and abs(j.heading_jump_rad) < 1e-12
        assert abs(j.bank_jump_rad) < 1e-12
    assert rep.junctions[1].at_m == pytest.approx(2000.0)


def test_bank_jump_at_a_junction_is_infeasible(rascal):
    """A straight leg followed by an arc steps the bank: BANK_JUMP at the junction."""
    line = SplinePiece(4, KNOTS, np.c_[np.linspace(-300.0, 0.0, 12), np.zeros(12)])
    rep = check_feasibility(Trajectory((line, circle_piece(200.0)), V), rascal)
    jumps = [v for v in rep.violations if v.kind is LimitKind.BANK_JUMP]
    assert not rep.feasible and len(jumps) == 1
    assert jumps[0].start_m == pytest.approx(line.length_m)
    assert jumps[0].peak == pytest.approx(math.atan(V**2 / (G_MPS2 * 200.0)), rel=1e-2)
    assert jumps[0].limit == BANK_JUMP_TOL_RAD
    assert abs(rep.junctions[0].heading_jump_rad) < 1e-3


def test_speed_outside_the_band_is_a_violation(rascal):
    """Checking at 35 m/s, above the Rascal's 28 m/s, adds a SPEED violation."""
    rep = check_feasibility(Trajectory(tuple(_split_line(1)), V), rascal, speed_mps=35.0)
    assert [v.kind for v in rep.violations] == [LimitKind.SPEED] and rep.speed_mps == 35.0


def test_bank_at_higher_speed_scales_with_v_squared(rascal):
    """The same arc flown faster banks more: tan(phi) = V^2 kappa / g."""
    piece = circle_piece(300.0)
    slow = check_feasibility(piece, rascal, speed_mps=18.0)
    fast = check_feasibility(piece, rascal, speed_mps=27.0)
    assert math.tan(fast.max_bank_rad) / math.tan(slow.max_bank_rad) == pytest.approx(
        (27.0 / 18.0) ** 2, rel=1e-9)


def test_a_cusp_counts_as_infeasible(rascal):
    """Vanishing parametric speed (repeated control points) gives non-finite curvature."""
    cp = np.c_[np.r_[0.0, 0.0, 0.0, 0.0, np.linspace(50.0, 400.0, 8)], np.r_[0, 0, 0, 0,
                                                                              np.full(8, 30.0)]]
    rep = check_feasibility(SplinePiece(4, KNOTS, cp), rascal)
    assert not rep.feasible and math.isinf(rep.max_curvature_per_m)


def test_bad_arguments_raise_input_error(rascal):
    """Wrong types and out-of-range sampling options name their field."""
    piece = circle_piece(200.0)
    with pytest.raises(InputError, match="trajectory"):
        check_feasibility(np.zeros((12, 2)), rascal)
    with pytest.raises(InputError, match="samples_per_span"):
        check_feasibility(piece, rascal, samples_per_span=1)
    with pytest.raises(InputError, match="speed_mps"):
        check_feasibility(piece, rascal, speed_mps=-1.0)


def test_roll_rate_step_at_a_c2_junction_is_reported_and_strict_mode_rejects_it(rascal):
    """Line then clothoid (kappa = c s): C2 junction whose roll rate steps by V^3 c / g."""
    c = 1.0 / 45_000.0
    line = SplinePiece(4, KNOTS, np.c_[np.linspace(-300.0, 0.0, 12), np.zeros(12)])
    traj = Trajectory((line, clothoid_piece(200.0, c)), V)
    rep = check_feasibility(traj, rascal)
    jump = rep.junctions[0]
    assert abs(jump.bank_jump_rad) < BANK_JUMP_TOL_RAD and abs(jump.heading_jump_rad) < 1e-3
    assert jump.roll_rate_jump_radps == pytest.approx(V**3 * c / G_MPS2, rel=2e-2)
    assert rep.feasible
    strict = check_feasibility(traj, rascal, strict_junctions=True)
    assert [v.kind for v in strict.violations] == [LimitKind.ROLL_RATE_JUMP]
    assert not strict.feasible
