"""The campaign job: Monte Carlo runs of a mission on a Dask cluster (``aerospline campaign``).

Run ``k`` of a campaign of ``N`` runs seeded ``S`` has the seed ``S + k``. Its parameters are
drawn from that seed (:mod:`aerospline.mission.campaign`), applied to the mission document,
checked again by the mission file loader, and the mission is flown by
:func:`aerospline.mission.manager.run_mission` without figures (:func:`campaign_run`). So a run
is a pure function of (mission, campaign, seed) and may be executed twice (after a worker died)
without changing anything.

Execution (:func:`execute_campaign`): every seed not yet in the store is submitted to a
``distributed.Client`` (:func:`open_client`: a local cluster on 127.0.0.1, or an existing
scheduler); rows are stored as their futures complete. A task that failed on the cluster (a
lost connection, a cancelled task) is submitted again, up to :data:`MAX_ATTEMPTS` times; a task
that kept killing workers (``KilledWorker``) becomes a row with that error. Rows are keyed by
seed, so none is lost or written twice.

:func:`run_campaign` is the whole job of the command: the store in the campaign folder, the
execution, the summary (:func:`campaign_summary`), ``summary.json`` and the figures.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aerospline.errors import InputError
from aerospline.mission.campaign import (
    Campaign,
    drop_edge,
    probe_documents,
    rate_by_bins,
    sample_run,
    separation_by_bins,
    summarize,
)

__all__ = [
    "CAMPAIGN_PLANNER_LIMIT_S",
    "CampaignOutcome",
    "CampaignStats",
    "campaign_run",
    "campaign_summary",
    "check_campaign",
    "execute_campaign",
    "mission_document",
    "open_client",
    "run_campaign",
]

#: Submissions of one seed before a cluster error becomes the run's row.
MAX_ATTEMPTS = 3
#: Bins of the success-rate tables and figures (over the flown wind speed and packet loss).
WIND_BINS = 6
LOSS_BINS = 6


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
    """The times to confirmation, s (the row's ``targets_*`` and ``success`` come from
    :meth:`MissionResult.row`)."""
    return {"time_to_confirmation_s": [float(t.confirmed_s) for t in result.targets
                                       if t.present and math.isfinite(t.confirmed_s)]}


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
    """:func:`~aerospline.mission.campaign.summarize` plus success by wind and packet loss, and
    ``separation`` (:func:`~aerospline.mission.campaign.separation_by_bins` by wind speed: least
    distance per pair and overall, losses, plan-time resolutions).

    ``wind_speed_above_which_success_below`` is the lowest wind-bin edge from which the
    success rate of every (non-empty) bin is below ``threshold`` (None if the highest bin is
    not): one low bin among higher ones is sampling noise at a few runs a bin, not a drop.
    """
    out = summarize(rows)
    for column, n, step, name in (("wind_speed_mps", WIND_BINS, 1.0, "by_wind_speed_mps"),
                                  ("packet_loss", LOSS_BINS, 0.1, "by_packet_loss")):
        edges = _edges(rows, column, n, step)
        out[name] = rate_by_bins(rows, column, edges) if edges and len(edges) > 2 else None
    edges = _edges(rows, "wind_speed_mps", WIND_BINS, 1.0)
    out["separation"] = separation_by_bins(rows, "wind_speed_mps", edges)
    out["threshold"] = threshold
    out["wind_speed_above_which_success_below"] = drop_edge(out["by_wind_speed_mps"] or [],
                                                            "success_rate", threshold)
    return out




# --------------------------------------------------------------------------------------------
# The whole job
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class CampaignOutcome:
    """What :func:`run_campaign` did: the report (``summary.json`` plus ``figures``), how the
    execution went (None when interrupted) and whether it was interrupted."""

    report: dict
    stats: CampaignStats | None
    interrupted: bool

    @property
    def complete(self) -> bool:
        """Every seed of the campaign has its row (failed runs included)."""
        return self.report["runs_stored"] == self.report["runs_requested"]


def run_campaign(document: Mapping, campaign: Campaign, seeds: Sequence[int], out, *,
                 planner_time_limit_s: float = CAMPAIGN_PLANNER_LIMIT_S,
                 workers: int | None = None, scheduler: str | None = None,
                 dashboard: str | None = None,
                 progress: Callable[[int, int, int], None] | None = None,
                 figures: bool = True) -> CampaignOutcome:
    """Run the seeds of a campaign not yet stored in ``out`` and summarise all of them.

    Parameters
    ----------
    document, campaign : the checked mission document (:func:`check_campaign`) and what varies.
    seeds : the campaign's seeds.
    out : the campaign folder (``runs.parquet``, ``campaign.json``, ``summary.json``, figures).
    planner_time_limit_s : wall-clock limit of each re-plan's search, s.
    workers, scheduler, dashboard : see :func:`open_client` (no cluster is started when every
        seed is already stored).
    progress : ``progress(done, failed, total)`` after each new row (total: seeds to run).
    figures : draw ``campaign_histograms.png`` and ``campaign_success.png`` (the HTML report
        of :func:`aerospline.io.viewer.write_campaign_report` is written whenever there are
        rows; its path is listed with the figures).

    Returns
    -------
    CampaignOutcome
        A Ctrl-C stops the execution, keeps the finished rows and is reported as
        ``interrupted``.
    """
    from aerospline.io.campaign_store import CampaignStore, document_digest, read_runs

    seeds = [int(s) for s in seeds]
    out = Path(out)
    manifest = {"format": "aerospline.campaign/1", "mission_digest": document_digest(document),
                "mission_name": document.get("name"), **campaign.describe(),
                "planner_time_limit_s": planner_time_limit_s}
    task = functools.partial(campaign_run, planner_time_limit_s=planner_time_limit_s)
    store = CampaignStore(out, manifest)
    already = len(store.done_seeds & set(seeds))
    total = len(seeds) - already
    report_progress = None if progress is None else (lambda d, f: progress(d, f, total))
    interrupted = False
    stats: CampaignStats | None = CampaignStats(len(seeds), already, 0, 0, 0.0, 0.0, 0)
    try:
        if already < len(seeds):  # a finished campaign needs no cluster
            with open_client(workers=workers, scheduler=scheduler,
                             dashboard=dashboard) as client:
                stats = execute_campaign(document, campaign, seeds, store, client=client,
                                         task=task, progress=report_progress)
    except KeyboardInterrupt:
        interrupted, stats = True, None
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
    drawn: list[str] = []
    if figures and rows:
        from aerospline.viz.campaign import plot_campaign

        drawn = [str(p) for p in plot_campaign(rows, summary, out)]
    if rows:
        from aerospline.io.viewer import write_campaign_report

        drawn.append(str(write_campaign_report(out)))
    report["figures"] = drawn
    return CampaignOutcome(report, stats, interrupted)
