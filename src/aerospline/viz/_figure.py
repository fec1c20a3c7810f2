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
