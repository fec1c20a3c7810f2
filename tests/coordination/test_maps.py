"""Tests of the coordination maps (docs/background.md Sec. 2.1, the paper's segmentation)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aerospline.coordination.maps import (
    coordination_maps,
    coordination_state,
    desired_speed_at,
    nominal_length_at,
    segment_index,
    segment_progress,
)
from aerospline.errors import InfeasibleError, InputError


@pytest.fixture
def two_vehicle_maps():
    """Two vehicles, three 20/30/15 s segments; the second drops out after two."""
    return coordination_maps([[440.0, 600.0, 300.0], [400.0, 750.0]], [20.0, 30.0, 15.0])


def test_desired_speed_is_length_over_duration(two_vehicle_maps):
    """v_d,i,k = L_i,k / T_k, NaN after a vehicle's last segment."""
    v = two_vehicle_maps.desired_speed_mps
    np.testing.assert_allclose(v[0], [22.0, 20.0, 20.0])
    np.testing.assert_allclose(v[1, :2], [20.0, 25.0])
    assert np.isnan(v[1, 2])


def test_xi_at_segment_ends_is_common_time(two_vehicle_maps):
    """Every vehicle's xi equals the common mission time at each of its segment ends."""
    m = two_vehicle_maps
    cum = m.cumulative_length_m
    for k in range(3):
        ell = np.array([cum[0, k], cum[1, min(k, 2)]])
        xi = coordination_state(m, ell)
        assert xi[0] == pytest.approx(m.segment_start_s[k])
        if k <= 2:
            assert xi[1] == pytest.approx(m.segment_start_s[k])


def test_xi_piecewise_linear_against_interp(two_vehicle_maps):
    """eta_i matches np.interp of (cumulative length, cumulative time) inside the path."""
    m = two_vehicle_maps
    rng = np.random.default_rng(1)
    for _ in range(50):
        ell = rng.uniform(0, m.total_length_m)
        xi = coordination_state(m, ell)
        ref0 = np.interp(ell[0], m.cumulative_length_m[0], m.segment_start_s)
        ref1 = np.interp(ell[1], m.cumulative_length_m[1, :3], m.segment_start_s[:3])
        np.testing.assert_allclose(xi, [ref0, ref1], atol=1e-9)


def test_xi_extrapolates_past_end(two_vehicle_maps):
    """Past its end a vehicle's xi keeps running at its last desired speed."""
    m = two_vehicle_maps
    xi = coordination_state(m, m.total_length_m + 50.0)
    np.testing.assert_allclose(xi, [65.0 + 50 / 20.0, 50.0 + 50 / 25.0])


@settings(deadline=None, max_examples=30)
@given(st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2))
def test_nominal_length_inverts_eta(fracs):
    """l_d,i(eta_i(l)) = l for lengths on the path."""
    m = coordination_maps([[440.0, 600.0, 300.0], [400.0, 750.0]], [20.0, 30.0, 15.0])
    ell = np.array(fracs) * m.total_length_m
    xi = coordination_state(m, ell)
    back = np.array([nominal_length_at(m, xi[i])[i] for i in range(2)])
    np.testing.assert_allclose(back, ell, atol=1e-9)


def test_desired_speed_at_follows_segments(two_vehicle_maps):
    """v_d(xi) picks the segment holding xi, and the last one past the end."""
    m = two_vehicle_maps
    np.testing.assert_allclose(desired_speed_at(m, np.array([10.0, 10.0])), [22.0, 20.0])
    np.testing.assert_allclose(desired_speed_at(m, np.array([55.0, 55.0])), [20.0, 25.0])
    np.testing.assert_allclose(desired_speed_at(m, np.array([-3.0, 99.0])), [22.0, 25.0])


def test_segment_progress_tau_prime(two_vehicle_maps):
    """tau' runs 0..1 across each segment (Fig. 12)."""
    k, f = segment_progress(two_vehicle_maps, np.array([440.0 + 300.0, 200.0]))
    assert k.tolist() == [1, 0]
    np.testing.assert_allclose(f, [0.5, 0.5])
    assert segment_index(two_vehicle_maps, np.array([0.0, 1e9])).tolist() == [0, 1]


def test_speed_band_violation_is_infeasible():
    """A desired speed outside [v_min, v_max] names the segment."""
    with pytest.raises(InfeasibleError, match=r"segment_lengths_m\[1\]\[0\]"):
        coordination_maps([[200.0], [400.0]], [10.0], min_speed_mps=17.0, max_speed_mps=28.0)


@pytest.mark.parametrize("lengths, durations, field", [
    ([[100.0]], [0.0], "segment_durations_s"),
    ([[100.0, 5.0]], [10.0], r"segment_lengths_m\[0\]"),
    ([[-1.0]], [10.0], r"segment_lengths_m\[0\]"),
    ([], [10.0], "segment_lengths_m"),
])
def test_bad_input_names_field(lengths, durations, field):
    """Malformed maps raise InputError naming the field."""
    with pytest.raises(InputError, match=field):
        coordination_maps(lengths, durations)
