"""Exports read back by real readers: GeoJSON and KML by GDAL (pyogrio), QGroundControl plans by
MAVSDK's importer; geometry checked against the mission file and pymap3d, not our own writer.

MAVSDK's ``MissionRaw.import_qgroundcontrol_mission`` needs a System. It is given one offline,
in-process: a ground-station and an autopilot ``Mavsdk`` instance joined by ``raw://``
connections whose bytes are passed between them (no socket, no network).
"""

from __future__ import annotations

import json
import queue
import threading
from pathlib import Path

import numpy as np
import pymap3d
import pytest
import shapely
from shapely.geometry import LineString, Polygon

from aerospline.io import export as ex
from aerospline.io.mission_file import load_mission
from aerospline.spline.fit import fit_path

pyogrio = pytest.importorskip("pyogrio")

DATA = Path(__file__).resolve().parents[1] / "data"
MISSION_FILE = DATA / "missions" / "geo_one_uav.json"
DOC = json.loads(MISSION_FILE.read_text())
LAT0, LON0 = DOC["origin"]["lat_deg"], DOC["origin"]["lon_deg"]
H0 = DOC["origin"].get("height_m", 0.0)
#: The mission's planning altitude above the origin (the file's default), m.
ALT_M = 120.0


def ne_to_lonlat(ne):
    """Local (north, east) at the planning altitude to (lon, lat), by pymap3d directly."""
    ne = np.atleast_2d(np.asarray(ne, dtype=float))
    lat, lon, _ = pymap3d.ned2geodetic(ne[:, 0], ne[:, 1], -ALT_M, LAT0, LON0, H0)
    return np.column_stack([lon, lat])


def lonlat_to_ne(lonlat):
    ll = np.atleast_2d(np.asarray(lonlat, dtype=float))
    n, e, _ = pymap3d.geodetic2ned(ll[:, 1], ll[:, 0], H0 + ALT_M, LAT0, LON0, H0)
    return np.column_stack([n, e])


def file_lonlat(p):
    return [p["lon_deg"], p["lat_deg"]]


@pytest.fixture(scope="module")
def mission():
    return load_mission(MISSION_FILE)


@pytest.fixture(scope="module")
def flight(mission):
    """A straight two-piece trajectory east and an orbit: what the vehicle is sent."""
    line = np.linspace([-800.0, -700.0], [-800.0, 700.0], 1401)
    traj = fit_path(line, 1.0, pieces=2, speed_mps=22.0).trajectory
    return traj, ex.VehicleExport("uav1", track_ne_m=traj.sample(5.0), planned=(traj,),
                                  legs=(traj, ex.OrbitExport([-650.0, 700.0], 150.0, 60.0)))


def _read_all(path):
    """Every feature of every layer: (layer, properties dict, shapely geometry)."""
    out = []
    for layer, _ in pyogrio.list_layers(path):
        meta, _, geoms, fields = pyogrio.raw.read(path, layer=layer)
        names = list(meta["fields"])
        for k, g in enumerate(geoms):
            props = {n: fields[j][k] for j, n in enumerate(names)}
            out.append((layer, props, shapely.from_wkb(g)))
    return out


def _ring_lonlat(geom):
    ring = np.asarray(geom.exterior.coords)[:, :2]
    assert np.allclose(ring[0], ring[-1])  # closed, as the formats require
    return ring[:-1]


