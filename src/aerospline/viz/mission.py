"""Figures of a whole mission run: overview map and the Fig. 1/11/12-like views.

* :func:`plot_overview` — area, no-fly zones, every target's probable and true locations, the
  flown tracks, detections, confirmation orbits and lost vehicles.
* :func:`plot_flown` — Fig. 11-like: every trajectory each vehicle was sent (dashed, per phase)
  against what it flew (solid), with the wind arrow.
* :func:`write_mission_figures` — these two plus Fig. 1- and 12-like figures of the first phase
  (:func:`aerospline.viz.coordination.plot_segments`, :func:`~aerospline.viz.coordination.
  plot_progress`) and the coordination error of the longest phase.

matplotlib is imported inside the functions (Agg backend). Maps: east right, north up.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aerospline.viz._figure import pyplot, save, save_track_map
from aerospline.viz.plan import VEHICLE_COLOURS, _axes_en, draw_mission


def _colour(result, vid):
    ids = list(result.mission.vehicle_ids)
    return VEHICLE_COLOURS[ids.index(vid) % len(VEHICLE_COLOURS)]


def plot_overview(result, path, *, title: str | None = None) -> Path:
    """Overview PNG of a :class:`~aerospline.mission.manager.MissionResult`."""
    plt = pyplot()
    from aerospline.mission.planner import mission_airspace

    m = result.mission
    fig, ax = plt.subplots(figsize=(9, 9))
    draw_mission(ax, m, target_index=None, buffers=mission_airspace(m).buffered_zones)
    for t in m.targets:
        if t.true_location_ne_m is not None:
            p = t.true_location_ne_m
            ax.plot(p[1], p[0], "x", color="k", ms=9, mew=2, zorder=6)
            ax.annotate(f"{t.id} truth", (p[1], p[0]), xytext=(4, -10),
                        textcoords="offset points", fontsize=7)
    for vid, tr in result.tracks.items():
        if tr.pos_ne_m.shape[0] == 0:
            continue
        c = _colour(result, vid)
        ax.plot(tr.pos_ne_m[:, 1], tr.pos_ne_m[:, 0], color=c, lw=1.2,
                label=f"{vid}: {tr.distance_m / 1000:.1f} km flown")
        ax.plot(tr.pos_ne_m[0, 1], tr.pos_ne_m[0, 0], "o", color=c, ms=6)
        if vid in result.lost:
            ax.plot(tr.pos_ne_m[-1, 1], tr.pos_ne_m[-1, 0], "X", color=c, ms=12,
                    label=f"{vid} lost at {result.lost[vid]:.0f} s")
    for o in result.orbits:
        th = np.linspace(0, 2 * np.pi, 100)
        ax.plot(o.center_ne_m[1] + o.radius_m * np.sin(th),
                o.center_ne_m[0] + o.radius_m * np.cos(th), ":", color=_colour(result, o.vehicle),
                lw=1.0)
    for k, d in enumerate(result.detections):
        ax.plot(d.vehicle_ne_m[1], d.vehicle_ne_m[0], "P", color="gold", mec="k", ms=11, zorder=7,
                label="detection (vehicle position)" if k == 0 else None)
        ax.annotate(f"{d.target} {d.time_s:.0f} s", (d.vehicle_ne_m[1], d.vehicle_ne_m[0]),
                    xytext=(6, 6), textcoords="offset points", fontsize=8, weight="bold")
    _axes_en(ax)
    ax.legend(loc="best", fontsize=7)
    found = sum(t.status.value == "confirmed" for t in result.targets)
    ax.set_title(title or f"{m.name}: {found}/{len(result.targets)} targets confirmed, "
                          f"{result.end_s:.0f} s")
    return save(fig, path)


def plot_flown(result, path, *, title: str = "") -> Path:
    """Fig. 11-like PNG: trajectories sent (dashed, the flown part of each) and tracks flown."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 8))
    for leg in result.legs:
        c = _colour(result, leg.vehicle)
        s = np.linspace(0.0, min(leg.flown_length_m, leg.trajectory.length_m),
                        max(2, int(leg.flown_length_m / 5.0)))
        p = leg.trajectory.position_at_length(s)
        ax.plot(p[:, 1], p[:, 0], "--", color=c, lw=0.9)
    for vid, tr in result.tracks.items():
        if tr.pos_ne_m.shape[0]:
            ax.plot(tr.pos_ne_m[:, 1], tr.pos_ne_m[:, 0], "-", color=_colour(result, vid),
                    lw=1.5, alpha=0.6, label=f"{vid} flown (dashed: sent)")
    mt = result.metrics
    return save_track_map(
        fig, ax, path, title, wind_ne_mps=result.mission.wind.vector_ne_mps,
        rms_m=mt["cross_track_rms_m"], max_m=mt["cross_track_max_m"], axes=_axes_en,
        corner_ne_m=lambda: np.vstack([t.pos_ne_m for t in result.tracks.values()
                                       if t.pos_ne_m.size]).min(axis=0))


def write_mission_figures(result, directory) -> list[Path]:
    """overview.png, tracks.png (Fig. 11), segments.png (Fig. 1), progress.png (Fig. 12) and
    coordination.png; the last three need ``run_mission(..., figures=True)``."""
    from aerospline.viz.coordination import plot_coordination_error, plot_progress, plot_segments

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = [plot_overview(result, out / "overview.png"), plot_flown(result, out / "tracks.png")]
    if result.phases:
        first = result.phases[0]
        paths.append(plot_segments(first.planned, first.table, out / "segments.png",
                                   sub_goal_pieces=first.sub_goal_pieces, names=first.vehicles,
                                   title="first plan: paths and equal-duration segments"))
        multi = [p for p in result.phases if len(p.vehicles) >= 2] or list(result.phases)
        longest = max(multi, key=lambda p: p.end_s - p.start_s)
        paths.append(plot_progress(longest.sim, out / "progress.png", names=longest.vehicles,
                                   segments=(0, 2),
                                   title=f"phase {longest.index} from {longest.start_s:.0f} s"))
        paths.append(plot_coordination_error(
            longest.sim, out / "coordination.png",
            title=f"phase {longest.index} ({longest.start_s:.0f}-{longest.end_s:.0f} s; "
                  "simulated beyond the switch)"))
    return paths
