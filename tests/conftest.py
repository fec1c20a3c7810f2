"""Shared fixtures and the deterministic hypothesis profile for CI."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", derandomize=True, deadline=None, max_examples=40,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", deadline=None, max_examples=40)
settings.load_profile("ci" if os.environ.get("CI") else "dev")

_APP = Path(__file__).resolve().parent / "app"


def pytest_collection_modifyitems(config, items):
    """Mark every test of ``tests/app`` ``realtime``.

    Those tests start the programs of the flying system (autopilot, onboard, ground, fleet,
    a MAVSDK ground station) on loopback ports, and the programs pace on wall time: beside other
    tests on a 2-core machine they fall behind their clock. ``tools/test.sh`` runs
    ``-m "not realtime"`` in parallel first, then ``-m realtime`` alone. A new test file there
    is covered without a marker of its own.
    """
    for item in items:
        if _APP in Path(str(item.path)).parents:
            item.add_marker(pytest.mark.realtime)


def planner_like_path(n_points: int = 400, *, seed: int = 0, length_m: float = 8000.0,
                      turn_radius_m: float = 150.0) -> np.ndarray:
    """A planner-like polyline: straight legs joined by arcs of ``turn_radius_m`` (north, east)."""
    rng = np.random.default_rng(seed)
    step = length_m / (n_points - 1)
    pts = [np.zeros(2)]
    psi = 0.0
    remaining_turn = 0.0
    leg_left = rng.uniform(600, 1400)
    for _ in range(n_points - 1):
        if remaining_turn == 0.0 and leg_left <= 0:
            remaining_turn = rng.choice([-1, 1]) * rng.uniform(np.pi / 4, np.pi * 0.9)
            leg_left = rng.uniform(600, 1400)
        if remaining_turn != 0.0:
            dpsi = np.sign(remaining_turn) * min(abs(remaining_turn), step / turn_radius_m)
            psi += dpsi
            remaining_turn -= dpsi
            if abs(remaining_turn) < 1e-12:
                remaining_turn = 0.0
        else:
            leg_left -= step
        pts.append(pts[-1] + step * np.array([np.cos(psi), np.sin(psi)]))
    return np.array(pts)


@pytest.fixture
def planner_path() -> np.ndarray:
    """400 points, 8 km, 150 m turns."""
    return planner_like_path()


@pytest.fixture(scope="session")
def default_run_dir(tmp_path_factory):
    """The output folder of ``aerospline run`` on the embedded default mission (seed 0), made
    once per test session."""
    from aerospline.cli import main

    out = tmp_path_factory.mktemp("default-run") / "run"
    assert main(["run", "-o", str(out), "--no-plot"]) == 0
    return out
