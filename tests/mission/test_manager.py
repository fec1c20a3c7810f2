"""Tests of the mission manager (vehicle loss included) on a small local mission."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from aerospline.io.messages import MESSAGE_SIZE_BYTES, decode_piece, encode_piece
from aerospline.io.mission_file import load_mission
from aerospline.mission.events import EventKind, event_line
from aerospline.mission.manager import (
    PIECE_MESSAGE_BYTES,
    LegKind,
    ManagerConfig,
    TargetStatus,
    run_mission,
)
from aerospline.mission.spec import Fault

SMALL = Path(__file__).resolve().parents[1] / "data" / "missions" / "small_search.yaml"
CFG = ManagerConfig(adaptive_latency=False)


@pytest.fixture(scope="module")
def small():
    return load_mission(SMALL)


@pytest.fixture(scope="module")
def run_and_progress(small):
    calls = []
    res = run_mission(small, seed=0, config=CFG, encoder=encode_piece,
                      progress=lambda fraction, text: calls.append((fraction, text)))
    return res, calls


@pytest.fixture(scope="module")
def result(run_and_progress):
    return run_and_progress[0]


@pytest.fixture(scope="module")
def lost_result(small):
    return run_mission(dataclasses.replace(small, faults=(Fault("uav2", 60.0),)), seed=0,
                       config=CFG)


def kinds(res):
    return [e.kind for e in res.events]


def test_every_event_kind_of_a_search_appears(result):
    """Planned, segments, detection, orbit, confirmation, re-tasking, freeing, abandon, finish,
    and no separation loss (no loss, so no orbit handed over either: that is
    tests/mission/test_manager_branches.py). (Since routes start with the flown curvature this
    mission's plans no longer conflict, so no separation_resolved either; resolutions are
    tested on the crossing and head-on missions, tests/mission/test_manager_separation.py.)"""
    want = set(EventKind) - {EventKind.VEHICLE_LOST, EventKind.SEPARATION_LOSS,
                             EventKind.SEPARATION_RESOLVED, EventKind.ORBIT_HANDED_OVER}
    assert want <= set(kinds(result))
    assert EventKind.VEHICLE_LOST not in kinds(result)
    assert EventKind.SEPARATION_LOSS not in kinds(result)


def test_events_are_time_ordered_json_lines(result):
    """Events come in time order and each is one JSON line {time_s, vehicle, kind, data}."""
    times = [e.time_s for e in result.events]
    assert times == sorted(times)
    for e in result.events:
        d = json.loads(event_line(e))
        assert set(d) == {"time_s", "vehicle", "kind", "data"}
        assert d["kind"] == e.kind.value


def test_target_found_confirmed_and_absent_one_abandoned(result):
    """T1 (present) is detected then confirmed after its orbit; T2 (absent) is given up."""
    t1, t2 = result.targets
    assert t1.status is TargetStatus.CONFIRMED and t1.vehicle is not None
    assert t1.detected_s < t1.confirmed_s
    assert t2.status is TargetStatus.ABANDONED and not t2.present
    assert [c[0] for c in t2.covered] == ["T2.L1"]
    assert result.row()["success"] is True


def test_detection_happens_inside_the_footprint(result, small):
    """At the detection time the detecting vehicle is within its footprint of the truth."""
    (d,) = result.detections
    tr = result.tracks[d.vehicle]
    k = int(np.argmin(np.abs(tr.time_s - d.time_s)))
    r = np.linalg.norm(tr.pos_ne_m[k] - small.targets[0].true_location_ne_m)
    assert r <= small.vehicle(d.vehicle).sensor.footprint_radius_m + 1e-6
    assert d.confirmed_s == pytest.approx(result.targets[0].confirmed_s)


def test_orbit_is_feasible_and_lasts_confirm_orbit_s(result, small):
    """The orbit respects r_min, was checked feasible, and confirmation follows ~30 s on it."""
    (o,) = result.orbits
    af = small.vehicle(o.vehicle).airframe
    assert o.radius_m >= af.min_turn_radius_m and o.feasible
    assert o.end_s - o.start_s == pytest.approx(small.targets[0].confirm_orbit_s, rel=0.25)
    tr = result.tracks[o.vehicle]
    on = (tr.time_s > o.start_s + 5) & (tr.time_s < o.end_s)
    r = np.linalg.norm(tr.pos_ne_m[on] - o.center_ne_m, axis=1)
    assert np.all(np.abs(r - o.radius_m) < 15.0)
    orbit_legs = [g for g in result.legs if g.kind is LegKind.ORBIT]
    assert orbit_legs and orbit_legs[0].vehicle == o.vehicle


def test_others_retasked_from_a_future_point_after_detection(result):
    """After the detection the other vehicle is re-tasked one look-ahead later (Sec. 2)."""
    det = next(e for e in result.events if e.kind is EventKind.DETECTED)
    re = [e for e in result.events if e.kind is EventKind.RETASKED
          and e.data["trigger"] == "detected"]
    assert re and all(e.vehicle != det.vehicle for e in re)
    assert all(e.data["from"] == "future_point" for e in re)
    assert re[0].time_s - det.time_s == pytest.approx(CFG.replan_latency_s, abs=0.06)
    assert result.replans[1].planning_s > 0


def test_link_bytes_count_every_piece_message(result):
    """Link bytes are 122 per piece sent, the messages decode, and dense paths cost far more."""
    assert PIECE_MESSAGE_BYTES == MESSAGE_SIZE_BYTES
    for vid, lk in result.link.items():
        legs = [g for g in result.legs if g.vehicle == vid]
        assert lk.messages == sum(len(g.trajectory.pieces) for g in legs)
        assert lk.bytes == MESSAGE_SIZE_BYTES * lk.messages
        assert lk.dense_bytes > 10 * lk.bytes
        msg = decode_piece(legs[0].messages[0])
        np.testing.assert_allclose(msg.piece.control_points_ne_m,
                                   legs[0].trajectory.pieces[0].control_points_ne_m, atol=0.006)


def test_tracks_start_at_the_starts_and_end_home(result, small):
    """Each track starts at the vehicle's start and ends near its goal; times increase."""
    for v in small.vehicles:
        tr = result.tracks[v.id]
        assert np.all(np.diff(tr.time_s) > 0)
        np.testing.assert_allclose(tr.pos_ne_m[0], v.start_ne_m, atol=1e-6)
        assert np.linalg.norm(tr.pos_ne_m[-1] - v.goal_ne_m) < 30.0
        assert tr.time_s[-1] <= v.time_budget_s


