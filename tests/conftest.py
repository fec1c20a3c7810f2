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


MISSIONS = Path(__file__).resolve().parent / "data" / "missions"


@pytest.fixture(scope="session")
def flown_at_seed_0():
    """``fly(name)``: ``run_mission`` of the mission ``name`` at seed 0 with a fixed planner
    look-ahead (``ManagerConfig(adaptive_latency=False)``, separation resolved), flown once per
    session when first asked for. ``name`` is ``"default"`` (the embedded default mission) or a
    file name under ``tests/data/missions``.

    tests/mission/test_default_mission.py and test_manager_separation.py check these same
    flights (path following there, separation here); the tests only read the results.
    """
    from aerospline.io.mission_file import default_mission, load_mission
    from aerospline.mission.manager import ManagerConfig, run_mission

    flown = {}

    def fly(name: str):
        if name not in flown:
            mission = default_mission() if name == "default" else load_mission(MISSIONS / name)
            flown[name] = run_mission(mission, seed=0,
                                      config=ManagerConfig(adaptive_latency=False))
        return flown[name]

    return fly


#: Test modules that share a session fixture's work: under ``pytest -n --dist loadscope`` each
#: group goes to one worker as one unit, so the work is done once (a module is a unit anyway).
_SHARED_SCOPES = {
    "tests/mission/test_default_mission.py": "flown_at_seed_0",
    "tests/mission/test_manager_separation.py": "flown_at_seed_0",
}


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """``--dist loadscope`` with the modules of ``_SHARED_SCOPES`` grouped per fixture."""
    if config.getvalue("dist") != "loadscope":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class _SharedScopeScheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            scope = super()._split_scope(nodeid)
            return _SHARED_SCOPES.get(scope.split("::", 1)[0], scope)

    return _SharedScopeScheduling(config, log)
