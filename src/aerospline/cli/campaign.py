"""``aerospline campaign [MISSION] --runs N``: Monte Carlo runs of a mission on Dask (issue 7).

Run ``k`` of ``--runs N --seed S`` has the seed ``S + k``. Its parameters are drawn from that
seed (``aerospline.mission.campaign``: ``--vary KEY=LO:HI``, ``--vary
targets[*].true_location=locations``, ``--lose-vehicle P``), applied to the mission document,
checked again by the mission file loader, and the mission is flown by
:func:`aerospline.mission.manager.run_mission` (the pipeline of ``aerospline run``, without
figures). So a run is a pure function of (mission, campaign, seed) and may be executed twice
(after a worker died) without changing anything.

Execution: a Dask ``LocalCluster`` (worker processes, ``--workers K``, default one per core, one
thread each, on 127.0.0.1, no dashboard unless ``--dashboard``) or, with ``--scheduler
tcp://HOST:PORT``, an existing cluster (its workers need aerospline installed). Results are
collected as they complete, with a progress bar on stderr, and appended to ``DIR/runs.parquet``
(``aerospline.io.campaign_store``); rerunning into the same DIR skips the seeds already there.
When a worker dies, Dask runs its tasks again elsewhere; a task that keeps killing workers ends
as a row with ``error = "KilledWorker: ..."``. Rows are keyed by seed, so none is lost or
written twice.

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

import contextlib
import functools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aerospline.errors import InputError
from aerospline.io.viewer import write_campaign_report
from aerospline.mission.campaign import (
    Campaign,
    LossSpec,
    drop_edge,
    parse_vary,
    probe_documents,
    rate_by_bins,
    sample_run,
    summarize,
)

__all__ = [
    "CampaignStats",
    "campaign_run",
    "check_campaign",
    "execute_campaign",
    "mission_document",
    "open_client",
    "register",
    "run",
]

#: Submissions of one seed before a cluster error becomes the run's row.
MAX_ATTEMPTS = 3
#: Bins of the success-rate tables and figures (over the flown wind speed and packet loss).
WIND_BINS = 6
LOSS_BINS = 6


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "campaign", help="Monte Carlo runs of a mission over wind, losses and faults (Dask)",
        description="Run a mission many times with parameters drawn per run from its seed, "
                    "spread over a local Dask cluster (or --scheduler), with results appended "
                    "to DIR/runs.parquet (resumable), a summary and figures.")
    p.add_argument("mission", nargs="?", default=None, metavar="MISSION",
                   help="mission file (YAML or JSON); default: the embedded mission")
    p.add_argument("--runs", type=int, required=True, metavar="N", help="number of runs")
    p.add_argument("--vary", action="append", default=[], metavar="KEY=LO:HI",
                   help="draw mission key KEY uniformly from [LO, HI] per run, e.g. "
                        "wind.speed_mps=0:12, network.packet_loss=0:0.6, "
                        "vehicles[*].sensor.detection_probability=0.5:1; or "
                        "targets[*].true_location=locations (or locations|none, none); "
                        "repeatable")
    p.add_argument("--lose-vehicle", type=float, default=None, metavar="P",
                   help="with probability P a run loses one vehicle (chosen by the seed) at a "
                        "random time")
    p.add_argument("--lose-window", default=None, metavar="LO:HI",
                   help="mission-time window of the loss, s (default 0 to half the vehicle's "
                        "time budget)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed of the first run; run k has seed S + k (default 0)")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="submit to an existing Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--dashboard", default=None, metavar="ADDRESS", nargs="?",
                   const="127.0.0.1:8787",
                   help="serve the Dask dashboard of the local cluster (default off; "
                        "127.0.0.1:8787 when given without an address)")
    p.add_argument("--planner-time-limit", type=float, default=CAMPAIGN_PLANNER_LIMIT_S,
                   metavar="S",
                   help=f"wall-clock limit of each re-plan's search, s (default "
                        f"{CAMPAIGN_PLANNER_LIMIT_S:g}: runs reproducible for a seed; 'aerospline "
                        f"run' uses 0.3, faster but dependent on the machine's load)")
    p.add_argument("-o", "--output", default="campaign", metavar="DIR",
                   help="campaign folder: runs.parquet, summary.json, figures (default campaign)")
    p.add_argument("--no-plot", action="store_true", help="do not write the figures")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


# --------------------------------------------------------------------------------------------
# One run (executed on a worker)
# --------------------------------------------------------------------------------------------

def _error_text(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:500]}"


def _flown_conditions(mission) -> dict:
    return {
        "wind_speed_mps": float(mission.wind.speed_mps),
        "wind_from_deg": math.degrees(mission.wind.from_rad),
        "packet_loss": float(mission.network.packet_loss),
    }


def _outcome_columns(result) -> dict:
    """Columns the summary relies on, from the result's target outcomes."""
    from aerospline.mission.manager import TargetStatus

    present = [t for t in result.targets if t.present]
    confirmed = [t for t in present if t.status is TargetStatus.CONFIRMED]
    return {
        "targets_present": len(present),
        "targets_confirmed": len(confirmed),
        "time_to_confirmation_s": [float(t.confirmed_s) for t in confirmed
                                   if math.isfinite(t.confirmed_s)],
    }


