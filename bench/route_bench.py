"""Benchmark of the low-level planner on nfz-10km: length, time, validity vs OMPL.

Prints the route length, the median wall time of several runs (the numba kernels and the
primitive cache are warmed up by a first, untimed run), the search statistics, an independent
validity check (every metre against shapely zones built here from the JSON, the area, the end
poses, the minimum turn radius from three-point circles), and the OMPL 2.0.1 reference numbers
of benchmarks/planning/README.md.

    .venv/bin/python bench/route_bench.py [SCENARIO.json] [--runs N]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import Polygon

from aerospline.cli.route import solve_scenario
from aerospline.io.scenario import load_scenario
from aerospline.spline.fit import densify_polyline

HERE = Path(__file__).resolve().parent
DEFAULT = HERE.parent / "tests" / "data" / "scenarios" / "nfz-10km.json"

OMPL = [("RRT*", "1 s", 12393), ("Informed RRT*", "1 s", 12322), ("BIT*", "1 s", 12573),
        ("RRT*", "2 s", 12322), ("Informed RRT*", "5 s", 12220), ("BIT*", "5 s", 12324),
        ("SORRT* + simplify (best known)", "30 s", 12058), ("Dubins lower bound", "-", 11564)]


def min_turn_radius(points: np.ndarray) -> float:
    """Smallest circumradius of consecutive point triples (straight triples count as inf)."""
    a, b, c = points[:-2], points[1:-1], points[2:]
    ab, bc, ca = (np.hypot(*(b - a).T), np.hypot(*(c - b).T), np.hypot(*(a - c).T))
    cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        r = ab * bc * ca / (2.0 * cross)
    r = r[(ab > 0.2) & (bc > 0.2)]
    return float(np.nanmin(np.where(np.isfinite(r), r, np.inf)))


def check(doc: dict, points: np.ndarray) -> dict:
    """Independent validity check of a path (n, 2) against the raw scenario document."""
    zones = [Polygon(o["vertices"]).buffer(doc["buffer_m"]) for o in doc["obstacles"]]
    dense = densify_polyline(np.asarray(points, dtype=float), 1.0)[0]
    hits = {}
    for o, z in zip(doc["obstacles"], zones, strict=True):
        k = int(shapely.intersects_xy(z, dense[:, 0], dense[:, 1]).sum())
        if k:
            hits[o["name"]] = k
    ar = doc["area"]
    outside = int((~((dense[:, 0] >= ar["x_min"]) & (dense[:, 0] <= ar["x_max"])
                     & (dense[:, 1] >= ar["y_min"]) & (dense[:, 1] <= ar["y_max"]))).sum())
    union = shapely.union_all(zones)
    clearance = float(shapely.distance(union, shapely.points(dense)).min())
    s, g = doc["start"], doc["goal"]
    return {
        "samples": len(dense),
        "zone_hits": hits,
        "outside_area": outside,
        "min_clearance_m": clearance,
        "start_error_m": float(np.hypot(points[0, 0] - s["x"], points[0, 1] - s["y"])),
        "goal_error_m": float(np.hypot(points[-1, 0] - g["x"], points[-1, 1] - g["y"])),
        "max_spacing_m": float(np.hypot(*np.diff(points, axis=0).T).max()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(DEFAULT))
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args()
    doc = json.loads(Path(args.scenario).read_text())
    sc = load_scenario(args.scenario)
    t = time.perf_counter()
    solve_scenario(sc)  # warm-up: numba kernels, primitive cache
    warm = time.perf_counter() - t
    times, route = [], None
    for _ in range(args.runs):
        t = time.perf_counter()
        route = solve_scenario(sc)
        times.append(time.perf_counter() - t)
    st = route.stats
    lattice_only = solve_scenario(sc, smooth=False)
    print(f"scenario: {doc.get('name')}  ({args.runs} timed runs, first untimed run {warm:.2f} s)")
    print(f"route length:        {route.length_m:9.1f} m   (target <= 12150 m)")
    print(f"wall time (median):  {statistics.median(times):9.3f} s   (target < 0.5 s; "
          f"min {min(times):.3f}, max {max(times):.3f})")
    print(f"  search {st.search_s:.3f} s, smoothing {st.smooth_s:.3f} s, "
          f"expansions {st.expansions}, generated {st.generated}, "
          f"exact collision checks {st.collision_checks}")
    print(f"lattice path (A* only): {lattice_only.length_m:9.1f} m in "
          f"{lattice_only.stats.total_s:.3f} s")
    pieces = [p.kind.value for p in route.pieces]
    print(f"pieces: {len(pieces)} ({pieces.count('dubins')} Dubins, "
          f"{pieces.count('primitive')} primitives)")
    for label, path in (("1 m dense path", route.points_ne_m),
                        ("--json path (5 m)", route.resample(5.0))):
        c = check(doc, path)
        ok = not c["zone_hits"] and not c["outside_area"] and c["start_error_m"] < 1e-6 \
            and c["goal_error_m"] < 1e-6
        print(f"check {label}: {'PASS' if ok else 'FAIL'}  samples {c['samples']}, zone hits "
              f"{c['zone_hits'] or 0}, outside area {c['outside_area']}, min clearance "
              f"{c['min_clearance_m']:.2f} m, max spacing {c['max_spacing_m']:.2f} m")
    r_min = min_turn_radius(route.points_ne_m)
    print(f"min turn radius (3-point circles, 1 m samples): {r_min:.3f} m "
          f"(limit {doc['turning_radius_m']} m): "
          f"{'PASS' if r_min >= doc['turning_radius_m'] * (1 - 1e-6) else 'FAIL'}")
    print("\nOMPL 2.0.1 reference (README, median of 5 seeds):")
    for name, budget, length in OMPL:
        print(f"  {name:32s} {budget:>5s}  {length:6d} m")
    print(f"  {'aerospline lattice A* + smoothing':32s} {statistics.median(times):4.2f}s "
          f"{route.length_m:7.0f} m")


if __name__ == "__main__":
    main()
