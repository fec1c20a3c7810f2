"""Fig. 3-like picture of a mission plan: area, zones with buffers, locations, paths per vehicle."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aerospline.viz._figure import pyplot, save

#: One colour per vehicle, in plan order.
VEHICLE_COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown",
                   "tab:pink", "tab:olive")


def _axes_en(ax):
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)


def draw_mission(ax, mission, *, target_index: int | None = 0, buffers=None) -> None:
    """Area, zones (with buffers) and probable locations on ``ax`` (east right, north up)."""
    area = np.vstack([mission.area_ne_m, mission.area_ne_m[:1]])
    ax.plot(area[:, 1], area[:, 0], color="k", lw=1.2, label="operating area")
    for k, z in enumerate(mission.zones):
        p = np.vstack([z.vertices_ne_m, z.vertices_ne_m[:1]])
        ax.fill(p[:, 1], p[:, 0], color="0.35", alpha=0.6,
                label="no-fly zone" if k == 0 else None)
        if buffers is not None:
            b = np.asarray(buffers[k].exterior.coords)
            ax.plot(b[:, 1], b[:, 0], color="0.35", ls="--", lw=0.8,
                    label="buffer" if k == 0 else None)
        c = z.vertices_ne_m.mean(axis=0)
        ax.annotate(z.name, (c[1], c[0]), ha="center", va="center", fontsize=7, color="w")
    markers = ("*", "D", "s", "^", "v")
    for ti, t in enumerate(mission.targets):
        emph = target_index is None or ti == target_index
        for k, loc in enumerate(t.locations):
            p = loc.path_ne_m
            style = dict(color="darkorange" if emph else "0.6", zorder=5)
            lab = f"{t.id} locations" if k == 0 else None
            if p.shape[0] == 1:
                ax.plot(p[0, 1], p[0, 0], markers[ti % len(markers)], ms=9 if emph else 6,
                        label=lab, **style)
            else:
                ax.plot(p[:, 1], p[:, 0], lw=4 if emph else 2, alpha=0.7, label=lab, **style)
            ax.annotate(f"{t.id}.L{k + 1}", (p[-1, 1], p[-1, 0]), xytext=(4, 4),
                        textcoords="offset points", fontsize=7)


def plot_plan(plan, path, *, title: str | None = None) -> Path:
    """Write the Fig. 3-like PNG of a :class:`~aerospline.mission.planner.MissionPlan`."""
    plt = pyplot()

    from aerospline.mission.planner import mission_airspace

    mission = plan.mission
    ti = mission.target_ids.index(plan.target_id)
    fig, ax = plt.subplots(figsize=(8, 8))
    draw_mission(ax, mission, target_index=ti,
                 buffers=mission_airspace(mission).buffered_zones)
    for k, vp in enumerate(plan.vehicles):
        col = VEHICLE_COLOURS[k % len(VEHICLE_COLOURS)]
        pts = vp.trajectory.sample(5.0)
        ax.plot(pts[:, 1], pts[:, 0], color=col, lw=1.6,
                label=f"{vp.vehicle_id}: {vp.length_m / 1000:.1f} km, {vp.duration_s:.0f} s")
        s = vp.trajectory.pieces[0].start_ne_m
        ax.plot(s[1], s[0], "o", color=col, ms=7)
        for sg in vp.visits:
            ax.plot(sg.pos_ne_m[1], sg.pos_ne_m[0], "o", mfc="none", mec=col, ms=12, mew=1.5)
    _axes_en(ax)
    ax.legend(loc="best", fontsize=7)
    ax.set_title(title or f"{mission.name}: plan for {plan.target_id} "
                          f"({plan.planning_seconds:.2f} s)")
    return save(fig, path)
