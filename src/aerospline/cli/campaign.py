"""``aerospline campaign [MISSION] --runs N``: Monte Carlo runs of a mission on Dask.

Run ``k`` of ``--runs N --seed S`` has the seed ``S + k``. Its parameters are drawn from that
seed (``aerospline.mission.campaign``: ``--vary KEY=LO:HI``, ``--vary
targets[*].true_location=locations``, ``--lose-vehicle P``), applied to the mission document,
checked again by the mission file loader, and the mission is flown by
:func:`aerospline.mission.manager.run_mission` (the pipeline of ``aerospline run``, without
figures). So a run is a pure function of (mission, campaign, seed) and may be executed twice
(after a worker died) without changing anything.

The job itself (runs, Dask execution, statistics) is :mod:`aerospline.app.campaign`; this
module parses the options and prints. Execution: a Dask ``LocalCluster`` (worker processes,
``--workers K``, default one per core, one thread each, on 127.0.0.1, no dashboard unless
``--dashboard``) or, with ``--scheduler tcp://HOST:PORT``, an existing cluster (its workers
need aerospline installed). Results are collected as they complete, with a progress bar on
stderr, and appended to ``DIR/runs.parquet`` (``aerospline.io.campaign_store``); rerunning into
the same DIR skips the seeds already there. When a worker dies, Dask runs its tasks again
elsewhere; a task that keeps killing workers ends as a row with ``error = "KilledWorker:
..."``. Rows are keyed by seed, so none is lost or written twice.

A row: ``seed``, the drawn parameters (one column per ``--vary`` key; ``targets[i].
true_location`` = location index or -1; ``lost_vehicle``, ``lost_at_s``), the flown mission's
``wind_speed_mps``, ``wind_from_deg``, ``packet_loss``, then :meth:`MissionResult.row` (targets
found, times to detection and confirmation, distance flown, coordination and path-following
metrics, link bytes, faults), ``targets_present``, ``targets_confirmed``,
``time_to_confirmation_s`` (list over the confirmed targets), ``error`` (None, or
``"Kind: message"`` of a run that failed) and ``run_s`` (wall time of the run on its worker).

Outputs in ``-o DIR`` (default ``campaign``): ``runs.parquet``, ``campaign.json`` (what the
campaign is), ``summary.json`` and figures (``campaign_histograms.png``,
``campaign_success.png``). The summary (success rate = every present target confirmed, with
its 95 % interval; percentiles of time to confirmation, coordination error and cross-track
error; failures by kind) is printed as a table, or as JSON with ``--json``. Exit 0 when every
seed of the campaign has its row (failed runs included), 1 when some are missing (interrupted),
2 on bad input.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from typing import Any

from aerospline.app.campaign import CAMPAIGN_PLANNER_LIMIT_S, CampaignStats
from aerospline.cli import _options
from aerospline.cli._progress import ProgressBar
from aerospline.errors import InputError
from aerospline.mission.campaign import Campaign, LossSpec, parse_vary

__all__ = ["campaign_from_args", "register", "run", "summary_table"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "campaign", help="Monte Carlo runs of a mission over wind, losses and faults (Dask)",
        description="Run a mission many times with parameters drawn per run from its seed, "
                    "spread over a local Dask cluster (or --scheduler), with results appended "
                    "to DIR/runs.parquet (resumable), a summary and figures.")
    _options.add_mission(p, help="mission file (YAML or JSON); default: the embedded mission")
    p.add_argument("--runs", type=_options.count(1, _options.MAX_RUNS), required=True,
                   metavar="N", help="number of runs")
    p.add_argument("--vary", action="append", default=[], metavar="KEY=LO:HI",
                   help="draw mission key KEY uniformly from [LO, HI] per run, e.g. "
                        "wind.speed_mps=0:12, network.packet_loss=0:0.6, "
                        "vehicles[*].sensor.detection_probability=0.5:1; or "
                        "targets[*].true_location=locations (or locations|none, none); "
                        "repeatable")
    p.add_argument("--lose-vehicle", type=_options.number("probability"), default=None,
                   metavar="P",
                   help="with probability P a run loses one vehicle (chosen by the seed) at a "
                        "random time")
    p.add_argument("--lose-window", type=_options.interval(":", strict=False), default=None,
                   metavar="LO:HI",
                   help="mission-time window of the loss, s (default 0 to half the vehicle's "
                        "time budget)")
    _options.add_seed(p, help="seed of the first run; run k has seed S + k (default 0)",
                      metavar="S")
    p.add_argument("--workers", type=_options.count(1, _options.MAX_WORKERS), default=None,
                   metavar="K",
                   help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="submit to an existing Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--dashboard", default=None, metavar="ADDRESS", nargs="?",
                   const="127.0.0.1:8787",
                   help="serve the Dask dashboard of the local cluster (default off; "
                        "127.0.0.1:8787 when given without an address)")
    p.add_argument("--planner-time-limit", type=_options.number("time_limit_s"),
                   default=CAMPAIGN_PLANNER_LIMIT_S,
                   metavar="S",
                   help=f"wall-clock limit of each re-plan's search, s (default "
                        f"{CAMPAIGN_PLANNER_LIMIT_S:g}: runs reproducible for a seed; 'aerospline "
                        f"run' uses 0.3, faster but dependent on the machine's load)")
    _options.add_output(p, "campaign", help="campaign folder: runs.parquet, summary.json, figures "
                                            "(default campaign)")
    _options.add_results(p, plot_help="do not write the figures",
                         json_help="print the summary as JSON")
    p.set_defaults(func=run)


# --------------------------------------------------------------------------------------------
# Checking the request
# --------------------------------------------------------------------------------------------

def campaign_from_args(args) -> Campaign:
    """The :class:`Campaign` of the parsed command line."""
    variations = tuple(parse_vary(v) for v in args.vary)
    loss = None
    if args.lose_vehicle is not None:
        loss = LossSpec(args.lose_vehicle, args.lose_window)
    elif args.lose_window is not None:
        raise InputError("--lose-window: needs --lose-vehicle P, got only the window")
    return Campaign(variations, loss)


# --------------------------------------------------------------------------------------------
# Summary
# --------------------------------------------------------------------------------------------

def _fmt(v: Any, spec: str = ".1f") -> str:
    return "-" if v is None else format(v, spec)


def _pct(v: float | None, spec: str = ".1f") -> str:
    return "-" if v is None else format(100 * v, spec)


def summary_table(summary: Mapping, stats: CampaignStats | None = None) -> str:
    """The summary as a few lines of text."""
    s = summary
    lines = []
    rate = s["success_rate"]
    ci = s["success_interval"]
    lines.append(f"runs {s['runs']}   succeeded {s['succeeded']}   failed {s['failed']}   "
                 f"success rate {_pct(rate)} %"
                 + (f" (95 % CI {100 * ci[0]:.1f}-{100 * ci[1]:.1f} %)" if ci else ""))
    if s["vehicle_losses"]:
        lines.append(f"vehicle lost in {s['vehicle_losses']} runs: success "
                     f"{_pct(s['success_rate_with_loss'])} % with a loss, "
                     f"{_pct(s['success_rate_without_loss'])} % without")
    lines.append(f"{'metric':<28}{'n':>6}{'p5':>10}{'p50':>10}{'p95':>10}{'max':>10}")
    for name, p in s["metrics"].items():
        lines.append(f"{name:<28}{p['n']:>6}{_fmt(p['p5']):>10}{_fmt(p['p50']):>10}"
                     f"{_fmt(p['p95']):>10}{_fmt(p['max']):>10}")
    if s["failures"]:
        lines.append("failures: " + ", ".join(f"{k} {v}" for k, v in s["failures"].items()))
    for key, label, spec in (("by_wind_speed_mps", "wind m/s", ".1f"),
                             ("by_packet_loss", "packet loss", ".2f")):
        bins = s.get(key)
        if bins:
            cells = [f"[{b['lo']:{spec}}, {b['hi']:{spec}}] {_pct(b['success_rate'], '.0f')} % "
                     f"({b['runs']})" for b in bins]
            lines.append(f"success by {label}: " + "; ".join(cells))
    sep = s.get("separation")
    if sep and sep.get("min_separation_m") is not None:
        pairs = ", ".join(f"{k.replace('_', '-')} {v:.1f} m" for k, v in sep["pairs"].items())
        lines.append(f"separation: least {sep['min_separation_m']:.1f} m ({pairs}); "
                     f"{sep['losses']} loss(es) in {sep['runs_with_losses']} run(s); "
                     f"{sep['resolutions']} conflict(s) resolved before dispatch, "
                     f"{sep['unresolved']} unresolved")
        cells = [f"[{b['lo']:.1f}, {b['hi']:.1f}] least {_fmt(b['min_separation_m'])} m, "
                 f"{b['losses']} loss(es) ({b['runs']})" for b in sep["by_bin"] if b["runs"]]
        if len(cells) > 1:
            lines.append("separation by wind m/s: " + "; ".join(cells))
    if s.get("wind_speed_above_which_success_below") is not None:
        lines.append(f"success rate drops below {100 * s['threshold']:.0f} % from wind "
                     f"{s['wind_speed_above_which_success_below']:.1f} m/s")
    if stats is not None:
        rpm = stats.completed / stats.wall_s * 60 if stats.wall_s > 0 else float("nan")
        lines.append(f"this execution: {stats.completed} new runs ({stats.skipped} already "
                     f"done) on {stats.workers} workers in {stats.wall_s:.1f} s, "
                     f"{rpm:.1f} runs/min")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------

def run(args) -> int:
    from aerospline.app.campaign import check_campaign, mission_document, run_campaign
    from aerospline.io.run_dir import check_output_folder

    if args.seed + args.runs - 1 > _options.SEED_MAX:
        raise InputError(f"--seed: must be an integer in [0, {_options.SEED_MAX - args.runs + 1}] "
                         f"(the last run's seed S + N - 1 at most {_options.SEED_MAX}), got "
                         f"{args.seed}")
    campaign = campaign_from_args(args)
    document = mission_document(args.mission)
    check_campaign(document, campaign)
    out = check_output_folder(args.output, index="campaign.json", replace=False)

    bar = ProgressBar("campaign", width=30)

    def progress(done: int, failed: int, total: int) -> None:
        eta = bar.elapsed_s / done * (total - done) if done else math.nan
        bar(done / total if total else 1.0,
            f"{done}/{total} runs, {failed} failed, {bar.elapsed_s:.0f} s"
            + (f", ETA {eta:.0f} s" if math.isfinite(eta) else ""))

    seeds = list(range(args.seed, args.seed + args.runs))
    outcome = run_campaign(document, campaign, seeds, out,
                           planner_time_limit_s=args.planner_time_limit, workers=args.workers,
                           scheduler=args.scheduler, dashboard=args.dashboard,
                           progress=progress, figures=not args.no_plot)
    if outcome.interrupted:
        print("aerospline campaign: interrupted; finished runs are kept, rerun to resume",
              file=sys.stderr)
    report = outcome.report
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(summary_table(report["summary"], outcome.stats))
        figures = report["figures"]
        print(f"wrote {out / 'runs.parquet'}, {out / 'summary.json'}"
              + (", " + ", ".join(figures) if figures else ""))
    if outcome.interrupted:
        return 130
    return 0 if outcome.complete else 1
