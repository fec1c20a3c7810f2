"""Mission planning (Sec. 2, 4, 6): route the team through a target's probable locations, fit.

Composes the planning and trajectory layers: the mission's area and zones become an
:class:`~aerospline.planning.airspace.Airspace`, its vehicles and the probable locations of one
target become the team planner's input (:func:`~aerospline.planning.team.plan_team`), and each
vehicle's dense path is fitted to 12-point quartic pieces that break at every sub-goal
(:func:`~aerospline.spline.flyable.fit_feasible`: fitted leg by leg, checked, the legs that
break a limit re-fitted; InfeasibleError names a leg no fit makes flyable).

Planning radius: the planner turns no tighter than r_plan = max(r_min / 0.7, r_wind), where
r_min / 0.7 leaves the path follower 30 % of the bank authority (the margin rule of
docs/background.md §1.4) and r_wind = (V + W)^2 / (g tan phi_max) / 0.9 is the radius the
aircraft can still hold over the ground with a tailwind W of the mission's mean wind plus gusts.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from aerospline.errors import InfeasibleError, InputError
from aerospline.mission.plan import PlanDiagnostics, SubGoalVisit, VehiclePlan
from aerospline.mission.spec import Mission, Vehicle
from aerospline.planning.airspace import Airspace
from aerospline.planning.team import SubGoal, TeamPlan, TeamVehicle, plan_team
from aerospline.spline.bounds import check_in_wind
from aerospline.spline.feasibility import check_feasibility
from aerospline.spline.flyable import FIT_TOLERANCE_M, fit_feasible
from aerospline.spline.trajectory import Mark
from aerospline.units import G_MPS2

#: Share of the bank authority the planned path may use (docs/background.md §1.4).
BANK_MARGIN = 0.7


@dataclass(frozen=True)
class MissionPlan:
    """A plan of the team for one target: a :class:`VehiclePlan` per vehicle that flies.

    ``unassigned`` holds the location indices of the target that no vehicle could reach
    within its budget; ``idle_ids`` the vehicles with nothing to fly.
    """

    mission: Mission
    target_id: str
    vehicles: tuple[VehiclePlan, ...]
    unassigned: tuple[int, ...]
    planning_seconds: float
    team: TeamPlan
    stats: dict = field(default_factory=dict)
    idle_ids: tuple[str, ...] = ()

    @property
    def unassigned_ids(self) -> tuple[str, ...]:
        """Display ids of the unassigned locations."""
        from aerospline.mission.plan import location_id

        return tuple(location_id(self.target_id, k) for k in self.unassigned)

    def vehicle_plan(self, vehicle_id: str) -> VehiclePlan | None:
        """The plan of one vehicle, or None when it has nothing to fly."""
        return next((vp for vp in self.vehicles if vp.vehicle_id == vehicle_id), None)


def mission_airspace(mission: Mission) -> Airspace:
    """The mission's area polygon and zones, each with its own buffer."""
    return Airspace.from_polygon(mission.area_ne_m, list(mission.zones))


def planning_radius_m(vehicle: Vehicle, mission: Mission) -> float:
    """r_plan = max(r_min / 0.7, (V + W)^2 / (g tan phi_max) / 0.9), m, W = wind + gust.

    The turn's worst ground speed is V + W (tailwind); the radius keeps 10 % of tan(phi_max) at
    the worst gust for path following. Measured on the test missions in docs/wind.md: the
    planned routes pass :func:`~aerospline.spline.feasibility.check_feasibility` in the
    mission's wind and gust margin wherever they keep to r_plan, at the planned speed.
    """
    af = vehicle.airframe
    w = mission.wind.speed_mps + mission.wind.gust_mps
    r_wind = (af.speed_mps + w) ** 2 / (G_MPS2 * math.tan(af.max_bank_rad)) / 0.9
    return max(af.min_turn_radius_m / BANK_MARGIN, r_wind)


def mission_start_pose(vehicle: Vehicle, mission: Mission) -> tuple[float, float, float]:
    """Where a vehicle's first route starts: (north_m, east_m, course_rad), wings level.

    The mission's start heading is the aircraft's heading psi; its route starts along the
    ground track chi it flies at its airspeed V in the mission's mean wind W (the wind
    triangle: chi = atan2(V sin psi + W_e, V cos psi + W_n)). A route started along psi
    instead begins with a course error of the crab angle (15 deg at 6 m/s across 22 m/s) and
    a cross-track error of 5.5 m in the first 2 s (geo_one_uav, docs/wind.md).
    """
    wn, we = (float(c) for c in mission.wind.vector_ne_mps)
    psi0, va = float(vehicle.start_heading_rad), vehicle.airframe.speed_mps
    course = math.atan2(va * math.sin(psi0) + we, va * math.cos(psi0) + wn)
    return float(vehicle.start_ne_m[0]), float(vehicle.start_ne_m[1]), course


