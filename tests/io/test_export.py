"""Geographic exports (aerospline.io.export): GeoJSON, KML and QGroundControl plans parsed back."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from aerospline.errors import InputError
from aerospline.io import export as ex
from aerospline.io.geodesy import geodetic_to_ne, origin_from_deg, origin_to_deg
from aerospline.io.mission_file import load_mission
from aerospline.mission import manager as mgr
from aerospline.mission.spec import Location, Mission, NoFlyZone, Target, Vehicle
from aerospline.model import airframe_preset
from aerospline.spline.fit import fit_path
from tests.conftest import planner_like_path

DATA = Path(__file__).resolve().parents[1] / "data"
KML = "{http://www.opengis.net/kml/2.2}"
LAT0, LON0 = 35.76, -120.80
# WGS-84 meridian radius of curvature at LAT0 (closed form), for the "north is +lat" check
_E2 = (1 / 298.257223563) * (2 - 1 / 298.257223563)
M_RADIUS_M = 6378137.0 * (1 - _E2) / (1 - _E2 * math.sin(math.radians(LAT0)) ** 2) ** 1.5


# -- fixtures -----------------------------------------------------------------------------------

def _mission(origin=True) -> Mission:
    """Two vehicles, a zone given clockwise on the map and one counter-clockwise, a traverse."""
    rascal = airframe_preset("rascal")
    return Mission(
        name="export-test",
        area_ne_m=[[-2000, -2000], [-2000, 2000], [2000, 2000], [2000, -2000]],
        vehicles=(Vehicle("uav1", rascal, [-1500, -1500], 0.0, 900.0, goal_ne_m=[-1500, -1400]),
                  Vehicle("uav2", rascal, [-1500, 1500], 0.0, 900.0)),
        targets=(Target("T1", (Location.point([1000.0, 0.0]),
                               Location([[0.0, 1000.0], [500.0, 1200.0]])),
                        true_location_ne_m=[1000.0, 0.0]),),
        zones=(NoFlyZone("cw", [[0, -300], [200, -100], [0, -100]], buffer_m=40.0),
               NoFlyZone("ccw", [[-500, 300], [-500, 500], [-300, 400]], buffer_m=0.0)),
        altitude_m=150.0,
        origin=origin_from_deg(LAT0, LON0, 10.0) if origin else None,
    )


@pytest.fixture(scope="module")
def mission() -> Mission:
    """The export-test mission."""
    return _mission()


@pytest.fixture(scope="module")
def trajectory(mission):
    """A fitted 3 km planner-like trajectory (120 m turns) starting at uav1's start."""
    path = planner_like_path(300, length_m=3000.0, turn_radius_m=120.0) + [-1500.0, -1500.0]
    return fit_path(path, 2.0, speed_mps=22.0).trajectory


@pytest.fixture(scope="module")
def orbit_leg():
    """An entry straight east then 1.25 clockwise turns of radius 150 m, fitted; its centre."""
    start = np.array([500.0, -800.0])
    straight = start + np.outer(np.arange(0.0, 300.0, 1.0), [0.0, 1.0])
    center = start + [-150.0, 300.0]        # right of an eastward heading: clockwise
    a = np.linspace(0.0, 2.5 * np.pi, 1500)  # angle from the centre, clockwise from north
    circle = center + 150.0 * np.stack([np.cos(a), np.sin(a)], axis=1)
    path = np.vstack([straight, circle])
    return fit_path(path, 1.0, speed_mps=22.0).trajectory, center


def _sample(traj, spacing_m=0.1):
    return traj.sample(spacing_m)


def _plan(mission, vehicle, **kw):
    doc = ex.qgc_plan(mission, vehicle, **kw)
    return json.loads(json.dumps(doc))      # what a reader gets back from the file


def _waypoints_ne(mission, plan, command=16):
    pts = [(it["params"][4], it["params"][5]) for it in plan["mission"]["items"]
           if it["command"] == command]
    lat, lon = np.array(pts).T
    return geodetic_to_ne(lat, lon, mission.origin, altitude_m=mission.altitude_m)


