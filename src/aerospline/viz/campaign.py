"""Figures of a Monte Carlo campaign: histograms and success against conditions.

``plot_campaign(rows, summary, out_dir)`` writes

* ``campaign_histograms.png``: histograms of time to confirmation (every confirmed target of
  every run), maximum coordination error, RMS and maximum cross-track error;
* ``campaign_success.png``: success rate (every present target confirmed) against wind speed
  and against packet loss, in bins, with 95 % Wilson intervals and the run count per bin.

``rows`` are campaign rows (mappings, see ``aerospline.cli.campaign``); ``summary`` is the
campaign summary with its ``by_wind_speed_mps`` and ``by_packet_loss`` bins. matplotlib is
imported inside the functions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from aerospline.mission.campaign import wilson_interval
from aerospline.viz._figure import pyplot, save

__all__ = ["plot_campaign", "plot_histograms", "plot_success"]

_HISTOGRAMS = (
    ("time_to_confirmation_s", "time to confirmation (s)"),
    ("coordination_error_max_s", "max coordination error (s)"),
    ("cross_track_rms_m", "RMS cross-track error (m)"),
    ("cross_track_max_m", "max cross-track error (m)"),
)


def _values(rows: Sequence[Mapping], column: str) -> np.ndarray:
    out: list[float] = []
    for r in rows:
        v = r.get(column)
        items = v if isinstance(v, (list, tuple)) else [v]
        out.extend(float(x) for x in items if isinstance(x, (int, float))
                   and not isinstance(x, bool) and math.isfinite(x))
    return np.asarray(out, dtype=float)


def plot_histograms(rows: Sequence[Mapping], path: str | Path) -> Path:
    """Histograms of the campaign's main metrics (one panel each); returns ``path``."""
    plt = pyplot()

    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for ax, (column, label) in zip(axes.ravel(), _HISTOGRAMS, strict=True):
        data = _values(rows, column)
        if data.size:
            ax.hist(data, bins=min(30, max(5, int(np.sqrt(data.size)) + 1)), color="tab:blue",
                    alpha=0.8)
            ax.axvline(float(np.median(data)), color="k", lw=1, ls="--", label="median")
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(label)
        ax.set_ylabel("count")
    return save(fig, path, f"campaign of {len(rows)} runs")


def _success_panel(ax, bins: Sequence[Mapping] | None, label: str) -> None:
    if not bins:
        ax.text(0.5, 0.5, "not varied", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(label)
        return
    centres, rates, lo_err, hi_err, counts = [], [], [], [], []
    for b in bins:
        if b["success_rate"] is None:
            continue
        centres.append(0.5 * (b["lo"] + b["hi"]))
        rates.append(b["success_rate"])
        n = b["runs"]
        lo, hi = wilson_interval(b.get("succeeded", round(b["success_rate"] * n)), n)
        lo_err.append(max(0.0, b["success_rate"] - lo))
        hi_err.append(max(0.0, hi - b["success_rate"]))
        counts.append(n)
    ax.errorbar(centres, rates, yerr=[lo_err, hi_err], fmt="o-", capsize=3)
    for x, y, n in zip(centres, rates, counts, strict=True):
        ax.annotate(str(n), (x, y), textcoords="offset points", xytext=(0, 6), fontsize=7,
                    ha="center")
    ax.axhline(0.9, color="tab:red", lw=0.8, ls=":", label="90 %")
    ax.set_ylim(-0.05, 1.1)
    ax.set_xlabel(label)
    ax.set_ylabel("success rate")
    ax.legend(fontsize=8)


def plot_success(summary: Mapping, path: str | Path) -> Path:
    """Success rate against wind speed and against packet loss; returns ``path``."""
    plt = pyplot()

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    _success_panel(axes[0], summary.get("by_wind_speed_mps"), "wind speed (m/s)")
    _success_panel(axes[1], summary.get("by_packet_loss"), "packet loss")
    return save(fig, path, "success: every present target confirmed (run counts above the points)")


def plot_campaign(rows: Sequence[Mapping], summary: Mapping, out_dir: str | Path) -> list[Path]:
    """Write both campaign figures into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [plot_histograms(rows, out / "campaign_histograms.png"),
            plot_success(summary, out / "campaign_success.png")]
