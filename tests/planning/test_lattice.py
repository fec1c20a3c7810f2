"""Tests of the lattice A* route planner (G_L) on small scenarios and once on nfz-10km."""

from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from aerospline.errors import InfeasibleError, InputError
from aerospline.io.scenario import load_scenario
from aerospline.planning.airspace import Airspace, NoFlyZone
from aerospline.planning.dubins import dubins_length
from aerospline.planning.lattice import PieceKind, solve_route

RHO, V = 150.0, 22.0
NFZ = Path(__file__).resolve().parents[1] / "data" / "scenarios" / "nfz-10km.json"
WALL = [[1400, 0], [1600, 0], [1600, 2300], [1400, 2300]]  # gap of 700 m at the east edge


def _min_radius(pts):
    a, b, c = pts[:-2], pts[1:-1], pts[2:]
    ab, bc, ca = np.hypot(*(b - a).T), np.hypot(*(c - b).T), np.hypot(*(a - c).T)
    cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        r = ab * bc * ca / (2 * cross)
    return np.nanmin(np.where(np.isfinite(r), r, np.inf))


def _assert_valid(route, zones_vertices, buffer_m, bounds):
    """Independent check: every metre outside Polygon(v).buffer(b), inside the area, r >= RHO."""
    pts = route.points_ne_m
    assert np.hypot(*np.diff(pts, axis=0).T).max() <= 1.0 + 1e-9
    for v in zones_vertices:
        assert not shapely.intersects_xy(Polygon(v).buffer(buffer_m), pts[:, 0], pts[:, 1]).any()
    assert (pts[:, 0] >= bounds[0]).all() and (pts[:, 0] <= bounds[1]).all()
    assert (pts[:, 1] >= bounds[2]).all() and (pts[:, 1] <= bounds[3]).all()
    assert _min_radius(pts) >= RHO * (1 - 1e-9)


def test_free_space_cost_bounds_and_smoothing():
    """Empty map: lattice length >= Dubins and within 10 %; smoothing gives the Dubins path."""
    air = Airspace((0, 3000, 0, 3000))
    q0, q1 = (500.0, 500.0, 0.0), (2500.0, 2200.0, np.pi / 2)
    d = dubins_length(q0, q1, RHO)
    raw = solve_route(air, q0, q1, speed_mps=V, turning_radius_m=RHO, smooth=False)
    assert d - 1e-6 <= raw.length_m <= 1.10 * d
    assert raw.duration_s == pytest.approx(raw.length_m / V)
    smooth = solve_route(air, q0, q1, speed_mps=V, turning_radius_m=RHO)
    assert smooth.length_m == pytest.approx(d, rel=1e-5)
    assert smooth.stats.expansions > 0 and smooth.stats.total_s > 0


def test_route_through_a_gap_is_valid_and_hits_the_poses():
    """Around a wall: the dense path is collision free, in the area, r >= rho, exact end poses."""
    air = Airspace((0, 3000, 0, 3000), [NoFlyZone("wall", WALL)], 50.0)
    q0, q1 = (300.0, 1000.0, 0.0), (2700.0, 1000.0, np.pi)
    for smooth in (False, True):
        r = solve_route(air, q0, q1, speed_mps=V, turning_radius_m=RHO, smooth=smooth)
        _assert_valid(r, [WALL], 50.0, (0, 3000, 0, 3000))
        assert np.allclose(r.points_ne_m[0], q0[:2]) and np.allclose(r.points_ne_m[-1], q1[:2])
        assert abs((r.psi_rad[-1] - q1[2] + np.pi) % (2 * np.pi) - np.pi) < 1e-9
        assert r.points_ne_m[:, 1].max() > 2300  # it went through the gap
    assert any(p.kind is PieceKind.DUBINS for p in r.pieces)


def test_off_lattice_start_heading():
    """A start heading that is not a lattice heading is joined to the lattice by Dubins seeds."""
    air = Airspace((0, 3000, 0, 3000))
    r = solve_route(air, (400.0, 420.0, 0.3), (2500.0, 2500.0, 1.0), speed_mps=V,
                    turning_radius_m=RHO, smooth=False)
    assert np.allclose(r.points_ne_m[0], [400.0, 420.0])
    assert _min_radius(r.points_ne_m) >= RHO * (1 - 1e-9)


def test_start_or_goal_in_a_zone_names_it():
    """A start or goal inside a buffered zone is an InputError naming the zone."""
    air = Airspace((0, 3000, 0, 3000), [NoFlyZone("wall", WALL)], 50.0)
    with pytest.raises(InputError, match="start.*'wall'"):
        solve_route(air, (1500.0, 100.0, 0.0), (2700.0, 1000.0, 0.0), speed_mps=V,
                    turning_radius_m=RHO)
    with pytest.raises(InputError, match="goal.*outside the operating area"):
        solve_route(air, (300.0, 1000.0, 0.0), (3500.0, 1000.0, 0.0), speed_mps=V,
                    turning_radius_m=RHO)


def test_no_path_is_infeasible_with_a_reason():
    """A wall across the whole area leaves no path: InfeasibleError saying why."""
    full = [[1400, -10], [1600, -10], [1600, 3010], [1400, 3010]]
    air = Airspace((0, 3000, 0, 3000), [NoFlyZone("barrier", full)], 50.0)
    with pytest.raises(InfeasibleError, match="no path on the lattice"):
        solve_route(air, (300.0, 1000.0, 0.0), (2700.0, 1000.0, 0.0), speed_mps=V,
                    turning_radius_m=RHO)


def test_nfz_10km_meets_the_length_target():
    """nfz-10km: length <= 12150 m, >= the Dubins bound, valid every metre."""
    sc = load_scenario(NFZ)
    r = solve_route(sc.airspace, sc.start, sc.goal, speed_mps=sc.speed_mps,
                    turning_radius_m=sc.turning_radius_m)
    assert 11564.0 <= r.length_m <= 12150.0
    verts = [z.vertices_ne_m for z in sc.airspace.zones]
    _assert_valid(r, verts, 50.0, sc.airspace.bounds_m)