def _lonlat_to_ne(mission, coords):
    c = np.asarray(coords, dtype=float)
    return geodetic_to_ne(c[..., 1], c[..., 0], mission.origin, altitude_m=mission.altitude_m)


def _features(doc, kind):
    return [f for f in doc["features"] if f["properties"]["kind"] == kind]


# -- Douglas-Peucker kernel ---------------------------------------------------------------------

@settings(deadline=None, max_examples=30)
@given(st.integers(3, 200), st.floats(0.1, 20.0), st.integers(0, 10_000))
def test_simplify_keeps_every_point_within_tolerance(n, tol, seed):
    """Every dropped vertex is within the tolerance of the kept polyline (shapely distance)."""
    pts = np.cumsum(np.random.default_rng(seed).normal(0.0, 10.0, (n, 2)), axis=0)
    keep = ex.simplify_polyline(pts, tol)
    assert keep[0] == 0 and keep[-1] == n - 1 and np.all(np.diff(keep) > 0)
    line = shapely.LineString(pts[keep]) if len(keep) > 1 else shapely.Point(pts[0])
    d = shapely.distance(shapely.points(pts), line)
    assert d.max() <= tol + 1e-9


def test_simplify_edge_cases():
    """A single point, two points and a closed loop (start == end) are handled."""
    assert ex.simplify_polyline([[0.0, 0.0]], 1.0).tolist() == [0]
    assert ex.simplify_polyline([[0.0, 0.0], [1.0, 1.0]], 1.0).tolist() == [0, 1]
    a = np.linspace(0, 2 * np.pi, 100)
    loop = 100 * np.stack([np.cos(a), np.sin(a)], axis=1)
    keep = ex.simplify_polyline(loop, 1.0)
    assert 4 < len(keep) < 100      # the degenerate first chord did not stop the split


def test_polyline_distance_matches_shapely():
    """polyline_distance_m equals shapely's point-to-line distance."""
    rng = np.random.default_rng(3)
    line = np.cumsum(rng.normal(0, 50, (30, 2)), axis=0)
    pts = rng.uniform(-300, 300, (500, 2))
    ref = shapely.distance(shapely.points(pts), shapely.LineString(line))
    assert np.allclose(ex.polyline_distance_m(pts, line), ref, atol=1e-9)


# -- GeoJSON ------------------------------------------------------------------------------------

def test_geojson_is_lon_lat(mission):
    """A location 1000 m north has larger latitude in coordinates[1], one east larger lon in [0]."""
    doc = json.loads(json.dumps(ex.geojson_document(mission)))
    assert doc["type"] == "FeatureCollection"
    north = next(f for f in _features(doc, "location") if f["geometry"]["type"] == "Point")
    lon, lat = north["geometry"]["coordinates"]
    assert lat - LAT0 == pytest.approx(math.degrees(1000.0 / M_RADIUS_M), rel=1e-3)
    assert lon == pytest.approx(LON0, abs=1e-6)
    trav = next(f for f in _features(doc, "location") if f["geometry"]["type"] == "LineString")
    lon_t, lat_t = trav["geometry"]["coordinates"][0]     # (north 0, east 1000)
    assert lon_t > LON0 + 0.005 and lat_t == pytest.approx(LAT0, abs=1e-4)
    assert trav["properties"]["location_kind"] == "traverse"


def test_geojson_polygons_closed_and_counter_clockwise(mission):
    """Every Polygon ring is closed and counter-clockwise in (lon, lat) (RFC 7946 §3.1.6)."""
    doc = ex.geojson_document(mission)
    polys = [f for f in doc["features"] if f["geometry"]["type"] == "Polygon"]
    kinds = sorted(f["properties"]["kind"] for f in polys)
    assert kinds == ["area", "no_fly_buffer", "no_fly_zone", "no_fly_zone"]
    for f in polys:
        (ring,) = f["geometry"]["coordinates"]
        assert ring[0] == ring[-1]
        assert shapely.LinearRing(ring).is_ccw, f["properties"]


