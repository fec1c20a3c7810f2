"""Path-following accuracy of whole missions in their wind: cross-track after capture.

Usage: python bench/track_bench.py [--seed N] [--worst K] [MISSION ...] (default: the
embedded mission and every mission under tests/data/missions/).

Each mission is flown by the mission manager (``run_mission``, fixed planner look-ahead). Per
vehicle and in total it prints the cross-track error after capture (|y_F| from the first sample
under 5 m in each phase, as the mission metrics count it): RMS and max, and where the max
happens, by phase of flight:

- ``orbit``       flying a confirmation-orbit leg (entry and circle);
- ``after-orbit`` the 90 s after an orbit leg ended;
- ``re-plan``     the 30 s after a switch to a new trajectory (other than the above);
- ``leg``         everything else.

Also the flown bank max against phi_max, the commanded airspeed in orbits, the targets
confirmed, and the K worst samples (time, phase, bank, speed). Prints figures; asserts nothing.
Wall and CPU time of each run are printed beside the figures.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from aerospline.io.mission_file import default_mission_text, load_mission
from aerospline.mission.manager import LegKind, ManagerConfig, TargetStatus, run_mission

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = sorted(str(p) for p in (ROOT / "tests" / "data" / "missions").iterdir())
AFTER_ORBIT_S = 90.0
AFTER_REPLAN_S = 30.0
CAPTURE_M = 5.0
PHASES = ("leg", "orbit", "after-orbit", "re-plan")


def classify(result, vid: str, t: np.ndarray) -> np.ndarray:
    """Phase-of-flight label index (into PHASES) of each sample time of vehicle ``vid``."""
    lab = np.zeros(t.size, dtype=int)
    legs = [lg for lg in result.legs if lg.vehicle == vid]
    for lg in legs:
        if lg.start_s > 0:
            lab[(t >= lg.start_s) & (t < lg.start_s + AFTER_REPLAN_S)] = 3
    for lg in legs:
        if lg.kind is LegKind.ORBIT:
            lab[(t >= lg.end_s) & (t < lg.end_s + AFTER_ORBIT_S) & (lab != 1)] = 2
            lab[(t >= lg.start_s) & (t < lg.end_s)] = 1
    return lab


def captured(track) -> np.ndarray:
    """Samples counted by the mission metrics: from the first |y| < 5 m in each phase."""
    keep = np.zeros(track.time_s.size, dtype=bool)
    for ph in np.unique(track.phase):
        idx = np.nonzero(track.phase == ph)[0]
        ok = idx[np.abs(track.cross_track_m[idx]) < CAPTURE_M]
        if ok.size:
            keep[ok[0]:idx[-1] + 1] = True
    return keep


def report(label: str, mission, seed: int, worst: int) -> dict:
    c0, w0 = time.process_time(), time.perf_counter()
    res = run_mission(mission, seed=seed, config=ManagerConfig(adaptive_latency=False))
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    conf = sum(t.status is TargetStatus.CONFIRMED for t in res.targets)
    present = sum(t.present for t in res.targets)
    print(f"== {label} (seed {seed}): wind {mission.wind.speed_mps:g} m/s gust "
          f"{mission.wind.gust_mps:g} m/s; targets confirmed {conf}/{present}; "
          f"metrics max {res.metrics['cross_track_max_m']:.2f} m RMS "
          f"{res.metrics['cross_track_rms_m']:.2f} m; run {wall:.1f} s wall, {cpu:.1f} s CPU")
    all_y, rows = [], []
    bank_over = 0.0
    for v in mission.vehicles:
        tr = res.tracks[v.id]
        if not tr.time_s.size:
            continue
        keep = captured(tr)
        lab = classify(res, v.id, tr.time_s)
        y = np.abs(tr.cross_track_m)
        phi_max = v.airframe.max_bank_rad
        bank = float(np.max(np.abs(tr.bank_rad)))
        bank_over = max(bank_over, bank - phi_max)
        parts = []
        for k, name in enumerate(PHASES):
            sel = keep & (lab == k)
            if sel.any():
                parts.append(f"{name} {y[sel].max():5.1f}/{math.sqrt(np.mean(y[sel] ** 2)):4.2f}")
        yk = y[keep]
        j = int(np.argmax(np.where(keep, y, -1.0)))
        orb = lab == 1
        vorb = (f"{tr.speed_command_mps[orb].min():.1f}-{tr.speed_command_mps[orb].max():.1f}"
                if orb.any() else "-")
        print(f"  {v.id}: max {yk.max():5.2f} m at {tr.time_s[j]:7.1f} s ({PHASES[lab[j]]}), "
              f"RMS {math.sqrt(np.mean(yk ** 2)):4.2f} m; bank max {math.degrees(bank):5.2f} "
              f"deg (phi_max {math.degrees(phi_max):.0f}); speed cmd in orbits {vorb} m/s")
        print("      by phase max/RMS m: " + ", ".join(parts))
        all_y.append(yk)
        for jj in np.nonzero(keep)[0]:
            rows.append((y[jj], v.id, tr.time_s[jj], PHASES[lab[jj]],
                         math.degrees(tr.bank_rad[jj]), tr.speed_mps[jj],
                         tr.speed_command_mps[jj]))
    ya = np.concatenate(all_y) if all_y else np.zeros(1)
    rows.sort(key=lambda r: -r[0])
    seen: list[tuple[str, float]] = []
    shown = 0
    for r in rows:
        if shown >= worst:
            break
        if any(r[1] == s[0] and abs(r[2] - s[1]) < 20.0 for s in seen):
            continue
        seen.append((r[1], r[2]))
        shown += 1
        print(f"    worst: {r[0]:5.1f} m {r[1]} t={r[2]:7.1f} s {r[3]:11s} bank {r[4]:6.1f} "
              f"deg speed {r[5]:4.1f} cmd {r[6]:4.1f} m/s")
    out = dict(max_m=float(ya.max()), rms_m=float(math.sqrt(np.mean(ya ** 2))),
               bank_over_deg=math.degrees(bank_over), confirmed=conf, present=present)
    print(f"  all: max {out['max_m']:.2f} m, RMS {out['rms_m']:.2f} m, bank above phi_max by "
          f"{max(out['bank_over_deg'], 0.0):.2f} deg")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("missions", nargs="*")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--worst", type=int, default=5)
    a = ap.parse_args()
    paths = a.missions or [None, *MISSIONS]
    for p in paths:
        m = load_mission(default_mission_text() if p is None else p)
        report(Path(p).name if p else "default", m, a.seed, a.worst)


if __name__ == "__main__":
    main()