#: Wall-clock safety limit of each re-plan's orienteering search in a campaign, s. The search
#: is deterministic when its iteration budget ends it, not this limit (planning.orienteering);
#: a campaign's workers share the cores, so the manager's default (0.3 s) could cut it short
#: depending on the load.
CAMPAIGN_PLANNER_LIMIT_S = 30.0


def _reproducible_config(planner_time_limit_s: float = CAMPAIGN_PLANNER_LIMIT_S):
    """The manager's settings for campaigns: a fixed re-plan look-ahead (not the measured
    planning time) and, by default, a search ended by its iteration budget, so that a run does
    not depend on how loaded its worker is."""
    from aerospline.mission.manager import ManagerConfig

    return ManagerConfig(adaptive_latency=False, planner_time_limit_s=planner_time_limit_s)


def campaign_run(document: Mapping, campaign: Campaign, seed: int, *,
                 planner_time_limit_s: float = CAMPAIGN_PLANNER_LIMIT_S) -> dict:
    """Run ``seed`` of a campaign: draw, check, fly; one row (a failed run is a row too).

    Pure in (document, campaign, seed) except the measured wall times (``run_s``,
    ``wall_time_s``, ``replan_*_s``), as long as ``planner_time_limit_s`` does not cut a
    re-plan's search short (the default leaves the search to its iteration budget; the 0.3 s
    of ``aerospline run`` is faster and depends on the worker's load).
    """
    from aerospline.io.mission_file import load_mission
    from aerospline.mission.manager import run_mission

    t0 = time.perf_counter()
    row: dict[str, Any] = {"seed": int(seed)}
    try:
        sampled = sample_run(document, campaign, seed)
        row.update(sampled.params)
        mission = load_mission(sampled.document)
        row.update(_flown_conditions(mission))
        result = run_mission(mission, seed=int(seed), figures=False, capture_errors=True,
                             config=_reproducible_config(planner_time_limit_s))
        metrics = result.row()
        for key, value in metrics.items():
            if key != "seed":
                row.setdefault(key, value)
        if result.error is None:
            for key, value in _outcome_columns(result).items():
                row.setdefault(key, value)
        row["error"] = result.error if result.error else metrics.get("error")
    except Exception as exc:  # noqa: BLE001 (a failed run is a row, not a crash of the campaign)
        row["error"] = _error_text(exc)
    row["run_s"] = time.perf_counter() - t0
    return row


# --------------------------------------------------------------------------------------------
# Checking the request
# --------------------------------------------------------------------------------------------