def test_geojson_polygons_round_trip(mission):
    """Area and zone rings converted back to the local frame are the mission's vertices (1 cm)."""
    doc = ex.geojson_document(mission)
    for f in _features(doc, "area") + _features(doc, "no_fly_zone"):
        ring = _lonlat_to_ne(mission, f["geometry"]["coordinates"][0][:-1])
        src = (mission.area_ne_m if f["properties"]["kind"] == "area"
               else next(z.vertices_ne_m for z in mission.zones
                         if z.name == f["properties"]["name"]))
        assert len(ring) == len(src)
        for p in src:
            assert np.min(np.linalg.norm(ring - p, axis=1)) < 0.01


def test_geojson_buffer_is_the_shapely_buffer(mission):
    """The buffered zone has the area of shapely's buffer of the zone (within 0.5 %)."""
    doc = ex.geojson_document(mission)
    (f,) = _features(doc, "no_fly_buffer")
    ring = _lonlat_to_ne(mission, f["geometry"]["coordinates"][0])
    ref = shapely.Polygon(mission.zones[0].vertices_ne_m).buffer(40.0, quad_segs=32).area
    assert shapely.Polygon(ring).area == pytest.approx(ref, rel=5e-3)
    assert not _features(ex.geojson_document(mission, buffers=False), "no_fly_buffer")


def test_geojson_tracks_detections_orbits(mission, trajectory):
    """Tracks (thinned within 0.5 m), planned lines, orbits and detections with their properties."""
    track = _sample(trajectory, 1.0) + np.random.default_rng(0).normal(0, 0.2, (1, 2))
    orbit = ex.OrbitExport([1000.0, 150.0], 150.0, 60.0, target_id="T1", start_s=300.0)
    v = ex.VehicleExport("uav1", track_ne_m=track, planned=(trajectory,), legs=(orbit,))
    det = ex.DetectionExport(295.5, "uav1", "T1", [1000.0, 0.0], range_m=120.0)
    doc = json.loads(json.dumps(ex.geojson_document(mission, [v], [det])))
    (tr,) = _features(doc, "track")
    assert tr["properties"]["vehicle"] == "uav1"
    line = _lonlat_to_ne(mission, tr["geometry"]["coordinates"])
    d = shapely.distance(shapely.points(track), shapely.LineString(line))
    assert d.max() <= 0.5 + 0.01
    assert len(line) < len(track) / 3
    (pl,) = _features(doc, "planned")
    assert pl["properties"]["length_m"] == pytest.approx(trajectory.length_m)
    (orb,) = _features(doc, "orbit")
    ring = _lonlat_to_ne(mission, orb["geometry"]["coordinates"])
    assert np.allclose(np.linalg.norm(ring - [1000.0, 150.0], axis=1), 150.0, atol=0.01)
    (dd,) = _features(doc, "detection")
    assert dd["geometry"]["type"] == "Point"
    assert {k: dd["properties"][k] for k in ("time_s", "vehicle", "target")} == {
        "time_s": 295.5, "vehicle": "uav1", "target": "T1"}
    assert np.allclose(_lonlat_to_ne(mission, dd["geometry"]["coordinates"]), [1000.0, 0.0],
                       atol=0.01)


# -- QGroundControl plan ------------------------------------------------------------------------

def test_plan_header_and_items(mission, trajectory):
    """fileType Plan v1, mission v2, fixed wing, doJumpId 1..n, params of 7, frames 2 / 3."""
    plan = _plan(mission, ex.VehicleExport("uav1", planned=(trajectory,)))
    assert (plan["fileType"], plan["version"], plan["groundStation"]) == ("Plan", 1, "aerospline")
    ms = plan["mission"]
    assert ms["version"] == 2 and ms["vehicleType"] == 1 and ms["firmwareType"] == 12
    assert ms["cruiseSpeed"] == pytest.approx(22.0)
    assert ms["plannedHomePosition"] == pytest.approx([LAT0, LON0, 10.0])
    items = ms["items"]
    assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
    for it in items:
        assert it["type"] == "SimpleItem" and it["autoContinue"] is True
        assert len(it["params"]) == 7
    assert items[0]["command"] == 178 and items[0]["params"][1] == pytest.approx(22.0)
    assert items[0]["frame"] == 2
    for it in items[1:]:
        assert it["command"] == 16 and it["frame"] == 3
        assert it["params"][6] == pytest.approx(150.0)


