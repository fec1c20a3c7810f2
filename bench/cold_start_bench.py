"""Cold start on a fresh clone: the first ``aerospline run``, its re-plan latencies, warm ``route``.

Clones this checkout's current branch into a temporary directory, installs it as the README
says (``python3 -m venv .venv && .venv/bin/pip install -e '.[dev]'``, packages from pip's
cache where it has them), and with an empty numba cache (``NUMBA_CACHE_DIR`` set to a new
directory, so nothing compiled before counts) times, as whole processes:

1. the first ``aerospline run --no-plot`` (every kernel compiles), with the time of its
   initial plan and the largest and mean latency of its re-plans in flight (``summary.json``:
   the entries after the one at mission time 0); targets <= 30 s wall and <= 2 s;
2. on a second empty cache, the install-time ``aerospline warmup`` (every kernel group, in
   parallel processes; its per-group lines are printed) and the first run after it;
3. a second ``aerospline run --no-plot`` on the first cache (the kernels come from the disk
   cache);
4. ``aerospline route tests/data/scenarios/nfz-10km.json``, once cold and then five times
   warm (median); target <= 1 s wall for the warm process.

Each process is reported with its wall time and its CPU time (user + system, from the
children's resource usage): the machine may be shared, and CPU time is the comparable figure.

``--serial`` sets ``AEROSPLINE_COMPILE_AHEAD=0``: the first run compiles its kernel groups one
after the other in one process instead of the team and spline groups side by side.

``--no-cold-run`` leaves out (1), ``--no-warmup`` (2).

    python bench/cold_start_bench.py [--keep] [--workdir DIR] [--serial] [--no-cold-run]
                                     [--no-warmup]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _cpu_children() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _sh(cmd, cwd, env=None, *, keep_stderr=False) -> tuple[float, float]:
    """Run ``cmd``; returns (wall s, CPU s) of the process and its children."""
    t0, c0 = time.perf_counter(), _cpu_children()
    done = subprocess.run(cmd, cwd=cwd, env=env, check=True, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE)
    if keep_stderr:
        sys.stdout.write("".join(f"  {ln}\n" for ln in done.stderr.decode().splitlines()))
    return time.perf_counter() - t0, _cpu_children() - c0


def _run(exe, label, out, clone, env) -> None:
    """Time one ``aerospline run --no-plot`` and print it with its plan latencies."""
    took = _sh([exe, "run", "--no-plot", "-o", str(out)], clone, env)
    detail = json.loads((out / "summary.json").read_text())["replans_detail"]
    initial = [r["planning_s"] for r in detail if r["time_s"] == 0.0]
    lat = [r["planning_s"] for r in detail if r["time_s"] > 0.0]
    print(f"{label}: {_fmt(took)}; initial plan {sum(initial):.2f} s; {len(lat)} "
          f"re-plans in flight, latency max {max(lat, default=0.0):.2f} s, mean "
          f"{statistics.mean(lat) if lat else 0.0:.2f} s", flush=True)


def _fmt(wc: tuple[float, float]) -> str:
    return f"{wc[0]:.1f} s wall / {wc[1]:.1f} s CPU"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", action="store_true", help="keep the clone")
    ap.add_argument("--workdir", help="where to clone (default: a new temporary directory)")
    ap.add_argument("--serial", action="store_true", help="AEROSPLINE_COMPILE_AHEAD=0")
    ap.add_argument("--no-cold-run", action="store_true", help="leave out the cold first run")
    ap.add_argument("--no-warmup", action="store_true", help="leave out warmup + first run")
    args = ap.parse_args(argv)
    branch = subprocess.run(["git", "rev-parse", "--abbrev-ref", "HEAD"], cwd=REPO, check=True,
                            capture_output=True, text=True).stdout.strip()
    work = Path(args.workdir or tempfile.mkdtemp(prefix="aerospline-cold-"))
    clone = work / "aerospline"
    try:
        t_clone = _sh(["git", "clone", "-q", "--branch", branch, str(REPO), str(clone)], work)
        t_install = _sh(["sh", "-c", "python3 -m venv .venv && .venv/bin/pip install -q -e "
                         "'.[dev]'"], clone)
        cache = work / "numba-cache"
        cache.mkdir()
        env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
        env.pop("XDG_CACHE_HOME", None)
        if args.serial:
            env["AEROSPLINE_COMPILE_AHEAD"] = "0"
        exe = str(clone / ".venv" / "bin" / "aerospline")
        load = os.getloadavg()
        print(f"clone {_fmt(t_clone)}, install {_fmt(t_install)} (branch {branch}"
              f"{', serial compile' if args.serial else ''}; load average "
              f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, {os.cpu_count()} CPUs)", flush=True)
        if not args.no_cold_run:
            _run(exe, "first run (cold cache)", work / "first-run", clone, env)
        if not args.no_warmup:
            cache2 = work / "numba-cache-warmup"
            cache2.mkdir()
            env2 = dict(env, NUMBA_CACHE_DIR=str(cache2))
            print("aerospline warmup (empty cache):", flush=True)
            took = _sh([exe, "warmup"], clone, env2, keep_stderr=True)
            print(f"warmup: {_fmt(took)}", flush=True)
            _run(exe, "first run after warmup", work / "after-warmup", clone, env2)
            if args.no_cold_run:
                env = env2
        _run(exe, "second run (warm cache)", work / "second-run", clone, env)
        scen = str(clone / "tests" / "data" / "scenarios" / "nfz-10km.json")
        cold_route = _sh([exe, "route", scen], clone, env)
        warm = [_sh([exe, "route", scen], clone, env) for _ in range(5)]
        print(f"route nfz-10km: {_fmt(cold_route)} the first time (after the runs), warm "
              f"median {statistics.median(w for w, _ in warm):.2f} s wall / "
              f"{statistics.median(c for _, c in warm):.2f} s CPU "
              f"({', '.join(f'{w:.2f}/{c:.2f}' for w, c in warm)})")
        load = os.getloadavg()
        print(f"targets: first run <= 30 s, its re-plans <= 2 s; warm route <= 1 s (load average "
              f"at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})")
    except subprocess.CalledProcessError as exc:
        print(f"failed: {' '.join(map(str, exc.cmd))}: {exc.stderr.decode()[-2000:]}",
              file=sys.stderr)
        return 1
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
