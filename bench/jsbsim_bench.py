"""Benchmark of the JSBSim flight check: J3Cub, both followers, five winds.

Prints, for the embedded default mission with its two vehicles re-equipped as ``j3cub`` and
planned by ``plan_mission`` (the same plan ``aerospline plan`` writes; ``--synthetic`` flies the
older hand-made layout instead: legs joined by 250 m turns, fitted at 5 m and 30 m/s), the
cross-track RMS / max after the 20 s capture for both followers
side by side in calm air and in a 5 m/s wind from 0, 90, 180 and 270 deg, with the wall-clock and
CPU-time real-time factors. Targets: RMS <= 1 m, max <= 3 m, >= 100x real time.

Then a feasible / infeasible pair: the same layout with 250 m and with 80 m turns, checked by
``check_feasibility`` for ``j3cub`` and flown in a 5 m/s wind, showing that the infeasible one
saturates the bank and leaves the curve in its turns.

The machine is shared (2 cores, several engineers): wall-clock factors measured under load are
pessimistic; the CPU-time factor is closer to what an idle machine gives.

Usage: ``python bench/jsbsim_bench.py [--quick]`` (quick: one wind direction, one vehicle).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from aerospline.model.airframe import airframe_preset
from aerospline.sim.follower import FollowerKind
from aerospline.sim.jsbsim_backend import aircraft_config, fly_trajectory
from aerospline.spline.feasibility import check_feasibility
from aerospline.spline.fit import fit_path
from aerospline.units import wind_vector

SPEED_MPS = 30.0
#: Fit tolerance. At 2 m, fit_path put a 43.6 deg bank spike into uav2 (250 m turns need 24.5),
#: which check_feasibility rightly rejects; 5 m gives feasible fits of both vehicles.
FIT_TOL_M = 5.0


def legs_and_turns(start_ne_m, heading_deg, legs_m, turns_deg, radius_m, spacing_m=10.0):
    """Polyline (n, 2): straight legs joined by circular turns (positive: right) of radius_m."""
    pts = [np.asarray(start_ne_m, float)]
    psi = math.radians(heading_deg)
    for i, leg in enumerate(legs_m):
        for _ in range(int(leg / spacing_m)):
            pts.append(pts[-1] + spacing_m * np.array([math.cos(psi), math.sin(psi)]))
        if i < len(turns_deg):
            turn = math.radians(turns_deg[i])
            n = max(2, int(abs(turn) * radius_m / spacing_m))
            dpsi = turn / n
            step = 2 * radius_m * math.sin(abs(dpsi) / 2)
            for _ in range(n):
                psi += dpsi / 2
                pts.append(pts[-1] + step * np.array([math.cos(psi), math.sin(psi)]))
                psi += dpsi / 2
    return np.array(pts)


def mission(radius_m=250.0):
    """Two vehicles, about 4-5 km each, in the style of the default two-UAV mission."""
    a = legs_and_turns((0, 0), 0, [900, 700, 900, 600], [110, -140, 120], radius_m)
    b = legs_and_turns((-600, 1500), 90, [800, 900, 600, 700], [-100, 130, -120], radius_m)
    return {"uav1": fit_path(a, FIT_TOL_M, speed_mps=SPEED_MPS).trajectory,
            "uav2": fit_path(b, FIT_TOL_M, speed_mps=SPEED_MPS).trajectory}


def planned_mission():
    """The default mission's plan for T1 with both vehicles flown as ``j3cub``."""
    from aerospline.io.mission_file import default_mission_text, load_mission
    from aerospline.mission.planner import plan_mission

    m = load_mission(default_mission_text().replace("airframe: rascal", "airframe: j3cub"))
    plan = plan_mission(m)
    return {vp.vehicle_id: vp.trajectory for vp in plan.vehicles}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="JSBSim flight-check benchmark")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--synthetic", action="store_true",
                    help="fly the hand-made two-vehicle layout instead of the planner's output")
    args = ap.parse_args(argv)
    cfg = aircraft_config("j3cub")
    af = airframe_preset("j3cub")
    trajs = mission() if args.synthetic else planned_mission()
    if args.quick:
        trajs = {"uav1": trajs["uav1"]}
    for name, tr in trajs.items():
        rep = check_feasibility(tr, af)
        print(f"{name}: {tr.length_m:.0f} m, {len(tr.pieces)} pieces, feasible for j3cub: "
              f"{rep.feasible} (max bank {math.degrees(rep.max_bank_rad):.1f} deg)")
    winds = [("calm", None)] + [(f"5@{d}", d) for d in ((0, 90, 180, 270) if not args.quick
                                                         else (90,))]
    print(f"\n{'wind':8s} {'vehicle':8s} | {'L1 rms/max (m)':>16s} {'bank':>6s} | "
          f"{'VT rms/max (m)':>16s} {'bank':>6s} | rt wall L1/VT, rt cpu L1/VT")
    worst = {k: [0.0, 0.0] for k in FollowerKind}
    flown = wall = cpu = 0.0
    t0 = time.perf_counter()
    for label, frm in winds:
        w = (0.0, 0.0) if frm is None else tuple(wind_vector(5.0, math.radians(frm)))
        for name, tr in trajs.items():
            rec = {k: fly_trajectory(tr, config=cfg, follower=k, wind=w, name=name)
                   for k in (FollowerKind.L1, FollowerKind.VIRTUAL_TARGET)}
            for k, r in rec.items():
                worst[k][0] = max(worst[k][0], r.cross_track_rms_m)
                worst[k][1] = max(worst[k][1], r.cross_track_max_m)
                flown += r.flown_s
                wall += r.wall_s
                cpu += r.cpu_s
            a, b = rec[FollowerKind.L1], rec[FollowerKind.VIRTUAL_TARGET]
            print(f"{label:8s} {name:8s} | {a.cross_track_rms_m:7.2f} / {a.cross_track_max_m:6.2f}"
                  f" {math.degrees(a.max_bank_rad):5.1f}d | {b.cross_track_rms_m:7.2f} / "
                  f"{b.cross_track_max_m:6.2f} {math.degrees(b.max_bank_rad):5.1f}d | "
                  f"{a.realtime_factor:4.0f}x/{b.realtime_factor:4.0f}x, "
                  f"{a.flown_s / a.cpu_s:4.0f}x/{b.flown_s / b.cpu_s:4.0f}x")
    print(f"\nworst case: L1 rms {worst[FollowerKind.L1][0]:.2f} m max "
          f"{worst[FollowerKind.L1][1]:.2f} m; virtual target rms "
          f"{worst[FollowerKind.VIRTUAL_TARGET][0]:.2f} m max "
          f"{worst[FollowerKind.VIRTUAL_TARGET][1]:.2f} m (targets 1 m / 3 m)")
    print(f"real time: {flown:.0f} s flown in {wall:.1f} s wall ({flown / wall:.0f}x) and "
          f"{cpu:.1f} s CPU ({flown / cpu:.0f}x); target 100x; bench wall "
          f"{time.perf_counter() - t0:.0f} s (shared machine: wall figures are pessimistic)")

    print("\nfeasible / infeasible pair (uav1 layout, 5 m/s wind from 90 deg, L1 and VT):")
    w = tuple(wind_vector(5.0, math.radians(90.0)))
    for radius in (250.0, 80.0):
        pts = legs_and_turns((0, 0), 0, [900, 700, 900, 600], [110, -140, 120], radius)
        tr = fit_path(pts, FIT_TOL_M, speed_mps=SPEED_MPS).trajectory
        rep = check_feasibility(tr, af)
        verdict = "feasible" if rep.feasible else "INFEASIBLE"
        line = (f"  turns {radius:5.0f} m: check says {verdict}"
                f" (needs {math.degrees(rep.max_bank_rad):.1f} deg bank, limit "
                f"{math.degrees(af.max_bank_rad):.0f}; guidance may use "
                f"{math.degrees(cfg.bank_limit_rad):.0f})")
        print(line)
        for k in (FollowerKind.L1, FollowerKind.VIRTUAL_TARGET):
            r = fly_trajectory(tr, config=cfg, follower=k, wind=w)
            sat = np.mean(np.abs(r.column("bank_cmd_rad")) >= cfg.bank_limit_rad - 1e-6)
            print(f"    {k.value:15s} rms {r.cross_track_rms_m:6.2f} m, max "
                  f"{r.cross_track_max_m:6.2f} m, max bank {math.degrees(r.max_bank_rad):5.1f} "
                  f"deg, bank command saturated {100 * sat:4.1f}% of the time")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
