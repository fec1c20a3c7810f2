"""A note on a terminal's stderr when a command's numba kernels are not compiled yet.

numba compiles the kernels on their first call and caches them on disk (``cache=True``,
``docs/numba-cache.md``); on a fresh install that first call takes from a few seconds
(``fit``) to over a minute (``run``), silently. Before such a command runs, one line says so.
Which kernel groups a command uses, and whether each is compiled for the current sources, is
the warm-up registry's knowledge (:mod:`aerospline.warmup`); after a command has run, its
groups are stamped compiled (:func:`mark_used`). Only an interactive stderr gets the note, so
captured or logged output stays as it was.
"""

from __future__ import annotations

import sys

from aerospline import warmup


def note_first_use(command: str, stream=None) -> bool:
    """Print the first-use note for ``command`` on ``stream`` (stderr) if it is a terminal
    and a kernel group of the command is cold; returns True if it printed."""
    stream = stream or sys.stderr
    if not warmup.COMMAND_GROUPS.get(command) or not (hasattr(stream, "isatty")
                                                      and stream.isatty()):
        return False
    if not warmup.cold_groups(command):
        return False
    stream.write(f"aerospline {command}: first use on this machine: compiling the numerical "
                 f"kernels (up to about a minute and a half; cached for later runs)\n")
    stream.flush()
    return True


def mark_used(command: str) -> None:
    """Stamp the kernel groups of ``command`` compiled (it has just run them)."""
    warmup.mark(warmup.COMMAND_GROUPS.get(command, ()))