def test_plan_waypoints_lat_lon_within_5_m(mission, trajectory):
    """params[4], [5] are lat, lon; the waypoint polyline is within 5 m of the trajectory."""
    plan = _plan(mission, ex.VehicleExport("uav1", planned=(trajectory,)))
    first = plan["mission"]["items"][1]["params"]
    assert first[4] == pytest.approx(LAT0, abs=0.05) and first[5] == pytest.approx(LON0, abs=0.05)
    wp = _waypoints_ne(mission, plan)
    assert np.allclose(wp[0], trajectory.position_at_length([0.0])[0], atol=0.01)
    assert np.allclose(wp[-1], trajectory.position_at_length([trajectory.length_m])[0],
                       atol=0.01)
    dense = _sample(trajectory, 0.1)
    curve_to_wp = shapely.distance(shapely.points(dense), shapely.LineString(wp))
    wp_line = shapely.LineString(wp)
    wp_dense = shapely.line_interpolate_point(wp_line, np.arange(0.0, wp_line.length, 0.1))
    # nearest dense sample (0.1 m apart): over-estimates the distance to the curve by <= 5 cm
    wp_to_curve, _ = cKDTree(dense).query(shapely.get_coordinates(wp_dense))
    assert curve_to_wp.max() <= 5.0
    assert wp_to_curve.max() <= 5.0
    assert curve_to_wp.max() > 3.0          # the tolerance is used, not wasted
    assert len(wp) < trajectory.length_m / 100


def test_plan_tolerance_is_a_parameter(mission, trajectory):
    """A 1 m tolerance gives more waypoints, all within 1 m."""
    plan = _plan(mission, ex.VehicleExport("uav1", planned=(trajectory,)), tolerance_m=1.0,
                 spacing_m=0.2)
    wp = _waypoints_ne(mission, plan)
    d = shapely.distance(shapely.points(_sample(trajectory, 0.1)), shapely.LineString(wp))
    assert d.max() <= 1.0
    assert len(wp) > len(_waypoints_ne(mission, _plan(mission, ex.VehicleExport(
        "uav1", planned=(trajectory,)))))


def test_plan_loiter_items(mission, trajectory):
    """Each orbit is a LOITER_TIME at its centre: time, signed radius (+ clockwise), lat, lon."""
    o1 = ex.OrbitExport([1000.0, 150.0], 150.0, 60.0, clockwise=True)
    o2 = ex.OrbitExport([-200.0, 800.0], 120.0, 45.0, clockwise=False)
    plan = _plan(mission, ex.VehicleExport("uav1", legs=(trajectory, o1, o2)))
    items = plan["mission"]["items"]
    loiters = [it for it in items if it["command"] == 19]
    assert len(loiters) == 2 and items[-1]["command"] == 19
    assert [it["params"][0] for it in loiters] == [60.0, 45.0]
    assert [it["params"][2] for it in loiters] == [150.0, -120.0]
    assert np.allclose(_waypoints_ne(mission, plan, 19), [[1000.0, 150.0], [-200.0, 800.0]],
                       atol=0.01)
    turns = _plan(mission, ex.VehicleExport("uav1", legs=(trajectory, o1)),
                  loiter=ex.LoiterCommand.TURNS)
    (lt,) = [it for it in turns["mission"]["items"] if it["command"] == 18]
    assert lt["params"][0] == pytest.approx(60.0 * 22.0 / (2 * math.pi * 150.0))


def test_plan_speed_change_per_trajectory(mission, trajectory):
    """A trajectory flown at another speed is preceded by its own DO_CHANGE_SPEED."""
    slow = type(trajectory)(trajectory.pieces, 18.0)
    plan = _plan(mission, ex.VehicleExport("uav1", legs=(trajectory, slow)))
    speeds = [it["params"][1] for it in plan["mission"]["items"] if it["command"] == 178]
    assert speeds == [22.0, 18.0]


