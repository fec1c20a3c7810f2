"""Tests of ``aerospline simulate`` (short runs on the fixture plan)."""

import json
import math

import pytest

from aerospline.cli import main
from tests._plan_fixture import write_fixture_plan
from tests._viewer import page_data


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory):
    """The two-Rascal fixture plan directory."""
    return write_fixture_plan(tmp_path_factory.mktemp("plan") / "plan")


def test_json_metrics_and_outputs(plan_dir, tmp_path, capsys):
    """--json prints the issue's keys; logs, simulate.json and figures are written."""
    out = tmp_path / "sim"
    rc = main(["simulate", str(plan_dir), "--wind", "6@45", "--gust", "1", "--packet-loss",
               "0.3", "--seed", "3", "-o", str(out), "--json"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("cross_track_rms_m", "cross_track_max_m", "coordination_error_max_s",
                "arrival_spread_max_s", "saturation_s", "realtime_factor", "vehicles"):
        assert key in d
    assert set(d["vehicles"]) == {"uav1", "uav2"}
    assert d["success"] is True  # every vehicle reached its end: exit 0
    assert d["cross_track_max_m"] < 15.0
    seg = d["segments"]  # 4 sub-goal cuts, split until each vehicle holds one piece
    assert seg["n_segments"] == 4 + len(seg["split_s"])
    assert all(n == 1 for row in seg["pieces_per_segment"] for n in row if n)
    assert d["packet_loss"] == 0.3 and d["packets"]["delivered"] < d["packets"]["sent"]
    header = (out / "uav1.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["time_s", "north_m", "east_m"] and header[-1] == "neighbours_heard"
    for name in ("segments.png", "tracks.png", "progress.png", "coordination.png",
                 "simulate.json"):
        assert (out / name).stat().st_size > 1000
    # the viewer: the plan's mission, the flown trajectories with their segment boundaries,
    # and the coordination error from the logged coordination states
    view = page_data(out / "viewer.html")
    assert view["kind"] == "simulate" and view["mission"]["name"] == "fixture-two-uav"
    assert {g["vehicle"] for g in view["legs"]} == {"uav1", "uav2"}
    assert all(len(g["segments"]["t"]) >= 4 for g in view["legs"])
    ce = [x for x in view["team"]["coordination_error_s"] if x is not None]
    assert 0 < max(ce) <= d["coordination_error_max_s"] + 5.0


def test_no_coordination_and_l1(plan_dir, tmp_path, capsys):
    """--no-coordination and --follower l1 run; the text report names them."""
    rc = main(["simulate", str(plan_dir), "--no-coordination", "--follower", "l1",
               "--duration", "40", "--no-plot", "-o", str(tmp_path / "s")])
    text = capsys.readouterr().out
    assert rc == 1  # stopped at 40 s: nobody finished
    assert "follower l1" in text and "coordination off" in text
    assert json.loads((tmp_path / "s" / "simulate.json").read_text())["success"] is False


@pytest.mark.parametrize("argv, field", [
    (["--wind", "fast"], "--wind"),
    (["--packet-loss", "1.5"], "--packet-loss"),
    (["--gust", "-1"], "--gust"),
])
def test_bad_options_exit_2(plan_dir, tmp_path, capsys, argv, field):
    """Bad option values exit 2 with a one-line message naming the option."""
    rc = main(["simulate", str(plan_dir), "--no-plot", "-o", str(tmp_path / "s"), *argv])
    assert rc == 2
    assert field in capsys.readouterr().err


def test_missing_plan_dir_exits_2(tmp_path, capsys):
    """A folder without plan.json exits 2 naming it."""
    assert main(["simulate", str(tmp_path), "--no-plot"]) == 2
    assert "plan.json" in capsys.readouterr().err


def test_mixed_team_flies_each_airframe(tmp_path, capsys):
    """A plan of three airframes (different speeds, bank and roll limits): every vehicle flies
    its own, within its bank limit + 0.1 deg and its speed band; arrival spread <= 0.5 s; no
    note about a shared airframe any more."""
    from aerospline.io.plan_dir import write_plan_dir
    from tests._plan_fixture import mixed_team_plan

    plan = mixed_team_plan()
    d = write_plan_dir(tmp_path / "plan", plan)
    rc = main(["simulate", str(d), "--seed", "2", "-o", str(tmp_path / "sim"), "--json",
               "--no-plot"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert "notes" not in out
    afs = {vid: af for vid, af in zip(plan.vehicles, plan.airframes(), strict=True)}
    assert {v["airframe"] for v in out["vehicles"].values()} == {"rascal", "j3cub", "slow"}
    for vid, v in out["vehicles"].items():
        af = afs[vid]
        assert v["airframe"] == af.name
        assert v["bank_max_deg"] <= math.degrees(af.max_bank_rad) + 0.1
        assert af.min_speed_mps <= v["speed_min_mps"] <= v["speed_max_mps"] <= af.max_speed_mps
        assert (af.min_speed_mps <= v["speed_command_min_mps"]
                <= v["speed_command_max_mps"] <= af.max_speed_mps)
        assert v["finish_time_s"] is not None
    # the J3Cub flies faster than the Rascal's band allows
    assert out["vehicles"]["cub1"]["speed_min_mps"] > 28.0
    assert out["arrival_spread_max_s"] <= 0.5