def target_sub_goals(mission: Mission, target_index: int, *,
                     exclude: set[int] | None = None) -> tuple[list[SubGoal], list[int]]:
    """The probable locations of target ``target_index`` as sub-goals, and their indices."""
    if not 0 <= target_index < len(mission.targets):
        raise InputError(f"target_index: must be in [0, {len(mission.targets) - 1}], "
                         f"got {target_index!r}")
    t = mission.targets[target_index]
    exclude = exclude or set()
    keep = [k for k in range(len(t.locations)) if k not in exclude]
    return ([SubGoal(f"{t.id}.L{k + 1}", t.locations[k].path_ne_m) for k in keep], keep)


def plan_mission(mission: Mission, *, target_index: int = 0, exclude_locations=None,
                 start_poses: dict | None = None, budgets_s: dict | None = None,
                 vehicle_ids=None, time_limit_s: float | None = None, seed: int = 0,
                 fit_tolerance_m: float = FIT_TOLERANCE_M,
                 require_work: bool = True) -> MissionPlan:
    """Plan the team through the probable locations of one target and fit the trajectories.

    Parameters
    ----------
    mission : Mission
    target_index : int
        Which target (0 = highest priority).
    exclude_locations : set of int, optional
        Location indices of that target already covered.
    start_poses, budgets_s : dict, optional
        Per vehicle id: start pose (north_m, east_m, psi_rad[, kappa_per_m]) and remaining
        budget, s, for re-tasking from current positions or from the ends of unfolding plans
        (Sec. 2). kappa is the curvature flown at the start (default 0, wings level): the route
        continues it and rolls out (:func:`~aerospline.planning.team.lead_in`).
    vehicle_ids : iterable of str, optional
        Only these vehicles (default: all).
    time_limit_s, seed
        Team orienteering search limit, s (None: scaled to the problem,
        :func:`~aerospline.planning.team.search_time_limit_s`; the limit used is
        ``stats["search_limit_s"]``), and seed.
    fit_tolerance_m : float
        Position tolerance of the fitted pieces, m.
    require_work : bool
        True (default): a plan in which no vehicle covers a location is an InfeasibleError
        naming the budgets (a mission's first plan); False: such a plan is returned, its
        vehicles idle (a re-plan, where a vehicle may have nothing left to do).
    """
    t0 = time.perf_counter()
    airspace = mission_airspace(mission)
    ids = mission.vehicle_ids if vehicle_ids is None else tuple(vehicle_ids)
    team = []
    for vid in ids:
        v = mission.vehicle(vid)
        pose, kappa0 = mission_start_pose(v, mission), 0.0
        if start_poses and vid in start_poses:
            given = tuple(float(x) for x in start_poses[vid])
            pose, kappa0 = given[:3], (given[3] if len(given) > 3 else 0.0)
        budget = v.time_budget_s if not budgets_s or vid not in budgets_s else budgets_s[vid]
        team.append(TeamVehicle(vid, v.airframe, pose, float(budget), v.goal_ne_m,
                                planning_radius_m(v, mission),
                                mission.wind.speed_mps + mission.wind.gust_mps,
                                start_curvature_per_m=kappa0))
    goals, loc_index = target_sub_goals(mission, target_index, exclude=exclude_locations)
    target_id = mission.targets[target_index].id
    tp = plan_team(airspace, team, goals, time_limit_s=time_limit_s, seed=seed)
    t_plan = time.perf_counter() - t0
    plans = []
    idle = []
    widened = 0
    for tv, route in zip(team, tp.routes, strict=True):
        v = mission.vehicle(tv.id)
        if not route.sub_goals and (v.goal_ne_m is None or route.length_m < 1.0):
            idle.append(tv.id)  # nothing to fly: free for the next target (Sec. 2)
            continue
        pts, breaks = decimate(route.points_ne_m, route.sub_goal_point_index)
        names = [goals[j].id for j in route.sub_goals]
        fit, rep = _fit_in_wind(pts, v.airframe, breaks, fit_tolerance_m, mission,
                                break_names=names, name=tv.id, refits=0)
        radius_m = tv.radius_m
        if not rep.feasible and route.sub_goals:
            # the fit overshoots a turn flown downwind: fly the same sub-goals again with
            # wider turns and keep that plan if it passes in wind; else refit within derated
            # still-air limits (slower, and it cannot take back an overshoot of a nominal arc)
            wide = _widened_route(airspace, tv, route, goals, seed)
            if wide is not None:
                route2, radius2_m = wide
                pts2, breaks2 = decimate(route2.points_ne_m, route2.sub_goal_point_index)
                fit2, rep2 = _fit_in_wind(pts2, v.airframe, breaks2, fit_tolerance_m, mission,
                                          break_names=[goals[j].id for j in route2.sub_goals],
                                          name=tv.id, refits=0)
                if not rep2.feasible:  # the wider turns, refitted within derated limits
                    fit2, rep2 = _fit_in_wind(pts2, v.airframe, breaks2, fit_tolerance_m,
                                              mission, name=tv.id, break_names=[
                                                  goals[j].id for j in route2.sub_goals])
                if rep2.feasible:
                    route, pts, breaks, fit, rep, radius_m = (route2, pts2, breaks2, fit2,
                                                              rep2, radius2_m)
                    widened += 1
        if not rep.feasible:
            fit, rep = _fit_in_wind(pts, v.airframe, breaks, fit_tolerance_m, mission,
                                    break_names=names, name=tv.id)
        traj = fit.trajectory
        pieces = _pieces_ending_at(fit.break_indices, breaks)
        ends = traj.piece_start_m[1:]
        marks = [Mark(k, SubGoalVisit(target_id, loc_index[j], np.array(goals[j].exit, float),
                                      float(ends[k] / traj.speed_mps)))
                 for j, k in zip(route.sub_goals, pieces, strict=True)]
        plans.append(VehiclePlan(
            v.id, v.airframe, traj.with_marks(marks), float(tv.budget_s), v.goal_ne_m,
            route.points_ne_m, PlanDiagnostics(fit.max_deviation_m, rep, radius_m)))
    if require_work and goals and not any(r.sub_goals for r in tp.routes):
        raise InfeasibleError(_no_work_reason(mission, team, goals, target_id))
    unassigned = tuple(loc_index[j] for j in tp.unassigned)
    total = time.perf_counter() - t0
    stats = dict(tp.stats, route_s=t_plan, fit_and_check_s=total - t_plan,
                 widened_for_wind=widened)
    return MissionPlan(mission, target_id, tuple(plans), unassigned, total, tp, stats,
                       tuple(idle))


