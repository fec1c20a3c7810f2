"""The team planner (Sec. 4): visibility graph G_H, allocation, legs flown around zones."""

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from aerospline.errors import InfeasibleError, InputError
from aerospline.model import airframe_preset
from aerospline.planning.airspace import Airspace, NoFlyZone
from aerospline.planning.orienteering import solve_team_orienteering
from aerospline.planning.team import SubGoal, TeamVehicle, balance_routes, plan_team
from aerospline.planning.visibility import VisibilityGraph

SQUARE = np.array([[2000.0, 2000.0], [2000.0, 3000.0], [3000.0, 3000.0], [3000.0, 2000.0]])


@pytest.fixture
def airspace():
    return Airspace.from_polygon([[0, 0], [0, 5000], [5000, 5000], [5000, 0]],
                                 [NoFlyZone("square", SQUARE, 50.0)])


def test_visibility_detour_around_a_square(airspace):
    """Shortest distance around a buffered square is longer than the chord, and free."""
    pts = np.array([[2500.0, 1000.0], [2500.0, 4000.0], [500.0, 500.0]])
    vg = VisibilityGraph(airspace, pts)
    d = vg.distance()
    assert d[0, 2] == pytest.approx(np.hypot(2000, 500))  # clear line of sight
    assert d[0, 1] > 3000.0 + 100  # must go around the 1100 m wide buffered square
    assert d[0, 1] < 3000.0 + 2 * 700
    path = vg.path(0, 1)
    line = shapely.LineString(path)
    assert not line.intersects(airspace.buffered_zones[0])
    assert line.length == pytest.approx(d[0, 1])


def test_polygon_area_is_respected():
    """Points outside an L-shaped area are not free, inside ones are."""
    a = Airspace.from_polygon([[0, 0], [0, 1000], [500, 1000], [500, 500], [1000, 500],
                               [1000, 0]])
    assert a.is_free([[250, 250], [750, 750], [250, 750]]).tolist() == [True, False, True]
    assert a.zone_containing([750, 750]) == "outside the operating area"


def _vehicle(i, pose, budget, goal=None):
    return TeamVehicle(f"uav{i}", airframe_preset("rascal"), pose, budget, goal, 120.0)


def _check_routes(plan, airspace, vehicles, goals):
    buffered = shapely.union_all(airspace.buffered_zones)
    for r, v in zip(plan.routes, vehicles, strict=True):
        pts = r.points_ne_m
        seg = np.hypot(*np.diff(pts, axis=0).T)
        assert seg.max() <= 2.0 + 1e-9
        assert not shapely.LineString(pts).intersects(buffered)
        assert r.duration_s <= v.budget_s
        assert np.allclose(pts[0], v.start_pose[:2])
        if v.goal_ne_m is not None:
            assert np.hypot(*(pts[-1] - v.goal_ne_m)) < 1e-6
        for j, idx in zip(r.sub_goals, r.sub_goal_point_index, strict=True):
            assert np.hypot(*(pts[idx] - goals[j].exit)) < 1e-6


def test_team_covers_all_within_budget(airspace):
    """Two vehicles cover six sub-goals (one a traverse) around a zone within their budgets."""
    vehicles = [_vehicle(1, (200.0, 200.0, 0.0), 900.0, np.array([200.0, 200.0])),
                _vehicle(2, (200.0, 400.0, 0.0), 900.0, np.array([200.0, 400.0]))]
    goals = [SubGoal("a", [[4500, 4500]]), SubGoal("b", [[4500, 500]]),
             SubGoal("c", [[500, 4500]]), SubGoal("d", [[2500, 4200]]),
             SubGoal("e", [[3800, 1000]]),
             SubGoal("road", [[1200, 1500], [1500, 1800], [1700, 2300]])]
    plan = plan_team(airspace, vehicles, goals, seed=1)
    assert plan.unassigned == ()
    assert sorted(j for r in plan.routes for j in r.sub_goals) == list(range(6))
    _check_routes(plan, airspace, vehicles, goals)
    # the road is flown along: the path passes its 40-degree bend as close as a roll-rate
    # bounded turn can (the curvature smoothing rounds the corner), well inside a footprint
    r = next(r for r in plan.routes if 5 in r.sub_goals)
    assert np.hypot(*(r.points_ne_m - [1500, 1800]).T).min() < 25.0


