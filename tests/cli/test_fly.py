"""``aerospline fly``: plan folders and files, JSON figures, outputs, bad input."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from aerospline.cli import main
from aerospline.cli.fly import collect_trajectories, parse_wind
from aerospline.errors import InputError
from aerospline.io.trajectory_json import write_trajectory
from aerospline.spline import SplinePiece, Trajectory, clamped_uniform_knots
from tests._viewer import page_data

KEYS = {"cross_track_rms_m", "cross_track_max_m", "max_bank_deg", "altitude_error_max_m",
        "speed_error_max_mps", "realtime_factor", "vehicles"}


def _curve(offset_east_m: float = 0.0) -> Trajectory:
    n = np.linspace(0.0, 800.0, 12)
    e = 100.0 * np.sin(np.linspace(0.0, np.pi, 12)) + offset_east_m
    return Trajectory.of([SplinePiece(4, clamped_uniform_knots(4, 12), np.c_[n, e])], 30.0)


@pytest.fixture()
def plan_dir(tmp_path):
    d = tmp_path / "plan"
    (d / "uav1").mkdir(parents=True)
    write_trajectory(_curve(), d / "uav1" / "trajectory.json")
    write_trajectory(_curve(300.0), d / "uav2.trajectory.json")
    return d


def test_fly_plan_dir_json(plan_dir, tmp_path, capsys):
    """A plan folder with both layouts flies both vehicles; --json has the issue's keys."""
    out = tmp_path / "out"
    rc = main(["fly", str(plan_dir), "--duration", "22", "--capture", "8", "--wind", "5@90",
               "-o", str(out), "--json", "--no-plot"])
    summary = json.loads(capsys.readouterr().out)
    assert rc in (0, 1)
    assert KEYS <= set(summary)
    assert summary["success"] is summary["within_targets"] is (rc == 0)
    assert set(summary["vehicles"]) == {"uav1", "uav2"}
    assert summary["wind"]["speed_mps"] == pytest.approx(5.0)
    assert summary["wind"]["from_deg"] == pytest.approx(90.0)
    assert summary["cross_track_max_m"] == max(v["cross_track_max_m"]
                                               for v in summary["vehicles"].values())
    assert summary["cross_track_max_m"] < 3.0 and rc == 0
    with open(out / "tracks.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["vehicle"] for r in rows} == {"uav1", "uav2"}
    assert "bank_deg" in rows[0] and "cross_track_m" in rows[0]
    assert json.loads((out / "fly.json").read_text())["vehicles"].keys() == {"uav1", "uav2"}
    view = page_data(out / "viewer.html")  # the viewer (this plan folder has no mission)
    assert view["kind"] == "fly" and view["vehicles"] == ["uav1", "uav2"]
    assert view["mission"] is None
    assert {g["vehicle"] for g in view["legs"]} == {"uav1", "uav2"}


def test_fly_file_writes_figure(tmp_path, capsys):
    """A trajectory file given directly flies as vehicle <stem> and the PNG figure is written."""
    f = tmp_path / "alpha.trajectory.json"
    write_trajectory(_curve(), f)
    out = tmp_path / "o"
    rc = main(["fly", str(f), "--follower", "virtual-target", "--duration", "12",
               "--capture", "5", "-o", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "alpha" in text and "virtual-target" in text
    png = (out / "fly.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_parse_wind():
    """SPEED@FROM_DEG parses to m/s and radians; malformed text names --wind."""
    assert parse_wind("5@270") == pytest.approx((5.0, math.radians(270.0)))
    assert parse_wind(" 0 @ 0 ") == (0.0, 0.0)
    for bad in ("5", "five@90", "-1@0", "5@nan", "", "5@90@1"):
        with pytest.raises(InputError, match="--wind"):
            parse_wind(bad)


def test_collect_rejects_duplicates_and_empty(tmp_path, plan_dir):
    """A vehicle given twice or a folder with no trajectory is an InputError naming the path."""
    with pytest.raises(InputError, match="vehicle 'uav2' must appear once"):
        collect_trajectories([str(plan_dir / "uav2.trajectory.json"), str(plan_dir)])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="empty"):
        collect_trajectories([str(empty)])


@pytest.mark.parametrize("argv, needle", [
    (["--wind", "north"], "--wind"),
    (["--turbulence", "9"], "gusts"),
    (["--gust", "-1"], "--gust"),
    (["--altitude", "10"], "altitude"),
    (["--jsbsim-root", "/nonexistent", "--aircraft", "rascal"], "aircraft"),
])
def test_bad_options_exit_2(plan_dir, tmp_path, capsys, argv, needle):
    """Bad options exit 2 with a one-line message naming the option, no traceback."""
    rc = main(["fly", str(plan_dir), "--duration", "2", "-o", str(tmp_path / "x"),
               "--no-plot"] + argv)
    err = capsys.readouterr().err
    assert rc == 2
    assert needle in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_missing_and_malformed_inputs_exit_2(tmp_path, capsys):
    """A missing path and a malformed trajectory file exit 2 naming the file."""
    assert main(["fly", str(tmp_path / "nope")]) == 2
    assert "nope" in capsys.readouterr().err
    bad = tmp_path / "b.trajectory.json"
    bad.write_text('{"format": "aerospline.trajectory/1", "speed_mps": 30, "pieces": []}')
    assert main(["fly", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "b.trajectory.json" in err and "pieces" in err


def test_mission_wind_in_plan_dir_and_user_aircraft(plan_dir, tmp_path, capsys):
    """A mission file in the plan folder supplies wind and gusts; --jsbsim-root flies a user's
    model (here the J3Cub copied under another name)."""
    import shutil
    from pathlib import Path

    import jsbsim

    shutil.copy(Path(__file__).parents[1] / "data" / "missions" / "local_two_uav.yaml",
                plan_dir / "mission.yaml")
    (plan_dir / "uav2.trajectory.json").unlink()
    root = tmp_path / "root"
    src = Path(jsbsim.get_default_root_dir()) / "aircraft" / "J3Cub"
    dst = root / "aircraft" / "mycub"
    shutil.copytree(src, dst)
    (dst / "J3Cub.xml").rename(dst / "mycub.xml")
    rc = main(["fly", str(plan_dir), "--jsbsim-root", str(root), "--aircraft", "mycub",
               "--duration", "10", "--capture", "4", "-o", str(tmp_path / "o"), "--json",
               "--no-plot"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert summary["aircraft"] == "mycub"
    assert summary["wind"] == {"speed_mps": pytest.approx(4.0), "from_deg": pytest.approx(90.0),
                               "gust_mps": pytest.approx(1.0)}
    assert summary["vehicles"]["uav1"]["flown_s"] == pytest.approx(10.0, abs=0.1)


def test_mixed_team_flies_each_airframe(tmp_path, capsys):
    """Vehicles the mission names fly their own airframes: the J3Cub preset in JSBSim's J3Cub,
    the Rascal and a custom airframe (no JSBSim model) in the J3Cub with their own limits. Each
    flies a half turn that its own bank limit makes tight (the guidance saturates downwind):
    the guidance and the roll loop's envelope are each airframe's own bank limit, the flown
    bank stays within it + 0.1 deg at every JSBSim step, the airspeed in its own band."""
    from aerospline.io.mission_file import load_mission
    from tests._plan_fixture import MIXED_MISSION_TEXT
    from tests.sim.test_jsbsim_backend import _tight_turn

    d = tmp_path / "plan"
    d.mkdir()
    (d / "mission.yaml").write_text(MIXED_MISSION_TEXT)
    mission = load_mission(MIXED_MISSION_TEXT)
    speeds = {"rascal1": 22.0, "cub1": 30.0, "slow1": 21.0}
    for vid, v in speeds.items():
        write_trajectory(_tight_turn(mission.vehicle(vid).airframe, v),
                         d / f"{vid}.trajectory.json")
    # each alone at its trajectory's speed (coordinated, the ground-speed cap for the turns
    # ahead keeps the bank off the limit that this test needs to reach)
    rc = main(["fly", str(d), "--capture", "4", "-o", str(tmp_path / "o"), "--json",
               "--no-plot", "--no-coordination"])
    summary = json.loads(capsys.readouterr().out)
    assert rc in (0, 1)
    veh = summary["vehicles"]
    assert {k: v["airframe"] for k, v in veh.items()} == {"rascal1": "rascal", "cub1": "j3cub",
                                                          "slow1": "slow"}
    assert all(v["aircraft"] == "J3Cub" for v in veh.values())
    assert veh["slow1"]["guidance_max_bank_deg"] == pytest.approx(28.0)
    assert veh["rascal1"]["guidance_max_bank_deg"] == pytest.approx(30.0)
    for vid, v in veh.items():
        af = mission.vehicle(vid).airframe
        assert v["max_bank_all_deg"] <= math.degrees(af.max_bank_rad) + 0.1
        assert v["max_bank_all_deg"] > math.degrees(af.max_bank_rad) - 3.0  # near the limit
        assert af.min_speed_mps <= v["airspeed_min_mps"] <= v["airspeed_max_mps"] \
            <= af.max_speed_mps
        assert v["cross_track_max_m"] < 8.0
        assert v["arrival_s"] == pytest.approx(v["flown_s"])
    assert summary["arrival_lateness_spread_s"] == pytest.approx(
        max(v["arrival_s"] - v["planned_s"] for v in veh.values())
        - min(v["arrival_s"] - v["planned_s"] for v in veh.values()))
    # --airframe still sets one airframe for all
    main(["fly", str(d), "--duration", "2", "--capture", "1", "--airframe", "rascal", "-o",
          str(tmp_path / "o2"), "--json", "--no-plot"])
    veh = json.loads(capsys.readouterr().out)["vehicles"]
    assert {v["airframe"] for v in veh.values()} == {"rascal"}


# -- coordinated flight (the team in lockstep with the consensus law) -------------------------

MIXED_THREE = Path(__file__).parents[1] / "data" / "missions" / "mixed_three.yaml"


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """Plan folders of the embedded default mission and of mixed_three.yaml, made once."""
    root = tmp_path_factory.mktemp("fly-coordinated")
    out = {}
    for key, src in (("default", []), ("mixed_three", [str(MIXED_THREE)])):
        d = root / key
        assert main(["plan", *src, "-o", str(d), "--no-plot"]) == 0
        out[key] = d
    return out


def _own_limits(plan_dir, veh: dict, tracks) -> None:
    """Each vehicle's flown bank within its own phi_max + 0.1 deg at every JSBSim step, its
    flown airspeed and its airspeed commands within its own band."""
    from aerospline.io.plan_dir import read_plan_dir

    plan = read_plan_dir(plan_dir)
    assert set(veh) == set(plan.vehicle_ids)
    with open(tracks) as fh:
        rows = list(csv.DictReader(fh))
    for vid, vp in plan.vehicles.items():
        af, v = vp.airframe, veh[vid]
        assert v["max_bank_all_deg"] <= math.degrees(af.max_bank_rad) + 0.1, vid
        assert af.min_speed_mps <= v["airspeed_min_mps"] <= v["airspeed_max_mps"] \
            <= af.max_speed_mps, vid
        cmd = np.array([float(r["airspeed_cmd_mps"]) for r in rows if r["vehicle"] == vid])
        # the band, its lower edge raised to the J3Cub stand-in's least airspeed (19 m/s)
        assert cmd.min() >= max(af.min_speed_mps, 19.0) - 1e-9, vid
        assert cmd.max() <= af.max_speed_mps + 1e-9, vid
        assert np.ptp(cmd) > 0.5, vid  # the consensus does move the speed commands


@pytest.mark.parametrize("key", ["default", "mixed_three"])
def test_fly_coordinated_arrival_spread(planned, key, tmp_path, capsys):
    """Two or more vehicles fly coordinated by default: the arrival spread at the segment ends
    (as aerospline simulate defines it) stays within 0.5 s, each aircraft within its own bank
    limit and speed band, on the path (cross-track max within 3 m)."""
    out = tmp_path / "o"
    rc = main(["fly", str(planned[key]), "--duration", "150", "-o", str(out), "--json",
               "--no-plot"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert summary["coordinated"] is True
    reached = [x for x in summary["arrival_spread_s"] if x is not None]
    assert len(reached) >= 5
    assert summary["arrival_spread_max_s"] == pytest.approx(max(reached))
    assert summary["arrival_spread_max_s"] <= 0.5
    assert summary["cross_track_max_m"] < 3.0
    _own_limits(planned[key], summary["vehicles"], out / "tracks.csv")


def test_fly_team_without_consensus_spreads(planned):
    """The same default plan flown without the consensus (u = 1: each vehicle on its own
    desired speed profile) spreads its arrivals beyond 0.5 s: the coordinated test above
    measures the coordination, not a plan that arrives together anyway."""
    from aerospline.cli.fly import aircraft_per_vehicle, collect_trajectories, sub_goal_pieces
    from aerospline.coordination.segments import segment_table
    from aerospline.io.mission_file import load_mission
    from aerospline.sim.jsbsim_backend import fly_team

    d = planned["default"]
    trajs, mpath = collect_trajectories([str(d)])
    mission = load_mission(mpath)
    wind = mission.wind.simulator_wind()
    cfg = aircraft_per_vehicle(trajs, mission, airframe=None, aircraft=None, root_dir=None)
    names = list(trajs)
    sgp = sub_goal_pieces([str(d)], trajs)
    table = segment_table([trajs[k] for k in names], [sgp[k] for k in names],
                          airframes=[cfg[k].airframe for k in names],
                          wind_ne_mps=wind.mean_ne_mps, measure=False)
    flown = dict(zip(names, table.trajectories(), strict=True))
    rep = fly_team(flown, table.coordination_maps(), config=cfg, wind=wind,
                   duration_s=150.0, coordinate=False)
    assert rep.coordinated is False
    assert rep.arrival_spread_max_s > 0.5
