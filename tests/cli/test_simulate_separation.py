"""``aerospline simulate`` resolves a plan's separation conflicts before it flies it, as the
mission manager does before every dispatch (docs/separation.md): the crossing case's plan
(tests/data/missions/crossing.yaml, routes crossing the origin at the same time) is flown with
one vehicle on a slower speed profile and loses no separation."""

import json
from pathlib import Path

from aerospline.cli import main

CROSSING = Path(__file__).resolve().parents[1] / "data" / "missions" / "crossing.yaml"


def test_simulate_flies_the_crossing_plan_resolved(tmp_path, capsys):
    plan = tmp_path / "plan"
    assert main(["plan", str(CROSSING), "-o", str(plan)]) == 0
    capsys.readouterr()
    rc = main(["simulate", str(plan), "--no-plot", "-o", str(tmp_path / "sim"), "--json"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    res = d["separation_resolution"]
    assert res["resolved"] and res["least_before_m"] < 1.0
    assert res["least_after_m"] >= res["required_m"]
    (act,) = res["actions"]
    assert act["kind"] == "speed" and 5.2 <= act["cost_s"] <= 7.0 and act["cost_m"] == 0.0
    assert d["separation_losses"] == 0 and d["separation_loss_events"] == []
    assert d["min_separation_uav1_uav2_m"] >= 50.0
    # the delayed vehicle finishes later by the delay (nobody changed route)
    fin = {k: v["finish_time_s"] for k, v in d["vehicles"].items()}
    assert abs(abs(fin["uav1"] - fin["uav2"]) - act["cost_s"]) < 1.0
