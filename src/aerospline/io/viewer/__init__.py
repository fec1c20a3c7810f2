"""Offline HTML pages of a run folder (``viewer.html``) and of a campaign (``report.html``).

:func:`build_viewer` reads a run folder written by ``aerospline run``, ``simulate`` or ``fly``
(the mission copy ``mission.yaml``, ``summary.json``/``simulate.json``/``fly.json``,
``events.jsonl``, the flown logs ``<vehicle>.csv`` or ``tracks.csv`` and ``trajectories/*.json``)
and returns one self-contained HTML page: its data, script and style are inlined, and it makes
no network request (docs/viewer.md). The page depends only on the folder's files, so
``aerospline view DIR`` rebuilds it byte for byte on another machine.

:func:`write_viewer` is what the commands call after writing their outputs: it first copies
into the folder what the page needs and the folder lacks (the mission, the trajectories a
vehicle flew when the command holds them only in memory), then writes ``viewer.html``.

:func:`write_campaign_report` writes ``report.html`` beside a campaign's ``runs.parquet``.
"""

from aerospline.io.viewer.build import (
    VIEWER_FILE,
    build_viewer,
    viewer_data,
    write_run_context,
    write_viewer,
)
from aerospline.io.viewer.report import REPORT_FILE, build_campaign_report, write_campaign_report

__all__ = [
    "REPORT_FILE",
    "VIEWER_FILE",
    "build_campaign_report",
    "build_viewer",
    "viewer_data",
    "write_campaign_report",
    "write_run_context",
    "write_viewer",
]
