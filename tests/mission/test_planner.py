"""Mission planning on the embedded default mission (Sec. 2, 4, 6)."""

import numpy as np
import pytest

from aerospline.io.mission_file import default_mission
from aerospline.mission.planner import mission_airspace, plan_mission, planning_radius_m
from aerospline.spline.feasibility import check_feasibility
from tests.mission._windy import windy_nfz_mission


@pytest.fixture(scope="module")
def plan():
    return plan_mission(default_mission())


def test_every_location_of_the_first_target_is_covered(plan):
    """All probable locations of T1 are sub-goals of some vehicle."""
    got = sorted(i for vp in plan.vehicles for i in vp.sub_goal_ids)
    assert got == ["T1.L1", "T1.L2", "T1.L3"]
    assert plan.unassigned_ids == ()


def test_trajectories_are_feasible_and_within_budget(plan):
    """Each fitted trajectory passes the feasibility check and fits its vehicle's budget."""
    for vp in plan.vehicles:
        assert vp.diagnostics.feasibility.feasible
        assert vp.duration_s <= vp.time_budget_s


def test_feasibility_is_reported_in_the_missions_wind(plan):
    """diagnostics.feasibility is the check in the mission's wind with its gust margin (6 m/s
    + 1.5 m/s), and the plan passes it; the still-air bank of the same route is lower. Pieces
    the wind bounds prove report their bounds: the maxima are at or above the exact check's,
    equal to them when no piece was proven."""
    import math

    from aerospline.spline.feasibility import check_feasibility

    w = plan.mission.wind
    for vp in plan.vehicles:
        rep = vp.diagnostics.feasibility
        assert rep.wind_ne_mps == pytest.approx(tuple(w.vector_ne_mps))
        assert rep.gust_mps == w.gust_mps
        assert rep.feasible
        ref = check_feasibility(vp.trajectory, vp.airframe, wind_ne_mps=w.vector_ne_mps,
                                gust_mps=w.gust_mps)
        assert ref.feasible
        if rep.n_certified_pieces == 0:
            assert rep.max_bank_rad == pytest.approx(ref.max_bank_rad, rel=1e-12)
        assert rep.max_bank_rad >= ref.max_bank_rad * (1 - 1e-12)
        assert rep.max_aileron_radps >= ref.max_aileron_radps * (1 - 1e-12)
        assert rep.max_bank_rad <= vp.airframe.max_bank_rad
        assert rep.certified == (rep.n_certified_pieces == len(vp.trajectory.pieces))
        calm = check_feasibility(vp.trajectory, vp.airframe)
        assert calm.max_bank_rad < rep.max_bank_rad - math.radians(3.0)


def test_a_first_route_starts_along_the_ground_track():
    """The mission's start heading is the aircraft's: the route starts along its course in the
    wind (crab), wings level."""
    import math
    from pathlib import Path

    from aerospline.io.mission_file import load_mission
    from aerospline.mission.planner import mission_start_pose

    m = load_mission(Path(__file__).resolve().parents[1] / "data" / "missions"
                     / "geo_one_uav.json")  # 6 m/s across the start heading
    v = m.vehicles[0]
    x, y, chi = mission_start_pose(v, m)
    va, psi, (wn, we) = v.airframe.speed_mps, v.start_heading_rad, m.wind.vector_ne_mps
    assert (x, y) == (v.start_ne_m[0], v.start_ne_m[1])
    assert chi == pytest.approx(math.atan2(va * math.sin(psi) + we, va * math.cos(psi) + wn))
    assert abs(chi - psi) > math.radians(5.0)
    vp = plan_mission(m, vehicle_ids=[v.id]).vehicles[0]
    d = vp.trajectory.derivatives_at_length([0.0], order=1)[0, 1]
    assert math.atan2(d[1], d[0]) == pytest.approx(chi, abs=1e-3)


