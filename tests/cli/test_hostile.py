"""Hostile input: each class of broken or extreme input is refused with one line, exit 2.

The contract of every command: bad input is answered by exactly one line on stderr that names
the field, exit code 2, no traceback, no file outside the output folder, never a silently wrong
result. Each test stands for a class of inputs, not for one example.
"""

from __future__ import annotations

import copy
import json
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml

from aerospline.cli import main
from aerospline.errors import InputError
from aerospline.io import limits
from aerospline.io import messages as msg
from aerospline.io.mission_file import load_mission
from aerospline.io.trajectory_json import trajectory_from_dict, trajectory_to_dict
from aerospline.spline import SplinePiece, Trajectory, clamped_uniform_knots

DATA = Path(__file__).resolve().parents[1] / "data"
MISSION = yaml.safe_load((DATA / "missions" / "local_two_uav.yaml").read_text())
SCENARIO = json.loads((DATA / "scenarios" / "nfz-10km.json").read_text())


def refused(argv, capsys, field: str) -> str:
    """``main(argv)`` exits 2 with one stderr line naming ``field``; returns that line."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert field in lines[0], lines[0]
    return lines[0]


def mission_with(tmp_path, edit, *, name="m.json") -> Path:
    doc = copy.deepcopy(MISSION)
    edit(doc)
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


def straight_piece(n0=0.0, length=300.0) -> SplinePiece:
    cp = np.column_stack([np.linspace(n0, n0 + length, 12), np.zeros(12)])
    return SplinePiece(4, clamped_uniform_knots(4, 12), cp)


def traj_file(tmp_path, doc, name="t.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


# -- class 1: ids are names, never paths --------------------------------------------------------

@pytest.mark.parametrize("bad_id", ["../../escaped", ".", "..", "a/b", "uav\n1", "   ", "",
                                    "x" * 33, "-lead", "uav 1", "a\x00b"])
def test_ids_that_are_paths_are_refused_and_nothing_is_written(tmp_path, capsys, bad_id):
    """A vehicle or target id that is not a plain name is refused before any file is written."""
    for where in ("vehicles", "targets"):
        out = tmp_path / "deep" / "out"
        p = mission_with(tmp_path, lambda d, w=where: d[w][0].__setitem__("id", bad_id))
        refused(["plan", p, "-o", out, "--no-plot"], capsys, f"{where}[0].id")
        assert not (tmp_path / "deep").exists()
        assert not (tmp_path / "escaped").exists()


def test_id_pattern_is_documented():
    """The pattern in the policy is the one docs/input-limits.md states."""
    doc = (Path(__file__).resolve().parents[2] / "docs" / "input-limits.md").read_text()
    assert limits.ID_PATTERN.pattern in doc
    for name in limits.RANGES:
        assert f"`{name}`" in doc, name


# -- class 2: tracebacks on nesting and overflow ----------------------------------------------

@pytest.mark.parametrize("kind", ["json", "yaml"])
def test_deeply_nested_mission_is_refused(tmp_path, capsys, kind):
    """Nesting of 100,000 levels is refused by depth, not by Python's recursion limit."""
    p = tmp_path / f"deep.{kind}"
    p.write_text("[" * 100_000 + "]" * 100_000)
    refused(["plan", p, "-o", tmp_path / "o"], capsys, "nest")


def test_deeply_nested_trajectory_and_scenario_are_refused(tmp_path, capsys):
    """Trajectory and scenario files nested too deep: one line, exit 2."""
    p = tmp_path / "deep.json"
    p.write_text('{"pieces": ' + "[" * 50_000 + "]" * 50_000 + "}")
    refused(["check", p], capsys, "nest")
    refused(["route", p], capsys, "nest")


@pytest.mark.parametrize("value", [10**400, 1e308, 1e154, -1e154])
def test_huge_numbers_in_a_mission_are_refused(tmp_path, capsys, value):
    """Coordinates whose squares overflow, and integers no float holds, name their field."""
    p = tmp_path / "m.json"
    doc = copy.deepcopy(MISSION)
    doc["vehicles"][0]["start"]["north_m"] = value
    text = json.dumps(doc)
    p.write_text(text)
    refused(["plan", p, "-o", tmp_path / "o"], capsys, "vehicles[0].start.north_m")


