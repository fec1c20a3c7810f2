"""Smoke tests of the coordination figures (files written, non-empty)."""

import numpy as np
import pytest

from aerospline.coordination.segments import segment_table
from aerospline.model import airframe_preset
from aerospline.sim.simulate import SimConfig, WindModel, simulate_team
from aerospline.viz.coordination import (
    coordination_error_history,
    plot_coordination_error,
    plot_progress,
    plot_segments,
    plot_tracks,
    segment_progress_history,
)
from tests._plan_fixture import two_vehicle_plan


@pytest.fixture(scope="module")
def flown():
    """Fixture plan, its table and a 120 s coordinated flight in wind."""
    plan = two_vehicle_plan()
    table = segment_table(plan.trajectories(), plan.sub_goal_pieces())
    res = simulate_team(table.trajectories(), airframe_preset("rascal"),
                        maps=table.coordination_maps(), wind=WindModel((-3.0, -3.0), 0.5),
                        config=SimConfig(max_duration_s=120.0),
                        initial_length_m=[0.0, 20.0])
    return plan, table, res


def test_all_figures_are_written(flown, tmp_path):
    """Figs. 1, 11, 12 and the coordination error are non-empty PNG files."""
    plan, table, res = flown
    paths = [
        plot_segments(plan.trajectories(), table, tmp_path / "seg.png",
                      sub_goal_pieces=plan.sub_goal_pieces(), names=plan.vehicle_ids),
        plot_tracks(plan.trajectories(), res, tmp_path / "tracks.png", wind_ne_mps=(-3, -3)),
        plot_progress(res, tmp_path / "progress.png", segments=(0, 2)),
        plot_coordination_error(res, tmp_path / "coord.png"),
    ]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000


def test_progress_history_is_normalised(flown):
    """tau' lies in [0, 1] while active and starts at 0 in segment 0."""
    _, _, res = flown
    k, tau = segment_progress_history(res)
    act = res.active
    assert np.all((tau[act] >= 0) & (tau[act] <= 1))
    assert k[0, 0] == 0 and tau[0, 0] == pytest.approx(0.0)


def test_coordination_error_history_matches_xi(flown):
    """The error history is |xi_1 - xi_2| while both fly."""
    _, _, res = flown
    err = coordination_error_history(res)
    both = res.active.all(axis=1)
    np.testing.assert_allclose(err[both], np.abs(res.xi_s[both, 0] - res.xi_s[both, 1]))
