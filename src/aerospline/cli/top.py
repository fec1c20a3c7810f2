"""``aerospline top INSTANCE.txt``: solve a Chao-Golden-Wasil team orienteering instance.

Benchmark mode of the team planner: Euclidean distances between the file's points,
every vehicle from the first point to the last within ``tmax``. Prints the score and routes;
``--json`` prints ``{"instance", "score", "routes", "seconds"}`` where each route lists point
indices in visiting order, start and end included. A vehicle whose end is out of reach (tmax
shorter than the start-end distance) gets an empty route.
"""

from __future__ import annotations

import json
import math
import time

from aerospline.cli import _options
from aerospline.errors import InputError
from aerospline.io.top_instance import load_top_instance
from aerospline.planning.orienteering import Method, solve_team_orienteering

#: Benchmark mode: without --iterations the search runs until the time limit or this many
#: iterations without a better score.
BENCH_STALL = 20_000
_UNBOUNDED_ITERATIONS = 10**9


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "top",
        help="solve a Chao-Golden-Wasil team orienteering instance (benchmark mode)",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("instance", help="instance file (n N / m P / tmax T / x y score lines)")
    p.add_argument("--time-limit", type=_options.number("time_limit_s"), default=5.0, metavar="S",
                   help="wall-clock limit of the search, s (default 5)")
    _options.add_seed(p, help="random seed (default 0)")
    p.add_argument("--iterations", type=_options.count(0, 10**9), default=None, metavar="N",
                   help="ILS iteration budget of each worker (default: none, the time limit "
                        "or --stall ends the search; give one for a result that does not "
                        "depend on speed)")
    p.add_argument("--stall", type=_options.count(1, 10**9), default=BENCH_STALL, metavar="N",
                   help=f"stop after N iterations without a better score (default {BENCH_STALL})")
    p.add_argument("--workers", type=_options.count(1, 64), default=None, metavar="N",
                   help="parallel ILS searches (threads; default: min(2, CPU count))")
    p.add_argument("--greedy", action="store_true", help="run only the paper's greedy baseline")
    _options.add_results(p, json_help="print one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    if not (args.time_limit > 0.0 and math.isfinite(args.time_limit)):
        raise InputError(f"--time-limit: must be finite and > 0, got {args.time_limit}")
    if args.iterations is not None and args.iterations < 0:
        raise InputError(f"--iterations: must be >= 0, got {args.iterations}")
    if args.stall < 1:
        raise InputError(f"--stall: must be >= 1, got {args.stall}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {args.workers}")
    t0 = time.perf_counter()
    inst = load_top_instance(args.instance)
    m = inst.n_vehicles
    sol = solve_team_orienteering(
        inst.distance_matrix(),
        inst.scores,
        [inst.start] * m,
        [inst.end] * m,
        [inst.tmax] * m,
        method=Method.GREEDY if args.greedy else Method.ILS,
        time_limit_s=args.time_limit,
        max_iterations=_UNBOUNDED_ITERATIONS if args.iterations is None else args.iterations,
        stall_iterations=args.stall,
        seed=args.seed,
        skip_unreachable=True,
        workers=args.workers,
    )
    routes = inst.within_tmax(sol.routes)
    score = float(sum(inst.scores[v] for r in routes for v in r[1:-1]))
    seconds = time.perf_counter() - t0
    if args.json:
        out = {"instance": inst.name, "score": score, "routes": routes, "seconds": seconds}
        print(json.dumps(out))
    else:
        print(f"{inst.name}: score {score:g} with {m} vehicles, tmax {inst.tmax:g} "
              f"({sol.method.value}, {sol.iterations} iterations, {seconds:.2f} s)")
        for k, r in enumerate(routes):
            if r:
                length = inst.route_length(r)
                print(f"  vehicle {k}: length {length:.4f}: " + " ".join(str(v) for v in r))
            else:
                print(f"  vehicle {k}: idle (end out of reach)")
    return 0
