"""The mission file aerospline.mission/1: schema, loader errors, default mission."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon

from aerospline.errors import InputError
from aerospline.io.geodesy import geodetic_to_ne, origin_from_deg
from aerospline.io.mission_file import (
    MissionFileError,
    default_mission,
    default_mission_text,
    load_mission,
    mission_json_schema,
    parse_mission,
)
from aerospline.mission.spec import (
    Location,
    LocationKind,
    Mission,
    Sensor,
    Target,
    Vehicle,
)
from aerospline.model import PRESETS, airframe_preset

DATA = Path(__file__).resolve().parents[1] / "data"
BAD = DATA / "bad"
MISSIONS = DATA / "missions"

# One broken file per failure of mission-format.md ("Errors a loader must give") and a few more;
# each names the key path (and, where the contract asks, the zone or the presets) its error must
# name.
BAD_FILES = {
    # unknown format, missing required keys, unknown keys
    "format_unknown": "format: must be 'aerospline.mission/1', got 'aerospline.mission/2'",
    "format_missing": "format: is required",
    "missing_name": "name: is required",
    "missing_budget": "vehicles[0].time_budget_s: is required",
    "unknown_key_top": "no_fly_zone: unknown key (did you mean 'no_fly_zones'?)",
    "unknown_key_nested": "vehicles[1].sensor.footprint_radius: unknown key",
    # NaN, infinity, latitude and longitude ranges
    "nan_value": "wind.speed_mps: must be a finite number, got nan",
    "infinite_value": "vehicles[0].time_budget_s: must be a finite number, got inf",
    "latitude_out_of_range": "vehicles[1].start.lat_deg: must be in [-90, 90], got 123.0",
    "longitude_out_of_range":
        "targets[0].locations[1].path[0].lon_deg: must be in [-180, 180], got 200.5",
    # geographic positions without origin
    "geographic_without_origin": "area[0]: geographic positions need a top-level 'origin'",
    # polygons
    "polygon_too_few_points": "no_fly_zones[0].polygon: must have at least 3 points, got 2",
    "polygon_self_intersecting": "area: must be a simple polygon",
    "polygon_closed": "area[4]: must not repeat the first point",
    # start, goal, locations outside the area or inside a zone with its buffer
    "start_outside_area": "vehicles[0].start: must be inside area",
    "goal_in_zone": "vehicles[1].goal: must be outside no-fly zone 'tower'",
    "location_in_zone_buffer": "targets[1].locations[0]: must be outside no-fly zone 'tower'",
    "traverse_leaves_area": "targets[0].locations[1].path: must be inside area",
    "traverse_crosses_zone": "targets[0].locations[1].path: must be outside no-fly zone 'tower'",
    # duplicate ids, non-positive numbers, speed band, bank, probabilities
    "duplicate_vehicle_id": "vehicles[1].id: must be unique, got 'uav1'",
    "duplicate_target_id": "targets[1].id: must be unique, got 'T1'",
    "speed_not_positive": "vehicles[0].airframe.speed_mps: must be in [1, 300], got 0",
    "budget_not_positive": "vehicles[0].time_budget_s: must be in [1, 1e+06], got -5",
    "radius_not_positive": "vehicles[0].sensor.footprint_radius_m: must be in (0, 100000], got 0",
    "buffer_negative": "no_fly_zones[0].buffer_m: must be in [0, 100000], got -10",
    "range_not_positive": "network.range_m: must be in (0, 100000], got 0",
    "min_speed_above_max": "vehicles[0].airframe.min_speed_mps: must be <= max_speed_mps",
    "speed_outside_band": "vehicles[0].airframe.speed_mps: must be in [min_speed_mps,",
    "bank_out_of_range": "vehicles[0].airframe.max_bank_deg: must be in (0, 80), got 85",
    "probability_out_of_range":
        "vehicles[0].sensor.detection_probability: must be in [0, 1], got 1.2",
    "packet_loss_out_of_range": "network.packet_loss: must be in [0, 1], got -0.1",
    # airframe presets
    "unknown_preset": "vehicles[1].airframe: must be a preset (",
    "airframe_not_mapping": "vehicles[1].airframe: must be a preset name (",
    # positions, faults, text
    "position_mixed": "targets[1].locations[0]: must be either {lat_deg, lon_deg} or",
    "position_half": "vehicles[0].start.lon_deg: is required with lat_deg",
    "fault_unknown_vehicle": "faults[0].vehicle: must be one of the vehicle ids",
    "yaml_syntax": "mission_yaml_syntax.yaml: must be valid YAML",
    "duplicate_key": "duplicate key 'name' at line 4",
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_file_names_its_key_path(name):
    """Each deliberately broken file fails with an InputError naming its key path."""
    with pytest.raises(InputError) as info:
        load_mission(BAD / f"mission_{name}.yaml")
    assert BAD_FILES[name] in str(info.value)
    assert "\n" not in str(info.value)


def test_every_bad_mission_file_is_in_the_table():
    """No broken mission fixture (tests/data/bad/mission_*.yaml) goes untested."""
    files = {p.stem.removeprefix("mission_") for p in BAD.glob("mission_*.yaml")}
    assert files == set(BAD_FILES)


def test_contract_example_message_exactly():
    """The message of the contract's own example is reproduced character for character."""
    with pytest.raises(MissionFileError) as info:
        load_mission(BAD / "mission_latitude_out_of_range.yaml")
    assert info.value.errors == ("vehicles[1].start.lat_deg: must be in [-90, 90], got 123.0",)


