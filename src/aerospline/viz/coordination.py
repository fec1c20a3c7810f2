"""Figures of coordinated execution: Figs. 1, 11, 12 of the paper, coordination error.

* :func:`plot_segments` — Fig. 1: above, the planned paths with their sub-goals; below, the
  equal-duration segments in alternating colours, numbered.
* :func:`plot_tracks` — Fig. 11: planned and flown tracks in wind.
* :func:`plot_progress` — Fig. 12: each vehicle's normalised progress tau' within the current
  segment against time.
* :func:`plot_coordination_error` — max |xi_i - xi_j| over the active vehicles against time.

Maps are drawn east to the right and north up. matplotlib is imported inside each function
(Agg backend), so importing this module costs nothing.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from aerospline.coordination.segments import SegmentTable
from aerospline.sim.simulate import SimResult
from aerospline.spline.trajectory import Trajectory
from aerospline.viz._figure import map_axes, pyplot, save, save_track_map


def _names(names, n):
    return list(names) if names is not None else [f"uav{i + 1}" for i in range(n)]


def plot_segments(planned: Sequence[Trajectory], table: SegmentTable, path, *,
                  sub_goal_pieces: Sequence[Sequence[int]] | None = None, names=None,
                  title: str = "") -> Path:
    """Fig. 1-like PNG: planned paths (top) and the numbered equal-duration segments (bottom).

    Parameters
    ----------
    planned : sequence of n Trajectory
        The planner's fitted trajectories (before subdivision).
    table : SegmentTable
        Their segment table.
    sub_goal_pieces : optional, per vehicle the pieces ending at sub-goals (marked on top).
    """
    plt = pyplot()
    names = _names(names, len(planned))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 11))
    for i, tr in enumerate(planned):
        c = colors[i % len(colors)]
        pts = tr.sample(5.0)
        top.plot(pts[:, 1], pts[:, 0], "-", color=c, lw=1.5, label=names[i])
        top.plot(pts[0, 1], pts[0, 0], "o", color=c)
        if sub_goal_pieces is not None:
            for j in sub_goal_pieces[i]:
                e = tr.pieces[j].end_ne_m
                top.plot(e[1], e[0], "s", color=c, ms=6, mfc="none")
    pair = ("tab:red", "tab:blue")
    for veh in table.pieces:
        for k, seg in enumerate(veh):
            pts = Trajectory(tuple(seg), 1.0).sample(5.0)
            bottom.plot(pts[:, 1], pts[:, 0], "-", color=pair[k % 2], lw=2.0)
            mid = pts[len(pts) // 2]
            bottom.annotate(str(k + 1), (mid[1], mid[0]), fontsize=7, ha="center",
                            va="center", bbox=dict(boxstyle="round,pad=0.15", fc="white",
                                                   ec=pair[k % 2], lw=0.5))
    for f in table.free:
        bottom.plot(f.pos_ne_m[1], f.pos_ne_m[0], "k*", ms=9)
        bottom.annotate(f"{names[f.vehicle]} free {f.time_s:.0f} s",
                        (f.pos_ne_m[1], f.pos_ne_m[0]), fontsize=7, xytext=(4, 4),
                        textcoords="offset points")
    top.set_title("paths from the route planner (squares: sub-goals)")
    bottom.set_title(f"{table.n_segments} segments of equal duration (shortest "
                     f"{table.shortest_s:.1f} s, subdivision error "
                     f"{table.subdivision_error_m * 100:.1f} cm)")
    for ax in (top, bottom):
        map_axes(ax)
    top.legend(fontsize=8)
    return save(fig, path, title)


def plot_tracks(planned: Sequence[Trajectory], result: SimResult, path, *, names=None,
                wind_ne_mps=None, title: str = "") -> Path:
    """Fig. 11-like PNG: planned (dashed) and flown (solid) tracks, wind arrow."""
    plt = pyplot()
    names = _names(names, len(planned))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, ax = plt.subplots(figsize=(9, 8))
    for i, tr in enumerate(planned):
        c = colors[i % len(colors)]
        pts = tr.sample(5.0)
        ax.plot(pts[:, 1], pts[:, 0], "--", color=c, lw=1.0, label=f"{names[i]} planned")
        act = result.active[:, i]
        flown = result.pos_ne_m[act, i]
        ax.plot(flown[:, 1], flown[:, 0], "-", color=c, lw=1.6, alpha=0.7,
                label=f"{names[i]} flown")
    m = result.metrics
    return save_track_map(
        fig, ax, path, title, wind_ne_mps=wind_ne_mps, rms_m=m.cross_track_rms_m,
        max_m=m.cross_track_max_m,
        corner_ne_m=lambda: np.nanmin(result.pos_ne_m.reshape(-1, 2), axis=0))


def segment_progress_history(result: SimResult) -> tuple[np.ndarray, np.ndarray]:
    """Segment index and tau' in [0, 1] of every vehicle at every logged time, each (m, n).

    NaN / -1 where the vehicle is no longer active.
    """
    maps = result.maps
    m, n = result.length_m.shape
    k_out = np.full((m, n), -1, dtype=np.int64)
    tau = np.full((m, n), np.nan)
    for i in range(n):
        k_i = int(maps.n_segments[i])
        cum = maps.cumulative_length_m[i, : k_i + 1]
        ell = result.length_m[:, i]
        k = np.clip(np.searchsorted(cum, ell, side="right") - 1, 0, k_i - 1)
        frac = np.clip((ell - cum[k]) / maps.segment_lengths_m[i, k], 0.0, 1.0)
        act = result.active[:, i]
        k_out[act, i] = k[act]
        tau[act, i] = frac[act]
    return k_out, tau


def plot_progress(result: SimResult, path, *, names=None, segments: tuple[int, int] | None = None,
                  title: str = "") -> Path:
    """Fig. 12-like PNG: tau' of each vehicle across segments against time.

    ``segments=(k0, k1)`` restricts the time axis to segments k0..k1-1 (the paper shows two).
    """
    plt = pyplot()
    n = result.length_m.shape[1]
    names = _names(names, n)
    k, tau = segment_progress_history(result)
    t = result.time_s
    bounds = result.maps.segment_start_s
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for i in range(n):
        y = tau[:, i].copy()
        # break the line where a new segment starts so the saw-tooth has no diagonal
        jump = np.r_[False, np.diff(k[:, i]) != 0]
        y[jump] = np.nan
        ax.plot(t, y, lw=1.3, label=names[i])
    for b in bounds:
        ax.axvline(b, color="0.6", lw=0.6, ls=":")
    if segments is not None:
        k0, k1 = segments
        k1 = min(k1, bounds.size - 1)
        ax.set_xlim(bounds[k0] - 5.0, bounds[k1] + 5.0)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("time (s); dotted: nominal segment ends")
    ax.set_ylabel("tau' (normalised progress in segment)")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    return save(fig, path, title)


def coordination_error_history(result: SimResult) -> np.ndarray:
    """max |xi_i - xi_j| over the active vehicles at every logged time, (m,) s (NaN if < 2)."""
    act = result.active
    xi = result.xi_s
    hi = np.max(np.where(act, xi, -np.inf), axis=1)
    lo = np.min(np.where(act, xi, np.inf), axis=1)
    return np.where(act.sum(axis=1) >= 2, hi - lo, np.nan)


def plot_coordination_error(result: SimResult, path, *, title: str = "") -> Path:
    """PNG of the coordination error max |xi_i - xi_j| (s) against time, log scale."""
    plt = pyplot()
    err = coordination_error_history(result)
    fig, ax = plt.subplots(figsize=(10, 4))
    ok = np.isfinite(err)
    ax.semilogy(result.time_s[ok], np.maximum(err[ok], 1e-4), lw=1.2, color="tab:purple")
    for b in result.maps.segment_start_s:
        ax.axvline(b, color="0.6", lw=0.6, ls=":")
    m = result.metrics
    ax.set_title(f"coordination error; max after capture {m.coordination_error_max_s:.3f} s, "
                 f"arrival spread max {m.arrival_spread_max_s:.3f} s")
    ax.set_xlabel("time (s); dotted: nominal segment ends")
    ax.set_ylabel("max |xi_i - xi_j| (s)")
    ax.grid(True, which="both", lw=0.3)
    return save(fig, path, title)