#: Planning radius factor of the fall-back that widens a vehicle's turns when its fit fails in
#: the mission's wind (the fit overshoots the curvature of a turn flown downwind).
WIDEN_FACTOR = 1.15


def _widened_route(airspace, tv: TeamVehicle, route, goals, seed: int):
    """``route``'s sub-goals flown again by ``tv`` alone at WIDEN_FACTOR x its planning radius
    (the order the team planner gives them); (route, radius_m), None when it cannot keep all
    of them within the budget or fly them at all."""
    sub = [goals[j] for j in route.sub_goals]
    wide = replace(tv, turn_radius_m=tv.radius_m * WIDEN_FACTOR)
    try:
        got = plan_team(airspace, [wide], sub, seed=seed).routes[0]
    except InfeasibleError:
        return None
    if len(got.sub_goals) != len(sub):
        return None
    return replace(got, sub_goals=tuple(route.sub_goals[k] for k in got.sub_goals)), \
        wide.radius_m


def _no_work_reason(mission: Mission, team, goals, target_id: str) -> str:
    """Why no vehicle covers a location: each budget beside a lower bound on the time to the
    nearest location of the target and on to the vehicle's goal (straight lines)."""
    parts = []
    for tv in team:
        v = mission.vehicle(tv.id)
        start = np.asarray(tv.start_pose[:2], dtype=float)
        need = math.inf
        for g in goals:
            pts = np.asarray(g.path_ne_m, dtype=float).reshape(-1, 2)
            d = float(np.min(np.hypot(*(pts - start).T)))
            back = 0.0 if v.goal_ne_m is None else float(
                np.min(np.hypot(*(pts - np.asarray(v.goal_ne_m, dtype=float)).T)))
            need = min(need, (d + back) / v.airframe.speed_mps)
        parts.append(f"{tv.id!r} has {tv.budget_s:.0f} s, needs at least {need:.0f} s")
    return (f"vehicles[*].time_budget_s: no vehicle can cover a location of target "
            f"{target_id!r} within its budget ({'; '.join(parts)})")


#: Refits tried when a fit made within the airframe's own limits fails the check in the
#: mission's wind (the wind's ground speed adds curvature demand a still-air fit does not see).
WIND_REFITS = 3


def _derated(af, tan_bank: float, factor: float):
    """``af`` with its bank limit at atan(tan_bank) and its roll-rate limit scaled by
    ``factor`` (at most its own limits); the aileron authority, -L_p p_max / L_delta_a,
    scales with the roll-rate limit."""
    return replace(af, max_bank_rad=min(af.max_bank_rad, math.atan(tan_bank)),
                   max_roll_rate_radps=min(1.0, factor) * af.max_roll_rate_radps)