def test_short_budget_leaves_sub_goals_unassigned(airspace):
    """A budget too short for everything covers what it can, within budget."""
    vehicles = [_vehicle(1, (200.0, 200.0, 0.0), 300.0, np.array([200.0, 200.0]))]
    goals = [SubGoal("near", [[1500, 500]]), SubGoal("far", [[4800, 4800]])]
    plan = plan_team(airspace, vehicles, goals)
    assert plan.routes[0].sub_goals == (0,)
    assert plan.unassigned == (1,)
    _check_routes(plan, airspace, vehicles, goals)


def test_goal_out_of_reach_is_infeasible(airspace):
    """A budget that cannot reach the goal is an InfeasibleError naming the budget."""
    vehicles = [_vehicle(1, (200.0, 200.0, 0.0), 60.0, np.array([4800.0, 4800.0]))]
    with pytest.raises(InfeasibleError, match="time_budget_s"):
        plan_team(airspace, vehicles, [SubGoal("x", [[1000, 1000]])])


def test_sub_goal_in_zone_is_named(airspace):
    """A sub-goal inside the buffered zone is an InputError naming the zone."""
    vehicles = [_vehicle(1, (200.0, 200.0, 0.0), 900.0)]
    with pytest.raises(InputError, match="square"):
        plan_team(airspace, vehicles, [SubGoal("bad", [[2030, 2030]])])


def test_balance_shortens_the_longest_route():
    """Makespan balancing moves waypoints to the idle vehicle without losing any."""
    pts = np.array([[0, 0], [0, 0], [0, 0], [0, 0], [1000, 0], [2000, 0], [1000, 100]])
    cost = np.hypot(*(pts[:, None] - pts[None]).T).T
    routes = [[0, 4, 5, 6, 2], [1, 3]]
    out = balance_routes(cost, routes, np.array([1e5, 1e5]))
    c = [sum(cost[a, b] for a, b in zip(r[:-1], r[1:], strict=True)) for r in out]
    assert sorted(w for r in out for w in r[1:-1]) == [4, 5, 6]
    assert max(c) < 4200 - 1.0


def test_top_terminates_with_large_asymmetric_costs():
    """Large 'forbidden' arc costs do not make the local search cycle (regression)."""
    cost = np.array([[0, 1e9, 0, 569, 4050, 4565, 6758], [1e9, 0, 569, 0, 4147, 4264, 6669],
                     [1e9] * 7, [1e9] * 7, [1e9, 1e9, 4050, 4147, 0, 4502, 3923],
                     [1e9, 1e9, 4565, 4264, 4502, 0, 3842], [1e9, 1e9, 6758, 6669, 3923,
                                                             3842, 0]], dtype=float)
    cost[2, 2] = cost[3, 3] = 0.0
    sol = solve_team_orienteering(cost, np.ones(7), [0, 1], [2, 3], [36278.0, 36278.0],
                                  max_iterations=200, time_limit_s=30.0)
    assert sol.score == 3.0
    assert all(c <= 36278.0 for c in sol.route_costs)
    assert math.isfinite(sum(sol.route_costs))


def test_from_polygon_rejects_bowtie():
    """A self-intersecting area polygon is an InputError naming the area."""
    with pytest.raises(InputError, match="area"):
        Airspace.from_polygon([[0, 0], [10, 10], [10, 0], [0, 10]])
    assert Polygon(SQUARE).is_valid