def test_unknown_preset_lists_the_presets():
    """An unknown airframe preset's message lists every preset."""
    with pytest.raises(InputError) as info:
        load_mission(BAD / "mission_unknown_preset.yaml")
    assert all(name in str(info.value) for name in PRESETS)


def test_all_schema_errors_are_reported():
    """Several schema errors are all collected, each with its own key path."""
    data = yaml.safe_load((MISSIONS / "local_two_uav.yaml").read_text())
    data["vehicles"][0]["time_budget_s"] = -1
    data["vehicles"][1]["sensor"] = {"detection_probability": 2}
    data["wind"]["gust"] = 3
    del data["name"]
    with pytest.raises(MissionFileError) as info:
        parse_mission(data)
    errors = info.value.errors
    assert len(errors) == 4
    for path in ("name:", "wind.gust:", "vehicles[0].time_budget_s:",
                 "vehicles[1].sensor.detection_probability:"):
        assert any(e.startswith(path) for e in errors), (path, errors)
    assert str(info.value).count(";") >= 3


def test_not_a_mapping():
    """A document that is not a mapping is rejected with a clear message."""
    with pytest.raises(InputError, match="mission: must be a mapping"):
        load_mission("- a\n- b\n")


def test_missing_file_is_input_error(tmp_path):
    """A path that does not exist is an InputError naming the path."""
    with pytest.raises(InputError, match="must be an existing file"):
        load_mission(tmp_path / "nope.yaml")


# ----------------------------------------------------------------------------------------------
# Valid missions
# ----------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def local_mission() -> Mission:
    return load_mission(MISSIONS / "local_two_uav.yaml")


def test_local_mission_values(local_mission):
    """A local-frame file maps to SI/radian domain values with defaults filled in."""
    m = local_mission
    assert m.origin is None and m.altitude_m == 100
    assert m.area_ne_m.shape == (4, 2) and m.area_ne_m[0].tolist() == [-1000, -1000]
    uav1, uav2 = m.vehicles
    assert uav1.airframe.name == "trainer"
    assert uav1.airframe.max_bank_rad == pytest.approx(math.radians(35))
    assert uav1.airframe.max_roll_rate_radps == pytest.approx(math.radians(50))
    assert uav1.start_heading_rad == pytest.approx(math.pi / 2)
    assert uav1.goal_ne_m is None and uav1.sensor == Sensor(120, 0.8)
    assert uav2.airframe == airframe_preset("rascal")
    assert uav2.sensor == Sensor() and uav2.goal_ne_m.tolist() == [-800, -700]
    t1, t2 = m.targets
    assert [loc.kind for loc in t1.locations] == [LocationKind.POINT, LocationKind.TRAVERSE]
    assert t1.locations[1].length_m == pytest.approx(800)
    assert t1.true_location_ne_m.tolist() == [300, 600] and t1.confirm_orbit_s == 45
    assert t2.true_location_ne_m is None and t2.confirm_orbit_s == 60
    assert m.zones[0].name == "tower" and m.zones[0].buffer_m == 50
    assert m.wind.from_rad == pytest.approx(math.pi / 2)
    assert np.allclose(m.wind.vector_ne_mps, [0, -4])  # from the east blows west
    assert (m.network.rate_hz, m.network.packet_loss, m.network.range_m) == (10, 0.05, 5000)
    assert m.faults[0].vehicle == "uav2" and m.faults[0].lost_at_s == 300
    assert m.vehicle_ids == ("uav1", "uav2") and m.target_ids == ("T1", "T2")


def test_domain_arrays_are_read_only(local_mission):
    """Positions in a loaded Mission cannot be modified in place."""
    with pytest.raises(ValueError):
        local_mission.area_ne_m[0, 0] = 5.0
    with pytest.raises(ValueError):
        local_mission.targets[0].locations[0].path_ne_m[0, 0] = 5.0


