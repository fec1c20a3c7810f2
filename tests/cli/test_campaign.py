"""'aerospline campaign': Dask execution, runs.parquet store, resume, killed workers."""

from __future__ import annotations

import functools
import json
import math
import os
import signal
import time
import urllib.error
import urllib.request
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from aerospline.app.campaign import (
    CAMPAIGN_PLANNER_LIMIT_S,
    campaign_summary,
    execute_campaign,
    open_client,
)
from aerospline.cli import main
from aerospline.cli.campaign import summary_table
from aerospline.errors import InputError
from aerospline.io.campaign_store import CampaignStore, read_runs, runs_path
from aerospline.io.mission_file import default_mission_text
from aerospline.mission.campaign import Campaign, LossSpec, parse_vary, sample_run

TOY_RUN_S = 0.15


def toy_run(document, campaign, seed):
    """Stand-in for campaign_run (Dask plumbing only): the real draws, a made-up outcome."""
    time.sleep(TOY_RUN_S)
    return toy_row(document, campaign, seed) | {"worker_pid": os.getpid()}


def toy_row(document, campaign, seed):
    """toy_run's row, at once."""
    sampled = sample_run(document, campaign, seed)
    wind = sampled.params.get("wind.speed_mps", 0.0)
    return {"seed": seed, **sampled.params, "wind_speed_mps": wind, "packet_loss": 0.1,
            "targets_present": 1, "targets_confirmed": int(wind < 6.0),
            "time_to_confirmation_s": [100.0 + wind], "error": None, "run_s": TOY_RUN_S}


def suicidal_run(document, campaign, seed, *, marker: str, victim: int):
    """toy_run, except that the first execution of seed ``victim`` kills its own worker."""
    path = Path(marker)
    if seed == victim and not path.exists():
        path.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return toy_run(document, campaign, seed)


@pytest.fixture(scope="module")
def document() -> dict:
    """The embedded default mission as a document."""
    return yaml.safe_load(default_mission_text())


@pytest.fixture(scope="module")
def campaign() -> Campaign:
    """Wind and loss varied."""
    return Campaign((parse_vary("wind.speed_mps=0:12"),), LossSpec(0.3))


@pytest.fixture(scope="module")
def client():
    """A local cluster of 2 worker processes (loopback, no dashboard), shared by the module."""
    with open_client(workers=2) as c:
        yield c


def _manifest(campaign: Campaign) -> dict:
    return {"format": "test", **campaign.describe()}


def _raw_rows(directory: Path) -> list[dict]:
    return [r for p in sorted(runs_path(directory).glob("part-*.parquet"))
            for r in pq.read_table(p).to_pylist()]


def test_local_cluster_is_loopback_without_dashboard(client):
    """The default cluster listens on 127.0.0.1, one thread per worker, no dashboard."""
    info = client.scheduler_info(n_workers=-1)
    assert info["address"].startswith("tcp://127.0.0.1:")
    assert len(info["workers"]) == 2
    assert all(w["host"] == "127.0.0.1" and w["nthreads"] == 1
               for w in info["workers"].values())
    # distributed always runs an HTTP server; ours has no routes and a free port (not 8787)
    port = info["services"]["dashboard"]
    assert port != 8787
    with pytest.raises(urllib.error.HTTPError) as exc:
        urllib.request.urlopen(f"http://127.0.0.1:{port}/status", timeout=5)
    assert exc.value.code == 404


def test_twenty_runs_on_two_workers_then_resume(tmp_path, document, campaign, client):
    """20 runs land once each in runs.parquet; a rerun with 30 seeds only runs the 10 new ones."""
    progress = []
    with CampaignStore(tmp_path, _manifest(campaign), flush_every_s=0.0) as store:
        stats = execute_campaign(document, campaign, range(20), store, client=client,
                                 task=toy_run, progress=lambda d, f: progress.append(d))
    assert (stats.requested, stats.skipped, stats.completed, stats.failed) == (20, 0, 20, 0)
    assert stats.workers == 2
    assert progress[-1] == 20
    rows = read_runs(tmp_path)
    assert [r["seed"] for r in rows] == list(range(20))
    for r in rows:  # each row is the pure function of (mission, campaign, seed)
        draws = sample_run(document, campaign, r["seed"]).params
        assert r["wind.speed_mps"] == draws["wind.speed_mps"]
        assert r["lost_vehicle"] == draws["lost_vehicle"]
    assert len(_raw_rows(tmp_path)) == 20
    assert len({r["worker_pid"] for r in rows}) == 2  # both workers took runs

    with CampaignStore(tmp_path, _manifest(campaign), flush_every_s=0.0) as store:
        assert store.done_seeds == frozenset(range(20))
        again = execute_campaign(document, campaign, range(30), store, client=client,
                                 task=toy_run)
    assert (again.skipped, again.completed) == (20, 10)
    assert [r["seed"] for r in read_runs(tmp_path)] == list(range(30))
    assert len(_raw_rows(tmp_path)) == 30


