"""Hull bounds of bank, roll rate and aileron; the certificate; the fit within the limits."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aerospline.model import airframe_preset
from aerospline.model.airframe import Airframe
from aerospline.spline import flyable
from aerospline.spline.bounds import (
    bound_limits,
    certify,
    certify_in_wind,
    check_in_wind,
    span_bounds,
    wind_span_bounds,
)
from aerospline.spline.feasibility import _abs_quantities, _Model, check_feasibility
from aerospline.spline.fit import fit_path
from aerospline.spline.fit_limits import fit_leg_within_limits
from aerospline.spline.knots import clamped_uniform_knots
from aerospline.spline.trajectory import SplinePiece, Trajectory

LEG = Path(__file__).resolve().parents[1] / "data" / "fit" / "close-subgoals-leg.json"


def _random_piece(rng, jitter_m: float = 3.0) -> SplinePiece:
    """A 12-point quartic along an arc of random length and curvature, control points jittered
    (up to ``jitter_m``): curvature that changes sign, roll-rate and aileron peaks inside spans."""
    step = rng.uniform(5.0, 40.0)
    kappa = rng.uniform(-0.012, 0.012)
    heading = kappa * step * np.arange(11)
    d = step * np.c_[np.cos(heading), np.sin(heading)]
    ctrl = np.vstack([[0.0, 0.0], np.cumsum(d, axis=0)])
    ctrl += rng.normal(0.0, rng.uniform(0.0, jitter_m), ctrl.shape)
    return SplinePiece._trusted(4, clamped_uniform_knots(), ctrl)


def test_the_bounds_hold_everywhere_on_every_span():
    """On 120 random pieces, the largest |kappa|, |p|, |delta_a| of a 4000-per-span grid never
    exceeds its span's bound (one pass, no refinement: the loosest bounds)."""
    af = airframe_preset("rascal")
    m = _Model(af.speed_mps, af.roll_damping_per_s, af.roll_control_per_s, None)
    rng = np.random.default_rng(7)
    ratios = []
    for _ in range(120):
        piece = _random_piece(rng)
        b = span_bounds(piece, af, refine=False)
        bounds = np.stack([b.curvature_per_m, b.roll_rate_radps, b.aileron_radps], axis=1)
        for s, (_, lo, hi) in enumerate(b.breaks):
            tau = np.linspace(lo, hi, 4001)
            tau[-1] = np.nextafter(hi, lo)  # the span's own left limit at its end
            true = _abs_quantities(piece, tau, m).max(axis=0)
            assert np.all(true <= bounds[s] * (1 + 1e-12)), (s, true, bounds[s])
            ratios.append(bounds[s] / true)
    # and they are bounds worth having: the median over-estimate is small
    assert np.all(np.median(ratios, axis=0) < [1.5, 2.5, 3.0])


def test_the_bounds_of_a_circle_are_its_curvature():
    """A piece fitted to a 200 m circle arc: the curvature bound is within 2 % of 1/200."""
    t = np.linspace(0.0, 1.2, 300)
    pts = 200.0 * np.c_[np.sin(t), 1 - np.cos(t)]
    piece = fit_path(pts, 0.05, pieces=1).trajectory.pieces[0]
    b = span_bounds(piece, airframe_preset("rascal"))
    assert 1 / 200 <= b.curvature_per_m.max() < 1.02 / 200


def test_a_certificate_is_a_feasible_check():
    """Whenever the certificate proves a random piece feasible, the exact check agrees, and a
    piece the check rejects never gets a certificate."""
    af = airframe_preset("rascal")
    rng = np.random.default_rng(11)
    proved = refused = 0
    for _ in range(60):
        traj = Trajectory((_random_piece(rng, 1.0),), af.speed_mps)
        cert = certify(traj, af)
        rep = check_feasibility(traj, af)
        if cert is not None:
            proved += 1
            assert rep.feasible and cert.certified and cert.feasible
            assert cert.max_aileron_radps >= rep.max_aileron_radps * (1 - 1e-12)
            assert cert.max_roll_rate_radps >= rep.max_roll_rate_radps * (1 - 1e-12)
            assert cert.max_bank_rad >= rep.max_bank_rad * (1 - 1e-12)
        if not rep.feasible:
            refused += 1
            assert cert is None
    assert proved >= 10 and refused >= 10  # both sides exercised