@pytest.mark.parametrize("key,value", [("speed_mps", 10**400), ("speed_mps", 1e308),
                                       ("speed_mps", 1e-300)])
def test_huge_numbers_in_a_trajectory_are_refused(tmp_path, capsys, key, value):
    """A trajectory speed beyond any airspeed: one line naming speed_mps."""
    doc = trajectory_to_dict(Trajectory((straight_piece(),), 22.0))
    doc[key] = value
    del doc["duration_s"]
    refused(["check", traj_file(tmp_path, doc)], capsys, key)


def test_huge_coordinates_in_a_trajectory_are_refused(tmp_path, capsys):
    """Control points at 1e154 m (squares overflow): refused by the coordinate bound."""
    doc = trajectory_to_dict(Trajectory((straight_piece(),), 22.0))
    doc["pieces"][0]["control_points"][3][1] = 1e154
    refused(["check", traj_file(tmp_path, doc)], capsys, "pieces[0].control_points[3][1]")


def test_check_speed_too_large_is_refused(tmp_path, capsys):
    """``check --speed 1e308`` and ``--speed 10**400``: one line naming --speed."""
    p = traj_file(tmp_path, trajectory_to_dict(Trajectory((straight_piece(),), 22.0)))
    refused(["check", p, "--speed", "1e308"], capsys, "--speed")
    refused(["check", p, "--speed", str(10**400)], capsys, "--speed")


@pytest.mark.parametrize("text,field", [
    ("n 2\nm 1000000000000\ntmax 10\n0 0 0\n1 1 0\n", ":2: m"),
    ("n 60000\nm 1\ntmax 10\n", ":1: n"),
    ("n 2\nm 1\ntmax 1e308\n0 0 0\n1 1 0\n", ":3: tmax"),
    ("n 3\nm 1\ntmax 10\n0 0 0\n1 1 1e308\n2 2 0\n", "point 1 score"),
    ("n 3\nm 1\ntmax 10\n0 0 0\n1e154 1 1\n2 2 0\n", "point 1 x"),
])
def test_top_instances_that_overflow_are_refused(tmp_path, capsys, text, field):
    """TOP instances asking for a huge matrix, many vehicles or overflowing sums."""
    p = tmp_path / "inst.txt"
    p.write_text(text)
    refused(["top", p], capsys, field)


@pytest.mark.parametrize("argv,field", [
    (["--duration", "1e308"], "--duration"),
    (["--duration", "0"], "--duration"),
    (["--gust", "1e308"], "--gust"),
    (["--wind", "5@1e308"], "--wind"),
    (["--wind", "1e308@90"], "--wind"),
    (["--min-segment", "1e308"], "--min-segment"),
    (["--min-segment", "1e-9"], "--min-segment"),
    (["--packet-loss", "2"], "--packet-loss"),
])
def test_simulate_options_out_of_range_are_refused(tmp_path, capsys, argv, field):
    """Simulator options outside their physical range: one line, before anything is flown."""
    refused(["simulate", "-o", tmp_path / "o", *argv], capsys, field)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("edit,field", [
    (lambda d: d["wind"].__setitem__("speed_mps", 1e308), "wind.speed_mps"),
    (lambda d: d["vehicles"][0]["airframe"].__setitem__("max_roll_rate_dps", 1e-9),
     "vehicles[0].airframe.max_roll_rate_dps"),
    (lambda d: d["vehicles"][0]["airframe"].__setitem__("speed_mps", 1e-6),
     "vehicles[0].airframe.speed_mps"),
])
def test_mission_physics_out_of_range_is_refused(tmp_path, capsys, edit, field):
    """Wind of 1e308 m/s, a roll rate of 1e-9 deg/s, an airframe speed of 1e-6 m/s."""
    refused(["plan", mission_with(tmp_path, edit), "-o", tmp_path / "o"], capsys, field)


# -- class 3: bounded work ----------------------------------------------------------------------

@pytest.mark.parametrize("radius", [1e9, 1e5, 20000.0])
def test_route_with_a_radius_wider_than_the_area_is_refused(tmp_path, capsys, radius):
    """A turning radius beyond the area's side is refused at once instead of searching."""
    doc = copy.deepcopy(SCENARIO)
    doc["turning_radius_m"] = radius
    p = traj_file(tmp_path, doc, "sc.json")
    refused(["route", p], capsys, "turning_radius_m")


