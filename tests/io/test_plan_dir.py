"""Tests of the plan directory reader and writer (docs/plan-format.md)."""

import dataclasses
import hashlib
import json

import numpy as np
import pytest

from aerospline.errors import InputError
from aerospline.io.plan_dir import FORMAT, digest, read_plan_dir, write_plan_dir
from tests._plan_fixture import two_vehicle_plan


@pytest.fixture(scope="module")
def plan():
    """The two-Rascal fixture plan in memory."""
    return two_vehicle_plan()


@pytest.fixture
def plan_dir(tmp_path, plan):
    """The fixture plan written to a temporary directory."""
    return write_plan_dir(tmp_path / "plan", plan)


def test_layout_matches_the_format(plan_dir):
    """plan.json, mission.yaml and per-vehicle trajectory.json / path.csv are written."""
    index = json.loads((plan_dir / "plan.json").read_text())
    assert index["format"] == FORMAT
    assert list(index["vehicles"]) == ["uav1", "uav2"]
    v = index["vehicles"]["uav1"]
    assert v["trajectory"] == "uav1/trajectory.json" and v["path"] == "uav1/path.csv"
    assert {"id", "north_m", "east_m", "arrival_s"} <= set(v["sub_goals"][0])
    traj = json.loads((plan_dir / "uav1" / "trajectory.json").read_text())
    assert traj["format"] == "aerospline.trajectory/1"
    assert traj["vehicle_id"] == "uav1" and isinstance(traj["sub_goal_pieces"], list)
    assert (plan_dir / "mission.yaml").is_file()
    assert (plan_dir / "uav2" / "path.csv").read_text().startswith("x_north_m,y_east_m")


def test_round_trip(plan_dir, plan):
    """Reading back gives the same vehicles, sub-goals, pieces and mission."""
    back = read_plan_dir(plan_dir)
    assert back.vehicle_ids == plan.vehicle_ids
    assert back.mission_name == "fixture-two-uav" and back.target == "T1"
    for vid in plan.vehicle_ids:
        a, b = plan.vehicles[vid], back.vehicles[vid]
        assert b.sub_goal_pieces == a.sub_goal_pieces
        assert b.speed_mps == a.speed_mps
        assert [s.id for s in b.visits] == [s.id for s in a.visits]
        assert [(s.target_id, s.location_index) for s in b.visits] == \
            [(s.target_id, s.location_index) for s in a.visits]
        np.testing.assert_allclose(b.visits[0].pos_ne_m, a.visits[0].pos_ne_m)
        assert len(b.trajectory.pieces) == len(a.trajectory.pieces)
        np.testing.assert_allclose(b.trajectory.pieces[-1].control_points_ne_m,
                                   a.trajectory.pieces[-1].control_points_ne_m)
        np.testing.assert_allclose(b.path_ne_m, a.path_ne_m, atol=1e-3)
    assert back.mission().name == "fixture-two-uav"
    assert [af.name for af in back.airframes()] == ["rascal", "rascal"]


def _edit(plan_dir, fn, file="plan.json", *, reseal=True):
    """Edit one JSON file of the plan; for a listed file also update plan.json's digest
    (unless ``reseal`` is False), so the edit reaches the check behind the digest check."""
    p = plan_dir / file
    d = json.loads(p.read_text())
    fn(d)
    p.write_text(json.dumps(d))
    if file != "plan.json" and reseal:
        _edit(plan_dir, lambda i: i["files"].update({file: digest(p.read_bytes())}))


def test_missing_directory_and_index(tmp_path):
    """A missing directory or plan.json is an InputError naming it."""
    with pytest.raises(InputError, match="must be a plan directory"):
        read_plan_dir(tmp_path / "nope")
    with pytest.raises(InputError, match="plan.json"):
        read_plan_dir(tmp_path)


def test_wrong_format_is_named(plan_dir):
    """A wrong format tag is refused, naming the field."""
    _edit(plan_dir, lambda d: d.update(format="aerospline.plan/9"))
    with pytest.raises(InputError, match="format must be 'aerospline.plan/1'"):
        read_plan_dir(plan_dir)


