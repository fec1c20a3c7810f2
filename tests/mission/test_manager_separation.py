"""Separation applied in flight: the mission manager resolves every dispatch's conflicts.

The default mission, every mission under tests/data/missions, the crossing case
(tests/data/missions/crossing.yaml: two Rascals whose only routes cross the origin at the same
time at one altitude) and the head-on case (tests/data/missions/head_on.yaml: one line flown
both ways, which no delay separates) fly with zero ``separation_loss`` events. With the
resolution switched off (``ManagerConfig(resolve_separation=False)``) the default mission,
the crossing and the head-on case lose separation, so the resolution is what
keeps them apart.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aerospline.io.mission_file import default_mission, load_mission
from aerospline.mission.events import EventKind
from aerospline.mission.manager import ManagerConfig, run_mission

MISSIONS = Path(__file__).resolve().parents[1] / "data" / "missions"
NAMES = sorted(p.name for p in MISSIONS.iterdir() if p.suffix in (".yaml", ".json"))
#: Missions whose plans conflict when flown without the resolution (measured: default 29.3 m,
#: crossing 0.1 m, head_on 0.2 m; small_search lost 2.9 m until routes started with the flown
#: curvature, and has no loss without the resolution since).
CONFLICTING = ("default", "crossing.yaml", "head_on.yaml")


def _mission(name):
    return default_mission() if name == "default" else load_mission(MISSIONS / name)


def _fly(name, *, resolve=True):
    return run_mission(_mission(name), seed=0,
                       config=ManagerConfig(adaptive_latency=False, resolve_separation=resolve))


def _kinds(result, kind):
    return [e for e in result.events if e.kind is kind]


@pytest.fixture(scope="module")
def flown(flown_at_seed_0):
    """Each mission flown as ``_fly(name)`` does (flown once per session, tests/conftest.py)."""
    return {name: flown_at_seed_0(name) for name in ("default", *NAMES)}


@pytest.mark.parametrize("name", ["default", *NAMES])
def test_no_separation_loss_in_the_default_and_test_missions(flown, name):
    res = flown[name]
    row = res.row()
    assert res.error is None
    assert _kinds(res, EventKind.SEPARATION_LOSS) == []
    assert row["separation_losses"] == 0
    # A conflict no action can settle is reported, never hidden: local_two_uav starts its two
    # aircraft 100 m apart on converging headings, 67 m apart 2.5 s later at nominal timing, too
    # soon for a speed profile and with no detour that keeps the sub-goals. What could not be
    # kept there is the margin of the required distance (81 m), not the separation (50 m).
    unresolved = [e for e in _kinds(res, EventKind.SEPARATION_RESOLVED) if not e.data["resolved"]]
    assert row["separation_unresolved"] == sum(
        a["kind"] == "unresolved" for e in unresolved for a in e.data["actions"])
    assert all(e.data["least_after_m"] >= res.mission.separation.horizontal_m for e in unresolved)
    assert (name == "local_two_uav.yaml") == bool(unresolved)
    if row.get("min_separation_m") is not None:  # two or more aircraft flew together
        assert row["min_separation_m"] >= res.mission.separation.horizontal_m


@pytest.mark.parametrize("name", CONFLICTING)
def test_without_the_resolution_the_same_missions_lose_separation(flown, name):
    off = _fly(name, resolve=False)
    assert off.row()["separation_losses"] >= 1
    assert _kinds(off, EventKind.SEPARATION_RESOLVED) == []
    on = flown[name]
    (ev, *_) = _kinds(on, EventKind.SEPARATION_RESOLVED)
    assert ev.data["resolved"] and ev.data["least_after_m"] >= ev.data["required_m"]
    assert ev.data["least_before_m"] < ev.data["required_m"]
    assert on.row()["separation_resolutions"] >= 1 and on.row()["separation_cost_s"] > 0


def test_the_crossing_is_resolved_by_timing_and_both_locations_are_covered(flown):
    res = flown["crossing.yaml"]
    (ev,) = _kinds(res, EventKind.SEPARATION_RESOLVED)
    assert ev.time_s == 0.0 and ev.vehicle is None
    (act,) = ev.data["actions"]
    # perpendicular crossing at 22 m/s: D sqrt(2) / V = 5.2 s of delay at least
    assert act["kind"] == "speed" and 5.2 <= act["delay_s"] <= 7.0
    assert act["cost_s"] == act["delay_s"] and act["cost_m"] == 0.0
    (t1,) = res.targets
    assert dict(t1.covered).keys() == {"T1.L1", "T1.L2"}
    # the delayed vehicle keeps its route: each vehicle covers its own location, home after
    planned = {e.vehicle: e.data["sub_goals"] for e in _kinds(res, EventKind.PLANNED)}
    assert planned == {"uav1": ["T1.L1"], "uav2": ["T1.L2"]}
    fin = {e.vehicle: e.data["reason"] for e in _kinds(res, EventKind.FINISHED)}
    assert fin == {"uav1": "home", "uav2": "home"}
    assert res.row()["min_separation_m"] >= res.mission.separation.horizontal_m


def test_altitude_layers_resolve_when_timing_is_not_allowed_to(monkeypatch):
    """A mission that allows layers, with the timing search cut to nothing: the crossing is
    resolved by a climb, flown with the monitor counting that vehicle at its new altitude."""
    import dataclasses

    import aerospline.mission.separation as separation

    m = _mission("crossing.yaml")
    m = dataclasses.replace(m, separation=dataclasses.replace(m.separation,
                                                              altitude_layers=True))
    monkeypatch.setattr(separation, "MAX_DELAY_S", 0.0)
    res = run_mission(m, seed=0, config=ManagerConfig(adaptive_latency=False))
    (ev,) = _kinds(res, EventKind.SEPARATION_RESOLVED)
    (act,) = ev.data["actions"]
    assert act["kind"] == "altitude" and act["altitude_change_m"] == m.separation.vertical_m
    assert ev.data["resolved"]
    row = res.row()
    assert row["separation_losses"] == 0 and row["min_separation_m"] < 5.0  # over each other


def test_head_on_is_resolved_by_route_and_the_sub_goals_stay_where_they_are(flown):
    """On one line flown both ways no delay helps and layers are not allowed: uav2 is
    re-routed around uav1's position at the conflict; both locations are still covered."""
    res = flown["head_on.yaml"]
    (ev,) = _kinds(res, EventKind.SEPARATION_RESOLVED)
    (act,) = ev.data["actions"]
    assert act["kind"] == "route" and 0.0 < act["cost_m"] < 100.0
    assert act["cost_s"] == pytest.approx(act["cost_m"] / 22.0)
    assert ev.data["resolved"] and ev.data["least_after_m"] >= ev.data["required_m"]
    (t1,) = res.targets
    assert dict(t1.covered).keys() == {"T1.L1", "T1.L2"}
    # the detour passes the conflict sideways: uav2 leaves the line by about D there
    tr = res.tracks[act["vehicle"]]
    assert np.max(np.abs(tr.pos_ne_m[:, 1])) == pytest.approx(ev.data["required_m"], abs=10.0)
    assert res.row()["min_separation_m"] >= res.mission.separation.horizontal_m
