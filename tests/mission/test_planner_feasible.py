"""Every trajectory the planner emits is flyable: random team missions (hypothesis)."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aerospline.errors import InfeasibleError
from aerospline.mission.planner import plan_mission
from aerospline.mission.spec import Location, Mission, NoFlyZone, Target, Vehicle, Wind
from aerospline.model import airframe_preset
from aerospline.model.airframe import Airframe
from aerospline.spline.feasibility import check_feasibility

_SIDE_M = 3000.0


def _airframes():
    rascal = airframe_preset("rascal")
    # a slow-rolling airframe: its limits bind, so the fit's fallback is exercised
    sluggish = Airframe("sluggish", 18.0, 14.0, 24.0, math.radians(28), math.radians(18), 4.0)
    return [rascal, sluggish]


@st.composite
def missions(draw):
    n_vehicles = draw(st.integers(1, 3))
    n_locations = draw(st.integers(1, 6))
    frames = _airframes()
    zone_at = np.array(draw(st.tuples(st.floats(1000, 2000), st.floats(1000, 2000))))
    zone = NoFlyZone("block", zone_at + np.array([[-150.0, -150], [-150, 150], [150, 150],
                                                  [150, -150]]), 40.0)
    locs = []
    while len(locs) < n_locations:
        p = np.array(draw(st.tuples(st.floats(300, _SIDE_M - 300),
                                    st.floats(300, _SIDE_M - 300))))
        # clear of the zone and of the starts (a location on a start is a known gap)
        if np.max(np.abs(p - zone_at)) > 320 and p[1] > 420.0:
            locs.append(Location.point(p))
    vehicles = []
    for i in range(n_vehicles):
        start = np.array([300.0 + 200 * i, 300.0])
        heading = draw(st.floats(-math.pi, math.pi))
        vehicles.append(Vehicle(f"uav{i + 1}", frames[draw(st.integers(0, 1))], start, heading,
                                draw(st.floats(300, 900)), start))
    area = np.array([[0, 0], [0, _SIDE_M], [_SIDE_M, _SIDE_M], [_SIDE_M, 0]], dtype=float)
    wind = Wind(draw(st.floats(0, 6)), draw(st.floats(-math.pi, math.pi)), 1.0)
    return Mission("random", area, tuple(vehicles), (Target("T", tuple(locs)),), (zone,), wind)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                         HealthCheck.large_base_example])
@given(missions(), st.integers(0, 3))
def test_every_planned_trajectory_passes_the_independent_check(mission, seed):
    """plan_mission either plans (every trajectory passes check_feasibility, recomputed here
    and not read from the plan's own report) or says why it cannot (InfeasibleError)."""
    try:
        plan = plan_mission(mission, seed=seed, time_limit_s=0.05)
    except InfeasibleError as exc:
        assert str(exc)  # an honest refusal names what failed
        return
    for vp in plan.vehicles:
        rep = check_feasibility(vp.trajectory, vp.airframe)
        assert rep.feasible, (vp.vehicle_id, rep.violations[:3])