def test_resume_refuses_another_campaign(tmp_path, campaign):
    """A DIR holds one campaign: other --vary options are refused, naming what differs."""
    CampaignStore(tmp_path, _manifest(campaign)).close()
    other = Campaign((parse_vary("wind.speed_mps=0:6"),))
    with pytest.raises(InputError, match="different campaign.*lose_vehicle, vary"):
        CampaignStore(tmp_path, _manifest(other))


def test_worker_killed_from_outside_loses_no_run(tmp_path, document, campaign, client):
    """SIGKILL of a worker process mid-campaign: every seed stored once, rows unchanged."""
    killed = []

    def kill_one(done, failed):
        if done == 3 and not killed:
            pids = client.run(os.getpid)
            pid = sorted(pids.values())[0]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    with CampaignStore(tmp_path, _manifest(campaign), flush_every_s=0.0) as store:
        stats = execute_campaign(document, campaign, range(20), store, client=client,
                                 task=toy_run, progress=kill_one)
    assert killed
    assert stats.completed == 20
    rows = read_runs(tmp_path)
    assert [r["seed"] for r in rows] == list(range(20))
    assert len(_raw_rows(tmp_path)) == 20
    assert not [(r["seed"], r["error"]) for r in rows if r["error"]]
    assert [{k: v for k, v in r.items() if k != "worker_pid"} for r in rows] == [
        toy_row(document, campaign, s) for s in range(20)]


def test_worker_killed_inside_a_run_reruns_it(tmp_path, document, campaign, client):
    """A worker that dies while running seed 7 is replaced and seed 7 runs again, once stored."""
    client.wait_for_workers(2, timeout=30)
    marker = tmp_path / "killed.txt"
    task = functools.partial(suicidal_run, marker=str(marker), victim=7)
    with CampaignStore(tmp_path / "c", _manifest(campaign), flush_every_s=0.0) as store:
        stats = execute_campaign(document, campaign, range(20), store, client=client, task=task)
    assert marker.exists()  # the kill happened
    rows = read_runs(tmp_path / "c")
    assert not [(r["seed"], r["error"]) for r in rows if r["error"]]
    assert stats.completed == 20 and stats.failed == 0
    assert [r["seed"] for r in rows] == list(range(20))
    assert len(_raw_rows(tmp_path / "c")) == 20
    assert rows[7]["wind.speed_mps"] == sample_run(document, campaign, 7).params[
        "wind.speed_mps"]


def test_store_dedupes_and_compacts(tmp_path):
    """Rows of a seed already stored are dropped; compaction merges parts of different schemas."""
    with CampaignStore(tmp_path, {"format": "t"}, flush_every_s=0.0) as store:
        assert store.add({"seed": 2, "a": 1.0, "error": None})
        assert not store.add({"seed": 2, "a": 9.0})
        assert store.add({"seed": 1, "b": "x", "times": [1.0, float("nan")], "error": "E: m"})
    assert len(list(runs_path(tmp_path).glob("part-*.parquet"))) == 2
    store = CampaignStore(tmp_path, {"format": "t"})
    assert not store.add({"seed": 1})
    store.compact()
    parts = list(runs_path(tmp_path).glob("part-*.parquet"))
    assert len(parts) == 1
    rows = read_runs(tmp_path)
    assert rows[0] == {"seed": 1, "a": None, "error": "E: m", "b": "x", "times": [1.0, None]}
    assert rows[1]["a"] == 1.0 and rows[1]["b"] is None
    # the directory is a parquet dataset any reader opens as one table
    assert pq.read_table(runs_path(tmp_path)).num_rows == 2


def test_summary_and_table_from_toy_rows(document, campaign):
    """campaign_summary bins success by wind and finds where it drops below 90 %."""
    rows = [toy_row(document, campaign, s) for s in range(60)]
    s = campaign_summary(rows)
    assert s["runs"] == 60
    assert s["success_rate"] == pytest.approx(sum(r["wind_speed_mps"] < 6 for r in rows) / 60)
    first_bad = s["wind_speed_above_which_success_below"]
    assert first_bad is not None and 4.0 <= first_bad <= 6.0
    text = summary_table(s)
    assert "success rate" in text and "time_to_confirmation_s" in text


