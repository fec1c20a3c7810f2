"""A note on a terminal's stderr when a command's numba kernels are not in the disk cache yet.

numba compiles the kernels on their first call and caches them on disk (``cache=True``); on a
fresh install that first call takes from a few seconds (``fit``) to about a minute and a half
(``run``), silently. Before such a command runs, one line says so. Each command names a few
entry kernels it calls (``module:function``); the note is printed when one of them has neither
a compiled version in this process nor a fresh index in numba's cache (numba's own cache
files: its index is stale once the source changes). Only an interactive stderr gets it, so
captured or logged output stays as it was.
"""

from __future__ import annotations

import importlib
import sys

_SPLINE = ("aerospline.spline._fit_kernels:fit_lsq", "aerospline.spline._kernels:fine_table")
_FEASIBILITY = ("aerospline.spline.feasibility:_flight_kernel",)
_ROUTE = ("aerospline.planning.lattice:_astar", "aerospline.planning.dubins:sample_dubins")
_TEAM = ("aerospline.planning.orienteering:_ils_run",)
_FLIGHT = ("aerospline.sim._kernels:fly_chunk", "aerospline.coordination._kernels:consensus_tick")

#: Entry kernels of each command (``schema`` has none).
KERNELS = {
    "fit": _SPLINE,
    "check": _SPLINE + _FEASIBILITY,
    "route": _ROUTE,
    "top": _TEAM,
    "plan": _SPLINE + _ROUTE + _TEAM,
    "simulate": _SPLINE + _FLIGHT,
    "fly": _SPLINE + _FLIGHT,
    "run": _SPLINE + _FEASIBILITY + _ROUTE + _TEAM + _FLIGHT,
    "campaign": _SPLINE + _FEASIBILITY + _ROUTE + _TEAM + _FLIGHT,
}


def is_cached(dispatcher) -> bool:
    """True if a numba dispatcher has a compiled version now or a fresh index on disk.

    Reads numba's cache index through its (private) cache object; if that is not there (a
    dispatcher without ``cache=True``, another numba version), the answer is True: no note
    rather than a wrong one.
    """
    try:
        if dispatcher.overloads:
            return True
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - numba's private cache API: say nothing
        return True


def cold_kernels(names) -> list[str]:
    """The ``module:function`` names among ``names`` whose kernel is not cached."""
    cold = []
    for name in names:
        module, func = name.split(":")
        if not is_cached(getattr(importlib.import_module(module), func)):
            cold.append(name)
    return cold


def note_first_use(command: str, stream=None) -> bool:
    """Print the first-use note for ``command`` on ``stream`` (stderr) if it is a terminal
    and a kernel of the command is not cached; returns True if it printed."""
    stream = stream or sys.stderr
    names = KERNELS.get(command, ())
    if not names or not (hasattr(stream, "isatty") and stream.isatty()):
        return False
    if not cold_kernels(names):
        return False
    stream.write(f"aerospline {command}: first use on this machine: compiling the numerical "
                 f"kernels (up to about a minute and a half; cached for later runs)\n")
    stream.flush()
    return True
