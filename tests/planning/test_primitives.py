"""Contract tests every motion-primitive set passes (docs/background.md Sec. 3)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from aerospline.model import airframe_preset
from aerospline.planning import primitives as prim
from aerospline.planning.lattice import airframe_for_radius
from aerospline.planning.primitives import HEADINGS_16, LatticeSpec, primitive_set
from aerospline.units import G_MPS2

RASCAL = airframe_preset("rascal")
SETS = {
    "rascal-25m": (RASCAL, LatticeSpec(25.0)),
    "nfz-50m": (airframe_for_radius(22.0, 150.0), LatticeSpec(50.0)),
    "slow-roll-full-limits": (replace(RASCAL, roll_time_constant_s=3.0),
                              LatticeSpec(40.0, limit_fraction=1.0, turn_bins=(2, 4),
                                          sample_dt_s=0.05)),
}


@pytest.fixture(params=sorted(SETS), scope="module")
def pset(request):
    """Each primitive set of the contract (through the disk cache, as the planner gets it)."""
    af, spec = SETS[request.param]
    return primitive_set(af, spec)


def test_end_states_on_the_lattice(pset):
    """Every primitive starts at the origin and ends on a grid point with its lattice heading."""
    res = pset.spec.resolution_m
    for k in range(len(pset)):
        s = pset.samples_of(k)
        assert np.array_equal(s[0, 1:3], [0.0, 0.0])
        assert s[0, 3] == pytest.approx(HEADINGS_16[pset.start_heading[k]], abs=1e-12)
        assert np.allclose(s[-1, 1:3], pset.end_cell[k] * res, atol=1e-9)
        assert np.mod(s[-1, 3], 2 * np.pi) == pytest.approx(HEADINGS_16[pset.end_heading[k]],
                                                            abs=1e-9)


def test_headings_wrapped_and_level_roll_at_ends(pset):
    """Heading indices lie in [0, 16); bank and roll rate are zero at both ends."""
    assert pset.start_heading.min() >= 0 and pset.start_heading.max() < 16
    assert pset.end_heading.min() >= 0 and pset.end_heading.max() < 16
    assert np.all((HEADINGS_16 >= 0) & (HEADINGS_16 < 2 * np.pi))
    for k in range(len(pset)):
        s = pset.samples_of(k)
        assert np.allclose(s[[0, -1], 4:6], 0.0, atol=1e-7)


def test_limits_respected_along_every_primitive(pset):
    """|phi| <= phi_max, |p| <= p_max and kappa <= 1 / r_min at every sample."""
    af = pset.airframe
    s = pset.samples
    assert np.abs(s[:, 4]).max() <= af.max_bank_rad * pset.spec.limit_fraction + 1e-12
    assert np.abs(s[:, 5]).max() <= af.max_roll_rate_radps + 1e-12
    kappa = G_MPS2 * np.tan(np.abs(s[:, 4])) / af.speed_mps**2
    assert kappa.max() <= 1.0 / af.min_turn_radius_m + 1e-12


def test_samples_follow_the_dynamics(pset):
    """Positions advance at V and the heading at g tan(phi) / V between samples (Eqs. 3-5)."""
    v = pset.airframe.speed_mps
    for k in range(0, len(pset), 7):
        s = pset.samples_of(k)
        dt = np.diff(s[:, 0])
        assert np.all(dt > 0)
        step = np.hypot(*np.diff(s[:, 1:3], axis=0).T)
        assert np.allclose(step, v * dt, rtol=1e-4)
        rate = G_MPS2 * np.tan(0.5 * (s[1:, 4] + s[:-1, 4])) / v
        assert np.allclose(np.diff(s[:, 3]), rate * dt, atol=1e-4)  # trapezoid, dt <= 0.05 s
        assert pset.duration_s[k] == pytest.approx(s[-1, 0])
        assert pset.length_m[k] == pytest.approx(v * s[-1, 0])


def test_every_heading_has_straights_and_turns_both_ways(pset):
    """Each heading has its straights and left and right turns."""
    for h in range(16):
        ks = pset.from_heading(h)
        dh = (pset.end_heading[ks] - h) % 16
        assert 0 in dh and set(dh) & {1, 2} and set(dh) & {14, 15}


def test_disk_cache_round_trip(tmp_path, monkeypatch):
    """A set is written once to $AEROSPLINE_CACHE, read back identical, keyed by the airframe."""
    monkeypatch.setenv("AEROSPLINE_CACHE", str(tmp_path))
    monkeypatch.setattr(prim, "_MEMORY", {})
    spec = LatticeSpec(60.0, turn_bins=(1,))
    a = primitive_set(RASCAL, spec)
    files = list((tmp_path / "primitives").glob("*.npz"))
    assert len(files) == 1
    monkeypatch.setattr(prim, "_MEMORY", {})
    b = primitive_set(RASCAL, spec)
    assert np.array_equal(a.samples, b.samples) and np.array_equal(a.end_cell, b.end_cell)
    assert prim.cache_key(RASCAL, spec) != prim.cache_key(RASCAL.with_speed(25.0), spec)
    assert prim.cache_key(RASCAL, spec) != prim.cache_key(RASCAL, replace(spec, resolution_m=50))


def test_bad_spec():
    """Bad lattice settings raise InputError naming the field."""
    from aerospline.errors import InputError

    with pytest.raises(InputError, match="resolution_m"):
        LatticeSpec(-1.0)
    with pytest.raises(InputError, match="limit_fraction"):
        LatticeSpec(limit_fraction=1.5)


def _chain(pset, ids):
    pts, pos = [], np.zeros(2)
    for k in ids:
        s = pset.samples_of(k)[:, 1:3] + pos
        pts.append(s if not pts else s[1:])
        pos = pos + pset.end_cell[k] * pset.spec.resolution_m
    return np.vstack(pts)


@pytest.mark.parametrize(("preset", "resolution_m"),
                         [("rascal", 25.0), ("rascal", 50.0), ("j3cub", 25.0), ("j3cub", 50.0)])
def test_fitted_chain_passes_the_trajectory_core_feasibility_check(preset, resolution_m):
    """Random chains of six primitives, fitted by the trajectory core's fit_feasible, pass its
    feasibility check (bank, roll rate, aileron)."""
    from aerospline.model import airframe_preset
    from aerospline.spline.flyable import fit_feasible

    af = airframe_preset(preset)
    pset = primitive_set(af, LatticeSpec(resolution_m))
    rng = np.random.default_rng(3)
    verdicts = []
    for _ in range(8):
        h, ids = 0, []
        for _ in range(6):
            k = int(rng.choice(pset.from_heading(h)))
            ids.append(k)
            h = int(pset.end_heading[k])
        _, rep = fit_feasible(_chain(pset, ids)[::2], af)
        verdicts.append(rep.feasible)
    assert all(verdicts), f"feasible chains: {verdicts}"


def test_smoothstep_roll_meets_its_limits_and_eq1():
    """A smoothstep roll of the shortest duration reaches the bank with p = 0 and keeps |p| and
    the Eq. 1 aileron within the fraction of the limits, one of them reached."""
    af = RASCAL
    for dphi, frac in ((math.radians(24), 0.8), (math.radians(5), 0.5)):
        t = prim.roll_time_s(dphi, af, frac)
        x = np.linspace(0.0, 1.0, 20001)  # finer than the solver's grid
        s, ds, dds = prim._smoothstep(x)
        p = dphi * ds / t
        aileron = dphi * (dds / t**2 - af.roll_damping_per_s * ds / t) / af.roll_control_per_s
        assert s[-1] == pytest.approx(1.0) and p[0] == 0.0 and p[-1] == pytest.approx(0.0)
        ratio = max(np.abs(p).max() / af.max_roll_rate_radps,
                    np.abs(aileron).max() / af.max_aileron_radps)
        assert ratio == pytest.approx(frac, rel=1e-5)
        # Eq. 1 holds: p' = L_p p + L_da delta_a, with p' from finite differences of p
        dp = np.gradient(p, x * t)
        resid = dp - (af.roll_damping_per_s * p + af.roll_control_per_s * aileron)
        assert np.abs(resid[5:-5]).max() < 1e-3 * np.abs(dp).max()


