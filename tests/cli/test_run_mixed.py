"""``aerospline run`` with a mixed team: every aircraft flies its own airframe."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from aerospline.cli import main
from aerospline.io.mission_file import load_mission

MISSION = Path(__file__).parents[1] / "data" / "missions" / "mixed_three.yaml"


def test_run_mixed_team_within_each_airframe(tmp_path, capsys):
    """Three airframes of different speeds, bank and roll limits fly the mission (T1 found
    and confirmed by an orbit): each one's flown bank stays within its own phi_max + 0.1 deg,
    its speed and speed command within its own band, and the arrival spread within 0.5 s. (The
    slow airframe used to orbit at its 28 deg limit; since routes and orbit entries start with
    the flown curvature it needs 25.5 deg. That the limits are each airframe's own, and reached,
    is tested in tests/sim/test_mixed_team.py.)"""
    out = tmp_path / "run"
    rc = main(["run", str(MISSION), "-o", str(out), "--no-plot", "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert summary["success"] and summary["targets_confirmed"] == 1
    assert summary["arrival_spread_max_s"] <= 0.5
    mission = load_mission(MISSION)
    for v in mission.vehicles:
        af = v.airframe
        with open(out / f"{v.id}.csv") as fh:
            rows = list(csv.DictReader(fh))
        assert rows, v.id
        bank = np.abs([float(r["bank_deg"]) for r in rows])
        assert bank.max() <= math.degrees(af.max_bank_rad) + 0.1, v.id
        for col in ("speed_mps", "speed_command_mps"):
            x = np.array([float(r[col]) for r in rows])
            assert af.min_speed_mps - 1e-6 <= x.min() and x.max() <= af.max_speed_mps + 1e-6, \
                (v.id, col)
