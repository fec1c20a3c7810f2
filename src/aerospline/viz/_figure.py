"""What every figure module shares: pyplot on the Agg backend, imported on first use, and the
save epilogue (optional suptitle, tight layout, PNG at 110 dpi, figure closed)."""

from __future__ import annotations

from pathlib import Path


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
