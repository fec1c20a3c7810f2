"""The embedded default mission flown by the manager, with its outcome asserted (Sec. 2)."""

from __future__ import annotations

import pytest

from aerospline.io.mission_file import default_mission
from aerospline.mission.events import EventKind
from aerospline.mission.manager import ManagerConfig, TargetStatus, run_mission


@pytest.fixture(scope="module")
def result():
    """The default mission at seed 0 with a fixed planner look-ahead (reproducible)."""
    return run_mission(default_mission(), seed=0, config=ManagerConfig(adaptive_latency=False))


def test_every_present_target_is_confirmed(result):
    """All three targets are detected, orbited and confirmed, each by one vehicle."""
    assert result.error is None
    assert [t.status for t in result.targets] == [TargetStatus.CONFIRMED] * 3
    for t in result.targets:
        assert t.detected_s < t.confirmed_s <= result.end_s
    assert result.row()["success"] is True


def test_routes_are_completed_and_vehicles_re_tasked_from_both_kinds_of_start(result):
    """A vehicle that reaches its last sub-goal is freed (route complete) and re-tasked from its
    current pose; one still busy with sub-goals is re-tasked from its terminal point."""
    freed = [e for e in result.events if e.kind is EventKind.FREED]
    assert any(e.data["reason"] == "route_complete" for e in freed)
    assert any(e.data["reason"] == "orbit_complete" for e in freed)
    starts = {e.data["from"] for e in result.events if e.kind is EventKind.RETASKED}
    assert {"current", "terminal_point", "future_point"} <= starts


def test_every_vehicle_finishes_within_its_budget(result):
    """Each vehicle ends with a finished event, having flown no longer than its budget."""
    fin = {e.vehicle for e in result.events if e.kind is EventKind.FINISHED}
    assert fin == set(result.mission.vehicle_ids)
    for v in result.mission.vehicles:
        assert result.tracks[v.id].time_s[-1] <= v.time_budget_s + 1e-6


def test_coordination_and_path_following_figures_are_bounded(result):
    """Arrival spread within the 0.5 s coordination bound; cross-track RMS within 3 m."""
    m = result.metrics
    assert m["arrival_spread_max_s"] <= 0.5
    assert m["cross_track_rms_m"] <= 3.0
