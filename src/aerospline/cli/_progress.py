"""The one progress bar of the commands (``run``, ``campaign``), on stderr.

On a terminal the line is redrawn in place; in a log (stderr not a terminal) one line is
written per tenth of the work, and one at the end.
"""

from __future__ import annotations

import sys
import time


class ProgressBar:
    """``label [#####....]  40% text``: call it with the fraction done (0..1) and a short text.

    Parameters
    ----------
    label : str
        What runs (the command's name).
    stream : file, optional
        Where the bar goes (default stderr).
    width : int
        Characters of the bar.
    """

    def __init__(self, label: str, *, stream=None, width: int = 25) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.width = int(width)
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.monotonic()
        self._decile = -1
        self._ended = False
        self._pad = 0

    @property
    def elapsed_s(self) -> float:
        """Wall time since the bar was made, s."""
        return time.monotonic() - self.t0

    def __call__(self, fraction: float, text: str = "") -> None:
        frac = max(0.0, min(1.0, float(fraction)))
        pct = int(100 * frac)
        end = pct >= 100
        if self._ended:
            return
        decile = pct // 10
        if not self.tty and decile == self._decile and not end:
            return
        self._decile = decile
        fill = int(round(frac * self.width))
        line = f"{self.label} [{'#' * fill}{'.' * (self.width - fill)}] {pct:3d}% {text}"
        if self.tty:
            self._pad = max(self._pad, len(line))
            self.stream.write("\r" + line.ljust(self._pad) + ("\n" if end else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
        self._ended = end