def test_a_certificate_needs_continuous_junctions():
    """Two feasible pieces with a heading step between them: no certificate."""
    af = airframe_preset("rascal")
    kn = clamped_uniform_knots()
    a = SplinePiece._trusted(4, kn, np.c_[np.linspace(0, 200, 12), np.zeros(12)])
    b = SplinePiece._trusted(4, kn, np.c_[200 + np.linspace(0, 200, 12), np.linspace(0, 30, 12)])
    assert certify(Trajectory((a,), af.speed_mps), af) is not None
    assert certify(Trajectory((a, b), af.speed_mps), af) is None


def _leg():
    doc = json.loads(LEG.read_text())
    frame = [(np.array(doc[k]["tangent"]), doc[k]["curvature_per_m"])
             for k in ("start_frame", "end_frame")]
    return np.array(doc["points_ne_m"]), frame[0], frame[1], airframe_preset(doc["airframe"])


def test_a_leg_between_close_sub_goals_is_fitted_within_the_limits():
    """The least-squares fit of a 140 m leg between close sub-goals asks for 1.4x the aileron
    authority; the fit with the limits as a constraint flies it, within 0.2 m of the path, and
    the independent check agrees."""
    q, start, end, af = _leg()
    plain = fit_path(q, 2.0, speed_mps=af.speed_mps, lookahead=False, end_frames=True,
                     start_frame=start, end_frame=end)
    rep = check_feasibility(plain.trajectory, af)
    assert not rep.feasible and rep.max_aileron_radps > 1.3 * af.max_aileron_radps
    fit, weight = fit_leg_within_limits(q, plain.break_indices, start, end, af, af.speed_mps,
                                        2.0, 12.0)
    assert fit is not None and weight > 0
    assert check_feasibility(fit.trajectory, af).feasible
    assert fit.max_deviation_m < 0.2 and fit.tolerance_met
    # the leg's ends keep the frames, so it joins its neighbours C2 as before
    d0 = fit.trajectory.pieces[0].derivatives([0.0], 1)[0, 1]
    assert np.allclose(d0 / np.hypot(*d0), start[0], atol=1e-9)


def test_fit_feasible_takes_the_constrained_fit_for_that_leg():
    """fit_feasible (default method) re-fits the leg within the limits and returns its
    certificate; the independent check agrees."""
    q, start, end, af = _leg()
    flyable.clear_fit_cache()
    fit, rep = flyable.fit_feasible(q, af, require=True)
    assert rep.feasible and rep.certified
    assert check_feasibility(fit.trajectory, af).feasible
    assert flyable.fit_stats()["fit within limits"] == 1


def test_an_airframe_too_weak_for_a_turn_gets_no_fit_within_limits():
    """A 60 m turn for a 20-degree-bank airframe: every weight of the ladder fails (smoothing
    cannot widen a turn beyond the path's tolerance), so None, and no certificate either."""
    af = Airframe("stiff", 20.0, 15.0, 25.0, math.radians(20), math.radians(10), 1.0)
    t = np.linspace(0, math.pi / 2, 50)
    q = np.c_[60 * np.sin(t), 60 * (1 - np.cos(t))]
    plain = fit_path(q, 2.0, speed_mps=af.speed_mps, lookahead=False, end_frames=True)
    fit, _ = fit_leg_within_limits(q, plain.break_indices, None, None, af, af.speed_mps, 2.0,
                                   12.0)
    assert fit is None
    assert certify(plain.trajectory, af) is None
    assert bound_limits(af, af.speed_mps)[0] < 1 / 60


@pytest.mark.parametrize("seed", [0, 1])
def test_the_certificate_of_planner_like_fits_matches_the_check(seed):
    """Fits of smooth random paths are certified, and the certificate's maxima exceed the
    check's by less than 5 % of each limit (the bounds are tight where it matters)."""
    af = airframe_preset("rascal")
    rng = np.random.default_rng(seed)
    s = np.arange(0.0, 1500.0, 4.0)
    kappa = 0.006 * np.sin(s / rng.uniform(150, 300))
    heading = np.cumsum(kappa) * 4.0
    q = np.c_[np.cumsum(4.0 * np.cos(heading)), np.cumsum(4.0 * np.sin(heading))]
    flyable.clear_fit_cache()
    fit, rep = flyable.fit_feasible(q, af)
    exact = check_feasibility(fit.trajectory, af)
    assert exact.feasible and rep.certified
    assert 0 <= rep.max_roll_rate_radps - exact.max_roll_rate_radps < 0.05 * af.max_roll_rate_radps
    assert 0 <= rep.max_aileron_radps - exact.max_aileron_radps < 0.05 * af.max_aileron_radps
    assert 0 <= rep.max_bank_rad - exact.max_bank_rad < 0.05 * af.max_bank_rad


