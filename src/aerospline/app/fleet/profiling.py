"""Optional cProfile of a flying-system program's loop (``AEROSPLINE_PROFILE=1``).

With the environment variable ``AEROSPLINE_PROFILE`` set to 1, the companion and the autopilot
run their loop under :mod:`cProfile` and write ``<name>.prof`` into their output folder when
the loop ends (``python -m pstats`` reads it). The fleet's children inherit the environment,
so ``AEROSPLINE_PROFILE=1 aerospline fleet ...`` profiles every aircraft's programs
(bench/fleet_bench.py ``--profile`` prints the top entries). Off by default: profiling costs
CPU time itself.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

ENV = "AEROSPLINE_PROFILE"


@contextlib.contextmanager
def profiled(out_dir: Path, name: str):
    """Run the body under cProfile when ``AEROSPLINE_PROFILE=1``; write ``out_dir/name.prof``."""
    if os.environ.get(ENV, "") != "1":
        yield
        return
    import cProfile

    prof = cProfile.Profile()
    prof.enable()
    try:
        yield
    finally:
        prof.disable()
        prof.dump_stats(str(Path(out_dir) / f"{name}.prof"))