def test_wide_turn_routes_get_a_coarser_lattice():
    """A radius above 4 lattice cells is planned on a lattice of radius / 4 (bounded work)."""
    from aerospline.planning import lattice

    seen = {}
    real = lattice.plan_route

    def spy(airspace, start, goal, prims, **kw):
        seen["res"] = prims.spec.resolution_m
        raise InputError("stop: spied")

    lattice.plan_route = spy
    try:
        from aerospline.io.scenario import scenario_from_dict

        doc = copy.deepcopy(SCENARIO)
        doc["turning_radius_m"] = 4000.0
        sc = scenario_from_dict(doc)
        with pytest.raises(InputError, match="spied"):
            lattice.solve_route(sc.airspace, sc.start, sc.goal, speed_mps=sc.speed_mps,
                                turning_radius_m=sc.turning_radius_m)
    finally:
        lattice.plan_route = real
    assert seen["res"] == pytest.approx(1000.0, rel=1e-5)


# -- class 4: nonsense accepted as a result -----------------------------------------------------

@pytest.mark.parametrize("edit,field", [
    (lambda d: d["vehicles"][0]["start"].__setitem__("heading_deg", 1e308),
     "vehicles[0].start.heading_deg"),
    (lambda d: d["vehicles"][0]["start"].__setitem__("heading_deg", 720),
     "vehicles[0].start.heading_deg"),
    (lambda d: d.__setitem__("altitude_m", 1e308), "altitude_m"),
    (lambda d: d["targets"][0].__setitem__("confirm_orbit_s", 1e308),
     "targets[0].confirm_orbit_s"),
    (lambda d: d["vehicles"][0]["sensor"].__setitem__("footprint_radius_m", 1e308),
     "vehicles[0].sensor.footprint_radius_m"),
    (lambda d: d["network"].__setitem__("rate_hz", 1e308), "network.rate_hz"),
    (lambda d: d["network"].__setitem__("rate_hz", 1e-308), "network.rate_hz"),
    (lambda d: d.__setitem__("origin", {"lat_deg": 35.7, "lon_deg": -120.7,
                                        "height_m": 1e308}), "origin.height_m"),
    (lambda d: d["vehicles"][1].__setitem__("time_budget_s", 1e-9),
     "vehicles[1].time_budget_s"),
    (lambda d: d["faults"][0].__setitem__("lost_at_s", 1e308), "faults[0].lost_at_s"),
])
def test_mission_nonsense_is_refused(tmp_path, capsys, edit, field):
    """Values no mission can contain are refused with their field and range."""
    line = refused(["plan", mission_with(tmp_path, edit), "-o", tmp_path / "o"], capsys, field)
    assert "must be" in line


def test_budget_that_cannot_reach_the_goal_is_refused():
    """A goal farther than the budget flies at top speed: refused naming the budget."""
    doc = copy.deepcopy(MISSION)
    doc["vehicles"][1]["goal"] = {"north_m": 900, "east_m": 900}
    doc["vehicles"][1]["time_budget_s"] = 10
    with pytest.raises(InputError, match=r"vehicles\[1\]\.time_budget_s: must be >= "):
        load_mission(doc)


@pytest.mark.parametrize("argv,field", [
    (["--speed", "1e308"], "--speed"),
    (["--tolerance", "1e-12"], "--tolerance"),
    (["--control-points", "1000"], "--control-points"),
    (["--pieces", "0"], "--pieces"),
])
def test_fit_options_out_of_range_are_refused(capsys, argv, field):
    """fit with a speed of 1e308, a picometre tolerance or 1,000 control points per piece."""
    refused(["fit", *argv], capsys, field)


def test_trajectory_whose_stated_lengths_disagree_is_refused(tmp_path, capsys):
    """Stated length_m (trajectory or piece) or duration_s that the control points deny."""
    good = trajectory_to_dict(Trajectory((straight_piece(), straight_piece(300.0)), 22.0))
    assert main(["check", str(traj_file(tmp_path, good))]) == 0
    capsys.readouterr()
    for path, field in ((("length_m",), "length_m"), (("duration_s",), "duration_s"),
                        (("pieces", 1, "length_m"), "pieces[1].length_m")):
        doc = copy.deepcopy(good)
        node = doc
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] *= 1.5
        line = refused(["check", traj_file(tmp_path, doc)], capsys, field)
        assert "must agree with the control points" in line