def test_plan_fence_not_closed_and_rally(mission, trajectory):
    """Fence: area in, zones out, [lat, lon], first point not repeated; rally [lat, lon, alt]."""
    plan = _plan(mission, ex.VehicleExport("uav1", planned=(trajectory,)))
    fence = plan["geoFence"]
    assert fence["version"] == 2 and fence["circles"] == []
    polys = fence["polygons"]
    assert [p["inclusion"] for p in polys] == [True, False, False]
    srcs = [mission.area_ne_m] + [z.vertices_ne_m for z in mission.zones]
    for p, src in zip(polys, srcs, strict=True):
        ll = np.array(p["polygon"])
        assert len(ll) == len(src) and list(ll[0]) != list(ll[-1])
        assert np.all(np.abs(ll[:, 0] - LAT0) < 0.1) and np.all(np.abs(ll[:, 1] - LON0) < 0.1)
        ne = geodetic_to_ne(ll[:, 0], ll[:, 1], mission.origin, altitude_m=mission.altitude_m)
        assert np.allclose(ne, src, atol=0.01)
    rally = plan["rallyPoints"]
    assert rally["version"] == 2 and len(rally["points"]) == 2      # goal, start
    r = np.array(rally["points"])
    assert np.allclose(geodetic_to_ne(r[:, 0], r[:, 1], mission.origin, altitude_m=150.0),
                       [[-1500, -1400], [-1500, -1500]], atol=0.01)
    assert np.allclose(r[:, 2], 150.0)


# -- KML ----------------------------------------------------------------------------------------

def test_kml_parses_with_closed_ccw_rings(mission, trajectory):
    """KML 2.2 namespace; every outer ring closed and counter-clockwise; lon,lat,alt order."""
    v = ex.VehicleExport("uav1", track_ne_m=_sample(trajectory, 2.0), planned=(trajectory,),
                         legs=(ex.OrbitExport([1000.0, 150.0], 150.0, 60.0),))
    det = ex.DetectionExport(100.0, "uav1", "T1", [1000.0, 0.0])
    root = ET.fromstring(ex.kml_document(mission, [v], [det]))
    assert root.tag == f"{KML}kml"
    rings = root.findall(f".//{KML}Polygon/{KML}outerBoundaryIs/{KML}LinearRing/{KML}coordinates")
    assert len(rings) == 4          # area, two zones, one buffer
    for el in rings:
        pts = [tuple(map(float, c.split(","))) for c in el.text.split()]
        assert pts[0] == pts[-1] and len(pts[0]) == 3
        assert shapely.LinearRing([p[:2] for p in pts]).is_ccw
        assert all(abs(p[0] - LON0) < 0.1 and abs(p[1] - LAT0) < 0.1 for p in pts)
    styles = {s.get("id") for s in root.iter(f"{KML}Style")}
    assert {"vehicle-uav1", "vehicle-uav2", "planned-uav1"} <= styles


def test_kml_track_altitude_and_detection(mission, trajectory):
    """The track is relativeToGround at the planning altitude and returns to the local frame."""
    track = _sample(trajectory, 2.0)
    v = ex.VehicleExport("uav1", track_ne_m=track)
    det = ex.DetectionExport(100.0, "uav1", "T1", [1000.0, 0.0])
    root = ET.fromstring(ex.kml_document(mission, [v], [det], line_tolerance_m=0.0))
    marks = {pm.findtext(f"{KML}name"): pm for pm in root.iter(f"{KML}Placemark")}
    ls = marks["uav1 track"].find(f"{KML}LineString")
    assert ls.findtext(f"{KML}altitudeMode") == "relativeToGround"
    pts = np.array([list(map(float, c.split(","))) for c in
                    ls.findtext(f"{KML}coordinates").split()])
    assert np.allclose(pts[:, 2], 150.0)
    assert np.allclose(_lonlat_to_ne(mission, pts[:, :2]), track, atol=0.01)
    dp = marks["T1 detected"].find(f"{KML}Point")
    lon, lat, _ = map(float, dp.findtext(f"{KML}coordinates").split(","))
    assert np.allclose(_lonlat_to_ne(mission, [lon, lat]), [1000.0, 0.0], atol=0.01)


