"""``aerospline run``: outputs written and parsed back, summary on stdout, bad input."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from aerospline.cli import main
from aerospline.io.messages import MESSAGE_SIZE_BYTES, decode_piece
from aerospline.io.trajectory_json import read_trajectory

SMALL = Path(__file__).resolve().parents[1] / "data" / "missions" / "small_search.yaml"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    return out


def test_run_writes_every_output(run_dir, capsys):
    """A small mission: summary.json equals the --json output; every file parses back."""
    assert main(["run", str(SMALL), "-o", str(run_dir), "--json", "--seed", "1"]) == 0
    cap = capsys.readouterr()
    printed = json.loads(cap.out)
    assert "run:" in cap.err or "%" in cap.err  # the progress bar went to stderr
    saved = json.loads((run_dir / "summary.json").read_text())
    assert saved == printed
    assert saved["targets_confirmed"] == 1 and saved["seed"] == 1
    assert {t["target"]: t["status"] for t in saved["targets"]} == {
        "T1": "confirmed", "T2": "abandoned"}
    events = [json.loads(x) for x in (run_dir / "events.jsonl").read_text().splitlines()]
    assert {"planned", "detected", "orbit_started", "confirmed", "retasked", "finished"} <= {
        e["kind"] for e in events}
    assert all(set(e) == {"time_s", "vehicle", "kind", "data"} for e in events)
    trajs = sorted((run_dir / "trajectories").glob("*.json"))
    bins = sorted((run_dir / "messages").glob("*.bin"))
    assert len(trajs) == len(bins) >= 4
    total = 0
    for tj, bn in zip(trajs, bins, strict=True):
        assert tj.stem == bn.stem
        traj = read_trajectory(tj)
        data = bn.read_bytes()
        assert len(data) == MESSAGE_SIZE_BYTES * len(traj.pieces)
        first = decode_piece(data[:MESSAGE_SIZE_BYTES])
        assert first.piece.n_control == 12
        total += len(data)
    assert total == saved["link_bytes"] < saved["dense_bytes"]
    for vid in ("uav1", "uav2"):
        with open(run_dir / f"{vid}.csv") as fh:
            rows = list(csv.DictReader(fh))
        assert rows and float(rows[-1]["time_s"]) > float(rows[0]["time_s"])
        assert {"north_m", "east_m", "heading_deg", "cross_track_m", "phase"} <= set(rows[0])
    for png in ("overview", "tracks", "segments", "progress", "coordination"):
        assert (run_dir / f"{png}.png").stat().st_size > 10_000
    assert (run_dir / "mission.geojson").is_file() and (run_dir / "mission.kml").is_file()
    assert (run_dir / "uav1.plan").is_file() and "mission.kml" in saved["exports"]


def test_run_prints_a_summary_table(tmp_path, capsys):
    """Without --json the summary is a table naming targets, link bytes and latency."""
    assert main(["run", str(SMALL), "-o", str(tmp_path / "r"), "--no-plot"]) == 0
    out = capsys.readouterr().out
    assert "T1" in out and "confirmed" in out and "piece messages" in out
    assert "re-plans" in out and "cross-track" in out
    assert not (tmp_path / "r" / "overview.png").exists()


def test_run_missing_mission_exits_2(tmp_path, capsys):
    """A mission path that does not exist is a one-line error, exit 2."""
    assert main(["run", str(tmp_path / "nope.yaml"), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "nope.yaml" in err and "Traceback" not in err


def test_run_is_the_first_command():
    """'run' is listed first among the subcommands (the main job)."""
    from aerospline.cli import COMMANDS

    assert COMMANDS[0] == "run"


def test_run_local_mission_without_origin_notes_the_missing_exports(tmp_path, capsys):
    """No origin: the run completes and says on stderr that the exports were not written."""
    text = SMALL.read_text().replace("origin: {lat_deg: 35.76, lon_deg: -120.80}\n", "")
    path = tmp_path / "local.yaml"
    path.write_text(text)
    assert main(["run", str(path), "-o", str(tmp_path / "r"), "--no-plot", "--json"]) == 0
    cap = capsys.readouterr()
    assert "no origin" in cap.err and json.loads(cap.out)["exports"] == []
    assert not (tmp_path / "r" / "mission.geojson").exists()