def test_bad_speed_is_named(plan_dir):
    """A non-positive speed names vehicles.<id>.speed_mps."""
    _edit(plan_dir, lambda d: d["vehicles"]["uav2"].update(speed_mps=-1))
    with pytest.raises(InputError, match=r"vehicles\.uav2\.speed_mps"):
        read_plan_dir(plan_dir)


def test_sub_goal_piece_must_end_at_its_sub_goal(plan_dir):
    """A sub_goal_pieces index that does not end at its sub-goal is refused."""
    _edit(plan_dir, lambda d: d.update(sub_goal_pieces=[1, 2]), "uav1/trajectory.json")
    with pytest.raises(InputError, match="sub_goal_pieces"):
        read_plan_dir(plan_dir)


def test_sub_goal_count_must_match(plan_dir):
    """One index per sub-goal."""
    _edit(plan_dir, lambda d: d.update(sub_goal_pieces=[0]), "uav1/trajectory.json")
    with pytest.raises(InputError, match="one index per sub-goal"):
        read_plan_dir(plan_dir)


def test_separation_file_is_the_resolution(tmp_path, plan):
    """write_separation writes the dispatch resolution of the plan (actions, costs, checks,
    altitudes, delays, timing per vehicle); read_separation reads the same back."""
    from aerospline.io.plan_dir import (
        SEPARATION,
        SEPARATION_FORMAT,
        plan_with_resolution,
        read_separation,
        write_separation,
    )
    from aerospline.mission.separation import resolve_mission_dispatch

    mission = plan.mission()
    res = resolve_mission_dispatch(mission, {v: vp.trajectory for v, vp in plan.vehicles.items()},
                                   {v: vp.airframe for v, vp in plan.vehicles.items()},
                                   wind_ne_mps=(1.0, -2.0))
    root = write_plan_dir(tmp_path / "p", plan_with_resolution(plan, res), separation=res,
                          wind_ne_mps=(1.0, -2.0))
    doc = json.loads((root / SEPARATION).read_text())
    assert doc["format"] == SEPARATION_FORMAT and doc["wind_ne_mps"] == [1.0, -2.0]
    (tmp_path / "q").mkdir()
    lone = write_separation(tmp_path / "q", res, wind_ne_mps=(1.0, -2.0))
    assert lone.read_bytes() == (root / SEPARATION).read_bytes()
    assert {tuple(p["pair"]) for p in doc["before"]["pairs"]} == {("uav1", "uav2")}
    index = json.loads((root / "plan.json").read_text())
    assert index["separation"]["actions"] == doc["actions"] == res.event_data()["actions"]
    rec = read_separation(read_plan_dir(root))
    assert rec.event_data() == json.loads(json.dumps(res.event_data()))
    assert rec.altitudes_m == res.altitudes_m and rec.delays_s == res.delays_s
    assert rec.wind_ne_mps == (1.0, -2.0)
    for vid, tm in res.timing.items():
        if tm is None:
            assert rec.timing[vid] is None
        else:
            np.testing.assert_array_equal(rec.timing[vid][0], tm[0])
            np.testing.assert_array_equal(rec.timing[vid][1], tm[1])


def test_read_separation_none_for_folders_without_a_recorded_resolution(plan_dir):
    """No separation.json, or one from before plans recorded their timing: None."""
    from aerospline.io.plan_dir import SEPARATION, read_separation

    assert read_separation(read_plan_dir(plan_dir)) is None
    (plan_dir / SEPARATION).write_text(json.dumps({"format": "aerospline.separation/1",
                                                   "resolved": True, "actions": []}))
    _edit(plan_dir, lambda i: i["files"].update(
        {SEPARATION: digest((plan_dir / SEPARATION).read_bytes())}))
    assert read_separation(read_plan_dir(plan_dir)) is None