# -- in wind -----------------------------------------------------------------------------------

@settings(deadline=None, max_examples=40)
@given(seed=st.integers(0, 10_000), wind_frac=st.floats(0.0, 0.5), wind_dir=st.floats(0, 6.3),
       gust_frac=st.floats(0.0, 0.2), gust_at=st.tuples(st.floats(0, 1), st.floats(0, 6.3)),
       jitter_m=st.floats(0.0, 3.0))
def test_the_wind_bounds_hold_for_every_wind_in_the_gust_disc(seed, wind_frac, wind_dir,
                                                              gust_frac, gust_at, jitter_m):
    """Random pieces, winds and gust margins: |tan phi|, |p|, |delta_a| and |kappa| of the exact
    wind-triangle formulas on a 600-per-span grid, in a wind anywhere in the gust disc, never
    exceed the bounds (one pass, no refinement: the loosest bounds)."""
    af = airframe_preset("rascal")
    piece = _random_piece(np.random.default_rng(seed), jitter_m)
    wind = wind_frac * af.speed_mps * np.array([math.cos(wind_dir), math.sin(wind_dir)])
    gust = gust_frac * af.speed_mps
    flown = wind + gust * gust_at[0] * np.array([math.cos(gust_at[1]), math.sin(gust_at[1])])
    b = wind_span_bounds(piece, af, wind, gust, refine=False)
    bounds = np.stack([b.tan_bank, b.roll_rate_radps, b.aileron_radps, b.curvature_per_m], 1)
    m = _Model(af.speed_mps, af.roll_damping_per_s, af.roll_control_per_s, flown)
    for s, (_, lo, hi) in enumerate(b.breaks):
        tau = np.linspace(lo, hi, 601)
        tau[-1] = np.nextafter(hi, lo)
        true = _abs_quantities(piece, tau, m)[:, :4].max(axis=0)  # tan, p, delta_a, kappa
        assert np.all(true <= bounds[s] * (1 + 1e-12)), (s, true, bounds[s])


def test_the_wind_bounds_at_zero_wind_are_the_still_air_bounds():
    af = airframe_preset("rascal")
    piece = _random_piece(np.random.default_rng(5))
    still = span_bounds(piece, af)
    calm = wind_span_bounds(piece, af, (0.0, 0.0))
    v = af.speed_mps
    np.testing.assert_allclose(calm.tan_bank, v * v * still.curvature_per_m / 9.80665,
                               rtol=1e-12)
    np.testing.assert_allclose(calm.roll_rate_radps, still.roll_rate_radps, rtol=1e-12)
    np.testing.assert_allclose(calm.aileron_radps, still.aileron_radps, rtol=1e-10)


def test_a_wind_certificate_is_a_wind_check():
    """Whenever the wind certificate proves a random piece feasible in a wind with gusts, the
    exact check in that wind agrees and its maxima are below the certificate's; a piece the
    check rejects never gets one."""
    af = airframe_preset("rascal")
    rng = np.random.default_rng(12)
    proved = refused = 0
    for _ in range(40):
        traj = Trajectory((_random_piece(rng, 1.0),), af.speed_mps)
        a = rng.uniform(0, 2 * math.pi)
        wind, gust = rng.uniform(0, 8) * np.array([math.cos(a), math.sin(a)]), rng.uniform(0, 3)
        cert = certify_in_wind(traj, af, wind, gust)
        rep = check_feasibility(traj, af, wind_ne_mps=wind, gust_mps=gust)
        if cert is not None:
            proved += 1
            assert rep.feasible and cert.certified and cert.feasible and cert.n_samples == 0
            assert cert.max_aileron_radps >= rep.max_aileron_radps * (1 - 1e-12)
            assert cert.max_roll_rate_radps >= rep.max_roll_rate_radps * (1 - 1e-12)
            assert cert.max_bank_rad >= rep.max_bank_rad * (1 - 1e-12)
            assert cert.min_ground_speed_mps <= rep.min_ground_speed_mps
            assert cert.max_ground_speed_mps >= rep.max_ground_speed_mps
            assert cert.gust_mps == gust and cert.wind_ne_mps == tuple(wind)
        if not rep.feasible:
            refused += 1
            assert cert is None
    assert proved >= 4 and refused >= 8  # both sides exercised