def test_piece_with_an_unknown_key_is_refused(tmp_path, capsys):
    """A typo inside a piece (``knot`` for ``knots``) is refused, not ignored."""
    doc = trajectory_to_dict(Trajectory((straight_piece(),), 22.0))
    doc["pieces"][0]["speed_mps"] = 30.0
    refused(["check", traj_file(tmp_path, doc)], capsys, "pieces[0].speed_mps: unknown key")


@pytest.mark.parametrize("where", ["", "start", "area", "aircraft", "obstacles"])
def test_scenario_with_an_unknown_key_is_refused(tmp_path, capsys, where):
    """A scenario whose only fault is an unknown key names that key."""
    doc = copy.deepcopy(SCENARIO)
    node = doc if not where else (doc[where][0] if where == "obstacles" else doc[where])
    node["turning_radius"] = 150.0
    field = "turning_radius: unknown key" if not where else ".turning_radius: unknown key"
    refused(["route", traj_file(tmp_path, doc, "sc.json")], capsys, field)


def test_oversized_mission_file_is_refused_before_parsing(tmp_path, capsys):
    """A mission file above the size cap is refused from its size alone."""
    p = tmp_path / "big.yaml"
    p.write_bytes(b"# " + b"x" * (limits.MAX_BYTES["mission"] + 10) + b"\n")
    refused(["plan", p, "-o", tmp_path / "o"], capsys, "must be at most")


# -- class 5: one line, and a wind that beats the airspeed named as such -----------------------

def test_usage_errors_are_one_line(capsys):
    """argparse's usage errors are one line naming the option too."""
    refused(["fit", "--tolerance", "abc"], capsys, "--tolerance")
    refused(["top", "a.txt", "--stall", "x"], capsys, "--stall")


def test_wind_at_or_above_the_airspeed_is_refused_as_such(tmp_path, capsys):
    """A wind of 20 m/s against an airspeed of 20 m/s is named, not 'no lattice state'."""
    p = mission_with(tmp_path, lambda d: d["wind"].__setitem__("speed_mps", 20))
    line = refused(["plan", p, "-o", tmp_path / "o"], capsys, "wind.speed_mps")
    assert "airspeed" in line


# -- class 6: the decoder refuses what the encoder refuses ----------------------------------

def _reseal(data: bytes, offset: int, fmt: str, value) -> bytes:
    b = bytearray(data)
    struct.pack_into("<" + fmt, b, offset, value)
    struct.pack_into("<I", b, msg.MESSAGE_SIZE_BYTES - 4, zlib.crc32(bytes(b[:-4])))
    return bytes(b)


@pytest.mark.parametrize("offset,fmt,value,field", [
    (18, "f", 1e-40, "speed_mps"),  # a float32 subnormal
    (18, "f", 1e30, "speed_mps"),
    (10, "d", 1.7e308, "start_time_s"),
    (10, "d", 5e-324, None),  # a subnormal start time is a legal time near 0
])
def test_decoder_refuses_what_no_mission_contains(offset, fmt, value, field):
    """Subnormal or absurd speeds and start times of 1.7e308 s do not decode."""
    good = msg.encode_piece(straight_piece(), vehicle_id=1, segment_index=0, start_time_s=1.0,
                            speed_mps=22.0)
    bad = _reseal(good, offset, fmt, value)
    if field is None:
        msg.decode_piece(bad)
        return
    with pytest.raises(InputError, match=field):
        msg.decode_piece(bad)
    with pytest.raises(InputError, match=field):
        msg.encode_piece(straight_piece(), vehicle_id=1, segment_index=0,
                         **{"speed_mps": 22.0, "start_time_s": 1.0, field: value})


# -- class 7: wrong verdicts --------------------------------------------------------------------