def test_a_single_low_wind_bin_is_not_a_drop(document, campaign):
    """The drop is where success stays below 90 % up to the highest wind, not the first low bin:
    failures only in the calmest bin report none; failures above 8 m/s report that bin."""
    rows = [toy_row(document, campaign, s) for s in range(80)]
    for r in rows:
        r["targets_confirmed"] = int(r["wind_speed_mps"] >= 1.0)
    assert campaign_summary(rows)["wind_speed_above_which_success_below"] is None
    for r in rows:
        r["targets_confirmed"] = int(r["wind_speed_mps"] < 8.0)
    drop = campaign_summary(rows)["wind_speed_above_which_success_below"]
    assert drop is not None and 7.0 <= drop <= 8.5


@pytest.mark.parametrize("vary, names", [
    ("wind.speed=0:3", "--vary wind.speed: wind.speed: unknown key"),
    ("network.packet_loss=0:1.5", "--vary network.packet_loss: network.packet_loss: must be "
                                  "in [0, 1], got 1.5"),
    ("vehicles[5].sensor.detection_probability=0:1",
     "--vary vehicles[5].sensor.detection_probability: vehicles[5]: index must be in [0, 1]"),
    ("wind.speed_mps=3:1", "--vary wind.speed_mps: range must have LO <= HI, got '3:1'"),
    ("wind.speed_mps=fast", "--vary wind.speed_mps: range must be LO:HI"),
    ("vehicles[*].sensor.detection_probability=-0.5:1",
     "vehicles[0].sensor.detection_probability: must be in [0, 1], got -0.5"),
    ("targets[*].true_location=there", "--vary targets[*].true_location: must be 'locations'"),
])
def test_bad_vary_is_a_clear_error(tmp_path, capsys, vary, names):
    """Bad --vary keys and ranges exit 2 with one line naming the key (no cluster started)."""
    code = main(["campaign", "--runs", "3", "--vary", vary, "-o", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 2
    assert names in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("argv, names", [
    (["--runs", "0"], "--runs: must be an integer in [1, 1000000]"),
    (["--runs", "2", "--lose-vehicle", "1.5"], "--lose-vehicle: must be in [0, 1]"),
    (["--runs", "2", "--lose-vehicle", "0.5", "--lose-window", "9"], "--lose-window"),
    (["--runs", "2", "--workers", "0"], "--workers: must be an integer in [1, 64]"),
])
def test_bad_options_are_clear_errors(tmp_path, capsys, argv, names):
    """Bad --runs, --lose-vehicle, --lose-window and --workers exit 2 naming the option."""
    code = main(["campaign", *argv, "-o", str(tmp_path / "c")])
    assert code == 2
    assert names in capsys.readouterr().err


def test_finished_campaign_reruns_without_a_cluster(tmp_path, capsys, document):
    """A rerun into a complete DIR starts no cluster and rewrites summary.json from the rows."""
    from aerospline.app.campaign import mission_document
    from aerospline.cli.campaign import campaign_from_args
    from aerospline.io.campaign_store import document_digest

    class Args:
        vary, lose_vehicle, lose_window = [], None, None

    doc = mission_document(None)
    camp = campaign_from_args(Args)
    manifest = {"format": "aerospline.campaign/1", "mission_digest": document_digest(doc),
                "mission_name": doc["name"], **camp.describe(),
                "planner_time_limit_s": CAMPAIGN_PLANNER_LIMIT_S}
    with CampaignStore(tmp_path, manifest) as store:
        store.add_many(toy_row(doc, camp, s) for s in range(3))
    t0 = time.perf_counter()
    code = main(["campaign", "--runs", "3", "-o", str(tmp_path), "--json", "--no-plot"])
    assert code == 0
    assert time.perf_counter() - t0 < 5
    report = json.loads(capsys.readouterr().out)
    assert report["runs_stored"] == 3 and report["execution"]["new_runs"] == 0
    assert json.loads((tmp_path / "summary.json").read_text())["summary"]["runs"] == 3
    assert "3 runs, " in (tmp_path / "report.html").read_text()  # the report, also --no-plot


SHORT_MISSION = """\
format: aerospline.mission/1
name: campaign-short
altitude_m: 120
area:
  - {north_m: -200, east_m: -200}
  - {north_m: -200, east_m: 1800}
  - {north_m: 1800, east_m: 1800}
  - {north_m: 1800, east_m: -200}
wind: {speed_mps: 3, from_deg: 45, gust_mps: 0.5}
network: {rate_hz: 5, packet_loss: 0.1}
vehicles:
  - id: uav1
    start: {north_m: 0, east_m: 0, heading_deg: 45}
    goal: {north_m: 0, east_m: 0}
    time_budget_s: 400
  - id: uav2
    start: {north_m: 0, east_m: 300, heading_deg: 45}
    goal: {north_m: 0, east_m: 300}
    time_budget_s: 400
targets:
  - id: T1
    locations:
      - {north_m: 1200, east_m: 300}
      - {north_m: 600, east_m: 1300}
    true_location: {north_m: 1210, east_m: 310}
    confirm_orbit_s: 20
"""

#: Row columns that are measured wall times, not functions of (mission, campaign, seed).
WALL_CLOCK = {"run_s", "wall_time_s", "replan_max_s", "replan_mean_s"}


def test_real_campaign_twenty_runs_two_workers_and_resume(tmp_path, capsys):
    """20 runs of a short mission through run_mission on 2 workers; a rerun adds only new seeds."""
    from aerospline.app.campaign import campaign_run

    mission = tmp_path / "short.yaml"
    mission.write_text(SHORT_MISSION, encoding="utf-8")
    out = tmp_path / "campaign"
    argv = ["campaign", str(mission), "--workers", "2", "--vary", "wind.speed_mps=0:10",
            "--vary", "network.packet_loss=0:0.5",
            "--vary", "targets[*].true_location=locations|none", "--lose-vehicle", "0.3",
            "-o", str(out), "--json"]
    assert main([*argv, "--runs", "20"]) == 0
    cap = capsys.readouterr()
    report = json.loads(cap.out)
    assert "campaign [" in cap.err  # the progress bar
    assert report["runs_stored"] == 20 and report["execution"]["new_runs"] == 20
    rows = read_runs(out)
    assert [r["seed"] for r in rows] == list(range(20))
    assert len(_raw_rows(out)) == 20
    s = report["summary"]
    assert s["runs"] == 20
    assert s["succeeded"] == sum(bool(r.get("success")) for r in rows)
    assert s["failed"] == sum(bool(r["error"]) for r in rows)
    # every run flew: a run that raised is a row with an error, and none may have one here
    assert not [(r["seed"], r["error"]) for r in rows if r["error"]]
    assert s["failed"] == 0 and s["failures"] == {}
    for r in rows:
        draws = sample_run(yaml.safe_load(SHORT_MISSION), _short_campaign(), r["seed"]).params
        assert r["wind.speed_mps"] == draws["wind.speed_mps"] == r["wind_speed_mps"]
        assert r["targets[0].true_location"] == draws["targets[0].true_location"]
        assert r["targets_present"] == int(draws["targets[0].true_location"] >= 0)
        assert r["faults"] == int(draws["lost_vehicle"] is not None)
        assert r["distance_m"] > 0 and r["mission_time_s"] > 0
        assert r["success"] == (r["targets_confirmed"] == r["targets_present"])
    # an absent target is a success at once; a present one is found in most runs
    assert all(r["success"] for r in rows if r["targets_present"] == 0)
    present = [r for r in rows if r["targets_present"]]
    assert present and sum(r["success"] for r in present) >= len(present) // 2
    assert (out / "summary.json").exists()
    assert (out / "campaign_histograms.png").stat().st_size > 0
    assert (out / "campaign_success.png").stat().st_size > 0
    # a run on a worker is the run here (up to measured wall times, and to rounding: a worker
    # process may take other SIMD/BLAS paths, which moves float sums by ~1e-13)
    local = campaign_run(yaml.safe_load(SHORT_MISSION), _short_campaign(), 3)
    far = rows[3]
    mine = {k: v for k, v in local.items() if k not in WALL_CLOCK}
    theirs = {k: v for k, v in far.items() if k in local and k not in WALL_CLOCK}
    assert mine.keys() == theirs.keys()
    for k, v in mine.items():
        numbers = isinstance(v, (list, tuple)) and v and all(isinstance(x, float) for x in v)
        if (isinstance(v, float) and math.isfinite(v)) or numbers:
            assert theirs[k] == pytest.approx(v, rel=1e-9, abs=1e-9), k
        else:
            assert theirs[k] == v, k

    assert main([*argv, "--runs", "22"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["execution"]["new_runs"] == 2 and report["execution"]["already_done"] == 20
    assert [r["seed"] for r in read_runs(out)] == list(range(22))


def _short_campaign() -> Campaign:
    return Campaign((parse_vary("wind.speed_mps=0:10"), parse_vary("network.packet_loss=0:0.5"),
                     parse_vary("targets[*].true_location=locations|none")), LossSpec(0.3))