def _fit_in_wind(pts, airframe, breaks, tolerance_m: float, mission, *, break_names, name,
                 refits: int = WIND_REFITS):
    """fit_feasible within the still-air limits, then checked in the mission's wind with its
    gust margin (docs/wind.md) by :func:`~aerospline.spline.bounds.check_in_wind`: the exact
    check's verdict, with the pieces the wind bounds prove certified and only the others
    sampled (docs/feasible-fit.md, "In wind"). Where that check fails, the leg is refitted (at
    most ``refits`` times, default :data:`WIND_REFITS`) within still-air limits derated by what
    the wind adds: the
    still-air bank limit becomes tan(phi_still) * tan(phi_max) / tan(phi_wind) (0.97 of it),
    phi_still and phi_wind being the fit's peaks in still air and in wind, and the roll-rate
    limit (which sets the aileron authority) is scaled by 0.97 of the smaller of limit / peak
    in wind of roll rate and aileron where a peak exceeds its limit. Returns (fit, report in
    wind); the report says infeasible when no refit passes
    (the fit with the least bank in wind is returned)."""
    def in_wind(traj):
        wind, gust = mission.wind.vector_ne_mps, mission.wind.gust_mps
        return check_in_wind(traj, airframe, wind, gust)

    fit, still = fit_feasible(pts, airframe, breaks, tolerance_m, require=True,
                              break_names=break_names, name=name)
    rep = in_wind(fit.trajectory)
    limit = airframe
    for _ in range(refits):
        if rep.feasible:
            break
        still = check_feasibility(fit.trajectory, airframe)
        tan_ratio = math.tan(airframe.max_bank_rad) / math.tan(max(rep.max_bank_rad, 1e-6))
        rate_ratio = airframe.max_roll_rate_radps / max(rep.max_roll_rate_radps, 1e-9)
        ail_ratio = airframe.max_aileron_radps / max(rep.max_aileron_radps, 1e-9)
        rate_ratio = min(rate_ratio, ail_ratio)  # p_max scales the aileron authority too
        limit = _derated(limit, 0.97 * math.tan(still.max_bank_rad) * min(1.0, tan_ratio),
                         0.97 * min(1.0, rate_ratio) if rate_ratio < 1.0 else 1.0)
        cand, cand_still = fit_feasible(pts, limit, breaks, tolerance_m,
                                        break_names=break_names, name=name)
        if not cand_still.feasible:
            break
        cand_wind = in_wind(cand.trajectory)
        if cand_wind.max_bank_rad > rep.max_bank_rad and not cand_wind.feasible:
            break
        fit, rep = cand, cand_wind
    return fit, rep


#: Spacing of the points handed to the fit, m. A 12-point piece between two sub-goals 200 m
#: apart has 25 m knot spans; at 10 m (2.5 points per span) the least squares nearly
#: interpolates and its curvature waves (aileron up to 1.3x the limit at every tolerance of
#: fit_feasible, measured on bench/plan_bench.py seeds 1-2 and the 4-vehicle re-plan of
#: bench/mission_bench.py); at 4 m all of them are feasible at the first fit. 3 m and 2 m cost
#: 10 % and 40 % more and gained nothing there.
FIT_SPACING_M = 4.0


def decimate(points_ne_m: np.ndarray, keep, spacing_m: float = FIT_SPACING_M):
    """Points about ``spacing_m`` apart, evenly spread between the ``keep`` indices and the ends.

    Between two kept points the rows are equally spaced in index, so the spacing never drops to
    a short remainder next to a sub-goal (an uneven triple there skews the path's curvature
    that the fit pins at the piece end). Returns the points and the rows of ``keep`` in them.
    """
    n = points_ne_m.shape[0]
    seg = np.hypot(*np.diff(points_ne_m, axis=0).T)
    step = max(1, int(round(spacing_m / max(float(np.median(seg)), 1e-9))))
    anchors = sorted({0, n - 1} | {int(k) for k in keep})
    rows = [0]
    for a, b in zip(anchors[:-1], anchors[1:], strict=True):
        m = max(1, int(round((b - a) / step)))
        rows.extend(int(r) for r in np.rint(a + (b - a) * np.arange(1, m + 1) / m))
    order = np.array(rows)
    where = {int(r): i for i, r in enumerate(order)}
    return points_ne_m[order], tuple(where[int(k)] for k in keep)


def _pieces_ending_at(break_indices, point_indices) -> tuple[int, ...]:
    """Index of the piece ending at each point index (the fit breaks at every one)."""
    ends = list(break_indices[1:])
    out = []
    for p in point_indices:
        if p not in ends:
            raise AssertionError(f"fit did not break at sub-goal point {p}")  # a bug if fired
        out.append(ends.index(p))
    return tuple(out)