def test_read_separation_bad_timing_names_the_field(tmp_path, plan):
    from aerospline.io.plan_dir import SEPARATION, read_separation, write_separation
    from aerospline.mission.separation import resolve_mission_dispatch

    mission = plan.mission()
    res = resolve_mission_dispatch(mission, {v: vp.trajectory for v, vp in plan.vehicles.items()},
                                   {v: vp.airframe for v, vp in plan.vehicles.items()})
    root = write_plan_dir(tmp_path / "p", plan)
    write_separation(root, res)  # written beside the plan, not listed in its files
    doc = json.loads((root / SEPARATION).read_text())
    doc["timing"]["uav1"] = {"s_m": [0.0, 5.0], "t_s": [0.0, 1.0]}  # not the whole path
    (root / SEPARATION).write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"separation.json: must be listed in plan.json"):
        read_plan_dir(root)
    index = json.loads((root / "plan.json").read_text())
    index["files"][SEPARATION] = digest((root / SEPARATION).read_bytes())
    (root / "plan.json").write_text(json.dumps(index))
    with pytest.raises(InputError, match=r"separation.json: timing.uav1: must be increasing"):
        read_separation(read_plan_dir(root))


def test_an_edited_separation_file_is_refused(tmp_path, plan):
    """separation.json is one of the plan's files: listed with its digest, refused when edited."""
    from aerospline.io.plan_dir import SEPARATION
    from aerospline.mission.separation import resolve_mission_dispatch

    res = resolve_mission_dispatch(plan.mission(),
                                   {v: vp.trajectory for v, vp in plan.vehicles.items()},
                                   {v: vp.airframe for v, vp in plan.vehicles.items()})
    root = write_plan_dir(tmp_path / "p", plan, separation=res)
    assert SEPARATION in json.loads((root / "plan.json").read_text())["files"]
    read_plan_dir(root)
    doc = json.loads((root / SEPARATION).read_text())
    doc["delays_s"] = {v: 0.0 for v in doc["delays_s"]}
    (root / SEPARATION).write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"separation.json: must be the file plan.json lists"):
        read_plan_dir(root)


# -- the plan's files belong together; every quantity goes through the input policy ----------

def test_files_are_listed_with_their_digests(plan_dir):
    """plan.json lists mission.yaml and each vehicle's files with their SHA-256."""
    files = json.loads((plan_dir / "plan.json").read_text())["files"]
    assert set(files) == {"mission.yaml", "uav1/trajectory.json", "uav1/path.csv",
                          "uav2/trajectory.json", "uav2/path.csv"}
    for rel, want in files.items():
        assert want == "sha256:" + hashlib.sha256((plan_dir / rel).read_bytes()).hexdigest()


@pytest.mark.parametrize("rel", ["mission.yaml", "uav1/trajectory.json", "uav2/path.csv"])
def test_a_deleted_file_is_refused(plan_dir, rel):
    """A file of the plan deleted (the mission, a trajectory, a path) is refused naming it;
    a deleted mission.yaml or path.csv used to be read as 'no mission' / 'no path'."""
    (plan_dir / rel).unlink()
    with pytest.raises(InputError, match=rf"files\.{rel}: must be present"):
        read_plan_dir(plan_dir)


def test_another_missions_file_is_refused(plan_dir, tmp_path):
    """The mission file of another mission copied in is refused as not this plan's; so is a
    mission.yaml added to a plan made without one, and any edited file."""
    other = (plan_dir / "mission.yaml").read_text().replace("fixture-two-uav", "other-mission")
    (plan_dir / "mission.yaml").write_text(other)
    with pytest.raises(InputError, match=r"mission.yaml: must be the file plan.json lists"):
        read_plan_dir(plan_dir)
    bare = write_plan_dir(tmp_path / "bare", dataclasses.replace(two_vehicle_plan(),
                                                                 mission_text=None))
    read_plan_dir(bare)
    (bare / "mission.yaml").write_text(other)
    with pytest.raises(InputError, match=r"mission.yaml: must be listed in plan.json"):
        read_plan_dir(bare)


