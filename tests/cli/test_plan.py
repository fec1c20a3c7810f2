"""``aerospline plan``: plan directory, figure, JSON, bad input."""

import json

import pytest

from aerospline.cli import main
from aerospline.coordination.segments import nominal_timing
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


def test_plan_writes_the_separation_check_and_resolves_the_default_crossing(tmp_path, capsys):
    """The default mission's two routes cross near the start at one altitude: separation.json
    holds the conflict, the speed-profile delay that clears it (the resolution the mission
    manager makes before its first dispatch), its cost and the delayed timing."""
    out = tmp_path / "plan"
    assert main(["plan", "-o", str(out), "--no-plot"]) == 0
    text = capsys.readouterr().out
    doc = json.loads((out / "separation.json").read_text())
    assert doc["format"] == "aerospline.separation/1"
    before, after = doc["before"], doc["after"]
    assert before["required_m"] == 81.0  # 50 + 2 * 10 + 22 * 0.5
    assert not before["clear"] and before["pairs"][0]["least_m"] < 81.0
    assert doc["resolved"] and after["clear"] and after["pairs"][0]["least_m"] >= 81.0
    assert doc["least_after_m"] == after["pairs"][0]["least_m"]
    (act,) = doc["actions"]
    assert act["kind"] == "speed" and act["delay_s"] > 0
    assert act["cost_s"] == act["delay_s"] and act["cost_m"] == 0.0
    late = act["vehicle"]
    assert doc["delays_s"][late] == act["delay_s"]
    on_time = ({"uav1", "uav2"} - {late}).pop()
    assert doc["timing"][on_time] is None
    # the delayed vehicle's timing ends later than its nominal one (wind-aware, in the
    # mission's wind, slowed where a turn needs it) by the delay, on the same route
    plan = read_plan_dir(out)
    nominal = nominal_timing(plan.vehicles[late].trajectory,
                             plan.mission().wind.simulator_wind().mean_ne_mps,
                             max_bank_rad=plan.vehicles[late].airframe.max_bank_rad)
    tm = doc["timing"][late]
    assert tm["s_m"][-1] == pytest.approx(nominal[0][-1], abs=1e-6)
    assert tm["t_s"][-1] - nominal[1][-1] == pytest.approx(act["delay_s"], abs=1e-6)
    index = json.loads((out / "plan.json").read_text())
    assert index["separation"]["actions"] == doc["actions"]
    assert "separation: least" in text and "resolved" in text


@pytest.mark.parametrize("command", ["plan", "run"])
def test_budgets_too_short_for_any_location_are_refused_naming_them(tmp_path, capsys, command):
    """Budgets of 100 s on the default mission (home at the start) reach no location: the first
    plan is refused with one line naming the budgets and what each vehicle needs, exit 1 and
    no output folder (before, ``plan`` wrote a plan of no vehicles that its reader refused and
    ``run`` failed inside numpy)."""
    from aerospline.io.mission_file import default_mission_text

    text = default_mission_text().replace("time_budget_s: 1700", "time_budget_s: 100")
    assert text.count("time_budget_s: 100\n") == 2
    short = tmp_path / "short.yaml"
    short.write_text(text)
    out = tmp_path / "out"
    assert main([command, str(short), "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"aerospline {command}: infeasible: vehicles[*].time_budget_s: no "
                          "vehicle can cover a location of target 'T1'"), err
    assert "'uav1' has 100 s, needs at least" in err and "'uav2' has 100 s" in err
    assert not out.exists()
