"""Campaign benchmark: Dask throughput, scaling, overhead; a 100-run campaign.

Prints figures, asserts nothing. Targets of the issue on this 2-core machine:

* throughput (runs/min) with 1 and 2 workers, scaling >= 1.8x from 1 to 2 workers;
* Dask overhead per run <= 5 % of a run's time;
* a 100-run campaign of the default mission in <= 10 minutes, and what it found (the wind speed
  above which the confirmation rate drops below 90 %).

Throughput is measured on warm workers (each has flown one run first, so imports and the numba
cache load are not counted) as new rows per wall minute from the first submission to the last
row. Dask overhead per run is measured from the task stream: per worker, the time from the
first task's start to its last task's end not spent inside a run (scheduling gaps, transfer,
serialisation, the task wrapper), against the mean run time; printed beside it is all worker
time outside runs, ``(K * wall - sum of the runs' own times) / runs``, which also counts the
idle tail at the end of a short campaign, and the round trip of a no-op task.

Usage: ``python bench/campaign_bench.py [--throughput-runs 16] [--campaign-runs 100]
[--mission short|default] [--skip-campaign] [--out DIR]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

from aerospline.app.campaign import campaign_run, execute_campaign, open_client
from aerospline.cli import main as cli_main
from aerospline.io.campaign_store import CampaignStore, read_runs
from aerospline.io.mission_file import default_mission_text
from aerospline.mission.campaign import Campaign, drop_edge, parse_vary, wilson_interval

SHORT = Path(__file__).resolve().parents[1] / "tests" / "cli" / "test_campaign.py"


def _noop(document, campaign, seed):
    return {"seed": seed, "run_s": 0.0, "error": None}


def _document(which: str) -> dict:
    if which == "default":
        return yaml.safe_load(default_mission_text())
    sys.path.insert(0, str(SHORT.parents[2]))
    from tests.cli.test_campaign import SHORT_MISSION

    return yaml.safe_load(SHORT_MISSION)


def throughput(document: dict, campaign: Campaign, workers: int, runs: int) -> dict:
    """Runs/min and overhead of ``runs`` runs on ``workers`` warm local workers."""
    with open_client(workers=workers) as client, tempfile.TemporaryDirectory() as tmp:
        # warm every worker with one run (imports, numba cache), not measured
        with CampaignStore(Path(tmp) / "warm", {"warm": workers}) as store:
            execute_campaign(document, campaign, range(10_000, 10_000 + workers), store,
                             client=client)
        # no-op round trip (scheduler + transfer), one at a time
        t0 = time.perf_counter()
        for k in range(50):
            client.submit(_noop, None, None, k, key=f"noop-{workers}-{k}", pure=False).result()
        noop_s = (time.perf_counter() - t0) / 50
        from distributed import get_task_stream

        with CampaignStore(Path(tmp) / "c", {"c": workers}, flush_every_s=0.0) as store, \
                get_task_stream(client) as stream:
            stats = execute_campaign(document, campaign, range(runs), store, client=client)
        rows = read_runs(Path(tmp) / "c")
    run_times = [r["run_s"] for r in rows if r.get("run_s")]
    mean_run = statistics.fmean(run_times)
    # all worker time not spent inside a run, idle tail included (the last runs leave a
    # worker with nothing to do: load imbalance of a short campaign, not Dask)
    overhead = (workers * stats.wall_s - sum(run_times)) / len(run_times)
    # Dask's own share from the task stream: per worker, the time from its first task's start
    # to its last task's end that is not spent inside a run (scheduling gaps, transfers,
    # (de)serialisation, the task wrapper), plus the wait before its first task
    computes = {}
    for rec in stream.data:
        for ss in rec.get("startstops", ()):
            if ss.get("action") == "compute":
                computes.setdefault(rec["worker"], []).append((ss["start"], ss["stop"]))
    t_first = min(a for iv in computes.values() for a, _ in iv)
    busy = sum(max(b for _, b in iv) - t_first for iv in computes.values())
    dask_overhead = (busy - sum(run_times)) / len(run_times)
    return {"workers": workers, "runs": runs, "wall_s": stats.wall_s,
            "runs_per_min": runs / stats.wall_s * 60, "mean_run_s": mean_run,
            "overhead_per_run_s": overhead, "overhead_fraction": overhead / mean_run,
            "dask_overhead_per_run_s": dask_overhead,
            "dask_overhead_fraction": dask_overhead / mean_run,
            "noop_roundtrip_s": noop_s, "noop_fraction": noop_s / mean_run,
            "failed": stats.failed}


def confirmation_by_wind(rows: list[dict], edges: list[float]) -> list[dict]:
    """Fraction of present targets confirmed, and success rate, per wind-speed bin."""
    out = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = [r for r in rows if r.get("wind_speed_mps") is not None
               and (lo <= r["wind_speed_mps"] < hi or (hi == edges[-1]
                                                       and r["wind_speed_mps"] == hi))]
        present = sum(r.get("targets_present") or 0 for r in sel)
        confirmed = sum(r.get("targets_confirmed") or 0 for r in sel)
        ok = sum(bool(r.get("success")) for r in sel)
        out.append({"lo": lo, "hi": hi, "runs": len(sel),
                    "confirmation_rate": confirmed / present if present else None,
                    "confirmation_ci": wilson_interval(confirmed, present) if present else None,
                    "success_rate": ok / len(sel) if sel else None})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--throughput-runs", type=int, default=16)
    ap.add_argument("--campaign-runs", type=int, default=100)
    ap.add_argument("--mission", choices=("default", "short"), default="default",
                    help="mission of the throughput runs (the campaign flies the default)")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--skip-campaign", action="store_true")
    ap.add_argument("--planner-time-limit", default=None,
                    help="passed to the 100-run campaign (default: the campaign's, 30 s)")
    ap.add_argument("--out", default=None, help="campaign folder (default: a temporary one)")
    args = ap.parse_args()

    report: dict = {}
    if not args.skip_throughput:
        document = _document(args.mission)
        campaign = Campaign((parse_vary("wind.speed_mps=0:12"),))
        one = throughput(document, campaign, 1, args.throughput_runs)
        two = throughput(document, campaign, 2, args.throughput_runs)
        scaling = two["runs_per_min"] / one["runs_per_min"]
        report["throughput"] = {"mission": args.mission, "one": one, "two": two,
                                "scaling": scaling}
        for r in (one, two):
            print(f"{args.mission} mission, {r['workers']} worker(s): {r['runs']} runs in "
                  f"{r['wall_s']:.1f} s = {r['runs_per_min']:.2f} runs/min; mean run "
                  f"{r['mean_run_s']:.2f} s; Dask overhead {r['dask_overhead_per_run_s']:.3f} "
                  f"s/run = {100 * r['dask_overhead_fraction']:.1f} % (with the idle tail "
                  f"{100 * r['overhead_fraction']:.1f} %; no-op round trip "
                  f"{1000 * r['noop_roundtrip_s']:.1f} ms = {100 * r['noop_fraction']:.2f} %)")
        print(f"scaling 1 -> 2 workers: {scaling:.2f}x (target >= 1.8x)")
        # a run's own time inside a campaign against alone (contention of the 2 cores)
        t0 = time.perf_counter()
        campaign_run(document, campaign, 0)
        print(f"one run alone in this process: {time.perf_counter() - t0:.2f} s")

    if not args.skip_campaign:
        out = Path(args.out or tempfile.mkdtemp(prefix="campaign-bench-"))
        argv = ["campaign", "--runs", str(args.campaign_runs), "--workers", "2",
                "--vary", "wind.speed_mps=0:15", "-o", str(out), "--json"]
        if args.planner_time_limit is not None:
            argv += ["--planner-time-limit", str(args.planner_time_limit)]
        t0 = time.perf_counter()
        code = cli_main(argv)
        wall = time.perf_counter() - t0
        rows = read_runs(out)
        summary = json.loads((out / "summary.json").read_text())["summary"]
        bins = confirmation_by_wind(rows, [0, 2.5, 5, 7.5, 10, 12.5, 15])
        drop = drop_edge(bins, "confirmation_rate", 0.9)
        report["campaign"] = {"runs": len(rows), "exit": code, "wall_s": wall,
                              "success_rate": summary["success_rate"],
                              "failures": summary["failures"], "by_wind": bins,
                              "confirmation_below_90_from_wind_mps": drop, "dir": str(out)}
        print(f"\n{args.campaign_runs}-run campaign of the default mission, wind 0-15 m/s, "
              f"2 workers: {wall:.0f} s = {wall / 60:.1f} min (target <= 10 min), exit {code}")
        print(f"success rate {summary['success_rate']:.2f}; failures {summary['failures']}")
        for b in bins:
            cr = "-" if b["confirmation_rate"] is None else f"{100 * b['confirmation_rate']:.0f} %"
            lo_hi = b["confirmation_ci"]
            ci = "" if lo_hi is None else f" (95 % CI {100 * lo_hi[0]:.0f}-{100 * lo_hi[1]:.0f})"
            sr = "-" if b["success_rate"] is None else f"{100 * b['success_rate']:.0f} %"
            print(f"  wind [{b['lo']:4.1f}, {b['hi']:4.1f}) m/s: {b['runs']:3d} runs, "
                  f"targets confirmed {cr}{ci}, all confirmed {sr}")
        print("confirmation rate below 90 % in every bin from wind "
              + (f"{drop:.1f} m/s up" if drop is not None else "(none: not up to 15 m/s)"))
        print(f"outputs in {out}")
    print(json.dumps(report, indent=1, default=str), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