def test_out_and_back_in_place_is_not_feasible(tmp_path, capsys):
    """A path 1 km out and straight back is fitted, and check calls it INFEASIBLE."""
    a = np.linspace(0.0, 1000.0, 50)
    pts = np.concatenate([np.column_stack([a, np.zeros(50)]),
                          np.column_stack([a[::-1][1:], np.zeros(49)])])
    csv = tmp_path / "oab.csv"
    csv.write_text("x_north_m,y_east_m\n" + "".join(f"{n},{e}\n" for n, e in pts))
    traj = tmp_path / "oab.json"
    assert main(["fit", str(csv), "-o", str(traj)]) in (0, 1)
    capsys.readouterr()
    assert main(["check", str(traj), "--json"]) == 1
    rep = json.loads(capsys.readouterr().out)
    assert rep["feasible"] is False
    assert rep["max_bank_deg"] is None or rep["max_bank_deg"] > 80.0
    assert any(v["kind"] == "bank" for v in rep["violations"])


def test_piece_of_equal_control_points_is_a_zero_length_input(tmp_path, capsys):
    """Twelve equal control points: an input error (zero length), not 'bank 90 deg'."""
    doc = trajectory_to_dict(Trajectory((straight_piece(),), 22.0))
    doc["pieces"][0]["control_points"] = [[5.0, 5.0]] * 12
    for k in ("length_m", "duration_s"):
        del doc[k]
    del doc["pieces"][0]["length_m"]
    refused(["check", traj_file(tmp_path, doc)], capsys, "pieces[0].control_points")
    with pytest.raises(InputError, match="zero length"):
        trajectory_from_dict(doc)


# -- class 8: raw Python messages, alias bombs --------------------------------------------------

def test_non_utf8_and_nul_files_name_the_field(tmp_path, capsys):
    """Binary mission, trajectory, CSV and TOP files: the field and the offset, not a codec
    message."""
    p = tmp_path / "bin"
    p.write_bytes(b"format: \xff\xfe\n")
    for argv in (["plan", p, "-o", tmp_path / "o"], ["check", p], ["fit", p], ["top", p],
                 ["route", p]):
        line = refused(argv, capsys, "must be UTF-8 text")
        assert "codec" not in line
    p.write_bytes(b"format: aerospline.mission/1\nname: a\x00b\n")
    refused(["plan", p, "-o", tmp_path / "o"], capsys, "NUL")


def test_overlong_id_is_cut_in_the_message(tmp_path, capsys):
    """A 10,000-character id is refused with its field, and the line stays short."""
    p = mission_with(tmp_path, lambda d: d["vehicles"][0].__setitem__("id", "u" * 10_000))
    line = refused(["plan", p, "-o", tmp_path / "o"], capsys, "vehicles[0].id")
    assert len(line) < 400


def test_yaml_alias_bomb_is_refused_before_expanding(tmp_path, capsys):
    """Nine levels of aliases (a billion leaves) are refused at the first alias."""
    lines = ['a0: &a0 ["x","x","x","x","x","x","x","x","x","x"]']
    for i in range(1, 10):
        refs = ",".join([f"*a{i - 1}"] * 10)
        lines.append(f"a{i}: &a{i} [{refs}]")
    p = tmp_path / "bomb.yaml"
    p.write_text("format: aerospline.mission/1\n" + "\n".join(lines) + "\n")
    refused(["plan", p, "-o", tmp_path / "o"], capsys, "aliases")


def test_knots_too_close_together_are_refused(tmp_path, capsys):
    """A knot gap of 1e-308 (span polynomials overflow) is refused naming the knots."""
    doc = trajectory_to_dict(Trajectory((straight_piece(),), 22.0))
    doc["pieces"][0]["knots"][5] = 1e-308
    for k in ("length_m", "duration_s"):
        del doc[k]
    del doc["pieces"][0]["length_m"]
    refused(["check", traj_file(tmp_path, doc)], capsys, "pieces[0].knots")


# -- plan folders: files that do not belong together, quantities out of range ------------------

def _fixture_plan(tmp_path) -> Path:
    from tests._plan_fixture import write_fixture_plan

    return write_fixture_plan(tmp_path / "plan")


def _delete_trajectory(d: Path):
    (d / "uav2" / "trajectory.json").unlink()


def _delete_mission(d: Path):
    (d / "mission.yaml").unlink()


def _delete_path(d: Path):
    (d / "uav1" / "path.csv").unlink()


def _foreign_mission(d: Path):
    (d / "mission.yaml").write_text((DATA / "missions" / "local_two_uav.yaml").read_text())


def _plan_json(edit):
    def apply(d: Path):
        index = json.loads((d / "plan.json").read_text())
        edit(index)
        (d / "plan.json").write_text(json.dumps(index))
    return apply