def test_vehicle_loss_reassigns_its_sub_goals(lost_result):
    """uav2 lost at 60 s: its uncovered sub-goals go to uav1, which still finds T1."""
    lost = [e for e in lost_result.events if e.kind is EventKind.VEHICLE_LOST]
    assert len(lost) == 1 and lost[0].vehicle == "uav2" and lost[0].time_s == 60.0
    released = lost[0].data["released"]
    assert released
    later = [e for e in lost_result.events if e.kind is EventKind.RETASKED
             and e.time_s >= 60.0 and e.data["trigger"] == "vehicle_lost"]
    assert later and {e.vehicle for e in later} == {"uav1"}
    assert set(released) <= set(later[0].data["sub_goals"])
    assert lost_result.tracks["uav2"].time_s[-1] <= 60.0 + 1e-9
    assert lost_result.lost == {"uav2": 60.0}
    row = lost_result.row()
    assert row["vehicles_lost"] == "uav2" and row["lost_at_s"] == 60.0
    assert lost_result.targets[0].vehicle == "uav1"


def test_row_is_flat_and_json_serialisable(result):
    """row() holds only scalars (JSON-ready) with the campaign fields."""
    row = result.row()
    json.dumps(row)
    assert all(v is None or isinstance(v, (int, float, str, bool)) for v in row.values())
    for k in ("targets_confirmed", "T1_confirmed_s", "distance_m", "cross_track_rms_m",
              "coordination_error_max_s", "link_bytes", "dense_bytes", "faults", "error"):
        assert k in row
    assert row["error"] is None and row["T1_confirmed_s"] > row["T1_detected_s"]
    assert math.isfinite(row["replan_max_s"])


def test_capture_errors_turns_a_failure_into_a_row(small):
    """With capture_errors a failing run returns a result whose row names the error."""
    bad = ManagerConfig(dt_s=1.0)  # the simulator refuses dt > 0.5 s
    res = run_mission(small, seed=3, config=bad, capture_errors=True)
    assert res.error and "dt_s" in res.error
    assert res.row()["error"] == res.error and res.row()["success"] is False
    with pytest.raises(ValueError, match="dt_s"):
        run_mission(small, config=bad)


def test_progress_announces_every_plan_and_ends_done(run_and_progress):
    """Progress: the first plan at t=0 is announced before anything is flown, every re-plan
    too; fractions never fall and the last call is (1.0, "done")."""
    res, calls = run_and_progress
    assert calls[0] == (0.0, "planning at t=0 s")
    assert calls[-1] == (1.0, "done")
    fractions = [f for f, _ in calls]
    assert fractions == sorted(fractions) and 0.0 <= min(fractions) and max(fractions) <= 1.0
    planning = [t for _, t in calls if t.startswith("planning at t=")]
    assert len(planning) >= len(res.replans) >= 2