def mission_document(source: str | None) -> dict:
    """The parsed mission document of ``source`` (a file path) or of the embedded default."""
    from aerospline.io.campaign_store import read_mission_document

    return read_mission_document(source)


def check_campaign(document: Mapping, campaign: Campaign) -> None:
    """Check the mission and each varied key at both ends of its range with the loader.

    Raises :class:`InputError` naming the ``--vary`` key and the file key it rejects.
    """
    from aerospline.io.mission_file import load_mission

    load_mission(document)
    for key, doc in probe_documents(document, campaign):
        try:
            load_mission(doc)
        except InputError as exc:
            raise InputError(f"--vary {key}: {exc}") from None
    # every draw must also be applicable (e.g. a target list that exists)
    sample_run(document, campaign, 0)


def _parse_window(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    lo, sep, hi = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return float(lo), float(hi)
    except ValueError:
        raise InputError(f"--lose-window: must be LO:HI seconds, got {text!r}") from None


def campaign_from_args(args) -> Campaign:
    """The :class:`Campaign` of the parsed command line."""
    variations = tuple(parse_vary(v) for v in args.vary)
    loss = None
    if args.lose_vehicle is not None:
        loss = LossSpec(args.lose_vehicle, _parse_window(args.lose_window))
    elif args.lose_window is not None:
        raise InputError("--lose-window: needs --lose-vehicle P, got only the window")
    return Campaign(variations, loss)


# --------------------------------------------------------------------------------------------
# Dask
# --------------------------------------------------------------------------------------------

@contextlib.contextmanager
def open_client(*, workers: int | None = None, scheduler: str | None = None,
                dashboard: str | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: of a new local cluster, or connected to ``scheduler``.

    The local cluster has ``workers`` processes (default one per core) with one thread each,
    listens on 127.0.0.1 only and serves no dashboard unless ``dashboard`` is an address.
    """
    import logging

    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--scheduler: must be the address of a running Dask scheduler, "
                             f"got {scheduler!r} ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if not (isinstance(n, int) and n >= 1):
        raise InputError(f"--workers: must be >= 1, got {n!r}")
    if dashboard is None:
        # distributed's scheduler always serves HTTP (on :8787 by default); without a dashboard
        # it gets no routes and a free loopback port, so campaigns side by side never collide
        extra = {"scheduler_kwargs": {"dashboard": False, "dashboard_address": "127.0.0.1:0"}}
        config = {"distributed.scheduler.http.routes": []}
    else:
        extra, config = {"dashboard_address": dashboard}, {}
    with dask.config.set(config):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               host="127.0.0.1", silence_logs=logging.ERROR, **extra)
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


class ProgressBar:
    """A one-line progress bar on a stream (redrawn in place on a terminal)."""

    def __init__(self, total: int, *, stream=None, width: int = 30) -> None:
        self.total = max(int(total), 0)
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.t0 = time.monotonic()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_decile = -1

    def __call__(self, done: int, failed: int) -> None:
        frac = done / self.total if self.total else 1.0
        if not self.tty:  # a log: one line per tenth
            decile = int(frac * 10)
            if decile == self._last_decile and done < self.total:
                return
            self._last_decile = decile
        elapsed = time.monotonic() - self.t0
        eta = elapsed / done * (self.total - done) if done else float("nan")
        fill = int(round(frac * self.width))
        text = (f"campaign [{'#' * fill}{'.' * (self.width - fill)}] {done}/{self.total} runs, "
                f"{failed} failed, {elapsed:.0f} s" + (f", ETA {eta:.0f} s"
                                                         if math.isfinite(eta) else ""))
        end = "" if self.tty and done < self.total else "\n"
        print(("\r" if self.tty else "") + text, end=end, file=self.stream, flush=True)


@dataclass(frozen=True)
class CampaignStats:
    """How a campaign execution went."""

    requested: int  # seeds in the campaign
    skipped: int  # already in the store (resume)
    completed: int  # new rows stored by this execution
    failed: int  # of those, rows with an error
    wall_s: float  # from the first submission to the last row
    run_s_sum: float  # sum of the runs' own wall times (new rows)
    workers: int  # worker processes seen at the start


def execute_campaign(document: Mapping, campaign: Campaign, seeds: Sequence[int], store, *,
                     client, task: Callable[[Mapping, Campaign, int], dict] = campaign_run,
                     progress: Callable[[int, int], None] | None = None) -> CampaignStats:
    """Submit every seed not yet in ``store`` to ``client`` and store the rows as they come.

    Parameters
    ----------
    document, campaign : the mission document and what varies (sent with each task).
    seeds : the campaign's seeds.
    store : :class:`aerospline.io.campaign_store.CampaignStore` (its ``done_seeds`` are skipped;
        rows are added as their futures complete, deduplicated by seed).
    client : a ``distributed.Client``.
    task : the run function ``task(document, campaign, seed) -> row`` (default
        :func:`campaign_run`); must be importable by the workers.
    progress : ``progress(done, failed)`` after each row.
    """
    from distributed import as_completed

    done = store.done_seeds
    todo = [int(s) for s in seeds if int(s) not in done]
    skipped = len(seeds) - len(todo)
    workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
    tag = getattr(store, "tag", "campaign")
    t0 = time.perf_counter()
    futures = {}
    attempts: dict[int, int] = {}

    def submit(s: int):
        attempts[s] = attempts.get(s, 0) + 1
        suffix = "" if attempts[s] == 1 else f"-again{attempts[s]}"
        fut = client.submit(task, document, campaign, s, key=f"aerospline-run-{tag}-{s}{suffix}",
                            pure=False, retries=0)
        futures[fut.key] = (fut, s)
        return fut

    for s in todo:
        submit(s)
    completed = failed = 0
    run_s = 0.0
    if progress:
        progress(0, 0)
    try:
        pending = as_completed([f for f, _ in futures.values()])
        for fut in pending:
            seed = futures[fut.key][1]
            if fut.status == "finished":
                row = fut.result()
            else:  # the task itself never raises: this is the cluster failing it
                exc = fut.exception()
                fut.release()
                # a task that killed workers again and again (KilledWorker) is a failed run;
                # anything else (a lost connection, a cancelled task) is worth another go
                if type(exc).__name__ != "KilledWorker" and attempts[seed] < MAX_ATTEMPTS:
                    pending.add(submit(seed))
                    continue
                row = _failed_row(document, campaign, seed, exc)
            fut.release()
            if store.add(row):
                completed += 1
                failed += bool(row.get("error"))
                run_s += float(row.get("run_s") or 0.0)
            if progress:
                progress(completed, failed)
    finally:
        store.flush()
        for fut, _ in futures.values():
            fut.release()
    return CampaignStats(len(seeds), skipped, completed, failed, time.perf_counter() - t0,
                         run_s, workers)


def _failed_row(document: Mapping, campaign: Campaign, seed: int, exc: BaseException) -> dict:
    row: dict[str, Any] = {"seed": int(seed)}
    with contextlib.suppress(Exception):
        row.update(sample_run(document, campaign, seed).params)
    row["error"] = _error_text(exc)
    row["run_s"] = None
    return row


# --------------------------------------------------------------------------------------------
# Summary
# --------------------------------------------------------------------------------------------

def _edges(rows: Sequence[Mapping], column: str, n: int, step: float) -> list[float] | None:
    """``n`` equal bins over the values, the ends rounded out to multiples of ``step``."""
    values = [r[column] for r in rows if isinstance(r.get(column), (int, float))]
    if not values:
        return None
    lo = math.floor(min(values) / step + 1e-9) * step
    hi = math.ceil(max(values) / step - 1e-9) * step
    if hi <= lo:
        return [lo, hi]
    return [round(lo + (hi - lo) * k / n, 9) for k in range(n + 1)]


def campaign_summary(rows: Sequence[Mapping], *, threshold: float = 0.9) -> dict:
    """:func:`~aerospline.mission.campaign.summarize` plus success by wind and packet loss.

    ``wind_speed_above_which_success_below`` is the lowest wind-bin edge from which the
    success rate of every (non-empty) bin is below ``threshold`` (None if the highest bin is
    not): one low bin among higher ones is sampling noise at a few runs a bin, not a drop.
    """
    out = summarize(rows)
    for column, n, step, name in (("wind_speed_mps", WIND_BINS, 1.0, "by_wind_speed_mps"),
                                  ("packet_loss", LOSS_BINS, 0.1, "by_packet_loss")):
        edges = _edges(rows, column, n, step)
        out[name] = rate_by_bins(rows, column, edges) if edges and len(edges) > 2 else None
    out["threshold"] = threshold
    out["wind_speed_above_which_success_below"] = drop_edge(out["by_wind_speed_mps"] or [],
                                                            "success_rate", threshold)
    return out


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
    from aerospline.io.campaign_store import CampaignStore, document_digest, read_runs

    if not args.runs >= 1:
        raise InputError(f"--runs: must be >= 1, got {args.runs}")
    if args.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {args.seed}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {args.workers}")
    campaign = campaign_from_args(args)
    document = mission_document(args.mission)
    check_campaign(document, campaign)

    seeds = list(range(args.seed, args.seed + args.runs))
    out = Path(args.output)
    if not (math.isfinite(args.planner_time_limit) and args.planner_time_limit > 0):
        raise InputError(f"--planner-time-limit: must be > 0 s, got {args.planner_time_limit}")
    manifest = {"format": "aerospline.campaign/1", "mission_digest": document_digest(document),
                "mission_name": document.get("name"), **campaign.describe(),
                "planner_time_limit_s": args.planner_time_limit}
    task = functools.partial(campaign_run, planner_time_limit_s=args.planner_time_limit)
    store = CampaignStore(out, manifest)
    already = len(store.done_seeds & set(seeds))
    bar = ProgressBar(len(seeds) - already)
    interrupted = False
    stats = CampaignStats(len(seeds), already, 0, 0, 0.0, 0.0, 0)
    try:
        if already < len(seeds):  # a finished campaign needs no cluster
            with open_client(workers=args.workers, scheduler=args.scheduler,
                             dashboard=args.dashboard) as client:
                stats = execute_campaign(document, campaign, seeds, store, client=client,
                                         task=task, progress=bar)
    except KeyboardInterrupt:
        interrupted, stats = True, None
        print("aerospline campaign: interrupted; finished runs are kept, rerun to resume",
              file=sys.stderr)
    finally:
        store.close()
    with contextlib.suppress(OSError):
        store.compact()

    wanted = set(seeds)
    rows = [r for r in read_runs(out) if r["seed"] in wanted]
    summary = campaign_summary(rows)
    report = {
        "mission": document.get("name"),
        "seeds": [seeds[0], seeds[-1]],
        "runs_requested": len(seeds),
        "runs_stored": len(rows),
        **manifest,
        "summary": summary,
        "execution": None if stats is None else {
            "new_runs": stats.completed, "already_done": stats.skipped,
            "failed": stats.failed, "workers": stats.workers, "wall_s": stats.wall_s,
            "run_s_sum": stats.run_s_sum,
            "runs_per_min": stats.completed / stats.wall_s * 60 if stats.wall_s > 0 else None},
    }
    (out / "summary.json").write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    figures: list[str] = []
    if not args.no_plot and rows:
        from aerospline.viz.campaign import plot_campaign

        figures = [str(p) for p in plot_campaign(rows, summary, out)]
    figures += [str(write_campaign_report(out))] if rows else []
    report["figures"] = figures
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(summary_table(summary, stats))
        print(f"wrote {out / 'runs.parquet'}, {out / 'summary.json'}"
              + (", " + ", ".join(figures) if figures else ""))
    if interrupted:
        return 130
    return 0 if len(rows) == len(seeds) else 1
