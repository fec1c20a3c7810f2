"""Benchmark of coordinated execution: default mission, wind, gusts, losses.

Two Rascal-class vehicles fly the default mission's plan for target T1 (cut into the
equal-duration segment table) in 8 m/s wind from the north-east with 1.5 m/s gusts and 30 %
packet loss, over 20 seeds. Each seed also sets an initial along-track offset of 0-3 s per
vehicle, so coordination has something to remove. Printed side by side, median and worst over
the seeds: cross-track RMS and max after capture, arrival spread at the segment ends
(sub-goals), coordination error, time at the bank / roll-rate limits and at the speed limits,
for {virtual target, L1} x {coordinated, --no-coordination}. Then the real-time factor of a
4-vehicle run on one core (wall and CPU time).

Targets: cross-track RMS <= 3 m, max <= 15 m after capture; arrival spread <= 0.5 s at every
sub-goal; the spread grows without coordination; >= 200x real time for 4 vehicles.

The plan: ``--plan DIR`` reads a plan directory (``aerospline plan -o DIR``); otherwise
``aerospline.mission.planner.plan_mission`` if it runs, else (``--fallback-planner``, or when
it is missing) a stand-in made here: lattice routes (``planning.lattice.solve_route``) from each
start through T1's locations (uav1: L1 then L3, uav2: L2) back to the goal, at the planner's
wind-aware radius, each leg fitted with ``fit_path`` (2 m), so pieces end at sub-goals.

Consensus gains default to the team gains a = 0.8 /s, b = 0.0625 /s^2 and rate damping 1.5
(``coordination.consensus.TEAM_GAINS``). The arrival spread's distribution
over the seeds of the coordinated runs is printed too (sorted, worst seed named): the bound holds
on every seed or not at all. Measured before: the library default 0.2, 0.01
left 0.53 s median / 0.78 s worst over 10 seeds; a = 0.5 reached 0.40 / 0.50 s over 20 seeds
(virtual target) and 0.40 / 0.55 s (L1).

``--wind MPS`` changes the wind speed (e.g. 6 to compare against the feasible case, see the
wind note printed at the end).

Usage: ``python bench/coordination_bench.py [--plan DIR] [--fallback-planner] [--seeds N]
[--wind MPS] [--quick] [--gains A,B]``.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from aerospline.coordination.network import LossyNetwork
from aerospline.coordination.segments import segment_table
from aerospline.io.mission_file import default_mission
from aerospline.model.airframe import airframe_preset
from aerospline.sim.follower import FollowerKind
from aerospline.sim.simulate import SimConfig, WindModel, simulate_team
from aerospline.spline import Trajectory
from aerospline.spline.fit import fit_path
from aerospline.units import G_MPS2, wind_vector

GUST_MPS = 1.5
LOSS = 0.3
FROM_DEG = 45.0


def fallback_plan(mission, wind_mps: float):
    """Lattice legs through T1's locations, fitted per leg (see module notes)."""
    from aerospline.planning.airspace import Airspace, NoFlyZone
    from aerospline.planning.lattice import solve_route

    zones = [NoFlyZone(z.name, z.polygon_ne_m, z.buffer_m) for z in mission.zones]
    air = Airspace.from_polygon(mission.area_ne_m, zones)
    locs = [loc.end_ne_m for loc in mission.targets[0].locations]
    assign = {mission.vehicles[0].id: [locs[0], locs[2]], mission.vehicles[1].id: [locs[1]]}
    names, trajs, sgps = [], [], []
    for v in mission.vehicles[:2]:
        af = v.airframe
        w = wind_mps + GUST_MPS
        radius = max(af.min_turn_radius_m / 0.7,
                     (af.speed_mps + w) ** 2 / (G_MPS2 * math.tan(af.max_bank_rad)) / 0.9)
        pts = [v.start_ne_m, *assign[v.id], v.goal_ne_m]
        poses = [(*v.start_ne_m, v.start_heading_rad)]
        for a, b in zip(pts[1:], pts[2:], strict=False):
            poses.append((*a, math.atan2(b[1] - a[1], b[0] - a[0])))
        last = pts[-1] - pts[-2]
        poses.append((*pts[-1], math.atan2(last[1], last[0])))
        pieces, ends = [], []
        for p0, p1 in zip(poses, poses[1:], strict=False):
            route = solve_route(air, p0, p1, speed_mps=af.speed_mps, turning_radius_m=radius)
            fit = fit_path(route.points_ne_m, 2.0, speed_mps=af.speed_mps)
            pieces.extend(fit.trajectory.pieces)
            ends.append(len(pieces) - 1)
        names.append(v.id)
        trajs.append(Trajectory.of(pieces, af.speed_mps))
        sgps.append(tuple(ends[:-1]))
    return names, trajs, sgps, "fallback (lattice legs + fit_path)"