def test_pieces_end_exactly_at_sub_goals(plan):
    """The piece said to end at a sub-goal ends on it (pieces never straddle a sub-goal)."""
    for vp in plan.vehicles:
        for k, p in zip(vp.sub_goal_pieces, [g.pos_ne_m for g in vp.visits], strict=True):
            end = vp.trajectory.pieces[k].end_ne_m
            assert np.hypot(*(end - p)) < 1e-9
        assert np.all(np.diff(vp.arrival_s) > 0)


def test_trajectories_stay_clear_of_the_zone(plan):
    """Sampled every 2 m, the fitted trajectories stay out of the buffered zone and in the area."""
    air = mission_airspace(plan.mission)
    for vp in plan.vehicles:
        assert air.is_free(vp.trajectory.sample(2.0)).all()


def test_planning_radius_respects_wind_and_margin():
    """The planning radius leaves 30 % of the bank authority and covers the tailwind."""
    m = default_mission()
    v = m.vehicles[0]
    r = planning_radius_m(v, m)
    assert r >= v.airframe.min_turn_radius_m / 0.7
    assert r >= (v.airframe.speed_mps + 7.5) ** 2 / (9.80665 * np.tan(v.airframe.max_bank_rad))


def test_retasking_from_given_poses():
    """Planning from current poses and remaining budgets (re-tasking) covers the next target."""
    m = default_mission()
    poses = {"uav1": (500.0, 0.0, 0.0), "uav2": (-500.0, 1500.0, np.pi / 2)}
    p = plan_mission(m, target_index=1, start_poses=poses, budgets_s={"uav1": 1200.0,
                                                                      "uav2": 1200.0})
    assert sorted(i for vp in p.vehicles for i in vp.sub_goal_ids) == ["T2.L1", "T2.L2",
                                                                         "T2.L3"]
    for vp in p.vehicles:
        np.testing.assert_allclose(vp.trajectory.pieces[0].start_ne_m, poses[vp.vehicle_id][:2],
                                   atol=1e-9)


@pytest.mark.parametrize("name", ["geo_one_uav.json", "local_two_uav.yaml", "mixed_three.yaml"])
def test_plans_are_flyable_in_the_missions_wind(name):
    """Every trajectory the planner emits passes the independent check in the mission's wind
    and gust margin (a still-air fit is refitted within derated limits where it does not):
    geo_one_uav's still-air fit needs 30.5 deg in its 6 m/s wind against 30."""
    from pathlib import Path

    from aerospline.io.mission_file import load_mission

    m = load_mission(Path(__file__).resolve().parents[1] / "data" / "missions" / name)
    for vp in plan_mission(m, seed=0).vehicles:
        rep = check_feasibility(vp.trajectory, vp.airframe, wind_ne_mps=m.wind.vector_ne_mps,
                                gust_mps=m.wind.gust_mps)
        assert rep.feasible, (vp.vehicle_id, np.degrees(rep.max_bank_rad))
        assert vp.diagnostics.feasibility.feasible
        assert vp.diagnostics.fit_max_deviation_m <= 12.0


def test_a_plan_that_fails_in_wind_is_flown_again_with_wider_turns():
    """Seed 0: one vehicle's fit overshoots a downwind turn (30.3 deg at 30 deg in wind and gust
    with the planning radius); its sub-goals flown again at a wider radius pass, so every
    trajectory passes the exact check in the mission's wind and gust margin, with every
    location still covered."""
    m = windy_nfz_mission(0)
    p = plan_mission(m, seed=0)
    assert p.stats["widened_for_wind"] >= 1
    assert sum(len(v.sub_goal_ids) for v in p.vehicles) == 20
    for v in p.vehicles:
        rep = check_feasibility(v.trajectory, v.airframe, wind_ne_mps=m.wind.vector_ne_mps,
                                gust_mps=m.wind.gust_mps)
        assert rep.feasible, (v.vehicle_id, np.degrees(rep.max_bank_rad))
        assert v.diagnostics.feasibility.feasible