@pytest.mark.parametrize("command", ["simulate", "fly"])
@pytest.mark.parametrize("damage, field", [
    (_delete_trajectory, "files.uav2/trajectory.json: must be present"),
    (_delete_mission, "files.mission.yaml: must be present"),
    (_delete_path, "files.uav1/path.csv: must be present"),
    (_foreign_mission, "mission.yaml: must be the file plan.json lists"),
    (_plan_json(lambda i: i["vehicles"]["uav1"].update(speed_mps=1e308)),
     "vehicles.uav1.speed_mps: must be in [1, 300] m/s, got 1e+308"),
    (_plan_json(lambda i: i["vehicles"]["uav2"]["sub_goals"][0].update(arrival_s=1e308)),
     "vehicles.uav2.sub_goals[0].arrival_s: must be in"),
    (_plan_json(lambda i: i.update(planning_seconds=10**400)), "planning_seconds: must be a"),
])
def test_plan_folder_whose_files_do_not_belong_together_is_refused(tmp_path, capsys, command,
                                                                    damage, field):
    """A plan folder with a file deleted, another mission's file copied in, or a quantity out
    of range in plan.json: every command that reads a plan folder refuses it in one line
    naming the field, exit 2, and writes nothing."""
    d = _fixture_plan(tmp_path)
    damage(d)
    out = tmp_path / "out"
    refused([command, d, "-o", out], capsys, field)
    assert not out.exists()


# -- gusts: wind + gust below every vehicle's minimum airspeed ---------------------------------

@pytest.mark.parametrize("gust", [12.0, 30.0, 50.0])
def test_mission_gust_that_leaves_a_vehicle_unflyable_is_refused(tmp_path, capsys, gust):
    """wind 4 m/s + gust must stay below the 16 m/s minimum airspeed: 12, 30 and 50 m/s gusts
    used to pass (the gust range alone allows 50 m/s)."""
    p = mission_with(tmp_path, lambda d: d["wind"].__setitem__("gust_mps", gust))
    line = refused(["plan", p, "-o", tmp_path / "o", "--no-plot"], capsys, "wind.gust_mps")
    assert "must be in [0, 12) m/s" in line and "minimum airspeed 16 m/s" in line
    assert not (tmp_path / "o").exists()


def test_mission_gust_below_the_bound_is_accepted():
    """Just inside the bound the mission loads."""
    doc = copy.deepcopy(MISSION)
    doc["wind"]["gust_mps"] = 11.9
    assert load_mission(doc).wind.gust_mps == 11.9


@pytest.mark.parametrize("command, argv", [
    ("simulate", ["--gust", "12"]),  # fixture: wind 5 m/s, Rascal minimum 17 m/s
    ("simulate", ["--wind", "10@90", "--gust", "7"]),
    ("fly", ["--gust", "30"]),
])
def test_gust_option_that_leaves_a_vehicle_unflyable_is_refused(tmp_path, capsys, command,
                                                                argv):
    """``--gust`` of simulate and fly: wind + gust below each vehicle's minimum airspeed."""
    d = _fixture_plan(tmp_path)
    line = refused([command, d, "-o", tmp_path / "o", *argv], capsys, "--gust")
    assert "minimum airspeed 17 m/s" in line
    assert not (tmp_path / "o").exists()


def test_check_gust_margin_beyond_the_minimum_airspeed_is_refused(tmp_path, capsys):
    """``check --gust``: the margin must leave the airframe flyable too (Rascal: 17 m/s)."""
    d = _fixture_plan(tmp_path)
    refused(["check", d / "uav1" / "trajectory.json", "--wind", "5@0", "--gust", "12"], capsys,
            "--gust: must be in [0, 12) m/s")


# -- options of the flying-system commands and of campaign: the same policy --------------------

_FLYING = {
    "autopilot": ["--vehicle", "uav1"],
    "onboard": ["--vehicle", "uav1"],
    "ground": ["--key-file", "k.key"],
    "fleet": [],
    "campaign": ["--runs", "2"],
}