# -- bad input ----------------------------------------------------------------------------------

def test_no_origin_is_a_clear_input_error(tmp_path, trajectory):
    """A mission without origin: InputError naming `origin`, from every writer; nothing written."""
    local = _mission(origin=False)
    v = ex.VehicleExport("uav1", planned=(trajectory,))
    calls = [lambda: ex.geojson_document(local), lambda: ex.kml_document(local),
             lambda: ex.qgc_plan(local, v), lambda: ex.write_all(tmp_path / "out", local, [v])]
    for call in calls:
        with pytest.raises(InputError, match=r"^origin: geographic export needs `origin`"):
            call()
    assert not (tmp_path / "out").exists()


def test_unknown_vehicle_and_empty_legs(mission, trajectory):
    """An unknown vehicle id and a vehicle with nothing to fly are named."""
    with pytest.raises(InputError, match="vehicle: must be one of"):
        ex.qgc_plan(mission, ex.VehicleExport("uav9", planned=(trajectory,)))
    with pytest.raises(InputError, match=r"vehicle 'uav1'.legs: must hold at least one"):
        ex.qgc_plan(mission, ex.VehicleExport("uav1"))
    with pytest.raises(InputError, match="orbit.radius_m: must be > 0"):
        ex.OrbitExport([0.0, 0.0], 0.0, 60.0)
    with pytest.raises(InputError, match="track_ne_m: must be finite"):
        ex.VehicleExport("uav1", track_ne_m=[[0.0, np.nan], [1.0, 1.0]])


def test_plan_file_name_is_safe():
    """Vehicle ids become safe file names."""
    assert ex.plan_file_name("uav1") == "uav1.plan"
    assert ex.plan_file_name("../x y") == "_x_y.plan"


# -- everything, and the manager adapter --------------------------------------------------------

def _fake_result(mission, trajectory, orbit_leg):
    """A MissionResult by hand: uav1 flies half its search leg, then an orbit; uav2 one leg."""
    otraj, center = orbit_leg
    half = trajectory.length_m / 2
    n = 50
    track = mgr.Track("uav1", np.arange(n, dtype=float), _sample(trajectory, 20.0)[:n],
                      *(np.zeros(n) for _ in range(5)), np.zeros(n, dtype=int))
    legs = (
        mgr.Leg("uav1", 0, mgr.LegKind.SEARCH, "T1", ("T1.L1",), trajectory, 0.0,
                half / 22.0, half, (), ()),
        mgr.Leg("uav1", 1, mgr.LegKind.ORBIT, "T1", (), otraj, half / 22.0, 400.0,
                otraj.length_m, (), ()),
        mgr.Leg("uav2", 0, mgr.LegKind.SEARCH, "T1", ("T1.L2",), trajectory, 0.0, 200.0,
                1000.0, (), ()),
    )
    orbit = mgr.Orbit("uav1", "T1", center, 150.0, True, 80.0, 60.0, 140.0, otraj, True)
    det = mgr.Detection("T1", "uav1", 70.0, np.array([900.0, 0.0]), center, 130.0, 140.0)
    return mgr.MissionResult(mission, 0, (), {"uav1": track}, legs, (det,), (orbit,), (), {},
                             (), {}, {})


