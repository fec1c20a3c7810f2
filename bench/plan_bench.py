"""Mission-planning benchmark: 4 aircraft, 20 locations, a 10 km area, zones; and large teams.

Builds seeded random missions on the nfz-10km airspace (five buffered zones), plans them with
``plan_mission`` (G_H visibility graph, team orienteering, legs by Dubins or lattice A*, fit,
feasibility) and prints the wall and process CPU time of each stage; target: the whole plan in
<= 2 s. ``--large 8x100`` (or ``16x200``) plans :func:`large_mission_doc` missions on a 20 km
area instead (targets 3 s and 8 s, medians of 5 seeds), prints the team score beside that of a
search ten times longer (``--compare``), how often the fit took each attempt, and whether
every trajectory passes the exact check in still air and in the mission's wind (exit 1 if not).

    .venv/bin/python bench/plan_bench.py [--seeds 5] [--json]
    .venv/bin/python bench/plan_bench.py --large 8x100 [--compare] [--write-mission m.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import Polygon

from aerospline.errors import InfeasibleError
from aerospline.mission.planner import plan_mission
from aerospline.mission.spec import Mission
from aerospline.spline.feasibility import check_feasibility

SCENARIO = Path(__file__).resolve().parents[1] / "tests" / "data" / "scenarios" / "nfz-10km.json"


def build_mission(seed: int, n_vehicles: int = 4, n_locations: int = 20) -> Mission:
    """The seeded nfz-10km mission in wind of the planner tests (tests/mission/_windy.py)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests.mission._windy import windy_nfz_mission

    return windy_nfz_mission(seed, n_vehicles, n_locations)