def test_yaml_and_json_give_the_same_mission(local_mission):
    """The same keys written as JSON load to the same mission as the YAML file."""
    data = yaml.safe_load((MISSIONS / "local_two_uav.yaml").read_text())
    from_json = load_mission(json.dumps(data, indent=1))
    assert np.array_equal(from_json.area_ne_m, local_mission.area_ne_m)
    assert from_json.vehicles[0].airframe == local_mission.vehicles[0].airframe
    assert np.array_equal(from_json.targets[0].locations[1].path_ne_m,
                          local_mission.targets[0].locations[1].path_ne_m)


def test_geographic_mission_converts_at_altitude():
    """Geographic positions are converted once with pymap3d at the planning altitude."""
    m = load_mission(MISSIONS / "geo_one_uav.json")
    origin = origin_from_deg(35.76, -120.80)
    assert m.origin == origin
    expected = geodetic_to_ne(35.752, -120.808, origin, altitude_m=120.0)
    assert np.allclose(m.vehicles[0].start_ne_m, expected, atol=1e-9)
    assert m.vehicles[0].start_ne_m[0] < -800 and m.vehicles[0].start_ne_m[1] < -700
    assert m.zones[0].vertices_ne_m[0].tolist() == [-100, -100]  # local positions mix in
    assert m.wind.gust_mps == 0 and m.network.range_m is None and m.faults == ()


def test_exponent_floats_in_yaml():
    """YAML numbers like 1e3 read as floats, as they would in JSON."""
    text = (MISSIONS / "local_two_uav.yaml").read_text().replace(
        "time_budget_s: 700", "time_budget_s: 7e2")
    assert load_mission(text).vehicles[1].time_budget_s == 700.0


def test_traverse_may_touch_buffer_edge_but_not_enter():
    """A location exactly at buffer distance is accepted; 1 m closer is rejected."""
    data = yaml.safe_load((MISSIONS / "local_two_uav.yaml").read_text())
    data["targets"][1]["locations"] = [{"north_m": 200, "east_m": 350}]
    parse_mission(data)
    data["targets"][1]["locations"] = [{"north_m": 200, "east_m": 349}]
    with pytest.raises(InputError, match=re.escape("targets[1].locations[0]") + ".*'tower'"):
        parse_mission(data)


@settings(deadline=None, max_examples=25)
@given(lat=st.floats(-200, 200, allow_nan=False))
def test_latitude_range_invariant(lat):
    """Any origin latitude in [-90, 90] passes the range check; anything else names origin."""
    data = yaml.safe_load((MISSIONS / "local_two_uav.yaml").read_text())
    data["origin"] = {"lat_deg": lat, "lon_deg": 10.0}
    if -90 <= lat <= 90:
        assert parse_mission(data).origin.lat_rad == pytest.approx(math.radians(lat))
    else:
        with pytest.raises(InputError, match=re.escape("origin.lat_deg: must be in [-90, 90]")):
            parse_mission(data)


# ----------------------------------------------------------------------------------------------
# The embedded default mission
# ----------------------------------------------------------------------------------------------

def test_default_mission_contents():
    """The default mission: two Rascals, three targets (one traverse), a buffered zone, NE wind."""
    m = default_mission()
    assert m is default_mission()  # cached: one immutable object shared by every command
    assert m.origin is not None
    assert math.degrees(m.origin.lat_rad) == pytest.approx(35.76, abs=0.05)
    assert math.degrees(m.origin.lon_rad) == pytest.approx(-120.80, abs=0.05)
    assert [v.airframe.name for v in m.vehicles] == ["rascal", "rascal"]
    assert len(m.targets) == 3 and all(len(t.locations) >= 3 for t in m.targets)
    kinds = [loc.kind for t in m.targets for loc in t.locations]
    assert kinds.count(LocationKind.TRAVERSE) == 1
    assert len(m.zones) == 1 and m.zones[0].buffer_m > 0
    assert m.wind.speed_mps == 6 and m.wind.from_rad == pytest.approx(math.pi / 4)
    span = m.area_ne_m.max(axis=0) - m.area_ne_m.min(axis=0)
    assert np.all((span > 6000) & (span < 8000))
    for v in m.vehicles:
        assert 1500 <= v.time_budget_s <= 1800 and v.goal_ne_m is not None


def test_default_mission_is_clear_of_the_zone_and_truth_is_findable():
    """Independently of the loader: locations clear of the buffered zone; truth within footprint."""
    m = default_mission()
    area = Polygon(m.area_ne_m)
    zone = Polygon(m.zones[0].vertices_ne_m).buffer(m.zones[0].buffer_m)
    for t in m.targets:
        for loc in t.locations:
            geom = Point(loc.path_ne_m[0]) if len(loc.path_ne_m) == 1 else LineString(
                loc.path_ne_m)
            assert area.contains(geom) and not zone.intersects(geom)
        assert t.true_location_ne_m is not None
        nearest = min(LineString(loc.path_ne_m).distance(Point(t.true_location_ne_m))
                      if len(loc.path_ne_m) > 1 else
                      float(np.linalg.norm(loc.path_ne_m[0] - t.true_location_ne_m))
                      for loc in t.locations)
        assert nearest < 0.5 * m.vehicles[0].sensor.footprint_radius_m
    for v in m.vehicles:
        assert area.contains(Point(v.start_ne_m)) and not zone.contains(Point(v.start_ne_m))


