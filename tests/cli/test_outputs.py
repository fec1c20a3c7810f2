"""Output folders of plan, run, simulate and fly: whole or absent, inside -o, never -o ''."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from aerospline.cli import main
from aerospline.io.plan_dir import read_plan_dir
from tests._plan_fixture import write_fixture_plan

SMALL = Path(__file__).resolve().parents[1] / "data" / "missions" / "small_search.yaml"


def _one_line(err: str) -> str:
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.fixture
def plan_dir(tmp_path):
    return write_fixture_plan(tmp_path / "fixture-plan")


@pytest.mark.parametrize("command", ["plan", "run", "simulate", "fly", "campaign"])
def test_empty_output_is_refused(command, tmp_path, monkeypatch, capsys):
    """``-o ''`` is refused naming the option, before any work, and writes nothing (it used to
    write into the current folder)."""
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    extra = ["--runs", "1"] if command == "campaign" else []
    assert main([command, *extra, "-o", ""]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "-o: must be a folder name, got ''" in line
    assert _tree(work) == []


@pytest.mark.parametrize("vid", ["../escaped", "../../escaped", "/tmp/escaped-abs"])
def test_plan_vehicle_id_cannot_escape_the_folder(vid, tmp_path, capsys):
    """A vehicle id that is a path is refused (exit 2, one line); nothing lands outside -o."""
    text = SMALL.read_text().replace("id: uav2", f"id: {json.dumps(vid)}")
    mission = tmp_path / "m" / "mission.yaml"
    mission.parent.mkdir()
    mission.write_text(text)
    out = tmp_path / "a" / "b" / "plan"
    before = _tree(tmp_path)
    assert main(["plan", str(mission), "-o", str(out), "--no-plot"]) == 2
    _one_line(capsys.readouterr().err)
    assert _tree(tmp_path) == before
    assert not Path("/tmp/escaped-abs").exists()


def test_replanning_leaves_no_file_of_the_old_plan(tmp_path, capsys):
    """Planning into a previous plan's folder replaces it: a vehicle the new mission no longer
    has leaves no folder behind, and no staging folder is left beside it."""
    out = tmp_path / "plan"
    assert main(["plan", str(SMALL), "-o", str(out), "--no-plot"]) == 0
    assert (out / "uav2" / "trajectory.json").is_file()
    renamed = tmp_path / "renamed.yaml"
    renamed.write_text(SMALL.read_text().replace("id: uav2", "id: scout"))
    assert main(["plan", str(renamed), "-o", str(out), "--no-plot"]) == 0
    capsys.readouterr()
    assert not (out / "uav2").exists()
    assert (out / "scout" / "trajectory.json").is_file()
    assert read_plan_dir(out).vehicle_ids == ("uav1", "scout")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan", "renamed.yaml"]


def test_a_failed_plan_leaves_no_folder_and_keeps_the_old_one(tmp_path, monkeypatch, capsys):
    """A plan that fails while writing leaves no folder (a new target) or the previous plan
    untouched (an existing one), and no partial folder beside it."""
    import aerospline.viz.plan

    def broken(*args, **kwargs):
        raise OSError("No space left on device")

    monkeypatch.setattr(aerospline.viz.plan, "plot_plan", broken)
    new = tmp_path / "new"
    assert main(["plan", str(SMALL), "-o", str(new)]) == 2
    assert "No space left" in _one_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []

    old = tmp_path / "old"
    assert main(["plan", str(SMALL), "-o", str(old), "--no-plot"]) == 0
    index = (old / "plan.json").read_bytes()
    files = _tree(old)
    capsys.readouterr()
    assert main(["plan", str(SMALL), "-o", str(old), "--seed", "3"]) == 2
    assert (old / "plan.json").read_bytes() == index and _tree(old) == files
    assert [p.name for p in tmp_path.iterdir()] == ["old"]


def test_a_failed_run_leaves_no_folder(tmp_path, monkeypatch, capsys):
    """A run that fails while writing its outputs (here the exports) leaves no run folder."""
    import aerospline.io.export

    def broken(*args, **kwargs):
        raise OSError("No space left on device")

    monkeypatch.setattr(aerospline.io.export, "write_exports", broken)
    out = tmp_path / "runs" / "run"
    assert main(["run", str(SMALL), "-o", str(out), "--no-plot", "--seed", "1"]) == 2
    assert "No space left" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # not even the parent folder it created


def test_a_failed_simulation_leaves_no_folder(plan_dir, tmp_path, monkeypatch, capsys):
    """simulate: a failure while drawing leaves no folder; a good rerun replaces the old one."""
    import aerospline.viz.coordination

    out = tmp_path / "sim"
    argv = ["simulate", str(plan_dir), "--duration", "20", "-o", str(out)]
    assert main([*argv, "--no-plot"]) in (0, 1)
    (out / "stale.csv").write_text("old\n")

    def broken(*args, **kwargs):
        raise OSError("No space left on device")

    monkeypatch.setattr(aerospline.viz.coordination, "plot_progress", broken)
    assert main(argv) == 2
    assert (out / "stale.csv").is_file()  # the failed run changed nothing
    monkeypatch.undo()
    assert main([*argv, "--no-plot"]) in (0, 1)
    capsys.readouterr()
    names = {p.name for p in out.iterdir()}
    assert "stale.csv" not in names and {"simulate.json", "uav1.csv", "uav2.csv"} <= names
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fixture-plan", "sim"]


@pytest.mark.parametrize("command", ["plan", "simulate"])
def test_a_folder_of_other_files_is_not_replaced(command, plan_dir, tmp_path, capsys):
    """-o naming a folder that holds files this command did not write is refused, untouched."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me\n")
    argv = [command, "-o", str(out)] + ([str(plan_dir)] if command == "simulate" else [])
    assert main(argv) == 2
    line = _one_line(capsys.readouterr().err)
    assert "-o: must be a new or empty folder" in line
    assert _tree(out) == ["notes.txt"]


