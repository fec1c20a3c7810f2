"""Planned-against-flown figure of a JSBSim flight check (``aerospline fly``)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from aerospline.sim.jsbsim_backend import FlightRecord
from aerospline.spline.trajectory import Trajectory
from aerospline.viz._figure import map_axes, pyplot, save


def plot_flight(planned: Mapping[str, Trajectory], flown: Mapping[str, FlightRecord], path, *,
                title: str = "") -> Path:
    """Write a three-panel PNG: map (east right, north up), cross-track and bank against time.

    Parameters
    ----------
    planned : mapping vehicle -> Trajectory
    flown : mapping vehicle -> FlightRecord (same keys)
    path : str or Path
        Output file (its suffix picks the format).
    """
    plt = pyplot()

    fig = plt.figure(figsize=(12, 7.5))
    ax_map = fig.add_subplot(1, 2, 1)
    ax_ct = fig.add_subplot(2, 2, 2)
    ax_bank = fig.add_subplot(2, 2, 4, sharex=ax_ct)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (name, rec) in enumerate(flown.items()):
        c = colors[i % len(colors)]
        pts = planned[name].sample(5.0)
        ax_map.plot(pts[:, 1], pts[:, 0], "--", color=c, lw=1.0, label=f"{name} planned")
        ax_map.plot(rec.column("east_m"), rec.column("north_m"), "-", color=c, lw=1.8,
                    alpha=0.6, label=f"{name} flown ({rec.follower.value})")
        ax_map.plot(pts[0, 1], pts[0, 0], "o", color=c)
        t = rec.column("time_s")
        ax_ct.plot(t, rec.column("cross_track_m"), color=c,
                   label=f"{name}: rms {rec.cross_track_rms_m:.2f} m, "
                         f"max {rec.cross_track_max_m:.2f} m")
        ax_bank.plot(t, np.degrees(rec.column("bank_rad")), color=c, label=f"{name} bank")
        ax_bank.plot(t, np.degrees(rec.column("bank_cmd_rad")), ":", color=c,
                     label=f"{name} command")
    cap = max((r.capture_s for r in flown.values()), default=0.0)
    for ax in (ax_ct, ax_bank):
        ax.axvspan(0.0, cap, color="0.9", zorder=0)
        ax.grid(True, lw=0.3)
    map_axes(ax_map)
    ax_map.legend(fontsize=7, loc="best")
    ax_ct.set_ylabel("cross-track (m, > 0 right)")
    ax_ct.legend(fontsize=7, loc="best")
    ax_bank.set_ylabel("bank (deg)")
    ax_bank.set_xlabel(f"time (s); shaded: {cap:g} s capture, not scored")
    ax_bank.legend(fontsize=7, loc="best", ncol=2)
    return save(fig, path, title)
