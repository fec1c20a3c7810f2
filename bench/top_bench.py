"""Team orienteering benchmark: greedy and ILS on the Chao-Golden-Wasil instances.

Default: the 27 instances with a best-known score (bks.csv) -- table of instance, BKS, greedy
score, ILS score, gap %, seconds; summary of mean gap, best-knowns matched and instances below
Chao's 1996 reference. ``--all``: all 387 instances against chao_reference.csv (no BKS there).
``--json`` prints the summary as one JSON object on the last line.

Usage::

    .venv/bin/python bench/top_bench.py [--all] [--time-limit 5] [--seed 0] [--jobs 1]
        [--iterations N] [--stall N] [--moves BITS] [--workers N] [--dir TOP_DIR]
        [--only p4.2.a,p4.2.b]
        [--json]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import resource
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: The Chao-Golden-Wasil instance folder (``Set_*`` files, bks.csv, chao_reference.csv; public
#: data, not in this repository): ``--dir``, else ``$AEROSPLINE_TOP_DIR``.
DEFAULT_DIR = os.environ.get("AEROSPLINE_TOP_DIR")
#: Benchmark mode: the time limit or the stall count ends the search, not an iteration budget.
BENCH_ITERATIONS = 10**9
BENCH_STALL = 20_000


def _solve(task):
    path, time_limit_s, seed, iterations, stall, moves, workers = task
    from aerospline.io.top_instance import euclidean_route_length, load_top_instance
    from aerospline.planning import orienteering
    from aerospline.planning.orienteering import (
        greedy_team_orienteering,
        solve_team_orienteering,
    )

    if moves is not None:
        orienteering._TUNING["moves"] = moves

    inst = load_top_instance(path)
    m = inst.n_vehicles
    args = (inst.distance_matrix(), inst.scores, [0] * m, [inst.end] * m, [inst.tmax] * m)
    greedy = greedy_team_orienteering(*args, skip_unreachable=True)
    t0 = time.perf_counter()
    sol = solve_team_orienteering(
        *args, time_limit_s=time_limit_s, seed=seed, max_iterations=iterations,
        stall_iterations=stall, skip_unreachable=True, workers=workers,
    )
    seconds = time.perf_counter() - t0
    pts = inst.points.tolist()
    seen: set[int] = set()
    ok = True
    for r in sol.routes:
        if r and not euclidean_route_length(pts, r) <= inst.tmax:
            ok = False
        if r and (r[0] != 0 or r[-1] != inst.end):
            ok = False
        for v in r[1:-1]:
            ok = ok and v not in seen
            seen.add(v)
    return inst.name, greedy.score, sol.score, seconds, sol.iterations, ok


def _read_csv(path: Path, column: str) -> dict[str, float]:
    with path.open() as f:
        return {row["instance"]: float(row[column]) for row in csv.DictReader(f)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dir", type=Path, default=DEFAULT_DIR,
                   help="instance folder (default: $AEROSPLINE_TOP_DIR)")
    p.add_argument("--all", action="store_true", help="all 387 instances vs chao_reference")
    p.add_argument("--only", default=None, help="comma-separated instance names")
    p.add_argument("--time-limit", type=float, default=5.0, help="per instance, s")
    p.add_argument("--iterations", type=int, default=BENCH_ITERATIONS,
                   help="ILS iteration budget (default: so large that the time limit or "
                        "--stall ends the search)")
    p.add_argument("--stall", type=int, default=BENCH_STALL,
                   help="stop after this many iterations without a better score")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--moves", type=int, default=None,
                   help="bit mask of the inter-route segment moves (1 2-opt*, 2 cross-exchange, "
                        "4 ejection insert; default: the solver's)")
    p.add_argument("--workers", type=int, default=None,
                   help="ILS threads per instance (default: the solver's, min(2, cores)); "
                        "with --jobs > 1 the processes share the cores")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes")
    p.add_argument("--json", action="store_true", help="JSON summary on the last line")
    a = p.parse_args(argv)
    if a.dir is None:
        p.error("--dir: the folder of the Chao-Golden-Wasil instances is required "
                "(or set AEROSPLINE_TOP_DIR)")
    a.dir = Path(a.dir)

    bks = _read_csv(a.dir / "bks.csv", "bks")
    chao = _read_csv(a.dir / "chao_reference.csv", "chao_score")
    names = sorted(chao) if a.all else list(bks)
    if a.only:
        names = [n for n in a.only.split(",") if n]
    tasks = [(a.dir / "instances" / f"{n}.txt", a.time_limit, a.seed, a.iterations, a.stall,
              a.moves, a.workers) for n in names]

    # compile (or load the numba cache) once before timing anything
    _solve((a.dir / "instances" / "p2.2.a.txt", 0.5, 0, 10, None, a.moves, a.workers))

    def cpu_s() -> float:  # this process (every search thread) and its finished children
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return time.process_time() + kids.ru_utime + kids.ru_stime

    t_all, c_all = time.perf_counter(), cpu_s()
    if a.jobs > 1:
        with ProcessPoolExecutor(a.jobs) as ex:
            results = list(ex.map(_solve, tasks))
    else:
        results = []
        for t in tasks:
            results.append(_solve(t))
    wall = time.perf_counter() - t_all
    cpu = cpu_s() - c_all

    ref_name = "bks" if not a.all else "chao"
    print(f"{'instance':10s} {'bks':>6s} {'chao':>6s} {'greedy':>7s} {'ils':>7s} "
          f"{'gap%':>6s} {'g.gap%':>6s} {'sec':>5s} {'iters':>6s}")
    gaps, ggaps, secs = [], [], []
    matched = below_chao = above_chao = infeasible = 0
    for name, g, s, sec, iters, ok in results:
        b = bks.get(name)
        c = chao.get(name, math.nan)
        gap = 100.0 * (b - s) / b if b else math.nan
        ggap = 100.0 * (b - g) / b if b else math.nan
        if b:
            gaps.append(gap)
            ggaps.append(ggap)
            matched += s >= b
        below_chao += s < c
        above_chao += s > c
        infeasible += not ok
        secs.append(sec)
        bs = f"{b:6.0f}" if b else "     -"
        gs = f"{gap:6.2f}" if b else "     -"
        ggs = f"{ggap:6.2f}" if b else "     -"
        flag = "" if ok else "  INFEASIBLE"
        flag += "  BELOW CHAO" if s < c else ""
        print(f"{name:10s} {bs} {c:6.0f} {g:7.0f} {s:7.0f} {gs} {ggs} {sec:5.2f} {iters:6d}{flag}")
    summary = {
        "instances": len(results),
        "reference": ref_name,
        "mean_gap_pct": sum(gaps) / len(gaps) if gaps else None,
        "greedy_mean_gap_pct": sum(ggaps) / len(ggaps) if ggaps else None,
        "bks_instances": len(gaps),
        "bks_matched": matched,
        "below_chao": below_chao,
        "above_chao": above_chao,
        "infeasible": infeasible,
        "max_seconds": max(secs),
        "mean_seconds": sum(secs) / len(secs),
        "wall_seconds": wall,
        "cpu_seconds": cpu,
        "time_limit_s": a.time_limit,
        "seed": a.seed,
        "jobs": a.jobs,
        "workers": a.workers,
    }
    print()
    if gaps:
        print(f"mean gap to BKS: ILS {summary['mean_gap_pct']:.3f}%  "
              f"greedy {summary['greedy_mean_gap_pct']:.3f}%   BKS matched {matched}/{len(gaps)}")
    print(f"below chao: {below_chao}  above chao: {above_chao}  infeasible: {infeasible}  "
          f"seconds: mean {summary['mean_seconds']:.2f} max {summary['max_seconds']:.2f}  "
          f"(wall {wall:.0f} s, CPU {cpu:.0f} s, {a.jobs} job(s), workers "
          f"{a.workers or 'default'})")
    if a.json:
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
