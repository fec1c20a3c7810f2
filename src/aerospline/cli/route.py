"""``aerospline route SCENARIO.json [--json]``: shortest curvature-bounded route among no-fly zones.

Prints the length and flight time; ``--json`` prints ``{"length_m", "seconds", "path"}`` where
``seconds`` is the flight time at the scenario speed and ``path`` lists [north_m, east_m] points
at most 5 m apart.
"""

from __future__ import annotations

import json
import sys

from aerospline.io.scenario import RouteScenario, load_scenario
from aerospline.planning.lattice import Route, solve_route

#: Spacing of the printed path, m (the contract: at most 5 m, after rounding every coordinate
#: to the millimetre, which can stretch a step by up to 0.7 mm).
JSON_STEP_M = 4.99


def solve_scenario(sc: RouteScenario, **kwargs) -> Route:
    """Plan the route of a loaded scenario (keyword arguments go to ``plan_route``)."""
    return solve_route(sc.airspace, sc.start, sc.goal, speed_mps=sc.speed_mps,
                       turning_radius_m=sc.turning_radius_m, **kwargs)


def register(subparsers) -> None:
    p = subparsers.add_parser("route", help="plan a route among no-fly zones (lattice A*)",
                              description=__doc__.splitlines()[0])
    p.add_argument("scenario", help="scenario JSON (benchmarks/planning format)")
    p.add_argument("--json", action="store_true", help="print length, time and the path as JSON")
    p.add_argument("--no-smooth", dest="smooth", action="store_false",
                   help="return the raw lattice path (no Dubins shortcutting)")
    p.set_defaults(func=run)


def run(args) -> int:
    sc = load_scenario(args.scenario)
    route = solve_scenario(sc, smooth=args.smooth)
    if route.stats.smooth_stopped_at_limit:
        from aerospline.planning.lattice import SMOOTH_TIME_LIMIT_S

        print(f"route search: smoothing stopped at its {SMOOTH_TIME_LIMIT_S:g} s limit (the "
              f"lattice path shortened as far as it got)", file=sys.stderr)
    if args.json:
        pts = route.resample(JSON_STEP_M)
        print(json.dumps({"length_m": round(route.length_m, 3),
                          "seconds": round(route.duration_s, 3),
                          "path": [[round(float(x), 3), round(float(y), 3)] for x, y in pts]}))
    else:
        st = route.stats
        print(f"{sc.name}: length {route.length_m:.1f} m, flight time {route.duration_s:.1f} s "
              f"at {sc.speed_mps:g} m/s (planned in {st.total_s:.3f} s, {st.expansions} "
              f"expansions)")
    return 0