def test_output_may_not_be_the_current_folder(tmp_path, monkeypatch, capsys):
    """-o . would replace the folder the command runs in: refused."""
    monkeypatch.chdir(tmp_path)
    assert main(["plan", "-o", "."]) == 2
    assert "must not be the current folder" in _one_line(capsys.readouterr().err)


def test_plan_folder_reads_only_inside(plan_dir, tmp_path, capsys):
    """A plan.json naming a trajectory outside its folder (absolute, or up with ..) is refused
    naming the field, even when that file is a valid trajectory."""
    outside = tmp_path / "outside.json"
    shutil.copy(plan_dir / "uav1" / "trajectory.json", outside)
    index = json.loads((plan_dir / "plan.json").read_text())
    for rel in (str(outside), "../outside.json"):
        index["vehicles"]["uav1"]["trajectory"] = rel
        (plan_dir / "plan.json").write_text(json.dumps(index))
        assert main(["simulate", str(plan_dir), "-o", str(tmp_path / "s")]) == 2
        line = _one_line(capsys.readouterr().err)
        assert "vehicles.uav1.trajectory: must name a file inside" in line
        assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("value, needle", [("", "must be a file name, got ''"),
                                           (".", "which is a folder")])
def test_fit_output_must_be_a_file_name(value, needle, tmp_path, monkeypatch, capsys):
    """fit -o '' used to print to stdout as if no -o had been given; -o . is a folder."""
    monkeypatch.chdir(tmp_path)
    assert main(["fit", "-o", value]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "-o: must be a file name" in line and needle in line
    assert list(tmp_path.iterdir()) == []


def test_fit_writes_its_file_whole(tmp_path, capsys):
    """fit -o writes the trajectory and no partial file beside it."""
    out = tmp_path / "t.json"
    assert main(["fit", "-o", str(out)]) == 0
    capsys.readouterr()
    assert [p.name for p in tmp_path.iterdir()] == ["t.json"]
    assert json.loads(out.read_text())["format"] == "aerospline.trajectory/1"
