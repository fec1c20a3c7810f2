"""Knots and basis (App. A) against the paper and scipy.interpolate.BSpline."""

import numpy as np
import pytest
import scipy.interpolate as si
from hypothesis import given
from hypothesis import strategies as st

from aerospline.errors import InputError
from aerospline.spline import SplinePiece, basis, clamped_uniform_knots


def test_paper_knot_vector():
    """Sec. 6.2.1: 12 control points, quartic."""
    expected = [0, 0, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 8, 8, 8, 8]
    assert clamped_uniform_knots(4, 12).tolist() == expected


def test_paper_six_point_example():
    """App. A: six control points, quartic."""
    assert clamped_uniform_knots(4, 6).tolist() == [0, 0, 0, 0, 0, 1, 2, 2, 2, 2, 2]


def test_knots_reject_too_few_points():
    """Fewer control points than degree + 1 is an InputError naming the field."""
    with pytest.raises(InputError, match="control_points"):
        clamped_uniform_knots(4, 4)


@pytest.mark.parametrize("degree,n_ctrl", [(4, 12), (3, 8), (4, 5), (5, 14), (2, 3)])
@pytest.mark.parametrize("nu", [0, 1, 2, 3, 4])
def test_design_matrix_matches_scipy(degree, n_ctrl, nu):
    """Basis values and derivatives equal scipy's BSpline to 1e-12."""
    t = clamped_uniform_knots(degree, n_ctrl)
    tau = np.linspace(0, t[-1], 997)
    ours = basis.design_matrix(tau, t, degree, nu)
    ref = np.stack([si.BSpline(t, np.eye(n_ctrl)[m], degree)(tau, nu=nu) for m in range(n_ctrl)],
                   axis=1)
    assert np.abs(ours - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max())


@pytest.mark.parametrize("nu", [0, 1, 2, 3, 4])
def test_matrix_form_equals_tables(nu):
    """The paper's matrix form (Eqs. A.3-A.6, B.4-B.5) equals the per-span tables."""
    t = clamped_uniform_knots()
    for tau in np.linspace(0, 8, 61):
        i, vals = basis.basis_matrix_form(tau, t, 4, nu)
        row = basis.design_matrix([tau], t, 4, nu)[0]
        np.testing.assert_allclose(vals, row[i - 4:i + 1], atol=1e-13)


@given(st.lists(st.floats(0.0, 8.0), min_size=1, max_size=50))
def test_partition_of_unity(taus):
    """The basis sums to one everywhere on [0, tau_max] (App. A)."""
    m = basis.design_matrix(np.array(taus), clamped_uniform_knots(), 4)
    np.testing.assert_allclose(m.sum(axis=1), 1.0, atol=1e-14)
    assert (m >= -1e-15).all()


@given(st.integers(0, 2**32 - 1))
def test_endpoints_interpolate_control_points(seed):
    """A clamped curve starts at its first and ends at its last control point."""
    p = np.random.default_rng(seed).normal(size=(12, 2)) * 1000
    piece = SplinePiece(4, clamped_uniform_knots(), p)
    ends = piece.position([0.0, 8.0])
    np.testing.assert_allclose(ends, p[[0, -1]], atol=1e-9)


def test_positions_and_derivatives_match_scipy():
    """Curve position and derivatives 1-4 equal scipy's BSpline."""
    t = clamped_uniform_knots()
    p = np.random.default_rng(3).normal(size=(12, 2)) * 500
    piece = SplinePiece(4, t, p)
    tau = np.linspace(0, 8, 2001)
    d = piece.derivatives(tau, 4)
    bs = si.BSpline(t, p, 4)
    for nu in range(5):
        ref = bs(tau, nu=nu)
        assert np.abs(d[:, nu] - ref).max() <= 1e-12 * np.abs(ref).max()
    np.testing.assert_allclose(piece.position(tau), bs(tau), rtol=0, atol=1e-9)


def test_piece_rejects_bad_input():
    """NaN control points and wrong knot counts are InputErrors naming the field."""
    t = clamped_uniform_knots()
    p = np.zeros((12, 2))
    p[3, 0] = np.nan
    with pytest.raises(InputError, match="control_points"):
        SplinePiece(4, t, p)
    with pytest.raises(InputError, match="knots"):
        SplinePiece(4, t[:-1], np.zeros((12, 2)))
    with pytest.raises(InputError, match="control_points"):
        SplinePiece(4, t, np.zeros((12, 3)))
