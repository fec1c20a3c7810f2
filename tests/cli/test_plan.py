"""``aerospline plan``: plan directory, figure, JSON, bad input."""

import json

from aerospline.cli import main
from aerospline.io.plan_dir import read_plan_dir


def test_plan_default_mission_writes_a_plan_directory(tmp_path, capsys):
    """With no mission, the embedded default is planned and written."""
    out = tmp_path / "plan"
    assert main(["plan", "-o", str(out), "--json"]) == 0
    index = json.loads(capsys.readouterr().out)
    assert index["format"] == "aerospline.plan/1"
    assert index["target"] == "T1"
    plan = read_plan_dir(out)
    assert set(plan.vehicle_ids) <= {"uav1", "uav2"}
    assert (out / "plan.png").stat().st_size > 10_000
    assert (out / "mission.yaml").is_file()


def test_plan_bad_mission_file_exits_2(tmp_path, capsys):
    """A mission file missing its area is a one-line error naming the key, exit 2."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: aerospline.mission/1\nname: x\nbogus: 1\n")
    assert main(["plan", str(bad), "-o", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert "area: is required" in err and "Traceback" not in err
    assert err.count("\n") == 1


def test_plan_missing_file_exits_2(tmp_path, capsys):
    """A mission path that does not exist is named in the error."""
    assert main(["plan", str(tmp_path / "nope.yaml")]) == 2
    assert "nope.yaml" in capsys.readouterr().err