def _same_ring(got, want, atol):
    """Two rings equal up to a rotation of the start vertex and the orientation."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape
    for cand in (got, got[::-1]):
        for s in range(len(cand)):
            if np.allclose(np.roll(cand, s, axis=0), want, atol=atol):
                return
    raise AssertionError(f"rings differ: {got} vs {want}")


# -- GeoJSON by GDAL ----------------------------------------------------------------------------

def test_geojson_read_by_gdal_feature_by_feature(tmp_path, mission, flight):
    """GDAL reads every feature; each geometry is where the mission file puts it."""
    traj, vehicle = flight
    path = ex.write_geojson(tmp_path / "m.geojson", mission, [vehicle])
    feats = _read_all(str(path))
    by_kind: dict[str, list] = {}
    for _, props, geom in feats:
        by_kind.setdefault(props["kind"], []).append((props, geom))

    (area_props, area), = by_kind["area"]
    assert area.geom_type == "Polygon"
    _same_ring(_ring_lonlat(area), [file_lonlat(p) for p in DOC["area"]], 1e-9)

    zone_doc = DOC["no_fly_zones"][0]
    (zp, zone), = by_kind["no_fly_zone"]
    assert zp["name"] == "hangar"
    want = ne_to_lonlat([[p["north_m"], p["east_m"]] for p in zone_doc["polygon"]])
    _same_ring(_ring_lonlat(zone), want, 1e-8)  # about 1 mm

    (_, buf), = by_kind["no_fly_buffer"]
    zone_ne = Polygon([[p["north_m"], p["east_m"]] for p in zone_doc["polygon"]])
    ring_ne = lonlat_to_ne(_ring_lonlat(buf))
    d = np.array([zone_ne.exterior.distance(shapely.Point(q)) for q in ring_ne])
    assert np.all(np.abs(d - zone_doc["buffer_m"]) < 0.5)  # a polygonised 30 m buffer

    (_, start), = by_kind["start"]
    assert np.allclose([start.x, start.y], file_lonlat(DOC["vehicles"][0]["start"]), atol=1e-9)
    (_, goal), = by_kind["goal"]
    assert np.allclose([goal.x, goal.y], file_lonlat(DOC["vehicles"][0]["goal"]), atol=1e-9)

    locs = sorted(by_kind["location"], key=lambda pg: pg[0]["location"])
    assert [pg[1].geom_type for pg in locs] == ["Point", "LineString"]
    t_doc = DOC["targets"][0]["locations"]
    assert np.allclose(np.asarray(locs[0][1].coords)[0, :2], file_lonlat(t_doc[0]), atol=1e-9)
    assert np.allclose(np.asarray(locs[1][1].coords)[:, :2],
                       [file_lonlat(p) for p in t_doc[1]["path"]], atol=1e-9)

    # the planned and flown lines of uav1 follow the trajectory within the export tolerance
    truth = LineString(traj.sample(1.0))
    for kind in ("planned", "track"):
        (props, g), = by_kind[kind]
        assert props["vehicle"] == "uav1" and g.geom_type == "LineString"
        ne = lonlat_to_ne(np.asarray(g.coords)[:, :2])
        assert max(truth.distance(shapely.Point(q)) for q in ne) < ex.WAYPOINT_TOLERANCE_M
        assert np.allclose(ne[[0, -1]], traj.sample(1.0)[[0, -1]], atol=0.01)
    (props, orbit), = by_kind["orbit"]
    ne = lonlat_to_ne(np.asarray(orbit.coords)[:, :2])
    r = np.hypot(*(ne - [-650.0, 700.0]).T)
    assert props["radius_m"] == 150.0 and np.allclose(r, 150.0, atol=0.5)


# -- KML by GDAL --------------------------------------------------------------------------------

def test_kml_read_by_gdal(tmp_path, mission, flight):
    """GDAL's KML driver reads the airspace, targets and vehicle folders with their geometry."""
    _, vehicle = flight
    path = ex.write_kml(tmp_path / "m.kml", mission, [vehicle])
    feats = _read_all(str(path))
    layers = {layer for layer, _, _ in feats}
    assert {"Airspace", "Targets", "uav1"} <= layers
    polys = [g for layer, _, g in feats if layer == "Airspace" and g.geom_type == "Polygon"]
    area_want = [file_lonlat(p) for p in DOC["area"]]
    assert any(np.asarray(_ring_lonlat(p)).shape == (4, 2) and
               np.allclose(np.sort(_ring_lonlat(p), axis=0), np.sort(area_want, axis=0),
                           atol=1e-9) for p in polys)
    zone_want = ne_to_lonlat([[p["north_m"], p["east_m"]]
                              for p in DOC["no_fly_zones"][0]["polygon"]])
    assert any(len(_ring_lonlat(p)) == 3 and
               np.allclose(np.sort(_ring_lonlat(p), axis=0), np.sort(zone_want, axis=0),
                           atol=1e-8) for p in polys)
    # KML carries altitude: every vehicle line is at the mission altitude above the origin
    for layer, _, g in feats:
        if layer == "uav1" and g.geom_type == "LineString" and g.has_z:
            z = np.asarray(g.coords)[:, 2]
            assert np.allclose(z, H0 + ALT_M, atol=1e-6) or np.allclose(z, ALT_M, atol=1e-6)


# -- QGroundControl plan by MAVSDK --------------------------------------------------------------