def test_write_exports_from_a_manager_result(tmp_path, mission, trajectory, orbit_leg):
    """write_exports writes the three formats; uav1's plan stops at the flown half, then loiters."""
    result = _fake_result(mission, trajectory, orbit_leg)
    paths = ex.write_exports(tmp_path, mission, result)
    assert sorted(p.name for p in paths) == ["mission.geojson", "mission.kml", "uav1.plan",
                                             "uav2.plan"]
    doc = json.loads((tmp_path / "mission.geojson").read_text())
    planned = _features(doc, "planned")
    assert len(planned) == 3 and len(_features(doc, "track")) == 1
    assert [(f["properties"]["vehicle"], f["properties"]["leg_kind"]) for f in planned] == [
        ("uav1", "search"), ("uav1", "orbit"), ("uav2", "search")]
    (dd,) = _features(doc, "detection")
    assert dd["properties"]["confirmed_s"] == 140.0
    ET.parse(tmp_path / "mission.kml")
    plan = json.loads((tmp_path / "uav1.plan").read_text())
    items = plan["mission"]["items"]
    (loiter,) = [it for it in items if it["command"] == 19]
    assert loiter is items[-1] and loiter["params"][0] == 60.0 and loiter["params"][2] == 150.0
    wp = _waypoints_ne(mission, plan)
    otraj, center = orbit_leg
    half = trajectory.length_m / 2
    search = trajectory.position_at_length(np.arange(0.0, half, 0.1))
    # the first half of the search leg is covered within 5 m by the waypoints before the orbit
    assert shapely.distance(shapely.points(search), shapely.LineString(wp)).max() <= 5.0
    # the orbit entry ends where the curve joins its circle: the last waypoint is on it
    assert abs(np.linalg.norm(wp[-1] - center) - 150.0) <= 5.0
    entry_start = otraj.position_at_length([0.0])[0]
    assert np.min(np.linalg.norm(wp - entry_start, axis=1)) < 0.01
    plan2 = json.loads((tmp_path / "uav2.plan").read_text())
    wp2 = _waypoints_ne(mission, plan2)   # the last leg of uav2 is written in full
    assert np.allclose(wp2[-1], trajectory.position_at_length([trajectory.length_m])[0],
                       atol=0.01)


def test_origin_round_trip_constant():
    """The test's origin constants are the mission's (guards the fixtures)."""
    assert origin_to_deg(_mission().origin) == pytest.approx((LAT0, LON0))


@pytest.fixture(scope="module")
def flown():
    """geo_one_uav.json flown by the mission manager (10 Hz steps): mission and result."""
    m = load_mission(DATA / "missions" / "geo_one_uav.json")
    return m, mgr.run_mission(m, seed=0, config=mgr.ManagerConfig(dt_s=0.1))


def test_exports_of_a_real_run(tmp_path, flown):
    """A real run: detections and orbits reach the files; the flown spans are within 5 m."""
    m, result = flown
    assert result.error is None and result.orbits and result.detections
    paths = ex.write_exports(tmp_path, m, result)
    assert {p.name for p in paths} == {"mission.geojson", "mission.kml", "uav1.plan"}
    doc = json.loads((tmp_path / "mission.geojson").read_text())
    dets = _features(doc, "detection")
    assert len(dets) == len(result.detections)
    for f, d in zip(dets, result.detections, strict=True):
        assert f["properties"]["vehicle"] == d.vehicle and f["properties"]["target"] == d.target
        assert np.allclose(_lonlat_to_ne(m, f["geometry"]["coordinates"]), d.target_ne_m,
                           atol=0.01)
    plan = json.loads((tmp_path / "uav1.plan").read_text())
    loiters = [it for it in plan["mission"]["items"] if it["command"] == 19]
    assert len(loiters) == len(result.orbits)
    assert np.allclose(_waypoints_ne(m, plan, 19), [o.center_ne_m for o in result.orbits],
                       atol=0.01)
    wp = shapely.LineString(_waypoints_ne(m, plan))
    (vehicle,), _ = ex.exports_from_result(m, result)
    spans = [leg for leg in vehicle.legs if isinstance(leg, ex.TrajectorySpan)]
    assert spans
    for span in spans:
        assert shapely.distance(shapely.points(span.sample(0.2)), wp).max() <= 5.0
    root = ET.parse(tmp_path / "mission.kml").getroot()
    names = {pm.findtext(f"{KML}name") for pm in root.iter(f"{KML}Placemark")}
    assert "uav1 track" in names and any(n.startswith("uav1 orbit") for n in names)
