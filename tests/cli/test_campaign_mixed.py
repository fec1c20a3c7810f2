"""``aerospline campaign`` with a mixed team: every run's rows hold each aircraft to its own
airframe (bank limit, speed band) and the team's arrival spread."""

from __future__ import annotations

import json
from pathlib import Path

from aerospline.cli import main
from aerospline.io.campaign_store import read_runs
from aerospline.io.mission_file import load_mission

MISSION = Path(__file__).parents[1] / "data" / "missions" / "mixed_three.yaml"


def test_mixed_team_campaign_within_each_airframe(tmp_path, capsys):
    """Three runs of the three-airframe mission (Rascal, J3Cub, a slower 28 deg airframe) on
    two Dask workers, wind 0-8 m/s and packet loss 0-0.4 drawn per run: no run fails, and in
    every row each aircraft's flown bank stays within its own bank limit + 0.1 deg, its speed
    and speed command inside its own band, the arrival spread within 0.5 s. The windy run
    takes the J3Cub and the slow airframe to their limits, so the bound is exercised."""
    out = tmp_path / "campaign"
    rc = main(["campaign", str(MISSION), "--runs", "3", "--workers", "2",
               "--vary", "wind.speed_mps=0:8", "--vary", "network.packet_loss=0:0.4",
               "-o", str(out), "--no-plot", "--json"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["runs_stored"] == 3
    rows = read_runs(out)
    assert [r["seed"] for r in rows] == [0, 1, 2]
    assert not [(r["seed"], r["error"]) for r in rows if r["error"]]
    mission = load_mission(MISSION)
    near_limit = 0
    for r in rows:
        assert r["arrival_spread_max_s"] <= 0.5, r["seed"]
        for v in mission.vehicles:
            af = v.airframe
            assert r[f"bank_excess_{v.id}_deg"] <= 0.1, (r["seed"], v.id)
            assert abs(r[f"max_bank_{v.id}_deg"] - r[f"bank_excess_{v.id}_deg"]
                       - af.max_bank_rad * 180 / 3.141592653589793) < 1e-9
            assert r[f"speed_excess_{v.id}_mps"] <= 1e-9, (r["seed"], v.id)
            assert af.min_speed_mps - 1e-9 <= r[f"speed_min_{v.id}_mps"] \
                <= r[f"speed_max_{v.id}_mps"] <= af.max_speed_mps + 1e-9
            near_limit += r[f"bank_excess_{v.id}_deg"] > -0.5
        assert r["bank_excess_max_deg"] == max(r[f"bank_excess_{v.id}_deg"]
                                               for v in mission.vehicles)
    assert near_limit >= 1
