"""Benchmark of the mission manager: default run wall time, re-planning latency.

1. The default mission end to end (``run_mission``, no figures): wall time (target <= 60 s for
   ``aerospline run``, which adds figures and files), targets found, link bytes against dense.
2. Re-planning latency per event of that run (``MissionResult.replans``: planner + fit + check,
   measured wall time).
3. Four Rascal-class vehicles and 20 probable locations over the default range: latency of
   ``plan_mission`` from mid-mission poses with the remaining budgets (as the manager calls it),
   with none and half of the locations already covered, then a full manager run of that mission
   with every re-plan's latency (target <= 1 s per event).

Usage: ``python bench/mission_bench.py [--seed N] [--skip-four]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time

import numpy as np

from aerospline.io.messages import encode_piece
from aerospline.io.mission_file import default_mission
from aerospline.mission.manager import ManagerConfig, run_mission
from aerospline.mission.planner import mission_airspace, plan_mission
from aerospline.mission.spec import Location, Target, Vehicle


def report(res, label: str, cpu_s: float) -> None:
    row = res.row()
    print(f"\n{label}: wall {res.wall_time_s:.1f} s (CPU {cpu_s:.1f} s of this process) for "
          f"{row['mission_time_s']:.0f} s of mission, "
          f"{row['targets_confirmed']}/{row['targets_present']} present targets confirmed, "
          f"{row['targets_abandoned']} abandoned, {res.metrics['phases']} phases")
    for t in res.targets:
        print(f"  {t.target}: {t.status.value:10s} detected {t.detected_s:7.1f} s  confirmed "
              f"{t.confirmed_s:7.1f} s  by {t.vehicle}")
    print(f"  link: {row['link_messages']} messages, {row['link_bytes']} B vs dense "
          f"{row['dense_bytes']} B ({100 * (row['link_ratio'] or 0):.2f} %)")
    print(f"  cross-track rms {row['cross_track_rms_m']:.2f} m, max {row['cross_track_max_m']:.1f}"
          f" m; coordination error max {row['coordination_error_max_s']:.2f} s; arrival spread "
          f"max {row['arrival_spread_max_s']:.2f} s")
    print(f"  re-plans ({len(res.replans)}), latency per event:")
    for r in res.replans:
        print(f"    t={r.time_s:7.1f} s  {r.trigger.value:15s} -> {str(r.target):5s} "
              f"{len(r.vehicles)} vehicles  {r.planning_s:6.3f} s  (look-ahead "
              f"{r.latency_budget_s:.2f} s)"
              f"{'  LATE' if 0 < r.latency_budget_s < r.planning_s else ''}")
    lat = [r.planning_s for r in res.replans[1:]]  # the first is the initial plan (compiles)
    if lat:
        print(f"  in-flight re-plans: max {max(lat):.3f} s, median {np.median(lat):.3f} s, "
              f"{sum(x > 1.0 for x in lat)} over 1 s")


def four_vehicle_mission(seed: int):
    """The default range with 4 Rascals and one target with 20 probable locations."""
    base = default_mission()
    air = mission_airspace(base)
    rng = np.random.default_rng(seed)
    lo, hi = base.area_ne_m.min(axis=0), base.area_ne_m.max(axis=0)
    locs = []
    while len(locs) < 20:
        p = rng.uniform(lo, hi)
        if air.is_free(p[None, :], margin_m=200.0)[0]:
            locs.append(Location.point(p))
    v0 = base.vehicles[0]
    vehicles = []
    for k in range(4):
        start = v0.start_ne_m + np.array([0.0, 250.0 * k])
        vehicles.append(Vehicle(f"uav{k + 1}", v0.airframe, start, v0.start_heading_rad,
                                2400.0, start, v0.sensor))
    truth = locs[13].start_ne_m + np.array([40.0, -30.0])
    tgt = Target("T1", tuple(locs), truth, 60.0)
    return dataclasses.replace(base, name="four-uav-twenty-locations", vehicles=tuple(vehicles),
                               targets=(tgt,))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-four", action="store_true")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores (shared with other jobs; wall times vary)")
    m = default_mission()
    t0 = time.perf_counter()
    plan_mission(m)  # compile and load the kernels once, as a long-running process would
    print(f"warm-up plan (kernel compile/load): {time.perf_counter() - t0:.1f} s")
    c0 = time.process_time()
    res = run_mission(m, seed=args.seed, encoder=encode_piece)
    report(res, "default mission", time.process_time() - c0)
    if args.skip_four:
        return 0
    m4 = four_vehicle_mission(args.seed)
    # latency from mid-mission poses: each vehicle 600 s into a straight line north-east
    poses, budgets = {}, {}
    for k, v in enumerate(m4.vehicles):
        p = v.start_ne_m + 600.0 * 22.0 * 0.5 * np.array([math.cos(0.6 + 0.2 * k),
                                                         math.sin(0.6 + 0.2 * k)])
        p = np.clip(p, m4.area_ne_m.min(axis=0) + 500, m4.area_ne_m.max(axis=0) - 500)
        poses[v.id] = (float(p[0]), float(p[1]), 0.6 + 0.2 * k)
        budgets[v.id] = 1800.0
    print("\n4 vehicles, 20 locations: plan_mission from mid-mission poses")
    for excl in (set(), set(range(0, 20, 2))):
        times, cpus = [], []
        for rep in range(3):
            t0, c0 = time.perf_counter(), time.process_time()
            mp = plan_mission(m4, start_poses=poses, budgets_s=budgets, seed=rep,
                              exclude_locations=excl)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        st = mp.stats
        print(f"  {20 - len(excl):2d} locations open: {min(times):.3f} / {np.median(times):.3f} / "
              f"{max(times):.3f} s wall (min/median/max of 3), CPU median "
              f"{np.median(cpus):.3f} s; route {st.get('route_s', 0):.3f} s, "
              f"fit+check {st.get('fit_and_check_s', 0):.3f} s; unassigned "
              f"{len(mp.unassigned_ids)}")
    c0 = time.process_time()
    res4 = run_mission(m4, seed=args.seed, config=ManagerConfig(), encoder=encode_piece)
    report(res4, "4 vehicles, 20 locations, manager run", time.process_time() - c0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
