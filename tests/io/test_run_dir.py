"""io.run_dir: names kept inside a folder, folders written whole or not at all, CSV tracks."""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest

from aerospline.errors import InputError
from aerospline.io.plan_dir import read_plan_dir, write_plan_dir
from aerospline.io.run_dir import (
    check_output_folder,
    inside,
    staged_output,
    write_track_csv,
)
from tests._plan_fixture import two_vehicle_plan


@pytest.mark.parametrize("rel", ["uav1", "uav-1_b.csv", "trajectories/uav1_p00.json", "a b"])
def test_inside_accepts_plain_names(tmp_path, rel):
    assert inside(tmp_path, rel) == tmp_path.joinpath(*rel.split("/"))


@pytest.mark.parametrize("rel", ["", ".", "..", "../x", "a/../../x", "/etc/passwd", "a//b",
                                 "a/./b", "x\ny", "x\0y", "tab\there", "a\\..\\b", "a/"])
def test_inside_refuses_paths_that_are_not_plain_names_inside(tmp_path, rel):
    with pytest.raises(InputError, match=r"^vehicle id: must name a file inside .*, got "):
        inside(tmp_path, rel, field="vehicle id")


def test_inside_follows_links(tmp_path):
    """A name that is a link pointing out of the folder is outside."""
    root = tmp_path / "root"
    root.mkdir()
    (root / "out").symlink_to(tmp_path)
    with pytest.raises(InputError):
        inside(root, "out/x.json")


def test_write_plan_dir_refuses_escaping_ids(tmp_path):
    """write_plan_dir itself refuses a vehicle id that leaves the folder, writing nothing
    outside it."""
    plan = two_vehicle_plan()
    vehicles = dict(plan.vehicles)
    vehicles["../escaped"] = vehicles.pop("uav2")
    bad = type(plan)(plan.mission_name, plan.target, vehicles, plan.planning_seconds,
                     plan.mission_text)
    root = tmp_path / "p"
    with pytest.raises(InputError, match="vehicle id: must name a file inside"):
        write_plan_dir(root, bad)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p"]


def test_staged_output_replaces_the_whole_folder(tmp_path):
    out = tmp_path / "plan"
    with staged_output(out, index="plan.json") as stage:
        assert stage.parent == tmp_path and stage.name.startswith(".plan.")
        (stage / "plan.json").write_text("{}")
        (stage / "old-vehicle").mkdir()
    assert sorted(p.name for p in out.iterdir()) == ["old-vehicle", "plan.json"]
    with staged_output(out, index="plan.json") as stage:
        (stage / "plan.json").write_text("{\"v\": 2}")
    assert sorted(p.name for p in out.iterdir()) == ["plan.json"]
    assert (out / "plan.json").read_text() == "{\"v\": 2}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan"]
    mode = out.stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o777 & ~umask  # like a folder made by mkdir, not mkdtemp's 0700


def test_staged_output_failure_leaves_the_target_as_it_was(tmp_path):
    out = tmp_path / "deep" / "er" / "run"
    with pytest.raises(RuntimeError):
        with staged_output(out, index="summary.json") as stage:
            (stage / "summary.json").write_text("{}")
            raise RuntimeError("failed half way")
    assert list(tmp_path.iterdir()) == []  # the parents it made are gone too
    out.mkdir(parents=True)
    (out / "summary.json").write_text("old")
    with pytest.raises(KeyboardInterrupt):
        with staged_output(out, index="summary.json") as stage:
            (stage / "summary.json").write_text("new")
            raise KeyboardInterrupt
    assert [p.name for p in out.parent.iterdir()] == ["run"]
    assert (out / "summary.json").read_text() == "old"


@pytest.mark.parametrize("text, needle", [
    ("", "must be a folder name, got ''"),
    ("   ", "must be a folder name"),
    ("a\0b", "must be a folder name"),
])
def test_check_output_folder_refuses_names(text, needle):
    with pytest.raises(InputError, match=f"^-o: {needle}"):
        check_output_folder(text, index="plan.json")


def test_check_output_folder_refuses_files_cwd_and_foreign_folders(tmp_path, monkeypatch):
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="which is a file"):
        check_output_folder(tmp_path / "f", index="plan.json")
    with pytest.raises(InputError, match="which is a file"):
        check_output_folder(tmp_path / "f", index="plan.json", replace=False)
    monkeypatch.chdir(tmp_path)
    for text in (".", "..", str(tmp_path), "./"):
        with pytest.raises(InputError, match="must not be the current folder"):
            check_output_folder(text, index="plan.json")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "x.txt").write_text("x")
    with pytest.raises(InputError, match="holding plan.json"):
        check_output_folder("mine", index="plan.json")
    assert check_output_folder("mine", index="x.txt").name == "mine"
    assert check_output_folder("mine", index="plan.json", replace=False).name == "mine"
    assert check_output_folder("new/one", index="plan.json").name == "one"


def test_write_track_csv_columns(tmp_path):
    p = write_track_csv(tmp_path / "t.csv", {
        "vehicle": np.array(["a,b", "c"], dtype=object),
        "time_s": np.array([0.0, 0.123456]),
        "bank_deg": np.array([-0.00001, np.nan]),
        "phase": np.array([0, 3]),
    }, decimals=3)
    with open(p, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows == [["vehicle", "time_s", "bank_deg", "phase"],
                    ["a,b", "0.000", "-0.000", "0"], ["c", "0.123", "nan", "3"]]
    with pytest.raises(ValueError, match="rows"):
        write_track_csv(tmp_path / "u.csv", {"a": np.zeros(2), "b": np.zeros(3)})


def test_plan_dir_round_trip_unchanged(tmp_path):
    """The checks do not change what a good plan folder reads back as."""
    root = write_plan_dir(tmp_path / "p", two_vehicle_plan())
    assert read_plan_dir(root).vehicle_ids == ("uav1", "uav2")
