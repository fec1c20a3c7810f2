"""Tests of the Dubins kernels (docs/background.md Sec. 5)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from aerospline.errors import InputError
from aerospline.planning.dubins import (
    WORD_SIGNS,
    DubinsWord,
    dubins_length,
    dubins_path,
    dubins_word_lengths,
)

RHO = 100.0


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _integrate(q0, signs, lengths, rho):
    """Endpoint of a segment sequence by scipy ODE integration (independent of our kernels)."""
    q = np.array(q0, float)
    for sgn, ln in zip(signs, lengths, strict=True):
        if ln <= 0:
            continue
        sol = solve_ivp(lambda s, z, sg=sgn: [np.cos(z[2]), np.sin(z[2]), sg / rho],
                        (0.0, ln), q, rtol=1e-11, atol=1e-9)
        q = sol.y[:, -1]
    return q


def _center(q, sign, rho):
    return np.array([q[0] - sign * rho * np.sin(q[2]), q[1] + sign * rho * np.cos(q[2])])


def _csc_reference(q0, q1, s0, s1, rho):
    """Geometric CSC length from turning-circle tangents (slow reference)."""
    c0, c1 = _center(q0, s0, rho), _center(q1, s1, rho)
    dc = c1 - c0
    dist = np.hypot(*dc)
    phi_c = np.arctan2(dc[1], dc[0])
    if s0 == s1:
        straight, theta = dist, phi_c
    else:
        if abs(dist - 2 * rho) < 1e-6:
            return np.nan  # tangent circles: feasibility is decided by rounding
        if dist < 2 * rho:
            return np.inf
        straight = np.sqrt(dist**2 - 4 * rho**2)
        theta = phi_c + s0 * np.arctan2(2 * rho, straight)
    a0 = ((s0 * (theta - q0[2])) % (2 * np.pi)) * rho
    a1 = ((s1 * (q1[2] - theta)) % (2 * np.pi)) * rho
    return a0 + straight + a1


pose = st.tuples(st.floats(-600, 600), st.floats(-600, 600), st.floats(-np.pi, np.pi))


@settings(deadline=None, max_examples=20)
@given(pose, pose)
def test_every_word_reaches_the_goal_pose(q0, q1):
    """Each feasible word, integrated by scipy, ends on the goal pose."""
    lengths = dubins_word_lengths(q0, q1, RHO)[0]
    from aerospline.planning.dubins import _normalise, _word_tpq

    alpha, beta, d = _normalise(*q0, *q1, RHO)
    for w in range(6):
        if not np.isfinite(lengths[w]):
            continue
        t, p, q = _word_tpq(w, alpha, beta, d)
        end = _integrate(q0, WORD_SIGNS[w], np.array([t, p, q]) * RHO, RHO)
        assert np.allclose(end[:2], q1[:2], atol=1e-5)
        assert abs(_wrap(end[2] - q1[2])) < 1e-7


@settings(deadline=None, max_examples=60)
@given(pose, pose)
def test_csc_words_match_the_tangent_construction(q0, q1):
    """CSC lengths equal the geometric tangent-circle construction."""
    lengths = dubins_word_lengths(q0, q1, RHO)[0]
    for w, (s0, s1) in {DubinsWord.RSR: (1, 1), DubinsWord.LSL: (-1, -1),
                        DubinsWord.RSL: (1, -1), DubinsWord.LSR: (-1, 1)}.items():
        ref = _csc_reference(np.array(q0), np.array(q1), s0, s1, RHO)
        if np.isnan(ref):
            continue
        if np.isfinite(ref) and np.isfinite(lengths[w]):
            # an arc of exactly 0 or 2 pi is the same degenerate tangent: compare modulo 2 pi rho
            r = (lengths[w] - ref) % (2 * np.pi * RHO)
            assert min(r, 2 * np.pi * RHO - r) < 1e-6
        else:
            assert np.isfinite(ref) == np.isfinite(lengths[w])


@settings(deadline=None, max_examples=60)
@given(pose, pose)
def test_shortest_is_min_and_bounded_below_by_distance(q0, q1):
    """The shortest length is the minimum word and at least the straight-line distance."""
    length = dubins_length(q0, q1, RHO)
    assert length == pytest.approx(np.min(dubins_word_lengths(q0, q1, RHO)), abs=1e-9)
    assert length >= np.hypot(q1[0] - q0[0], q1[1] - q0[1]) - 1e-6


def test_closed_forms():
    """Straight line, half circle and a same-point full loop have their closed-form lengths."""
    assert dubins_length([0, 0, 0], [500, 0, 0], RHO) == pytest.approx(500.0)
    # U-turn to the right: half circle of radius rho, centre to the east (psi increasing).
    p = dubins_path([0, 0, 0], [0, 2 * RHO, np.pi], RHO)
    assert p.length_m == pytest.approx(np.pi * RHO)
    assert p.word in (DubinsWord.RSR, DubinsWord.RSL, DubinsWord.RLR)
    assert dubins_length([0, 0, 0], [0, 0, 0], RHO) == pytest.approx(0.0, abs=1e-9)


def test_sample_spacing_and_ends():
    """Samples are at most step apart, start and end on the poses, and stay on radius >= rho."""
    q0, q1 = np.array([10.0, -20.0, 0.3]), np.array([300.0, 250.0, -2.0])
    path = dubins_path(q0, q1, RHO)
    s = path.sample(2.0)
    steps = np.hypot(*np.diff(s[:, :2], axis=0).T)
    assert steps.max() <= 2.0 + 1e-9
    assert np.allclose(s[0], q0) and np.allclose(s[-1, :2], q1[:2])
    assert abs(_wrap(s[-1, 2] - q1[2])) < 1e-9
    assert steps.sum() <= path.length_m + 1e-6
    dpsi = np.abs(np.diff(s[:, 2]))  # heading change per sample: arc / rho at most
    assert np.all(dpsi * RHO <= path.length_m / (len(s) - 1) * (1 + 1e-9))


def test_vectorized_matches_scalar():
    """The (n, 3) call equals n scalar calls."""
    rng = np.random.default_rng(1)
    q0 = np.c_[rng.uniform(-300, 300, (20, 2)), rng.uniform(-3, 3, 20)]
    q1 = np.c_[rng.uniform(-300, 300, (20, 2)), rng.uniform(-3, 3, 20)]
    vec = dubins_length(q0, q1, RHO)
    assert vec.shape == (20,)
    assert np.allclose(vec, [dubins_length(a, b, RHO) for a, b in zip(q0, q1, strict=True)])


def test_bad_input_names_the_field():
    """Wrong shapes and radii raise InputError naming the argument."""
    with pytest.raises(InputError, match="q0"):
        dubins_length([0, 0], [1, 1, 0], RHO)
    with pytest.raises(InputError, match="rho_m"):
        dubins_length([0, 0, 0], [1, 1, 0], -1.0)
