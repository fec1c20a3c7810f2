"""Tests of the plan directory reader and writer (docs/plan-format.md)."""

import json

import numpy as np
import pytest

from aerospline.errors import InputError
from aerospline.io.plan_dir import FORMAT, read_plan_dir, write_plan_dir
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


def _edit(plan_dir, fn, file="plan.json"):
    p = plan_dir / file
    d = json.loads(p.read_text())
    fn(d)
    p.write_text(json.dumps(d))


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
    """write_separation writes the resolution of the plan's conflicts as separation.json, and
    nothing for a single vehicle (no pair to separate)."""
    from aerospline.io.plan_dir import SEPARATION, SEPARATION_FORMAT, write_separation

    mission = plan.mission()
    res = write_separation(tmp_path, plan.vehicles.values(), mission)
    doc = json.loads((tmp_path / SEPARATION).read_text())
    assert doc["format"] == SEPARATION_FORMAT
    assert doc == json.loads(json.dumps({"format": SEPARATION_FORMAT, **res.to_dict()}))
    assert {p.pair for p in res.before.pairs} == {("uav1", "uav2")}
    alone = tmp_path / "alone"
    alone.mkdir()
    assert write_separation(alone, [plan.vehicles["uav1"]], mission) is None
    assert not (alone / SEPARATION).exists()