def test_a_leg_no_method_flies_drops_the_sub_goal_it_leaves(airspace, monkeypatch):
    """When every leg method fails from a sub-goal (its exit next to a zone, heading at it),
    the route drops that sub-goal and is flown without it instead of failing the plan."""
    from aerospline.planning import team

    real = team._LegFlyer.fly

    def fly(self, a, b, vehicle, corners=None, *, free_heading=False):
        # every leg leaving "trap" (a route's first leg leaves from the end of its lead-in,
        # planning.team.lead_in, within 100 m of its start)
        if np.hypot(a[0] - 1500.0, a[1] - 500.0) < 100.0:
            raise InfeasibleError("goal: no path on the lattice (1 states expanded)")
        return real(self, a, b, vehicle, corners, free_heading=free_heading)

    monkeypatch.setattr(team._LegFlyer, "fly", fly)
    vehicles = [_vehicle(1, (200.0, 200.0, 0.0), 900.0, np.array([200.0, 200.0]))]
    goals = [SubGoal("trap", [[1500, 500]]), SubGoal("b", [[500, 1500]])]
    plan = plan_team(airspace, vehicles, goals, seed=0)
    assert plan.routes[0].sub_goals == (1,)
    assert plan.unassigned == (0,)
    assert plan.stats["dropped_unflyable_leg"] == 1
    _check_routes(plan, airspace, vehicles, goals)
    # with no sub-goal left to drop, the error says which vehicle cannot fly
    with pytest.raises(InfeasibleError, match=r"vehicles\[0\] \('uav1'\).*no path"):
        plan_team(airspace, [_vehicle(1, (1500.0, 500.0, 0.0), 900.0,
                                      np.array([200.0, 200.0]))], [], seed=0)


def _path_curvature(pts):
    """Curvature of a dense polyline at its interior points, 1/m (> 0 turning right)."""
    d = np.diff(pts, axis=0)
    psi = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    h = np.hypot(*d.T)
    return np.diff(psi) / (0.5 * (h[1:] + h[:-1]))


@pytest.mark.parametrize("kappa0", [0.0, -1 / 150.0, 1 / 160.0])
def test_lead_in_holds_the_flown_curvature_then_rolls_out_straight(kappa0):
    """The lead-in starts at kappa_0, rolls out at the curvature-rate budget and ends straight,
    long enough for the smoother's ramp into the first planned turn."""
    from aerospline.planning.team import PATH_STEP_M, lead_in

    v = TeamVehicle("v", airframe_preset("rascal"), (0.0, 0.0, 0.3), 600.0,
                    turn_radius_m=170.0, wind_mps=7.5, start_curvature_per_m=kappa0)
    pts, head = lead_in(v)
    k = _path_curvature(pts)
    rate = v.max_curvature_rate_per_m2
    ramp_m = 2.0 / v.radius_m / rate
    assert np.allclose(np.hypot(*np.diff(pts, axis=0).T), PATH_STEP_M, rtol=0.2)
    assert abs(k[0] - kappa0) < 0.02 / v.radius_m
    assert np.all(np.abs(np.diff(k)) / PATH_STEP_M <= rate * 1.05)
    straight = np.abs(k) < 1e-9
    n_straight = int(np.argmin(straight[::-1])) if not straight.all() else straight.size
    assert n_straight * PATH_STEP_M >= ramp_m - 2 * PATH_STEP_M
    length = float(np.hypot(*np.diff(pts, axis=0).T).sum())
    extra = ramp_m + abs(kappa0) / rate if kappa0 else 0.0
    assert length == pytest.approx(ramp_m + extra, abs=PATH_STEP_M)
    turned = head - 0.3
    assert turned == pytest.approx(kappa0 * (ramp_m + 0.5 * abs(kappa0) / rate), abs=1e-3)


def test_a_route_planned_from_a_turn_starts_in_that_turn(airspace):
    """A vehicle re-planned mid-turn (an orbit at 150 m, turning left) gets a route whose
    smoothed path starts at that curvature and changes it no faster than the budget, however
    the first planned turn goes."""
    kappa0 = -1 / 150.0
    v = _vehicle(1, (1000.0, 1000.0, 0.0), 900.0, None)
    v = TeamVehicle(v.id, v.airframe, v.start_pose, v.budget_s, None, v.turn_radius_m,
                    v.wind_mps, start_curvature_per_m=kappa0)
    plan = plan_team(airspace, [v], [SubGoal("a", [[600.0, 1400.0]])], seed=0)
    k = _path_curvature(plan.routes[0].points_ne_m)
    assert abs(k[0] - kappa0) < 0.1 * abs(kappa0)
    rate = v.max_curvature_rate_per_m2
    assert np.max(np.abs(np.diff(k[:60]))) / 2.0 <= 1.5 * rate