@pytest.mark.parametrize("command, argv, field", [
    *[(c, [opt, v], opt) for c in ("autopilot", "onboard", "ground", "fleet")
      for opt in ("--time-scale",) for v in ("0", "1e308", "nan", "-1", "abc")],
    *[(c, ["--epoch", v], "--epoch") for c in ("autopilot", "onboard", "ground")
      for v in ("1e308", "-5", "inf")],
    *[(c, ["--seed", v], "--seed") for c in ("autopilot", "onboard", "ground", "fleet",
                                             "campaign")
      for v in ("-1", "1.5", "10" * 200, "4294967296")],
    *[(c, ["--loss", v], "--loss") for c in ("autopilot", "onboard") for v in ("1.5", "nan")],
    *[(c, ["--loss", "0.99"], "--loss") for c in ("ground", "fleet")],
    *[(c, ["--duration", v], "--duration") for c in ("autopilot", "onboard")
      for v in ("0", "1e308")],
    *[(c, ["--outage", v], "--outage") for c in ("autopilot", "onboard")
      for v in ("5-2", "0-1e308", "a-b", "7")],
    *[(c, ["--base-port", v], "--base-port") for c in ("onboard", "ground", "fleet")
      for v in ("80", "70000", "1e3", "65530")],
    ("autopilot", ["--sysid", "255"], "--sysid"),
    ("autopilot", ["--sysid", "1.5"], "--sysid"),
    ("onboard", ["--tick-rate", "1e308"], "--tick-rate"),
    ("onboard", ["--tick-rate", "0.1"], "--tick-rate"),
    ("fleet", ["--startup", "1e308"], "--startup"),
    ("fleet", ["--kill", "uav1@1e308"], "--kill"),
    ("campaign", ["--runs", "10" * 40], "--runs"),
    ("campaign", ["--workers", "1000"], "--workers"),
    ("campaign", ["--lose-vehicle", "nan"], "--lose-vehicle"),
    ("campaign", ["--lose-vehicle", "0.5", "--lose-window", "0:1e308"], "--lose-window"),
    ("campaign", ["--planner-time-limit", "1e-9"], "--planner-time-limit"),
    ("campaign", ["--planner-time-limit", "1e308"], "--planner-time-limit"),
    ("campaign", ["--seed", "4294967295"], "--seed"),  # the second run's seed overflows
])
def test_flying_system_and_campaign_options_out_of_range_are_refused(
        tmp_path, capsys, monkeypatch, command, argv, field):
    """campaign, autopilot, onboard, ground and fleet take their options through
    cli/_options.py: one line naming the option and its range, exit 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    line = refused([command, *_FLYING[command], *argv, "-o", tmp_path / "o"], capsys, field)
    assert "must be" in line
    assert not (tmp_path / "o").exists()


# -- bounded work that says so ---------------------------------------------------------------

@pytest.mark.parametrize("limit_s, stopped", [("0.001", True), ("60", False)])
def test_team_search_says_when_it_stops_at_its_limit(tmp_path, capsys, limit_s, stopped):
    """The team search ends at its time limit or at its iteration budget; at the limit,
    ``plan`` says so in one stderr line and in plan.json's ``limits`` (1 ms is far too short
    for the 5,000 iterations of the default mission's search; 60 s is far more than enough)."""
    out = tmp_path / "p"
    assert main(["plan", "-o", str(out), "--no-plot", "--time-limit", limit_s]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("team search:")]
    assert lines == ([f"team search: stopped at its {float(limit_s):.3g} s limit (the best "
                      f"allocation found by then is planned)"] if stopped else [])
    index = json.loads((out / "plan.json").read_text())
    assert index["limits"]["team_search"] == {"limit_s": float(limit_s),
                                              "stopped_at_limit": stopped}


@pytest.mark.parametrize("limit_s, stopped", [(0.0, True), (None, False)])
def test_route_search_says_when_its_smoothing_stops_at_its_limit(capsys, monkeypatch,
                                                                 limit_s, stopped):
    """The route's smoothing has a wall-clock limit; reaching it is said on stderr in one line
    (a 0 s limit is reached at once; the default 2 s is far more than this route needs)."""
    from aerospline.planning import lattice

    if limit_s is not None:
        monkeypatch.setattr(lattice, "SMOOTH_TIME_LIMIT_S", limit_s)
    scenario = DATA / "scenarios" / "nfz-10km.json"
    assert main(["route", str(scenario)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == (["route search: smoothing stopped at its 0 s limit (the lattice path "
                    "shortened as far as it got)"] if stopped else [])
