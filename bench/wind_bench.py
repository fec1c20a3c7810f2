"""Plans checked in the mission's wind: bank of every planned trajectory and of the orbits.

Usage: python bench/wind_bench.py [MISSION ...] (default: the embedded mission and the test
missions). For each mission: plan the first target, check each vehicle's trajectory in still
air, in the mean wind and with the gust margin (the worst case of check_feasibility), and plan a
confirmation orbit for each vehicle at its first sub-goal as the manager would (circle and, in
wind, the ellipse). Prints figures; asserts nothing.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from aerospline.io.mission_file import default_mission_text, load_mission
from aerospline.mission.orbit import OrbitShape, orbit_radius_m, plan_orbit
from aerospline.mission.planner import plan_mission, planning_radius_m
from aerospline.spline.feasibility import check_feasibility

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = [None, *sorted(str(p) for p in (ROOT / "tests" / "data" / "missions").iterdir())]


def deg(x: float) -> float:
    return math.degrees(x)


def main(paths) -> None:
    for path in paths:
        m = load_mission(default_mission_text() if path is None else path)
        w, g = m.wind.vector_ne_mps, m.wind.gust_mps
        print(f"== {path or 'default'}: wind {m.wind.speed_mps:g} m/s gust {g:g} m/s")
        plan = plan_mission(m, seed=0)
        for vp in plan.vehicles:
            af = vp.airframe
            veh = m.vehicle(vp.vehicle_id)
            calm = check_feasibility(vp.trajectory, af)
            steady = check_feasibility(vp.trajectory, af, wind_ne_mps=w)
            gusty = check_feasibility(vp.trajectory, af, wind_ne_mps=w, gust_mps=g)
            print(f"  {vp.vehicle_id}: r_plan {planning_radius_m(veh, m):6.1f} m  bank "
                  f"calm {deg(calm.max_bank_rad):5.1f}  wind {deg(steady.max_bank_rad):5.1f}  "
                  f"wind+gust {deg(gusty.max_bank_rad):5.1f} deg  (limit "
                  f"{deg(af.max_bank_rad):.0f})  feasible {steady.feasible}/{gusty.feasible}")
            if not vp.visit_marks:
                continue
            r_plan = planning_radius_m(veh, m)
            r = orbit_radius_m(af, planning_radius_m=r_plan,
                               footprint_radius_m=veh.sensor.footprint_radius_m)
            p0 = vp.trajectory.position_at_length([0.0])[0]
            psi = float(np.arctan2(*(vp.trajectory.position_at_length([5.0])[0] - p0)[::-1]))
            tr = vp.trajectory
            first = tr.position_at_length([tr.mark_length_m(vp.visit_marks[0])])[0]
            tgt = first + np.array([40.0, 40.0])
            for label, kw in (("circle", dict(wind_ne_mps=w, gust_mps=g)),
                              ("ellipse", dict(wind_ne_mps=w, gust_mps=g,
                                               shape=OrbitShape.ELLIPSE))):
                op = plan_orbit((p0[0], p0[1], psi), tgt, airframe=af, radius_m=r, orbit_s=60.0,
                                entry_radius_m=max(r, r_plan), **kw)
                st = check_feasibility(op.trajectory, af, wind_ne_mps=w)
                gu = check_feasibility(op.trajectory, af, wind_ne_mps=w, gust_mps=g)
                print(f"    orbit R {r:5.1f} m {label:7s}: bank wind {deg(st.max_bank_rad):5.1f} "
                      f"wind+gust {deg(gu.max_bank_rad):5.1f} deg")


if __name__ == "__main__":
    main(sys.argv[1:] or DEFAULT)