def get_plan(args, mission):
    if args.plan:
        from aerospline.io.plan_dir import read_plan_dir

        p = read_plan_dir(args.plan)
        return list(p.vehicle_ids), p.trajectories(), p.sub_goal_pieces(), f"plan dir {args.plan}"
    if not args.fallback_planner:
        try:
            from aerospline.mission.planner import plan_mission
        except ImportError:
            plan_mission = None
        if plan_mission is not None:
            mp = plan_mission(mission)
            vs = list(mp.vehicles)
            return ([v.vehicle_id for v in vs], [v.trajectory for v in vs],
                    [tuple(v.sub_goal_pieces) for v in vs], "mission.planner.plan_mission")
    return fallback_plan(mission, args.wind)


GAINS = None


def fly(table, rascal, wind, seed, *, follower, coordinate, offsets_s):
    trajs = table.trajectories()
    n = len(trajs)
    net = LossyNetwork(n, drop_probability=LOSS, rng=seed + 7919)
    extra = {} if GAINS is None else {"consensus_gains": GAINS}
    cfg = SimConfig(follower=follower, coordinate=coordinate, seed=seed, **extra)
    ell0 = np.asarray(offsets_s) * table.speeds_mps
    t0 = time.process_time()
    res = simulate_team(trajs, rascal, maps=table.coordination_maps(), network=net, wind=wind,
                        config=cfg, initial_length_m=ell0)
    cpu = time.process_time() - t0
    m = res.metrics
    # Arrival spread at the table's segment ends (the sub-goal cuts), from the map intervals.
    ends = table.map_segment_ends()
    spreads = np.full(table.n_segments, np.nan)
    for k, col in enumerate(ends):
        a = res.segment_arrival_s[table.vehicle_segments > k, col]
        a = a[np.isfinite(a)]
        if a.size >= 2:
            spreads[k] = a.max() - a.min()
    act = res.active
    at_vmax = np.sum(act & (res.speed_command_mps >= rascal.max_speed_mps - 1e-6)) * cfg.dt_s
    at_vmin = np.sum(act & (res.speed_command_mps <= rascal.min_speed_mps + 1e-6)) * cfg.dt_s
    return {"rms": m.cross_track_rms_m, "max": m.cross_track_max_m,
            "spread": float(np.nanmax(spreads)) if np.any(np.isfinite(spreads)) else math.nan,
            "spread_all": m.arrival_spread_max_s, "coord": m.coordination_error_max_s,
            "sat": float(np.max(m.saturation_s)), "vmax_s": at_vmax, "vmin_s": at_vmin,
            "late": float(np.nanmax(res.finish_time_s - table.boundaries_s[
                table.vehicle_segments])),
            "rt": float(res.time_s[-1]) / cpu if cpu > 0 else math.inf,
            "spreads": spreads}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", default=None, help="plan directory to fly")
    ap.add_argument("--fallback-planner", action="store_true",
                    help="use the bench's stand-in planner even if plan_mission exists")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--wind", type=float, default=8.0, help="mean wind speed, m/s (from NE)")
    ap.add_argument("--quick", action="store_true", help="3 seeds")
    ap.add_argument("--ground-speed-plan", action="store_true",
                    help="nominal timing at constant ground speed (the plan's), not wind-aware")
    ap.add_argument("--gains", default=None, metavar="A,B[,C]",
                    help="consensus gains a (1/s), b (1/s^2) and rate damping c (default: "
                         "TEAM_GAINS, 0.8,0.0625,1.5; ConsensusGains() is 0.2,0.01,0)")
    args = ap.parse_args()
    global GAINS
    from aerospline.coordination.consensus import TEAM_GAINS, ConsensusGains

    GAINS = TEAM_GAINS
    if args.gains:
        a, b, *c = (float(x) for x in args.gains.split(","))
        GAINS = ConsensusGains(a_per_s=a, b_per_s2=b, rate_damping=c[0] if c else 0.0)
    print(f"consensus gains a = {GAINS.a_per_s:g} /s, b = {GAINS.b_per_s2:g} /s^2, rate "
          f"damping {GAINS.rate_damping:g}")
    seeds = range(3 if args.quick else args.seeds)
    mission = default_mission()
    rascal = airframe_preset("rascal")
    t0 = time.perf_counter()
    names, trajs, sgps, source = get_plan(args, mission)
    t_plan = time.perf_counter() - t0
    vec = wind_vector(args.wind, math.radians(FROM_DEG))
    wind = WindModel((float(vec[0]), float(vec[1])), GUST_MPS)
    t0 = time.perf_counter()
    table = segment_table(trajs, sgps, airframes=rascal,
                          wind_ne_mps=None if args.ground_speed_plan else wind.mean_ne_mps)
    t_table = time.perf_counter() - t0
    print(f"plan: {source}, {t_plan:.1f} s; vehicles {names}")
    for nm, tr, sg in zip(names, trajs, sgps, strict=True):
        print(f"  {nm}: {tr.length_m:.0f} m, {tr.duration_s:.1f} s at {tr.speed_mps:g} m/s, "
              f"{len(tr.pieces)} pieces, sub-goals end pieces {list(sg)}")
    print(f"segment table ({t_table:.2f} s): {table.n_segments} segments, durations "
          f"{np.round(table.durations_s, 1).tolist()} s, shortest {table.shortest_s:.1f} s, "
          f"deferred {np.round(table.deferred_s, 1).tolist()}, subdivision error "
          f"{table.subdivision_error_m * 100:.2f} cm, max deviation {table.max_deviation_m:.2f} m, "
          f"{table.n_merged} merged, pieces per segment {table.pieces_per_segment.tolist()}")
    print(f"timing: {'constant ground speed' if args.ground_speed_plan else 'wind-aware'}; "
          f"planned end times {np.round([tm[1][-1] for tm in table.timing], 1).tolist()} s")
    print(f"\nwind {args.wind:g} m/s from {FROM_DEG:g} deg, gusts {GUST_MPS} m/s, packet loss "
          f"{LOSS:.0%}, {len(seeds)} seeds, initial offsets 0-3 s per vehicle")
    rows = {}
    for follower in (FollowerKind.VIRTUAL_TARGET, FollowerKind.L1):
        for coordinate in (True, False):
            out = []
            for s in seeds:
                off = np.random.default_rng(s).uniform(0.0, 3.0, len(trajs))
                out.append(fly(table, rascal, wind, s, follower=follower, coordinate=coordinate,
                               offsets_s=off))
            rows[follower.value, coordinate] = out
    keys = [("rms", "xtrack rms m", 3.0), ("max", "xtrack max m", 15.0),
            ("spread", "arrival spread s", 0.5), ("spread_all", "spread all 5s ends", None),
            ("coord", "coord error s", None),
            ("sat", "bank/roll limit s", None), ("vmax_s", "at v_max s", None),
            ("vmin_s", "at v_min s", None), ("late", "last finish late s", None)]
    head = "".join(f"{f + ('/coord' if c else '/no-coord'):>24s}" for f, c in rows)
    print(f"{'median | worst':22s}{head}")
    for k, label, target in keys:
        cells = []
        for out in rows.values():
            v = np.array([o[k] for o in out], float)
            cells.append(f"{np.nanmedian(v):9.2f} | {np.nanmax(v):9.2f}   ")
        tgt = f"  (target <= {target:g})" if target is not None else ""
        print(f"{label:22s}" + "".join(f"{c:>24s}" for c in cells) + tgt)
    for fol in ("virtual-target", "l1"):
        sp = np.array([o["spread"] for o in rows[fol, True]])
        order = np.argsort(sp)
        print(f"{fol}/coord arrival spread over {sp.size} seeds: median {np.median(sp):.3f} s, "
              f"90th percentile {np.percentile(sp, 90):.3f} s, worst {sp.max():.3f} s (seed "
              f"{int(order[-1])}); {int(np.sum(sp > 0.5))} seeds above 0.5 s; sorted "
              f"{np.round(sp[order], 2).tolist()}")
    vt = rows["virtual-target", True]
    sp = np.array([o["spreads"] for o in vt])
    per_seg = [float(np.nanmax(c)) if np.any(np.isfinite(c)) else math.nan for c in sp.T]
    print(f"VT/coord worst arrival spread per segment end: {np.round(per_seg, 2).tolist()} s "
          "(NaN: one vehicle)")

    # Real-time factor, 4 vehicles (the two routes and offset copies), one core.
    trajs4 = table.trajectories()
    t4 = trajs4 + trajs4
    from aerospline.coordination.maps import coordination_maps

    m2 = table.coordination_maps()
    lens = [m2.segment_lengths_m[i, : m2.n_segments[i]] for i in range(m2.n_vehicles)]
    maps4 = coordination_maps(lens + lens, m2.segment_durations_s, rtol=1e-3)
    cfg = SimConfig(seed=1)
    simulate_team(t4, rascal, maps=maps4, wind=wind, config=SimConfig(max_duration_s=5.0))
    c0, w0 = time.process_time(), time.perf_counter()
    res = simulate_team(t4, rascal, maps=maps4, network=LossyNetwork(4, drop_probability=LOSS,
                                                                       rng=3),
                        wind=wind, config=cfg, initial_length_m=[0.0, 20.0, 40.0, 60.0])
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    sim_s = float(res.time_s[-1])
    print(f"\n4 vehicles, {sim_s:.0f} s simulated: x{sim_s / wall:.0f} real time wall-clock, "
          f"x{sim_s / cpu:.0f} CPU time (target >= 200; machine shared, "
          f"{os.cpu_count()} cores)")
    v_need = 22.0 + args.wind
    print(f"\nwind note: a constant ground-speed plan at 22 m/s needs up to {v_need:.1f} m/s "
          f"airspeed straight upwind and down to {22.0 - args.wind:.1f} m/s downwind; the "
          f"Rascal band is [{rascal.min_speed_mps:g}, {rascal.max_speed_mps:g}] m/s, "
          f"{rascal.max_speed_mps - rascal.min_speed_mps:g} m/s wide, narrower than the "
          f"{2 * args.wind:g} m/s a constant ground speed needs in {args.wind:g} m/s wind.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
