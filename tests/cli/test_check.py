"""``aerospline check``: feasibility report, exit codes 0 / 1 / 2."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.interpolate import make_lsq_spline

from aerospline.cli import main
from aerospline.io.trajectory_json import trajectory_to_dict, write_trajectory
from aerospline.spline import SplinePiece, Trajectory, clamped_uniform_knots
from aerospline.units import G_MPS2

KNOTS = clamped_uniform_knots()


def _arc(radius_m: float) -> SplinePiece:
    """A half circle of ``radius_m`` turning right, fitted by scipy (independent of our fit)."""
    th = np.linspace(0.0, math.pi, 2000)
    pts = np.c_[radius_m * np.sin(th), radius_m * (1.0 - np.cos(th))]
    return SplinePiece(4, KNOTS, make_lsq_spline(th / math.pi * 8.0, pts, KNOTS, k=4).c)


@pytest.fixture
def wide_turn(tmp_path):
    """A 200 m turn at 22 m/s: bank 13.9 deg, feasible for the Rascal."""
    path = tmp_path / "wide.json"
    write_trajectory(Trajectory((_arc(200.0),), 22.0), path)
    return path


@pytest.fixture
def tight_turn(tmp_path):
    """A 60 m turn at 22 m/s: bank 39.4 deg, beyond the Rascal's 30 deg."""
    path = tmp_path / "tight.json"
    write_trajectory(Trajectory((_arc(60.0),), 22.0), path)
    return path


def test_feasible_trajectory_exits_0_with_a_report_in_degrees(wide_turn, capsys):
    """A wide turn: exit 0, the report prints the bank in degrees and a FEASIBLE verdict."""
    assert main(["check", str(wide_turn)]) == 0
    out = capsys.readouterr().out
    assert "verdict: FEASIBLE" in out and "violations: none" in out
    bank_deg = math.degrees(math.atan(22.0**2 / (G_MPS2 * 200.0)))
    assert f"{bank_deg:.2f}" in out


def test_tight_turn_exits_1_and_names_the_bank_violation(tight_turn, capsys):
    """A turn tighter than r_min: exit 1, a bank violation over the piece."""
    assert main(["check", str(tight_turn)]) == 1
    out = capsys.readouterr().out
    assert "INFEASIBLE" in out and "bank" in out


def test_json_report_is_parseable_and_in_degrees(tight_turn, capsys):
    """--json prints one JSON object with degree-named fields and the violation list."""
    assert main(["check", str(tight_turn), "--json"]) == 1
    rep = json.loads(capsys.readouterr().out)
    assert rep["feasible"] is False
    assert rep["max_bank_deg"] == pytest.approx(
        math.degrees(math.atan(22.0**2 / (G_MPS2 * 60.0))), rel=1e-3)
    assert rep["limits"]["bank_deg"] == pytest.approx(30.0)
    kinds = {v["kind"] for v in rep["violations"]}
    assert "bank" in kinds
    bank = next(v for v in rep["violations"] if v["kind"] == "bank")
    assert bank["unit"] == "deg" and bank["end_m"] > bank["start_m"]


def test_speed_option_overrides_the_files_speed(wide_turn, capsys):
    """At 28 m/s the 200 m turn banks atan(28^2 / (200 g)) = 21.8 deg."""
    assert main(["check", str(wide_turn), "--speed", "28", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["speed_mps"] == 28.0
    assert rep["max_bank_deg"] == pytest.approx(
        math.degrees(math.atan(28.0**2 / (G_MPS2 * 200.0))), rel=1e-3)


def test_missing_field_exits_2_naming_it(tmp_path, wide_turn, capsys):
    """A piece without control points: exit 2, one line naming pieces[0].control_points."""
    d = json.loads(wide_turn.read_text())
    del d["pieces"][0]["control_points"]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "pieces[0].control_points" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("text, field", [
    ("{not json", "trajectory"),
    ('{"format": "other/1"}', "format"),
    (json.dumps({"format": "aerospline.trajectory/1", "speed_mps": -5, "pieces": []}),
     "speed_mps"),
])
def test_malformed_files_exit_2_naming_the_field(tmp_path, capsys, text, field):
    """Invalid JSON, a wrong format tag, a negative speed: exit 2 and the field's name."""
    bad = tmp_path / "bad.json"
    bad.write_text(text)
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err


def test_bad_knots_exit_2_naming_the_piece(tmp_path, capsys):
    """Decreasing knots in piece 0: exit 2 naming pieces[0].knots."""
    d = trajectory_to_dict(Trajectory((_arc(200.0),), 22.0))
    d["pieces"][0]["knots"] = d["pieces"][0]["knots"][::-1]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    assert main(["check", str(bad)]) == 2
    assert "pieces[0].knots" in capsys.readouterr().err


def test_missing_file_and_bad_speed_exit_2(tmp_path, wide_turn, capsys):
    """No such file, or --speed 0: exit 2 with a one-line message."""
    assert main(["check", str(tmp_path / "nope.json")]) == 2
    assert main(["check", str(wide_turn), "--speed", "0"]) == 2
    err = capsys.readouterr().err
    assert "nope.json" in err and "--speed: must be in [1, 300] m/s" in err


@pytest.fixture
def orbit_turn(tmp_path):
    """A 142.5 m half circle (north, east, south) at 22 m/s: 19.1 deg bank in still air."""
    path = tmp_path / "orbit.json"
    write_trajectory(Trajectory((_arc(142.5),), 22.0), path)
    return path


def test_wind_and_gust_make_a_calm_air_turn_infeasible(orbit_turn, capsys):
    """From the west the wind is a tailwind heading east: tan(phi) = (V + W + gust)^2 / (g R)."""
    assert main(["check", str(orbit_turn)]) == 0
    capsys.readouterr()
    assert main(["check", str(orbit_turn), "--wind", "6@270"]) == 0
    capsys.readouterr()
    assert main(["check", str(orbit_turn), "--wind", "6@270", "--gust", "1.5", "--json"]) == 1
    rep = json.loads(capsys.readouterr().out)
    assert rep["max_bank_deg"] == pytest.approx(
        math.degrees(math.atan(29.5**2 / (G_MPS2 * 142.5))), abs=0.05)
    assert rep["gust_mps"] == 1.5
    assert rep["wind_ne_mps"] == pytest.approx([0.0, 6.0], abs=1e-12)
    assert rep["max_ground_speed_mps"] == pytest.approx(29.5, abs=0.01)
    assert [v["kind"] for v in rep["violations"]] == ["bank"]
    assert main(["check", str(orbit_turn), "--wind", "6@270", "--gust", "1.5"]) == 1
    out = capsys.readouterr().out
    assert "wind:       6.0 m/s from 270 deg, gust margin 1.5 m/s" in out


@pytest.mark.parametrize("wind", ["6", "6@", "fast@45", "-3@10", "6@45@1"])
def test_bad_wind_exits_2_with_one_line(orbit_turn, capsys, wind):
    assert main(["check", str(orbit_turn), f"--wind={wind}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--wind: must be SPEED@FROM_DEG" in err[0]