def large_mission_doc(seed: int, n_vehicles: int = 8, n_locations: int = 100,
                      side_m: float = 20000.0) -> dict:
    """A mission file (``aerospline.mission/1``, local frame) on a ``side_m`` square area.

    The five nfz-10km zones scaled to the area, ``n_locations`` point locations of one target
    drawn uniformly outside the buffered zones, ``n_vehicles`` rascals starting in a row in the
    south-west corner with 1800 s each and returning home. ``aerospline plan`` reads it.
    """
    doc = json.loads(SCENARIO.read_text())
    k = side_m / 10000.0
    buffer_m = float(doc["buffer_m"])
    zones, polys = [], []
    for j, ob in enumerate(doc["obstacles"]):
        v = np.asarray(ob["vertices"], dtype=float) * k
        zones.append({"name": ob.get("name", f"zone{j}"), "buffer_m": buffer_m,
                      "polygon": [{"north_m": float(a), "east_m": float(b)} for a, b in v]})
        polys.append(Polygon(v).buffer(buffer_m + 60))
    blocked = shapely.union_all(polys)
    rng = np.random.default_rng(seed)
    locs = []
    while len(locs) < n_locations:
        p = rng.uniform(0.06 * side_m, 0.94 * side_m, 2)
        if not blocked.contains(shapely.Point(p)):
            locs.append({"north_m": round(float(p[0]), 1), "east_m": round(float(p[1]), 1)})
    vehicles = []
    for i in range(n_vehicles):
        start = {"north_m": 800.0 + 250.0 * (i % 16), "east_m": 800.0 + 250.0 * (i // 16)}
        vehicles.append({"id": f"uav{i + 1}", "airframe": "rascal",
                         "start": dict(start, heading_deg=45.0), "goal": dict(start),
                         "time_budget_s": 1800.0})
    area = [{"north_m": 0.0, "east_m": 0.0}, {"north_m": 0.0, "east_m": side_m},
            {"north_m": side_m, "east_m": side_m}, {"north_m": side_m, "east_m": 0.0}]
    return {"format": "aerospline.mission/1", "name": f"large-{n_vehicles}x{n_locations}-{seed}",
            "area": area, "no_fly_zones": zones,
            "wind": {"speed_mps": 6.0, "from_deg": 45.0, "gust_mps": 1.5},
            "vehicles": vehicles,
            "targets": [{"id": "T", "locations": locs, "true_location": locs[0]}]}


def _large(args) -> int:
    from aerospline.io.mission_file import load_mission
    from aerospline.spline import flyable

    n_v, n_l = (int(x) for x in args.large.lower().split("x"))
    if args.write_mission:
        Path(args.write_mission).write_text(json.dumps(large_mission_doc(0, n_v, n_l), indent=1))
        print(f"wrote {args.write_mission}")
        return 0
    plan_mission(load_mission(large_mission_doc(99, 4, 30)))  # warm: numba, primitive sets
    flyable.clear_fit_cache()
    rows = []
    for seed in range(args.seeds):
        m = load_mission(large_mission_doc(seed, n_v, n_l))
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            p = plan_mission(m, seed=seed)
        except InfeasibleError as exc:
            print(f"seed {seed}: no plan after {time.perf_counter() - t0:.2f} s wall: {exc}")
            rows.append({"seed": seed, "wall_s": time.perf_counter() - t0,
                         "cpu_s": time.process_time() - c0, "error": str(exc)})
            continue
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        row = {"seed": seed, "wall_s": wall, "cpu_s": cpu, "score": p.stats["top_score"],
               "limit_s": p.stats["search_limit_s"], "graph_s": p.stats["graph_s"],
               "allocation_s": p.stats["allocation_s"], "route_s": p.stats["route_s"],
               "fit_and_check_s": p.stats["fit_and_check_s"], "legs": p.stats["legs"],
               "dropped_unflyable_leg": p.stats["dropped_unflyable_leg"],
               # the independent check, outside the timed plan (the plan's own report is
               # the certificate of the bounds)
               "feasible": all(check_feasibility(v.trajectory, v.airframe).feasible
                               for v in p.vehicles),
               # and the exact check in the mission's wind and gust margin (the plan's own
               # report in wind proves most pieces by bounds, docs/feasible-fit.md)
               "feasible_in_wind": all(
                   check_feasibility(v.trajectory, v.airframe,
                                     wind_ne_mps=m.wind.vector_ne_mps,
                                     gust_mps=m.wind.gust_mps).feasible for v in p.vehicles),
               "pieces": sum(len(v.trajectory.pieces) for v in p.vehicles),
               "pieces_proven_in_wind": sum(v.diagnostics.feasibility.n_certified_pieces
                                            for v in p.vehicles)}
        if args.compare:
            try:
                long = plan_mission(m, seed=seed, time_limit_s=10 * p.stats["search_limit_s"])
                row["score_10x"] = long.stats["top_score"]
            except InfeasibleError as exc:
                print(f"seed {seed}: the 10x search's plan failed: {exc}")
                row["score_10x"] = float("nan")
        rows.append(row)
        print(f"seed {seed}: {wall:.2f} s wall, {cpu:.2f} s CPU (G_H {row['graph_s']:.2f}, "
              f"team search {row['allocation_s']:.2f} of limit {row['limit_s']:.2f}, legs+G_H+"
              f"search {row['route_s']:.2f}, fit+check {row['fit_and_check_s']:.2f}); score "
              f"{row['score']:.0f}/{n_l}" + (f" (10x search: {row['score_10x']:.0f})"
                                             if args.compare else "")
              + f"; legs {row['legs']}; independent check: "
              f"{'all feasible' if row['feasible'] else 'INFEASIBLE'}, in wind "
              f"{'all feasible' if row['feasible_in_wind'] else 'INFEASIBLE'}; pieces proven "
              f"in wind by the bounds {row['pieces_proven_in_wind']}/{row['pieces']}")
    med = statistics.median(r["wall_s"] for r in rows)
    med_cpu = statistics.median(r["cpu_s"] for r in rows)
    ok = [r for r in rows if "error" not in r]
    print(f"plans: {len(ok)} of {len(rows)}; every trajectory feasible by the independent "
          f"check: {all(r['feasible'] for r in ok)}, in wind "
          f"{all(r['feasible_in_wind'] for r in ok)}; score median "
          f"{statistics.median(r['score'] for r in ok):.0f}"
          + (f", 10x search {statistics.median(r['score_10x'] for r in ok):.0f}"
             if args.compare and ok else ""))
    target = {"8x100": 3.0, "16x200": 8.0}.get(f"{n_v}x{n_l}")
    print(f"{n_v} x {n_l}: median {med:.2f} s wall, {med_cpu:.2f} s CPU"
          + (f" (target <= {target:g} s)" if target else ""))
    print(f"fit attempts taken by the legs: {flyable.fit_stats()}")
    if args.json:
        print(json.dumps({"median_s": med, "median_cpu_s": med_cpu, "rows": rows}))
    # exit 1 when a seed has no plan or a trajectory fails the independent check
    return 0 if len(ok) == len(rows) and all(r["feasible"] and r["feasible_in_wind"]
                                             for r in ok) else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--large", help="VEHICLESxLOCATIONS on a 20 km area, e.g. 8x100")
    ap.add_argument("--compare", action="store_true",
                    help="with --large: also plan with a 10x longer team search, print its score")
    ap.add_argument("--write-mission", help="with --large: write seed 0's mission file, exit")
    args = ap.parse_args(argv)
    if args.large:
        return _large(args)
    # warm: numba caches, primitive sets (mission 91 takes every kind of leg, lattice A* included)
    plan_mission(build_mission(91))
    rows = []
    for seed in range(args.seeds):
        m = build_mission(seed)
        t0 = time.perf_counter()
        p = plan_mission(m, seed=seed)
        wall = time.perf_counter() - t0
        covered = sum(len(v.sub_goal_ids) for v in p.vehicles)
        rows.append({"seed": seed, "wall_s": wall, "route_s": p.stats["route_s"],
                     "allocation_s": p.stats["allocation_s"],
                     "fit_and_check_s": p.stats["fit_and_check_s"], "covered": covered,
                     "feasible": all(v.diagnostics.feasibility.feasible for v in p.vehicles),
                     "legs": p.stats["legs"]})
        print(f"seed {seed}: {wall:.2f} s (route {rows[-1]['route_s']:.2f}, of which allocation "
              f"{rows[-1]['allocation_s']:.2f}; fit+check {rows[-1]['fit_and_check_s']:.2f}); "
              f"{covered}/20 locations; legs {rows[-1]['legs']}; feasible {rows[-1]['feasible']}")
    med = statistics.median(r["wall_s"] for r in rows)
    print(f"median {med:.2f} s, worst {max(r['wall_s'] for r in rows):.2f} s (target <= 2 s)")
    if args.json:
        print(json.dumps({"median_s": med, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