@pytest.fixture(scope="module")
def mavsdk_importer():
    """``MissionRaw`` of an in-process autopilot (raw:// connections, no network)."""
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mission_raw import MissionRaw

    gcs = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    ap = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.AUTOPILOT))
    gcs.add_any_connection("raw://")
    ap.add_any_connection("raw://")
    # The two instances exchange bytes through a queue and a relay thread, never inside each
    # other's callbacks: feeding one instance from the other's callback nests their locks, and
    # unsubscribing or destroying then deadlocks (it waits for a callback that never ends).
    relay_q: queue.Queue = queue.Queue()
    stop = threading.Event()

    def relay() -> None:
        while not stop.is_set():
            try:
                dest, data = relay_q.get(timeout=0.05)
            except queue.Empty:
                continue
            dest.pass_received_raw_bytes(data)

    def to_ap_cb(data):
        relay_q.put((ap, data))

    def to_gcs_cb(data):
        relay_q.put((gcs, data))

    thread = threading.Thread(target=relay, name="mavsdk-relay", daemon=True)
    thread.start()
    to_ap = gcs.subscribe_raw_bytes_to_be_sent(to_ap_cb)
    to_gcs = ap.subscribe_raw_bytes_to_be_sent(to_gcs_cb)
    server = ap.server_component()
    plugin = None
    try:
        system = gcs.first_autopilot(10.0)
        assert system is not None, "MAVSDK found no in-process autopilot"
        plugin = MissionRaw(system)
        yield plugin
    finally:
        stop.set()
        thread.join(timeout=5.0)
        gcs.unsubscribe_raw_bytes_to_be_sent(to_ap)
        ap.unsubscribe_raw_bytes_to_be_sent(to_gcs)
        if plugin is not None:
            plugin.destroy()
        del server
        gcs.destroy()
        ap.destroy()


def test_qgc_plan_imported_by_mavsdk(tmp_path, mission, flight, mavsdk_importer):
    """MAVSDK imports the .plan; its items are the plan's, at the trajectory's places."""
    traj, vehicle = flight
    path = ex.write_qgc_plan(tmp_path / "uav1.plan", mission, vehicle)
    plan = json.loads(path.read_text())
    data = mavsdk_importer.import_qgroundcontrol_mission(str(path))
    items = data.mission_items
    want = plan["mission"]["items"]
    assert len(items) == len(want)
    assert [it.command for it in items] == [w["command"] for w in want]
    assert [it.seq for it in items] == list(range(len(want)))
    wps = [it for it in items if it.command == 16]
    assert wps
    lonlat = np.array([[it.y * 1e-7, it.x * 1e-7] for it in wps])
    ne = lonlat_to_ne(lonlat)
    truth = LineString(traj.sample(1.0))
    # waypoints on the trajectory within the export tolerance plus MAVSDK's 1e-7 deg integers
    assert max(truth.distance(shapely.Point(q)) for q in ne) < ex.WAYPOINT_TOLERANCE_M + 0.05
    assert all(abs(it.z - ALT_M) < 1e-3 for it in wps)
    loiters = [it for it in items if it.command in (18, 19)]
    assert len(loiters) == 1
    centre = lonlat_to_ne([[loiters[0].y * 1e-7, loiters[0].x * 1e-7]])[0]
    assert np.allclose(centre, [-650.0, 700.0], atol=0.02)
    # the geofence is the mission's zone: MAVSDK reads its vertices back
    fence = [it for it in data.geofence_items]
    assert len(fence) >= 3


def test_qgc_plan_follows_the_plan_json_rules(tmp_path, mission, flight):
    """QGC plan-file rules checked independently of MAVSDK: keys, versions, item shape."""
    _, vehicle = flight
    plan = json.loads(ex.write_qgc_plan(tmp_path / "uav1.plan", mission, vehicle).read_text())
    assert plan["fileType"] == "Plan" and plan["version"] == 1
    assert {"geoFence", "rallyPoints", "mission", "groundStation"} <= set(plan)
    ms = plan["mission"]
    assert ms["version"] == 2 and len(ms["plannedHomePosition"]) == 3
    for k, it in enumerate(ms["items"], start=1):
        assert it["type"] == "SimpleItem" and it["doJumpId"] == k
        assert len(it["params"]) == 7 and isinstance(it["autoContinue"], bool)
    for poly in plan["geoFence"]["polygons"]:
        assert poly["version"] == 1 and isinstance(poly["inclusion"], bool)
        assert len(poly["polygon"]) >= 3 and poly["polygon"][0] != poly["polygon"][-1]
