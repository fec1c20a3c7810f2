"""Which numba kernels compile more than once: the signatures of a default ``aerospline run``.

numba compiles a kernel once per distinct set of argument types it is called with (a
*signature*). A kernel called once with ``-1`` (an integer literal) and once with an ``int64``
array element, or once with ``True`` and once with ``1``, compiles twice; each extra signature
costs compile time on a first run and disk-cache space afterwards.

This script runs ``aerospline run --no-plot`` (the default mission) inside one Python process
and then lists, for every numba dispatcher defined in aerospline's modules, the signatures it
holds — those compiled or loaded from the cache by that run. By default numba's cache is a new,
empty directory (``NUMBA_CACHE_DIR``), so every kernel compiles (minutes of CPU on a cold
machine); ``--reuse-cache`` keeps the current cache location (the run loads its kernels from
the cache, which records the same signatures, in seconds). ``AEROSPLINE_COMPILE_AHEAD=0`` is
set so that all compiling happens in this process.

    python bench/numba_signatures.py [--reuse-cache] [--all] [-- extra run options]

Prints one line per dispatcher with more than one signature (``--all``: every dispatcher
called), then the totals; exits 1 if some dispatcher has more than one signature.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile

_CHILD = r"""
import json, sys, tempfile, time
t0, c0 = time.perf_counter(), time.process_time()
from aerospline.cli import main
out = tempfile.mkdtemp(prefix="aerospline-sigs-")
try:
    main(["run", "--no-plot", "-o", out] + sys.argv[1:])
except SystemExit as exc:
    if exc.code not in (0, None):
        raise
from aerospline.warmup import dispatcher_signatures
rows = dispatcher_signatures()
print(json.dumps({"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
                  "rows": rows}))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reuse-cache", action="store_true",
                    help="keep the current numba cache instead of a new empty one")
    ap.add_argument("--all", action="store_true", help="list every dispatcher called")
    ap.add_argument("run_args", nargs="*", help="extra options for aerospline run")
    args = ap.parse_args(argv)
    env = dict(os.environ, AEROSPLINE_COMPILE_AHEAD="0")
    cache = None
    if not args.reuse_cache:
        cache = tempfile.mkdtemp(prefix="aerospline-numba-")
        env["NUMBA_CACHE_DIR"] = cache
    try:
        proc = subprocess.run([sys.executable, "-c", _CHILD, *args.run_args], env=env,
                              check=False, capture_output=True, text=True)
    finally:
        if cache is not None:
            shutil.rmtree(cache, ignore_errors=True)
    if proc.returncode != 0:
        print(proc.stderr[-3000:], file=sys.stderr)
        return 1
    import json  # noqa: PLC0415

    res = json.loads(proc.stdout.strip().splitlines()[-1])
    rows = res["rows"]
    multi = [r for r in rows if len(r["signatures"]) > 1]
    for r in rows if args.all else multi:
        print(f"{r['name']}: {len(r['signatures'])}")
        for s in r["signatures"]:
            print(f"    {s}")
    n_sig = sum(len(r["signatures"]) for r in rows)
    print(f"{'empty' if cache else 'reused'} cache: run {res['wall_s']:.1f} s wall / "
          f"{res['cpu_s']:.1f} s CPU; {len(rows)} dispatchers called, {n_sig} signatures, "
          f"{len(multi)} with more than one")
    return 1 if multi else 0


if __name__ == "__main__":
    sys.exit(main())
