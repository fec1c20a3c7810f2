"""Curvature smoothing of planner paths (roll-rate bounded turn entries)."""

import numpy as np
import pytest

from aerospline.errors import InputError
from aerospline.planning.dubins import dubins_path
from aerospline.planning.smoothing import max_curvature_rate, smooth_curvature


def _curvature(p):
    d = np.diff(p, axis=0)
    h = np.hypot(*d.T)
    psi = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return np.diff(psi) / h[1:], h


def test_step_becomes_bounded_ramp_and_anchors_hold():
    """A Dubins straight-arc-straight gets |dkappa/ds| within budget; ends and anchors exact."""
    raw = dubins_path((0.0, 0.0, 0.0), (1500.0, 800.0, np.pi / 2), 150.0).sample(2.0)[:, :2]
    rate = max_curvature_rate(22.0, np.radians(22.5), np.radians(20))
    mid = raw.shape[0] // 2
    out, rows = smooth_curvature(raw, rate, anchors=[mid], step_m=2.0, start_heading_rad=0.0)
    np.testing.assert_allclose(out[0], raw[0], atol=1e-9)
    np.testing.assert_allclose(out[-1], raw[-1], atol=1e-6)
    np.testing.assert_allclose(out[rows[mid]], raw[mid], atol=1e-6)
    k, h = _curvature(out)
    dk = np.abs(np.diff(k)) / h[1:-1]
    k_raw, h_raw = _curvature(raw)
    dk_raw = np.abs(np.diff(k_raw)) / h_raw[1:-1]
    assert dk_raw.max() > 5 * rate  # the raw path has curvature steps
    assert dk.max() <= 1.5 * rate  # discretisation noise aside, the ramp keeps the budget
    assert np.hypot(*np.diff(out, axis=0).T).max() <= 2.0 + 1e-9
    import shapely

    assert shapely.LineString(raw).hausdorff_distance(shapely.LineString(out)) < 3.0


def test_bad_input_named():
    """A single point or a non-positive rate is an InputError naming the field."""
    with pytest.raises(InputError, match="points_ne_m"):
        smooth_curvature(np.zeros((1, 2)), 1e-4)
    with pytest.raises(InputError, match="max_curvature_rate"):
        smooth_curvature(np.array([[0.0, 0.0], [10.0, 0.0]]), 0.0)
