"""What every figure module shares: pyplot on the Agg backend, imported on first use, the
save epilogue (optional suptitle, tight layout, PNG at 110 dpi, figure closed), the
plan-view map's axes and wind arrow, and the epilogue of a planned-against-flown map."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def pyplot():
    """matplotlib.pyplot on the Agg backend (imported here so the package loads without it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path, title: str = "") -> Path:
    """Write ``fig`` to ``path`` as PNG (``title`` as its suptitle) and close it."""
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    pyplot().close(fig)
    return out


def map_axes(ax) -> None:
    """A plan-view map: equal scale, east along x and north along y (m), a light grid."""
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.grid(True, lw=0.3)


def wind_arrow(ax, corner_ne_m, wind_ne_mps, *, scale_s: float = 40.0) -> None:
    """The wind as an arrow from ``corner_ne_m`` (north, east, m) over ``scale_s`` seconds of
    drift, labelled with its speed."""
    lo = corner_ne_m
    w = wind_ne_mps
    ax.annotate("", xy=(lo[1] + scale_s * w[1], lo[0] + scale_s * w[0]), xytext=(lo[1], lo[0]),
                arrowprops=dict(arrowstyle="->", lw=2, color="k"))
    ax.text(lo[1], lo[0], f"  wind {np.hypot(*w):.1f} m/s", fontsize=8, va="top")


def save_track_map(fig, ax, path, title: str, *, wind_ne_mps, corner_ne_m, rms_m: float,
                   max_m: float, axes=map_axes) -> Path:
    """Finish and save a map of planned (dashed) against flown tracks: the wind arrow from
    ``corner_ne_m()`` (called only when there is wind; ``wind_ne_mps`` None: none), the
    cross-track after capture (``rms_m``, ``max_m``) as the title, ``axes(ax)``, the legend."""
    if wind_ne_mps is not None and np.hypot(*wind_ne_mps) > 0:
        wind_arrow(ax, corner_ne_m(), np.asarray(wind_ne_mps, float))
    ax.set_title(f"cross-track after capture: rms {rms_m:.2f} m, max {max_m:.2f} m")
    axes(ax)
    ax.legend(fontsize=8)
    return save(fig, path, title)
