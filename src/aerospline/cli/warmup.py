"""``aerospline warmup [GROUP ...] [--json] [--jobs N]``: compile the kernels ahead of use.

Compiles (or loads, when already cached) every kernel group a command uses, in parallel
processes over the available cores, into numba's disk cache, so that the first ``aerospline
run`` after it starts as fast as a later one (run once at install time, in a container image or
before starting Dask workers: ``docs/numba-cache.md``). One line per group on stderr with its
time; ``--json`` prints ``{"groups": {GROUP: {"seconds", "cpu_s", "was_cold"}}, "seconds"}``.
"""

from __future__ import annotations

import json
import sys
import time

from aerospline import warmup
from aerospline.errors import AerosplineError, InputError


def register(subparsers) -> None:
    p = subparsers.add_parser("warmup", help="compile the numerical kernels ahead of use",
                              description=__doc__.splitlines()[0])
    p.add_argument("groups", nargs="*", metavar="GROUP",
                   help=f"kernel groups (default: all of {', '.join(warmup.GROUPS)})")
    p.add_argument("--jobs", type=int, default=None,
                   help="processes at once (default: the available CPUs)")
    p.add_argument("--json", action="store_true", help="print the times as JSON on stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    unknown = [g for g in args.groups if g not in warmup.GROUPS]
    if unknown:
        raise InputError(f"GROUP: must be one of {', '.join(warmup.GROUPS)}, got {unknown[0]!r}")
    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs: must be an integer >= 1, got {args.jobs}")

    def line(row) -> None:
        state = "was cold" if row["was_cold"] else "was warm"
        print(f"warmup {row['group']}: {row['seconds']:.1f} s ({row['cpu_s']:.1f} s CPU, "
              f"{state})", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    try:
        rows = warmup.warm_processes(args.groups or None, jobs=args.jobs, report=line)
    except RuntimeError as exc:
        raise AerosplineError(str(exc)) from None
    took = time.perf_counter() - t0
    print(f"warmup: {len(rows)} kernel groups ready in {took:.1f} s", file=sys.stderr)
    if args.json:
        print(json.dumps({"groups": rows, "seconds": round(took, 3)}))
    return 0