def test_no_wind_certificate_at_or_above_the_airspeed():
    af = airframe_preset("rascal")
    traj = Trajectory((_random_piece(np.random.default_rng(1), 0.0),), af.speed_mps)
    assert certify_in_wind(traj, af, (af.speed_mps - 1.0, 0.0), 1.0) is None


def test_the_wind_certificate_of_planner_like_fits_is_tight():
    """A smooth fit certified in still air is certified in 6 m/s wind with 1.5 m/s gusts, and
    the certificate exceeds the exact check's maxima by less than 10 % of each limit."""
    af = airframe_preset("rascal")
    rng = np.random.default_rng(0)
    s = np.arange(0.0, 1500.0, 4.0)
    kappa = 0.004 * np.sin(s / rng.uniform(150, 300))
    heading = np.cumsum(kappa) * 4.0
    q = np.c_[np.cumsum(4.0 * np.cos(heading)), np.cumsum(4.0 * np.sin(heading))]
    flyable.clear_fit_cache()
    fit, _ = flyable.fit_feasible(q, af)
    wind = 6.0 * np.array([math.cos(0.8), math.sin(0.8)])
    cert = certify_in_wind(fit.trajectory, af, wind, 1.5)
    exact = check_feasibility(fit.trajectory, af, wind_ne_mps=wind, gust_mps=1.5)
    assert cert is not None and exact.feasible
    for attr, lim in (("max_bank_rad", af.max_bank_rad),
                      ("max_roll_rate_radps", af.max_roll_rate_radps),
                      ("max_aileron_radps", af.max_aileron_radps)):
        gap = getattr(cert, attr) - getattr(exact, attr)
        assert 0 <= gap < 0.10 * lim, (attr, getattr(cert, attr), getattr(exact, attr))


@pytest.mark.parametrize("amplitude", [0.004, 0.008, 0.012, 0.02])
def test_check_in_wind_gives_the_exact_checks_verdict(amplitude):
    """Fits of paths with two gentle to over-tight turns, in 7 m/s wind with 2 m/s gusts: the
    piece-wise check (bounds, exact check on the rest) has the exact check's verdict, the same
    violation kinds, and maxima at or above the exact ones; pieces it proves are counted."""
    af = airframe_preset("rascal")
    s = np.arange(0.0, 2000.0, 4.0)
    kappa = amplitude * (np.exp(-((s - 500) / 60) ** 2) - np.exp(-((s - 1400) / 80) ** 2))
    heading = np.cumsum(kappa) * 4.0
    q = np.c_[np.cumsum(4.0 * np.cos(heading)), np.cumsum(4.0 * np.sin(heading))]
    traj = fit_path(q, 2.0, speed_mps=af.speed_mps, pieces=10).trajectory
    wind = 7.0 * np.array([math.cos(2.0), math.sin(2.0)])
    got = check_in_wind(traj, af, wind, 2.0)
    exact = check_feasibility(traj, af, wind_ne_mps=wind, gust_mps=2.0)
    assert got.feasible == exact.feasible
    assert {v.kind for v in got.violations} == {v.kind for v in exact.violations}
    assert got.max_bank_rad >= exact.max_bank_rad * (1 - 1e-12)
    assert got.max_roll_rate_radps >= exact.max_roll_rate_radps * (1 - 1e-12)
    assert got.max_aileron_radps >= exact.max_aileron_radps * (1 - 1e-12)
    assert 0 < got.n_certified_pieces <= len(traj.pieces)  # straight stretches are proven
    assert got.certified == (got.n_certified_pieces == len(traj.pieces))
    if not exact.feasible:  # the violations are the exact check's, to rounding
        for a, b in zip(got.violations, exact.violations, strict=True):
            assert a.kind is b.kind and abs(a.start_m - b.start_m) < 1e-6
            assert abs(a.end_m - b.end_m) < 1e-6 and abs(a.peak - b.peak) < 1e-9
