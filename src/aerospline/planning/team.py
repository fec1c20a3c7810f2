"""The team planner (Sec. 4): which sub-goals each aircraft covers, and the dense paths flying them.

Two graph levels, as in the paper:

* G_H — transition costs between all starts, goals and sub-goals. Lengths come from a
  visibility graph around the buffered zones (:mod:`aerospline.planning.visibility`), plus a
  turn allowance of one planning turn radius per leg; a traverse adds its own length. The
  allocation is a team orienteering problem (:mod:`aerospline.planning.orienteering`, ILS)
  with each vehicle's budget T_MAX_i turned into metres at its speed, less a reserve.
* G_L — each chosen leg is flown between poses: a Dubins path at the planning radius when it is
  free, otherwise lattice A* with the airframe's motion primitives
  (:mod:`aerospline.planning.lattice`).

Headings at sub-goals: a point sub-goal is crossed on the bisector of the arrival bearing (the
last edge of the obstacle-aware shortest path from the previous sub-goal) and the departure
bearing (the first edge of the path to the next one), so the aircraft flies through it without
a loop; a traverse is entered and left along the road; a goal is reached on the arrival
bearing. If a flown route exceeds its budget (the G_H costs are estimates), the sub-goal whose
removal saves the most time is dropped and the route flown again. If no method flies a leg
(its start at a sub-goal next to a zone, heading at it, leaves no free Dubins path or lattice
seed), the sub-goal that leg leaves is dropped (the first leg: the one it reaches) and the route
flown again; ``stats["dropped_unflyable_leg"]`` counts these.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from aerospline.errors import InfeasibleError, InputError
from aerospline.model import Airframe
from aerospline.planning.airspace import Airspace
from aerospline.planning.dubins import dubins_path
from aerospline.planning.lattice import airframe_for_radius, plan_route
from aerospline.planning.orienteering import StopReason, solve_team_orienteering
from aerospline.planning.primitives import primitive_set
from aerospline.planning.smoothing import max_curvature_rate, smooth_curvature
from aerospline.planning.visibility import VisibilityGraph
from aerospline.spline.fit import densify_polyline
from aerospline.units import G_MPS2, wrap_pi

#: Fraction of each budget the allocation may use; the rest absorbs the estimate's error.
BUDGET_RESERVE = 0.03
#: Spacing of the dense paths, m.
PATH_STEP_M = 2.0
#: Clearance kept by Dubins legs from the buffered zones, m.
LEG_CLEARANCE_M = 1.0
_BIG = 1e9
#: Share of the roll-rate limit the smoothed path's turn entries may use (the rest is left to
#: the path follower and the fit).
ROLL_RATE_SHARE = 0.5


@dataclass(frozen=True)
class TeamVehicle:
    """One aircraft as the team planner sees it.

    ``start_pose`` is (north_m, east_m, psi_rad); ``goal_ne_m`` None lets the route end at its
    last sub-goal; ``turn_radius_m`` is the planning radius (>= the airframe's r_min);
    ``start_curvature_per_m`` the curvature the aircraft flies at the start (> 0 turning
    right; 0 wings level), which the route's lead-in continues and rolls out of
    (:func:`lead_in`).
    """

    id: str
    airframe: Airframe
    start_pose: tuple[float, float, float]
    budget_s: float
    goal_ne_m: np.ndarray | None = None
    turn_radius_m: float | None = None
    wind_mps: float = 0.0
    start_curvature_per_m: float = 0.0

    @property
    def max_curvature_rate_per_m2(self) -> float:
        """Curvature-rate budget of the smoothed path: half of p_max at the tailwind speed."""
        v = self.airframe.speed_mps + self.wind_mps
        bank = math.atan(v**2 / (G_MPS2 * self.radius_m))
        return max_curvature_rate(v, ROLL_RATE_SHARE * self.airframe.max_roll_rate_radps, bank)

    @property
    def radius_m(self) -> float:
        r = self.airframe.min_turn_radius_m
        return r if self.turn_radius_m is None else max(r, float(self.turn_radius_m))


@dataclass(frozen=True)
class SubGoal:
    """A probable location: a point (path of one row) or a traverse flown in order."""

    id: str
    path_ne_m: np.ndarray

    @property
    def entry(self) -> np.ndarray:
        return self.path_ne_m[0]

    @property
    def exit(self) -> np.ndarray:
        return self.path_ne_m[-1]

    @property
    def inner_length_m(self) -> float:
        return float(np.hypot(*np.diff(self.path_ne_m, axis=0).T).sum())


@dataclass(frozen=True)
class VehicleRoute:
    """The flown route of one vehicle.

    ``points_ne_m`` (n, 2) dense path; ``sub_goal_point_index`` the index in it where each
    visited sub-goal (in ``sub_goals`` order) is reached (a traverse: its exit);
    ``arrival_s`` the planned times of those arrivals; ``leg_kinds`` how each leg was flown.
    """

    vehicle_id: str
    sub_goals: tuple[int, ...]
    points_ne_m: np.ndarray
    sub_goal_point_index: tuple[int, ...]
    arrival_s: tuple[float, ...]
    length_m: float
    duration_s: float
    leg_kinds: tuple[str, ...]


@dataclass(frozen=True)
class TeamPlan:
    """Routes of the team, the sub-goals nobody covers, and timing."""

    routes: tuple[VehicleRoute, ...]
    unassigned: tuple[int, ...]
    seconds: float
    stats: dict = field(default_factory=dict)


def _bearing(a, b) -> float:
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    return math.atan2(d[1], d[0])


def _check(vehicles, sub_goals, airspace):
    if not vehicles:
        raise InputError("vehicles: must hold at least one vehicle, got none")
    for i, v in enumerate(vehicles):
        if not (math.isfinite(v.budget_s) and v.budget_s > 0):
            raise InputError(f"vehicles[{i}].budget_s: must be a finite number > 0, "
                             f"got {v.budget_s!r}")
        pts = [np.asarray(v.start_pose[:2], dtype=float)]
        if v.goal_ne_m is not None:
            pts.append(np.asarray(v.goal_ne_m, dtype=float))
        for name, p in zip(("start", "goal"), pts, strict=False):
            zone = airspace.zone_containing(p)
            if zone is not None:
                raise InputError(f"vehicles[{i}].{name}: must be in free airspace, got a point "
                                 f"in {zone}")
    for j, g in enumerate(sub_goals):
        p = np.asarray(g.path_ne_m, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 1 or not np.all(np.isfinite(p)):
            raise InputError(f"sub_goals[{j}].path_ne_m: must be (n >= 1, 2) finite, got shape "
                             f"{p.shape}")
        bad = ~airspace.is_free(p)
        if bad.any():
            zone = airspace.zone_containing(p[np.argmax(bad)])
            raise InputError(f"sub_goals[{j}] ({g.id}): must be in free airspace, got a point "
                             f"in {zone}")


class LegCache:
    """A bounded, thread-safe, least-recently-used map of flown legs (G_L) in this process.

    Re-plans of one mission (the manager re-tasks the team from where it is) fly many legs
    between the same sub-goals again; the key holds everything a leg depends on, so a hit
    returns what flying it again would. Values are read-only arrays.
    """

    def __init__(self, size: int = 4096):
        self.size = int(size)
        self._d: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key):
        with self._lock:
            got = self._d.get(key)
            if got is not None:
                self._d.move_to_end(key)
            return got

    def put(self, key, value) -> None:
        value[0].setflags(write=False)
        with self._lock:
            self._d[key] = value
            self._d.move_to_end(key)
            while len(self._d) > self.size:
                self._d.popitem(last=False)

    def clear(self) -> None:
        with self._lock:
            self._d.clear()


#: The process's cache of flown legs.
LEG_CACHE = LegCache()


def airspace_signature(airspace: Airspace) -> tuple:
    """Everything the flown legs depend on in an airspace, hashable (bounds, buffers, zones)."""
    area = None if airspace.area_ne_m is None else np.asarray(airspace.area_ne_m).tobytes()
    zones = tuple((z.name, np.asarray(z.vertices_ne_m, dtype=float).tobytes(),
                   airspace.buffer_m if z.buffer_m is None else float(z.buffer_m))
                  for z in airspace.zones)
    return (tuple(airspace.bounds_m), float(airspace.buffer_m), area, zones)


#: Team search time limit of a 4-vehicle, 20-sub-goal problem, s; larger problems scale it
#: by sqrt(vehicles x sub-goals / 80) (see :func:`search_time_limit_s`).
SEARCH_LIMIT_BASE_S = 0.3
#: Largest scaled team search time limit, s.
SEARCH_LIMIT_MAX_S = 1.5


def search_time_limit_s(n_vehicles: int, n_sub_goals: int) -> float:
    """The team search's time limit for a problem size, s.

    0.3 s for 4 vehicles and 20 sub-goals (the ILS converges there well within it), scaled by
    sqrt(vehicles x sub-goals / 80) and capped at 1.5 s: 0.95 s for 8 x 100, 1.5 s for
    16 x 200. ``bench/plan_bench.py`` prints the score a ten times longer search reaches.
    """
    scale = math.sqrt(max(1.0, n_vehicles * n_sub_goals / 80.0))
    return float(min(SEARCH_LIMIT_MAX_S, SEARCH_LIMIT_BASE_S * scale))


class _LegFlyer:
    """Flies legs between poses (G_L), cheapest first.

    1. one Dubins path, if it is free;
    2. a chain of Dubins paths through the corners of the leg's visibility-graph path, each
       corner crossed on the bisector of its two edges, if free;
    3. lattice A* with the airframe's motion primitives.
    """

    def __init__(self, airspace: Airspace):
        self.airspace = airspace
        self.calls = {"dubins": 0, "corners": 0, "lattice": 0, "cached": 0}
        self._signature = airspace_signature(airspace)

    def fly(self, a, b, vehicle: TeamVehicle, corners=None, *, free_heading: bool = False
            ) -> tuple[np.ndarray, str, float]:
        """:meth:`_fly`, once per distinct leg: a leg flown before (same airspace, poses,
        planning radius, airframe, corners) comes from :data:`LEG_CACHE`."""
        key = (self._signature, tuple(float(x) for x in a), tuple(float(x) for x in b),
               vehicle.radius_m, vehicle.airframe, None if corners is None
               else np.asarray(corners, dtype=float).tobytes(), bool(free_heading))
        got = LEG_CACHE.get(key)
        if got is not None:
            self.calls["cached"] += 1
            return got
        got = self._fly(a, b, vehicle, corners, free_heading=free_heading)
        LEG_CACHE.put(key, got)
        return got

    def _free(self, pts) -> bool:
        # samples PATH_STEP_M apart with a margin of half a step: the whole path is free
        return bool(self.airspace.is_free(pts, margin_m=LEG_CLEARANCE_M + PATH_STEP_M / 2).all())

    def _fly(self, a, b, vehicle: TeamVehicle, corners=None, *, free_heading: bool = False
             ) -> tuple[np.ndarray, str, float]:
        """Dense points (n, 2) from pose a to pose b, how they were found, the final heading.

        With ``free_heading`` (a point sub-goal) other arrival headings are tried, 45 degrees
        apart, when none of the three methods reaches b's own.
        """
        headings = [b[2]]
        if free_heading:
            headings += [b[2] + k * math.pi / 4 for k in (1, -1, 2, -2, 3, -3, 4)]
        targets = [(b[0], b[1], float(wrap_pi(h))) for h in headings]
        for target in targets:  # the cheap methods at every heading first
            got = self._cheap(a, target, vehicle, corners)
            if got is not None:
                return got[0], got[1], target[2]
        last_error = None
        for target in targets:  # then the lattice search
            try:
                return self._lattice(a, target, vehicle), "lattice", target[2]
            except InfeasibleError as exc:
                last_error = exc
        raise InfeasibleError(f"no flyable leg from ({a[0]:.0f}, {a[1]:.0f}) to "
                              f"({b[0]:.0f}, {b[1]:.0f}) m around the zones: {last_error}")

    def _cheap(self, a, b, vehicle: TeamVehicle, corners=None):
        """(points, kind) by one Dubins path or a Dubins chain through corners, else None."""
        rho = vehicle.radius_m
        pts = dubins_path(a, b, rho).sample(PATH_STEP_M)[:, :2]
        if self._free(pts):
            self.calls["dubins"] += 1
            return pts, "dubins"
        if corners is not None and len(corners) >= 3:
            poses = [a]
            for k in range(1, len(corners) - 1):
                h_in = _bearing(corners[k - 1], corners[k])
                h_out = _bearing(corners[k], corners[k + 1])
                h = h_in + 0.5 * float(wrap_pi(h_out - h_in))
                poses.append((float(corners[k][0]), float(corners[k][1]), h))
            poses.append(b)
            parts = [dubins_path(p, q, rho).sample(PATH_STEP_M)[:, :2]
                     for p, q in zip(poses[:-1], poses[1:], strict=True)]
            chain = np.vstack([parts[0]] + [p[1:] for p in parts[1:]])
            if self._free(chain):
                self.calls["corners"] += 1
                return chain, "corners"
        return None

    def _lattice(self, a, b, vehicle: TeamVehicle) -> np.ndarray:
        """Lattice A* with the airframe's motion primitives at the planning radius."""
        rho = vehicle.radius_m
        self.calls["lattice"] += 1
        prims = primitive_set(airframe_for_radius(vehicle.airframe.speed_mps, rho * (1 + 1e-6),
                                                  max_roll_rate_radps=vehicle.airframe
                                                  .max_roll_rate_radps,
                                                  roll_time_constant_s=vehicle.airframe
                                                  .roll_time_constant_s))
        route = plan_route(self.airspace, a, b, prims, turning_radius_m=rho * (1 + 1e-6),
                           step_m=PATH_STEP_M)
        return route.points_ne_m


class _UnflyableLeg(InfeasibleError):
    """No method flies leg ``position`` of a route (0: start -> order[0]; len(order): the
    last sub-goal -> the goal)."""

    def __init__(self, position: int, cause: InfeasibleError):
        super().__init__(str(cause))
        self.position = position


def lead_in(vehicle: TeamVehicle) -> tuple[np.ndarray, float]:
    """The lead-in of ``vehicle``'s route (:func:`lead_in_path` at its planning radius, from
    its start pose and curvature, at its curvature-rate budget)."""
    return lead_in_path(vehicle.start_pose, vehicle.start_curvature_per_m, vehicle.radius_m,
                        vehicle.max_curvature_rate_per_m2)


def lead_in_path(pose, start_curvature_per_m: float, radius_m: float,
                 max_curvature_rate_per_m2: float, *, step_m: float = PATH_STEP_M
                 ) -> tuple[np.ndarray, float]:
    """Dense points (``step_m`` apart, the start first) that begin a planned path, and the
    heading at their end, rad.

    A path starts where the aircraft is, with the curvature it flies there (kappa_0 > 0
    turning right; 0 wings level): a hold of kappa_0, a roll-out with the curvature falling
    linearly to zero at ``max_curvature_rate_per_m2`` (a clothoid), then a straight. Hold and
    straight are each as long as the ramp :func:`~aerospline.planning.smoothing.
    smooth_curvature` lays over a full reversal of the curvature 1 / ``radius_m``, so that the
    ramp into the first planned turn lies wholly after the start and the smoothed path starts at
    exactly kappa_0. A path that started in a turn the aircraft was not flying (a Dubins arc
    from a wings-level start, or a pose taken mid-orbit in the opposite bank) made the bank
    reverse at once: cross-track errors of up to 35 m (docs/wind.md).
    """
    x, y, psi = (float(c) for c in tuple(pose)[:3])
    k0 = float(start_curvature_per_m)
    rate = float(max_curvature_rate_per_m2)
    ramp_m = 2.0 / float(radius_m) / rate
    hold = ramp_m if abs(k0) > 1e-6 else 0.0
    roll = abs(k0) / rate
    total = hold + roll + ramp_m
    n = max(1, int(math.ceil(total / step_m)))
    s = np.linspace(0.0, total, n + 1)
    # curvature profile, its exact integral (heading), positions by the midpoint rule
    kap = np.where(s <= hold, k0, np.where(s <= hold + roll,
                                           k0 * (1.0 - (s - hold) / max(roll, 1e-12)), 0.0))
    h = np.diff(s)
    head = psi + np.concatenate([[0.0], np.cumsum(0.5 * (kap[1:] + kap[:-1]) * h)])
    mid = 0.5 * (head[1:] + head[:-1])
    pts = np.column_stack([x + np.concatenate([[0.0], np.cumsum(np.cos(mid) * h)]),
                           y + np.concatenate([[0.0], np.cumsum(np.sin(mid) * h)])])
    return pts, float(head[-1])


def _fly_route(order, vehicle, sub_goals, vis, qidx, flyer):
    """Poses through the sub-goals in ``order`` and the dense path flying them.

    Raises :class:`_UnflyableLeg` naming the leg no method flies."""
    start = np.asarray(vehicle.start_pose, dtype=float)
    stops = [qidx[("start", vehicle.id)]]
    for j in order:
        stops.append(qidx[("entry", j)])
    end_idx = qidx.get(("goal", vehicle.id))
    poses = []
    # headings at point sub-goals: bisector of arrival and departure bearings
    for n, j in enumerate(order):
        g = sub_goals[j]
        if g.path_ne_m.shape[0] >= 2:
            poses.append((g.entry, _bearing(g.path_ne_m[0], g.path_ne_m[1]),
                          g.exit, _bearing(g.path_ne_m[-2], g.path_ne_m[-1])))
            continue
        prev = qidx[("start", vehicle.id)] if n == 0 else qidx[("exit", order[n - 1])]
        arr_path = vis.path(prev, qidx[("entry", j)])
        arr = _bearing(arr_path[-2], arr_path[-1]) if len(arr_path) >= 2 else start[2]
        if n + 1 < len(order):
            nxt = qidx[("entry", order[n + 1])]
        else:
            nxt = end_idx
        if nxt is not None:
            dep_path = vis.path(qidx[("exit", j)], nxt)
            dep = _bearing(dep_path[0], dep_path[1]) if len(dep_path) >= 2 else arr
            if abs(wrap_pi(dep - arr)) < 0.9 * math.pi:
                arr = arr + 0.5 * float(wrap_pi(dep - arr))
        poses.append((g.entry, arr, g.exit, arr))
    pts = [start[None, :2]]
    kinds = []
    last_j = None
    sub_idx = []
    cur = (float(start[0]), float(start[1]), float(start[2]))
    goes = bool(order) or (vehicle.goal_ne_m is not None and float(
        np.hypot(*(np.asarray(vehicle.goal_ne_m, dtype=float) - start[:2]))) > 1e-6)
    lead, h_lead = lead_in(vehicle)
    if goes and flyer._free(lead[1:]):
        pts.append(lead[1:])
        cur = (float(lead[-1, 0]), float(lead[-1, 1]), h_lead)
    for n, ((entry, h_in, exit_, h_out), j) in enumerate(zip(poses, order, strict=True)):
        target = (float(entry[0]), float(entry[1]), float(h_in))
        prev_q = qidx[("start", vehicle.id)] if last_j is None else qidx[("exit", last_j)]
        is_point = sub_goals[j].path_ne_m.shape[0] == 1
        try:
            leg, kind, h_arr = flyer.fly(cur, target, vehicle,
                                         vis.path(prev_q, qidx[("entry", j)]),
                                         free_heading=is_point)
        except InfeasibleError as exc:
            raise _UnflyableLeg(n, exc) from exc
        if is_point:
            h_out = h_arr
        last_j = j
        pts.append(leg[1:])
        kinds.append(kind)
        g = sub_goals[j]
        if g.path_ne_m.shape[0] >= 2:
            inner = densify_polyline(np.asarray(g.path_ne_m, dtype=float), PATH_STEP_M)[0]
            pts.append(inner[1:])
            kinds.append("traverse")
        sub_idx.append(sum(p.shape[0] for p in pts) - 1)
        cur = (float(exit_[0]), float(exit_[1]), float(h_out))
    if vehicle.goal_ne_m is not None:
        g = np.asarray(vehicle.goal_ne_m, dtype=float)
        if np.hypot(*(g - np.array(cur[:2]))) > 1e-6:
            last = vis.path(stops[-1] if not order else qidx[("exit", order[-1])], end_idx)
            h = _bearing(last[-2], last[-1]) if len(last) >= 2 else cur[2]
            try:
                leg, kind, _ = flyer.fly(cur, (float(g[0]), float(g[1]), h), vehicle, last,
                                         free_heading=True)
            except InfeasibleError as exc:
                raise _UnflyableLeg(len(order), exc) from exc
            pts.append(leg[1:])
            kinds.append(kind)
    raw = np.vstack(pts)
    if raw.shape[0] < 2:  # nothing to fly (no sub-goal, no goal)
        return raw, (), (), 0.0, tuple(kinds)
    # turn the curvature steps of Dubins and lattice legs into roll-rate-bounded ramps
    path, rows = smooth_curvature(raw, vehicle.max_curvature_rate_per_m2, anchors=sub_idx,
                                  step_m=PATH_STEP_M, start_heading_rad=float(start[2]),
                                  max_curvature_per_m=1.0 / vehicle.radius_m)
    if flyer.airspace.is_free(path).all():
        sub_idx = [rows[i] for i in sub_idx]
        flyer.calls["smoothed"] = flyer.calls.get("smoothed", 0) + 1
    else:  # smoothing moved the path into a zone: keep the planner's own
        path = raw
        flyer.calls["unsmoothed"] = flyer.calls.get("unsmoothed", 0) + 1
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    v = vehicle.airframe.speed_mps
    return path, tuple(sub_idx), tuple(float(cum[i] / v) for i in sub_idx), float(cum[-1]), \
        tuple(kinds)


def _route_cost(cost, r) -> float:
    if len(r) < 2:
        return 0.0
    idx = np.asarray(r)
    return float(cost[idx[:-1], idx[1:]].sum())


def balance_routes(cost, routes, budgets):
    """Shorten the team's longest route without losing a sub-goal (makespan tie-break).

    Team orienteering maximises how many sub-goals are covered; among allocations that cover
    the same ones, the team should finish soonest, because the target is found sooner. Moves:
    relocate a waypoint from the longest route into another route, swap two waypoints between
    the longest and another route, and 2-opt inside a route; each is taken when it lowers the
    longest route's cost and keeps every route within its budget.
    """
    routes = [list(r) for r in routes]

    def costs():
        return [_route_cost(cost, r) if r else 0.0 for r in routes]

    def two_opt(r):
        improved = True
        while improved:
            improved = False
            for i in range(1, len(r) - 2):
                for j in range(i + 1, len(r) - 1):
                    cand = r[:i] + r[i:j + 1][::-1] + r[j + 1:]
                    if _route_cost(cost, cand) < _route_cost(cost, r) - 1e-9:
                        r[:] = cand
                        improved = True
        return r

    for r in routes:
        if len(r) > 3:
            two_opt(r)
    for _ in range(100):
        c = costs()
        k = int(np.argmax(c))
        best = None
        worst = c[k]
        rk_all = routes[k]
        for pos in range(1, len(rk_all) - 1):
            w = rk_all[pos]
            a, b = rk_all[pos - 1], rk_all[pos + 1]
            rk = rk_all[:pos] + rk_all[pos + 1:]
            ck = c[k] - cost[a, w] - cost[w, b] + cost[a, b]
            for o, ro in enumerate(routes):
                if o == k or not ro:
                    continue
                others = max((c[x] for x in range(len(routes)) if x not in (k, o)),
                             default=-np.inf)
                r = np.asarray(ro)
                # relocate w into route o before ro[ins], ins = 1 .. len - 1 (O(1) each)
                co = c[o] + cost[r[:-1], w] + cost[w, r[1:]] - cost[r[:-1], r[1:]]
                new = np.maximum(np.maximum(ck, co), others)
                ok = (co <= budgets[o]) & (new < worst - 1e-6)
                if ok.any():
                    i = int(np.flatnonzero(ok)[np.argmin(new[ok])])
                    if best is None or new[i] < best[0]:
                        best = (float(new[i]), k, rk, o, ro[:i + 1] + [w] + ro[i + 1:])
                if len(ro) < 3:
                    continue
                # swap w with ro[q], q = 1 .. len - 2
                x, xa, xb = r[1:-1], r[:-2], r[2:]
                ck2 = c[k] - cost[a, w] - cost[w, b] + cost[a, x] + cost[x, b]
                co2 = c[o] - cost[xa, x] - cost[x, xb] + cost[xa, w] + cost[w, xb]
                new = np.maximum(np.maximum(ck2, co2), others)
                ok = (ck2 <= budgets[k]) & (co2 <= budgets[o]) & (new < worst - 1e-6)
                if ok.any():
                    i = int(np.flatnonzero(ok)[np.argmin(new[ok])])
                    if best is None or new[i] < best[0]:
                        q = i + 1
                        best = (float(new[i]), k, rk_all[:pos] + [ro[q]] + rk_all[pos + 1:], o,
                                ro[:q] + [w] + ro[q + 1:])
        if best is None:
            break
        _, k, rk, o, ro = best
        routes[k] = two_opt(rk)
        routes[o] = two_opt(ro)
    return routes


def plan_team(airspace: Airspace, vehicles: list[TeamVehicle], sub_goals: list[SubGoal], *,
              time_limit_s: float | None = None, seed: int = 0) -> TeamPlan:
    """Allocate ``sub_goals`` to ``vehicles`` within their budgets and fly the routes (Sec. 4).

    ``time_limit_s`` limits the team search, s; None scales it to the problem
    (:func:`search_time_limit_s`); the limit used is ``stats["search_limit_s"]``.

    Returns a :class:`TeamPlan`; raises InfeasibleError when a vehicle cannot reach its goal
    within its budget at all, InputError for points in zones or malformed input.
    """
    t0 = time.perf_counter()
    vehicles = list(vehicles)
    sub_goals = [SubGoal(g.id, np.asarray(g.path_ne_m, dtype=float).reshape(-1, 2))
                 for g in sub_goals]
    _check(vehicles, sub_goals, airspace)
    # query points of the visibility graph
    qpts, qidx = [], {}

    def add(key, p):
        qidx[key] = len(qpts)
        qpts.append(np.asarray(p, dtype=float)[:2])

    for v in vehicles:
        add(("start", v.id), v.start_pose)
        if v.goal_ne_m is not None:
            add(("goal", v.id), v.goal_ne_m)
    for j, g in enumerate(sub_goals):
        add(("entry", j), g.entry)
        add(("exit", j), g.exit)
    vis = VisibilityGraph(airspace, np.array(qpts))
    d = vis.distance()
    t_graph = time.perf_counter() - t0
    m, k = len(vehicles), len(sub_goals)
    n = 2 * m + k
    allowance = max(v.radius_m for v in vehicles)
    cost = np.full((n, n), _BIG)
    # rows: where a vehicle leaves a node (its start, a sub-goal's exit); columns: where it
    # arrives (a sub-goal's entry, a vehicle's goal)
    src = np.array([qidx[("start", v.id)] for v in vehicles]
                   + [qidx[("exit", j)] for j in range(k)], dtype=int)
    rows = np.r_[np.arange(m), np.arange(2 * m, n)].astype(int)
    if k:
        entry = np.array([qidx[("entry", j)] for j in range(k)], dtype=int)
        inner = np.array([g.inner_length_m for g in sub_goals])
        dd = d[np.ix_(src, entry)]
        cost[np.ix_(rows, np.arange(2 * m, n))] = np.where(np.isfinite(dd),
                                                           dd + allowance + inner, _BIG)
    for i, v in enumerate(vehicles):
        if v.goal_ne_m is None:
            cost[rows, m + i] = 0.0
        else:
            dd = d[src, qidx[("goal", v.id)]]
            cost[rows, m + i] = np.where(np.isfinite(dd),
                                         dd + np.where(dd > 0, allowance, 0.0), _BIG)
    np.fill_diagonal(cost, 0.0)
    budgets_m = np.array([v.budget_s * v.airframe.speed_mps * (1 - BUDGET_RESERVE)
                          for v in vehicles])
    for i, v in enumerate(vehicles):
        if not cost[i, m + i] <= budgets_m[i]:
            need = cost[i, m + i] / v.airframe.speed_mps
            raise InfeasibleError(f"vehicles[{i}].time_budget_s: {v.budget_s:.0f} s cannot take "
                                  f"{v.id!r} from its start to its goal, which needs about "
                                  f"{need:.0f} s")
    scores = np.ones(n)
    if time_limit_s is None:
        time_limit_s = search_time_limit_s(m, k)
    t1 = time.perf_counter()
    # one search thread: a mission's plan is the same on every machine for a seed (the default
    # takes min(2, cores) threads), and Monte Carlo workers do not oversubscribe the cores
    sol = solve_team_orienteering(cost, scores, np.arange(m), np.arange(m, 2 * m), budgets_m,
                                  time_limit_s=time_limit_s, seed=seed, workers=1)
    balanced = balance_routes(cost, sol.routes, budgets_m)
    t_top = time.perf_counter() - t1
    flyer = _LegFlyer(airspace)
    routes = []
    assigned = set()
    dropped = unflyable = 0
    for i, v in enumerate(vehicles):
        order = [w - 2 * m for w in balanced[i][1:-1]]
        while True:
            try:
                path, sidx, arr, length, kinds = _fly_route(order, v, sub_goals, vis, qidx,
                                                            flyer)
            except _UnflyableLeg as exc:
                if not order:
                    raise InfeasibleError(f"vehicles[{i}] ({v.id!r}): {exc}") from exc
                # a leg no method flies (its start next to a zone, heading at it): drop the
                # sub-goal it leaves (the first leg: the one it reaches) and fly again
                order.pop(max(exc.position - 1, 0))
                unflyable += 1
                continue
            dur = length / v.airframe.speed_mps
            if dur <= v.budget_s or not order:
                break
            # drop the sub-goal whose removal saves the most estimated cost
            stops = [i] + [2 * m + j for j in order] + [m + i]
            saving = [cost[stops[p - 1], stops[p]] + cost[stops[p], stops[p + 1]]
                      - cost[stops[p - 1], stops[p + 1]] for p in range(1, len(stops) - 1)]
            order.pop(int(np.argmax(saving)))
            dropped += 1
        if dur > v.budget_s:
            raise InfeasibleError(f"vehicles[{i}].time_budget_s: {v.budget_s:.0f} s is too short "
                                  f"for {v.id!r} to fly from its start to its goal "
                                  f"({dur:.0f} s)")
        assigned.update(order)
        routes.append(VehicleRoute(v.id, tuple(order), path, sidx, arr, length, dur, kinds))
    unassigned = tuple(j for j in range(k) if j not in assigned)
    stats = {"graph_s": t_graph, "allocation_s": t_top, "legs": dict(flyer.calls),
             "dropped_after_flying": dropped, "dropped_unflyable_leg": unflyable,
             "visibility_nodes": int(vis.nodes_ne_m.shape[0]),
             "top_score": sol.score, "search_limit_s": float(time_limit_s),
             "search_stopped_at_limit": sol.stop_reason is StopReason.TIME}
    return TeamPlan(tuple(routes), unassigned, time.perf_counter() - t0, stats)