def test_a_resealed_foreign_mission_is_refused_by_name(plan_dir):
    """Even with its digest updated, another mission's file must carry this plan's name."""
    p = plan_dir / "mission.yaml"
    p.write_text(p.read_text().replace("fixture-two-uav", "other-mission"))
    _edit(plan_dir, lambda i: i["files"].update({"mission.yaml": digest(p.read_bytes())}))
    with pytest.raises(InputError, match=r"plan.json: mission must be 'other-mission'"):
        read_plan_dir(plan_dir)


def test_an_unlisted_trajectory_is_refused(plan_dir):
    """A vehicle's trajectory must be one of the listed files."""
    _edit(plan_dir, lambda i: i["files"].pop("uav2/trajectory.json"))
    with pytest.raises(InputError, match=r"vehicles\.uav2\.trajectory: must be a file listed"):
        read_plan_dir(plan_dir)


def test_missing_file_list_is_refused(plan_dir):
    """A plan.json without its list of files cannot say what belongs together: refused."""
    _edit(plan_dir, lambda i: i.pop("files"))
    with pytest.raises(InputError, match=r"plan.json: files: must list every file"):
        read_plan_dir(plan_dir)


@pytest.mark.parametrize("edit, field", [
    (lambda v: v.update(speed_mps=1e308), "vehicles.uav1.speed_mps: must be in [1, 300] m/s"),
    (lambda v: v.update(speed_mps=10**400), "vehicles.uav1.speed_mps: must be a number a float"),
    (lambda v: v.update(time_budget_s=1e308), "vehicles.uav1.time_budget_s: must be in"),
    (lambda v: v["sub_goals"][0].update(north_m=1e154), "sub_goals[0].north_m: must be in"),
    (lambda v: v["sub_goals"][0].update(arrival_s=-1.0), "sub_goals[0].arrival_s: must be in"),
    (lambda v: v["sub_goals"][0].update(target="../x"), "sub_goals[0].target: must be an id"),
    (lambda v: v["sub_goals"][0].update(location=10**12), "sub_goals[0].location: must be an"),
    (lambda v: v.update(goal={"north_m": 0.0, "east_m": 1e308}), "goal.east_m: must be in"),
    (lambda v: v["airframe_parameters"].update(max_bank_deg=1e308),
     "airframe_parameters.max_bank_deg: must be in"),
    (lambda v: v["airframe_parameters"].update(max_roll_rate_dps=1e-9),
     "airframe_parameters.max_roll_rate_dps: must be in"),
    (lambda v: v.update(length_m=1.0), "vehicles.uav1.length_m: must equal the trajectory's"),
    (lambda v: v.update(duration_s=1e308), "vehicles.uav1.duration_s: must be in"),
    (lambda v: v.update(airframe="x" * 100), "vehicles.uav1.airframe: must be a printable"),
])
def test_out_of_range_quantities_in_plan_json_are_refused(tmp_path, plan, edit, field):
    """Every quantity plan.json carries goes through the input policy (io/limits.py)."""
    no_mission = write_plan_dir(tmp_path / "p", dataclasses.replace(plan, mission_text=None))
    _edit(no_mission, lambda d: edit(d["vehicles"]["uav1"]))
    with pytest.raises(InputError) as exc:
        read_plan_dir(no_mission)
    assert field in str(exc.value)


@pytest.mark.parametrize("edit, field", [
    (lambda d: d.update(planning_seconds=1e308), "planning_seconds: must be in"),
    (lambda d: d.update(target="../../x"), "plan.json: target: must be an id"),
    (lambda d: d.update(mission="a\nb"), "plan.json: mission: must be a printable"),
    (lambda d: d["vehicles"].update({"../up": d["vehicles"]["uav1"]}), "vehicles.../up: must"),
])
def test_out_of_range_plan_fields_are_refused(plan_dir, edit, field):
    """The plan-wide fields too: times in range, ids that are names, labels on one line."""
    _edit(plan_dir, edit)
    with pytest.raises(InputError) as exc:
        read_plan_dir(plan_dir)
    assert field in str(exc.value)
