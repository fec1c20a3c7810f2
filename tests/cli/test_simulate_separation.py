"""One separation resolution for ``plan``, ``simulate`` and ``run`` (docs/separation.md).

``aerospline plan`` resolves a plan's conflicts with the call the mission manager makes before
its first dispatch and records the result in the plan folder (separation.json: actions, costs,
checks, the delayed timing); ``aerospline simulate PLAN_DIR`` flies that timing as recorded,
and resolves only a folder that records none. The case is the crossing mission
(tests/data/missions/crossing.yaml: routes crossing the origin at the same time at one
altitude)."""

import json
from pathlib import Path

import pytest

from aerospline.cli import main
from aerospline.io.plan_dir import digest

CROSSING = Path(__file__).resolve().parents[1] / "data" / "missions" / "crossing.yaml"


@pytest.fixture(scope="module")
def crossing_plan(tmp_path_factory):
    plan = tmp_path_factory.mktemp("crossing") / "plan"
    assert main(["plan", str(CROSSING), "-o", str(plan), "--no-plot"]) == 0
    return plan


def _simulate(plan, out, capsys):
    capsys.readouterr()
    rc = main(["simulate", str(plan), "--no-plot", "-o", str(out), "--json"])
    return rc, json.loads(capsys.readouterr().out)


def test_simulate_flies_the_crossing_plan_as_recorded(crossing_plan, tmp_path, capsys):
    rc, d = _simulate(crossing_plan, tmp_path / "sim", capsys)
    assert rc == 0
    assert d["separation_source"] == "plan"
    doc = json.loads((crossing_plan / "separation.json").read_text())
    res = d["separation_resolution"]
    assert res == {k: doc[k] for k in res}  # what the plan recorded, not a second resolution
    assert res["resolved"] and res["least_before_m"] < 1.0
    assert res["least_after_m"] >= res["required_m"]
    (act,) = res["actions"]
    assert act["kind"] == "speed" and 5.2 <= act["cost_s"] <= 7.0 and act["cost_m"] == 0.0
    assert d["separation_losses"] == 0 and d["separation_loss_events"] == []
    assert d["min_separation_uav1_uav2_m"] >= 50.0
    # the delayed vehicle finishes later by the delay (nobody changed route)
    fin = {k: v["finish_time_s"] for k, v in d["vehicles"].items()}
    assert abs(abs(fin["uav1"] - fin["uav2"]) - act["cost_s"]) < 1.0


def test_the_plan_records_what_runs_first_dispatch_resolves(crossing_plan, tmp_path, capsys):
    """separation.json (and plan.json's summary) hold exactly the ``separation_resolved`` data
    that ``aerospline run`` logs before its first dispatch of the same mission."""
    out = tmp_path / "run"
    assert main(["run", str(CROSSING), "-o", str(out), "--no-plot"]) == 0
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    first = next(e for e in events if e["kind"] == "separation_resolved")
    assert first["time_s"] == 0.0 and first["data"]["phase"] == 0
    data = {k: v for k, v in first["data"].items() if k != "phase"}
    doc = json.loads((crossing_plan / "separation.json").read_text())
    assert {k: doc[k] for k in data} == data
    index = json.loads((crossing_plan / "plan.json").read_text())
    assert {k: index["separation"][k] for k in data} == data
    assert not [e for e in events if e["kind"] == "separation_loss"]


def _relist(plan, sep_digest):
    """plan.json's files after separation.json was edited (its new digest) or removed (None)."""
    index = json.loads((plan / "plan.json").read_text())
    index["files"].pop("separation.json")
    if sep_digest is not None:
        index["files"]["separation.json"] = sep_digest
    (plan / "plan.json").write_text(json.dumps(index))


def test_simulate_does_not_resolve_a_recorded_plan_again(crossing_plan, tmp_path, capsys):
    """A folder whose separation.json records no delay is flown with none: the recorded timing
    is what flies (and this crossing then loses separation)."""
    import shutil

    plan = tmp_path / "plan"
    shutil.copytree(crossing_plan, plan)
    doc = json.loads((plan / "separation.json").read_text())
    doc["timing"] = {vid: None for vid in doc["timing"]}
    (plan / "separation.json").write_text(json.dumps(doc))
    _relist(plan, digest((plan / "separation.json").read_bytes()))
    rc, d = _simulate(plan, tmp_path / "sim", capsys)
    assert d["separation_source"] == "plan"
    assert d["separation_losses"] >= 1 and d["min_separation_uav1_uav2_m"] < 50.0


def test_simulate_resolves_a_folder_without_a_recorded_resolution(crossing_plan, tmp_path,
                                                                 capsys):
    """A plan folder from before plans recorded their resolution is resolved here, and says so;
    the result is the one the plan would have recorded."""
    import shutil

    plan = tmp_path / "plan"
    shutil.copytree(crossing_plan, plan)
    recorded = json.loads((plan / "separation.json").read_text())
    (plan / "separation.json").unlink()
    _relist(plan, None)
    rc, d = _simulate(plan, tmp_path / "sim", capsys)
    assert rc == 0
    assert d["separation_source"].startswith("resolved here")
    res = d["separation_resolution"]
    assert res == {k: recorded[k] for k in res}
    assert d["separation_losses"] == 0


def test_a_detour_is_the_plans_own_trajectory_and_is_flown(tmp_path, capsys):
    """Head-on (tests/data/missions/head_on.yaml): no delay separates them, so uav2 is
    re-routed; the plan folder holds the detour (longer by the action's cost_m, its sub-goal
    still marked) and simulate flies it without loss."""
    from aerospline.io.plan_dir import read_plan_dir

    plan = tmp_path / "plan"
    head_on = CROSSING.parent / "head_on.yaml"
    assert main(["plan", str(head_on), "-o", str(plan), "--no-plot"]) == 0
    doc = json.loads((plan / "separation.json").read_text())
    (act,) = doc["actions"]
    assert act["kind"] == "route" and doc["routed"] == [act["vehicle"]] and act["cost_m"] > 0
    p = read_plan_dir(plan)
    other = ({"uav1", "uav2"} - {act["vehicle"]}).pop()
    extra_m = p.vehicles[act["vehicle"]].trajectory.length_m - p.vehicles[other].trajectory.length_m
    assert extra_m == pytest.approx(act["cost_m"], abs=1e-6)  # both lines are 2500 m
    assert len(p.vehicles[act["vehicle"]].visits) == 1
    rc, d = _simulate(plan, tmp_path / "sim", capsys)
    assert rc == 0 and d["separation_source"] == "plan"
    assert d["separation_losses"] == 0 and d["min_separation_uav1_uav2_m"] >= 50.0