def test_default_mission_text_is_the_packaged_file():
    """default_mission_text() is YAML of format aerospline.mission/1."""
    assert yaml.safe_load(default_mission_text())["format"] == "aerospline.mission/1"


# ----------------------------------------------------------------------------------------------
# JSON Schema and domain objects
# ----------------------------------------------------------------------------------------------

def test_json_schema_reflects_the_contract():
    """The JSON Schema names the contract keys, forbids unknown keys and bounds latitudes."""
    schema = mission_json_schema()
    assert schema["$schema"].startswith("https://json-schema.org/")
    assert set(schema["required"]) == {"format", "name", "area", "vehicles", "targets"}
    assert schema["additionalProperties"] is False
    assert schema["properties"]["format"]["const"] == "aerospline.mission/1"
    pos = schema["$defs"]["PositionModel"]
    lat = next(a for a in pos["properties"]["lat_deg"]["anyOf"] if a.get("type") == "number")
    assert (lat["minimum"], lat["maximum"]) == (-90, 90)
    assert {"required": ["lat_deg", "lon_deg"]} in pos["anyOf"]
    bank = schema["$defs"]["AirframeModel"]["properties"]["max_bank_deg"]
    assert (bank["exclusiveMinimum"], bank["exclusiveMaximum"]) == (0, 80)
    json.dumps(schema)


def test_domain_objects_check_their_input():
    """Domain dataclasses reject bad values at construction, naming the field."""
    rascal = airframe_preset("rascal")
    with pytest.raises(InputError, match="time_budget_s: must be > 0"):
        Vehicle("u", rascal, [0.0, 0.0], 0.0, 0.0)
    with pytest.raises(InputError, match="start_ne_m: must have shape"):
        Vehicle("u", rascal, [0.0, 0.0, 0.0], 0.0, 10.0)
    with pytest.raises(InputError, match="detection_probability: must be in"):
        Sensor(100.0, 1.5)
    with pytest.raises(InputError, match="locations"):
        Target("T", ())
    assert Vehicle("u", rascal, [0, 0], 3 * math.pi / 2, 10.0).start_heading_rad == \
        pytest.approx(-math.pi / 2)
    assert Location.point([1.0, 2.0]).end_ne_m.tolist() == [1.0, 2.0]


# -- separation and per-vehicle altitude ------------------------------------------------------

def _doc_with(**extra):
    doc = yaml.safe_load(default_mission_text())
    doc.update(extra)
    return doc


def test_separation_and_altitudes_default_to_documented_values():
    m = parse_mission(_doc_with())
    assert (m.separation.horizontal_m, m.separation.vertical_m) == (50.0, 15.0)
    assert m.separation.altitude_layers is False
    assert all(v.altitude_m is None for v in m.vehicles)
    assert m.altitude_of("uav1") == m.altitude_m == 120.0


def test_separation_and_vehicle_altitude_are_read():
    doc = _doc_with(separation={"horizontal_m": 80, "vertical_m": 20, "altitude_layers": True})
    doc["vehicles"][1]["altitude_m"] = 150
    m = parse_mission(doc)
    assert (m.separation.horizontal_m, m.separation.vertical_m) == (80.0, 20.0)
    assert m.separation.altitude_layers is True
    assert m.altitude_of("uav2") == 150.0 and m.altitude_of("uav1") == 120.0
    schema = mission_json_schema()
    text = json.dumps(schema)
    assert "horizontal_m" in text and "altitude_layers" in text


@pytest.mark.parametrize("patch,message", [
    ({"separation": {"horizontal_m": 0}}, "separation.horizontal_m"),
    ({"separation": {"vertical_m": -5}}, "separation.vertical_m"),
    ({"separation": {"horizontal": 50}}, "separation.horizontal: unknown key"),
])
def test_bad_separation_names_its_key_path(patch, message):
    with pytest.raises(MissionFileError) as info:
        parse_mission(_doc_with(**patch))
    assert message in str(info.value)


def test_bad_vehicle_altitude_names_its_key_path():
    doc = _doc_with()
    doc["vehicles"][0]["altitude_m"] = 0
    with pytest.raises(MissionFileError) as info:
        parse_mission(doc)
    assert "vehicles[0].altitude_m" in str(info.value)
