"""What every figure module shares: pyplot on the Agg backend, imported on first use, the
save epilogue (optional suptitle, tight layout, PNG at 110 dpi, figure closed), and the
plan-view map's axes and wind arrow."""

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
