"""The mission file ``aerospline.mission/1`` (YAML or JSON): schema, loader and default mission.

The contract is docs/mission-format.md. Loading runs in two passes:

1. pydantic checks shape: required and unknown keys, types, NaN and infinity, ranges of single
   numbers (latitudes, probabilities, positive speeds, ...). Every failure is reported, each with
   its key path (``vehicles[1].start.lat_deg: must be in [-90, 90], got 123.0``).
2. :func:`parse_mission` checks meaning and builds the domain :class:`Mission`:
   positions (geographic ones need ``origin`` and are converted once, at the planning altitude,
   with :mod:`aerospline.io.geodesy`), polygons (open, at least 3 points, simple; shapely),
   unique ids, airframes (presets or parameter mappings), speed bands, and that every start, goal
   and probable location lies inside ``area`` and clear of every no-fly zone and its buffer. This
   pass stops at its first error.

Errors are :class:`MissionFileError` (an :class:`~aerospline.errors.InputError`); its ``errors``
attribute holds every message of the failing pass.
"""

from __future__ import annotations

import difflib
import json
import math
import os
import re
import types
import typing
from collections.abc import Mapping
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
)
from pydantic_core import PydanticCustomError
from shapely.geometry import LineString, Point, Polygon
from shapely.validation import explain_validity

from aerospline.errors import InputError
from aerospline.io import limits
from aerospline.io.geodesy import geodetic_to_ne, origin_from_deg
from aerospline.mission.spec import (
    Fault,
    GeoOrigin,
    Location,
    Mission,
    Network,
    NoFlyZone,
    Sensor,
    Separation,
    Target,
    Vehicle,
    Wind,
)
from aerospline.model import PRESETS, Airframe

__all__ = [
    "FORMAT",
    "MissionFile",
    "MissionFileError",
    "default_mission",
    "default_mission_text",
    "load_mission",
    "mission_json_schema",
    "parse_mission",
]

#: The value of the required ``format`` key.
FORMAT = "aerospline.mission/1"

_MAX_LISTED = 3  # errors spelled out in the one-line message


class MissionFileError(InputError):
    """A mission file that breaks the contract; ``errors`` lists every message found."""

    def __init__(self, errors: list[str]) -> None:
        self.errors: tuple[str, ...] = tuple(errors)
        head = "; ".join(self.errors[:_MAX_LISTED])
        more = len(self.errors) - _MAX_LISTED
        super().__init__(head + (f"; and {more} more" if more > 0 else ""))


# --------------------------------------------------------------------------------------------
# Pass 1: the pydantic schema
# --------------------------------------------------------------------------------------------

def _fmt(x: float) -> str:
    return f"{x:g}"


def _number(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
            hi_open: bool = False, description: str | None = None) -> Any:
    """A finite float type with an optional range, whose error says ``must be in [lo, hi]``."""
    if lo is not None and hi is not None:
        must = (f"must be in {'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}"
                f"{')' if hi_open else ']'}")
    elif lo is not None:
        must = f"must be {'>' if lo_open else '>='} {_fmt(lo)}"
    elif hi is not None:
        must = f"must be {'<' if hi_open else '<='} {_fmt(hi)}"
    else:
        must = ""

    def check(v: float) -> float:
        ok = True
        if lo is not None:
            ok = ok and (v > lo if lo_open else v >= lo)
        if hi is not None:
            ok = ok and (v < hi if hi_open else v <= hi)
        if not ok:
            raise PydanticCustomError("value_range", must)
        return v

    extra: dict[str, Any] = {}
    if lo is not None:
        extra["exclusiveMinimum" if lo_open else "minimum"] = lo
    if hi is not None:
        extra["exclusiveMaximum" if hi_open else "maximum"] = hi
    return Annotated[float, AfterValidator(check),
                     Field(json_schema_extra=extra or None, description=description)]


def _ranged(name: str, description: str | None = None) -> Any:
    """A finite float type with the range ``limits.RANGES[name]`` (the one input policy)."""
    r = limits.RANGES[name]
    return _number(r.lo, r.hi, lo_open=r.lo_open, hi_open=r.hi_open,
                   description=description or r.reason)


def _as_id(v: str) -> str:
    if limits.ID_PATTERN.fullmatch(v) is None:
        raise PydanticCustomError(
            "value_id", "must be an id of 1-32 letters, digits, '_' or '-' starting with a "
            "letter or digit")
    return v


def _as_label(v: str) -> str:
    if not v.strip() or len(v) > limits.LABEL_MAX_CHARS or not v.isprintable():
        raise PydanticCustomError(
            "value_label", f"must be a printable, non-blank name of at most "
            f"{limits.LABEL_MAX_CHARS} characters")
    return v


def _listed(item: Any, most: int, least: int = 0) -> Any:
    return Annotated[list[item], Field(min_length=least, max_length=most)]


_Lat = _number(-90.0, 90.0, description="WGS-84 latitude, degrees")
_Lon = _number(-180.0, 180.0, description="WGS-84 longitude, degrees")
_Coord = _ranged("coordinate_m", "local coordinate, m, within 1,000 km of the origin")
_Heading = _ranged("heading_deg")
_Airspeed = _ranged("airspeed_mps")
_Probability = _ranged("probability")
_Radius = _ranged("radius_m")
_Id = Annotated[str, AfterValidator(_as_id), Field(json_schema_extra={
    "pattern": f"^{limits.ID_PATTERN.pattern}$", "minLength": 1, "maxLength": 32})]
_Label = Annotated[str, AfterValidator(_as_label), Field(json_schema_extra={
    "minLength": 1, "maxLength": limits.LABEL_MAX_CHARS})]
_CONFIG = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)
_POSITION_ONE_OF = [{"required": ["lat_deg", "lon_deg"]}, {"required": ["north_m", "east_m"]}]


class _Model(BaseModel):
    model_config = _CONFIG


class PositionModel(_Model):
    """A position: geographic ``{lat_deg, lon_deg}`` or local ``{north_m, east_m}``."""

    model_config = ConfigDict(**_CONFIG, json_schema_extra={"anyOf": _POSITION_ONE_OF})

    lat_deg: _Lat | None = None
    lon_deg: _Lon | None = None
    north_m: _Coord | None = None
    east_m: _Coord | None = None


class StartModel(PositionModel):
    """A start pose: a position and the heading, degrees clockwise from north."""

    heading_deg: _Heading


class LocationModel(PositionModel):
    """A probable location: a sub-goal position, or ``{path: [...]}`` a traverse to fly along."""

    model_config = ConfigDict(**_CONFIG, json_schema_extra={
        "anyOf": _POSITION_ONE_OF + [{"required": ["path"]}]})

    path: Annotated[list[PositionModel], Field(min_length=2,
                    max_length=limits.MAX_POLYGON_POINTS)] | None = None


class OriginModel(_Model):
    """Geodetic origin of the local frame (x north, y east)."""

    lat_deg: _Lat
    lon_deg: _Lon
    height_m: _ranged("height_m") = 0.0


class ZoneModel(_Model):
    """A no-fly zone: a simple open polygon kept clear by ``buffer_m``."""

    name: _Label
    polygon: Annotated[list[PositionModel], Field(
        min_length=3, max_length=limits.MAX_POLYGON_POINTS)]
    buffer_m: _ranged("buffer_m") = 0.0


class WindModel(_Model):
    """Steady wind; ``from_deg`` is where it blows FROM, clockwise from north."""

    speed_mps: _ranged("wind_mps") = 0.0
    from_deg: _Heading = 0.0
    gust_mps: _ranged("gust_mps") = 0.0


class NetworkModel(_Model):
    """Link model; ``range_m: null`` is unlimited."""

    rate_hz: _ranged("rate_hz") = 5.0
    packet_loss: _Probability = 0.1
    range_m: _Radius | None = None


class SeparationModel(_Model):
    """Separation minima between the team's aircraft (docs/separation.md)."""

    horizontal_m: _Radius = 50.0
    vertical_m: _Radius = 15.0
    altitude_layers: bool = False


class SensorModel(_Model):
    """Circular sensor footprint and per-pass detection probability."""

    footprint_radius_m: _Radius = 150.0
    detection_probability: _Probability = 0.9


class AirframeModel(_Model):
    """Airframe parameters (Sec. 3); ``roll_control_derivative`` is derived when absent."""

    name: _Label | None = None
    speed_mps: _Airspeed
    min_speed_mps: _Airspeed
    max_speed_mps: _Airspeed
    max_bank_deg: _ranged("bank_deg")
    max_roll_rate_dps: _ranged("roll_rate_dps")
    roll_time_constant_s: _ranged("roll_time_constant_s")
    roll_control_derivative: _ranged("roll_control_derivative") | None = None


def _airframe_tag(v: Any) -> str | None:
    if isinstance(v, str):
        return "preset"
    if isinstance(v, Mapping) or isinstance(v, AirframeModel):
        return "mapping"
    return None


_AirframeField = Annotated[
    Union[Annotated[str, Tag("preset")], Annotated[AirframeModel, Tag("mapping")]],  # noqa: UP007
    Discriminator(_airframe_tag),
    Field(description=f"a preset name ({', '.join(sorted(PRESETS))}) or airframe parameters"),
]
_UNION_TAGS = {"preset", "mapping"}


class VehicleModel(_Model):
    """One aircraft: airframe, start pose, optional goal, time budget T_MAX and sensor."""

    id: _Id
    airframe: _AirframeField = "rascal"
    start: StartModel
    goal: PositionModel | None = None
    time_budget_s: _ranged("budget_s")
    sensor: SensorModel = SensorModel()
    altitude_m: _ranged("altitude_m") | None = None


class TargetModel(_Model):
    """A target: probable locations, simulation truth and the confirmation orbit time."""

    id: _Id
    locations: _listed(LocationModel, limits.MAX_LOCATIONS, 1)
    true_location: PositionModel | None = None
    confirm_orbit_s: _ranged("orbit_s") = 60.0


class FaultModel(_Model):
    """A simulated vehicle loss."""

    vehicle: _Id
    lost_at_s: _ranged("time_s")


class MissionFile(_Model):
    """An aerospline mission file (format ``aerospline.mission/1``)."""

    model_config = ConfigDict(**_CONFIG, title="aerospline mission")

    format: Literal["aerospline.mission/1"]
    name: _Label
    origin: OriginModel | None = None
    altitude_m: _ranged("altitude_m") = 120.0
    area: Annotated[list[PositionModel], Field(min_length=3,
                    max_length=limits.MAX_POLYGON_POINTS)]
    no_fly_zones: _listed(ZoneModel, limits.MAX_ZONES) = []
    wind: WindModel = WindModel()
    network: NetworkModel = NetworkModel()
    separation: SeparationModel = SeparationModel()
    vehicles: _listed(VehicleModel, limits.MAX_VEHICLES, 1)
    targets: _listed(TargetModel, limits.MAX_TARGETS, 1)
    faults: _listed(FaultModel, limits.MAX_VEHICLES) = []


def mission_json_schema() -> dict:
    """The JSON Schema (draft 2020-12) of ``aerospline.mission/1``, for editors."""
    schema = MissionFile.model_json_schema()
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://aerospline.invalid/schema/aerospline.mission-1.json",
        **schema,
        "description": ("An aerospline surveillance mission. Positions are {lat_deg, lon_deg} "
                        "(WGS-84, needs origin) or {north_m, east_m} (local frame, x north, "
                        "y east). Polygons are open and simple."),
    }


# --------------------------------------------------------------------------------------------
# Error formatting
# --------------------------------------------------------------------------------------------

def _key_path(loc: tuple) -> str:
    out = ""
    prev = None
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif prev == "airframe" and part in _UNION_TAGS:
            continue
        else:
            out += ("." if out else "") + str(part)
        prev = part
    return out or "mission"


def _got(value: Any) -> str:
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**80:
        return f"an integer of {len(str(abs(value)))} digits"
    return limits.got(value, 80)


def _model_at(loc: tuple) -> type[BaseModel] | None:
    """The schema model that holds the key at ``loc[-1]`` (to list allowed keys)."""
    model: Any = MissionFile
    for part in loc[:-1]:
        if isinstance(part, int) or part in _UNION_TAGS:
            continue
        field = model.model_fields.get(part) if isinstance(model, type) else None
        if field is None:
            return None
        model = _find_model(field.annotation)
        if model is None:
            return None
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def _find_model(tp: Any) -> type[BaseModel] | None:
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return tp
    origin = typing.get_origin(tp)
    if origin is Annotated:
        return _find_model(typing.get_args(tp)[0])
    if origin in (list, Union, types.UnionType):
        for arg in typing.get_args(tp):
            found = _find_model(arg)
            if found is not None:
                return found
    return None


def _format_error(err: Mapping[str, Any]) -> str:
    loc = tuple(err["loc"])
    path = _key_path(loc)
    kind = err["type"]
    value = err.get("input")
    ctx = err.get("ctx") or {}
    if kind == "missing":
        return f"{path}: is required but missing"
    if kind == "extra_forbidden":
        model = _model_at(loc)
        if model is None:
            return f"{path}: unknown key"
        allowed = list(model.model_fields)
        close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return f"{path}: unknown key{hint}; allowed keys are {', '.join(allowed)}"
    if kind in ("value_range", "value_id", "value_label"):
        return f"{path}: {err['msg']}, got {_got(value)}"
    if kind == "too_long":
        return (f"{path}: must hold at most {ctx.get('max_length')} items, got "
                f"{ctx.get('actual_length')}")
    if kind in ("finite_number",):
        return f"{path}: must be a finite number, got {_got(value)}"
    if kind in ("float_type", "float_parsing", "int_type"):
        return f"{path}: must be a number, got {_got(value)}"
    if kind in ("string_type", "str_type"):
        return f"{path}: must be a string, got {_got(value)}"
    if kind == "string_too_short":
        return f"{path}: must be a non-empty string, got {_got(value)}"
    if kind == "list_type":
        return f"{path}: must be a list, got {_got(value)}"
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return f"{path}: must be a mapping, got {_got(value)}"
    if kind == "too_short":
        n = ctx.get("min_length")
        what = "points" if loc and loc[-1] in ("area", "polygon", "path") else "items"
        return f"{path}: must have at least {n} {what}, got {len(value)}"
    if kind == "literal_error":
        return f"{path}: must be {ctx.get('expected')}, got {_got(value)}"
    if kind == "union_tag_not_found":
        return (f"{path}: must be a preset name ({', '.join(sorted(PRESETS))}) or a mapping of "
                f"airframe parameters, got {_got(value)}")
    return f"{path}: {err['msg'][:1].lower()}{err['msg'][1:]}, got {_got(value)}"


# --------------------------------------------------------------------------------------------
# Reading text
# --------------------------------------------------------------------------------------------

class _Loader(limits.BoundedComposer, yaml.SafeLoader):
    """Safe YAML that rejects duplicate keys, aliases and deep nesting, and reads ``1e3`` as a
    float (as JSON does)."""


def _construct_mapping(loader: _Loader, node: yaml.MappingNode) -> dict:
    loader.flatten_mapping(node)
    out: dict = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            duplicate = key in out
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"unhashable key {key!r}", key_node.start_mark) from None
        if duplicate:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
        out[key] = loader.construct_object(value_node, deep=True)
    return out


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def _parse_text(text: str, source: str) -> Any:
    """Parse mission text under the input policy: size, NUL, depth, no YAML aliases."""
    n_bytes = len(text.encode("utf-8", "surrogatepass"))
    if n_bytes > limits.MAX_BYTES["mission"]:
        raise MissionFileError([f"{source}: must be at most {limits.MAX_BYTES['mission']} "
                                f"bytes, got {n_bytes}"])
    try:
        limits.decode_text(text.encode("utf-8", "surrogatepass"), source)
    except InputError as exc:
        raise MissionFileError([str(exc)]) from None
    doc = _parse_json_or_yaml(text, source)
    try:
        limits.check_tree(doc, source)
    except InputError as exc:
        raise MissionFileError([str(exc)]) from None
    return doc


def _parse_json_or_yaml(text: str, source: str) -> Any:
    stripped = text.lstrip()
    if stripped.startswith("{") or stripped.startswith("["):
        try:
            limits.check_depth_json(text, source)
        except InputError as exc:
            raise MissionFileError([str(exc)]) from None
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            # JSON-looking text that json rejects may still be YAML flow style
            try:
                return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
            except yaml.YAMLError:
                raise MissionFileError([
                    f"{source}: must be valid JSON, got {exc.msg} at line {exc.lineno}, "
                    f"column {exc.colno}"]) from None
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise MissionFileError([f"{source}: must be valid YAML, got "
                                f"{' '.join(str(problem).split())}{where}"]) from None


def _read(source: str | os.PathLike | Mapping) -> tuple[Any, str]:
    if isinstance(source, Mapping):
        return source, "mission"
    if isinstance(source, os.PathLike) or (
        isinstance(source, str) and "\n" not in source and not source.lstrip().startswith("{")
    ):
        path = Path(source)
        try:
            text = limits.read_text(path, "mission", "mission")
        except InputError as exc:
            raise MissionFileError([str(exc)]) from None
        return _parse_text(text, path.name), path.name
    if isinstance(source, str):
        return _parse_text(source, "mission"), "mission"
    raise MissionFileError([f"mission: must be a path, YAML/JSON text or a mapping, "
                            f"got {type(source).__name__}"])


# --------------------------------------------------------------------------------------------
# Pass 2: meaning, and the domain Mission
# --------------------------------------------------------------------------------------------

def _fail(path: str, must: str, got: str) -> typing.NoReturn:
    raise MissionFileError([f"{path}: {must}, got {got}"])


def _ne_text(p: np.ndarray) -> str:
    return f"north_m={p[0]:.1f}, east_m={p[1]:.1f}"


class _Builder:
    """Turns a schema-valid :class:`MissionFile` into a checked :class:`Mission`."""

    def __init__(self, doc: MissionFile) -> None:
        self.doc = doc
        self.origin: GeoOrigin | None = None
        if doc.origin is not None:
            self.origin = origin_from_deg(doc.origin.lat_deg, doc.origin.lon_deg,
                                          doc.origin.height_m)
        self.area: Polygon | None = None
        self.zones: list[tuple[str, Polygon, float, str]] = []

    # positions ----------------------------------------------------------------------------
    def position(self, p: PositionModel, path: str) -> np.ndarray:
        geo = {k: getattr(p, k) for k in ("lat_deg", "lon_deg") if getattr(p, k) is not None}
        local = {k: getattr(p, k) for k in ("north_m", "east_m") if getattr(p, k) is not None}
        if geo and local:
            _fail(path, "must be either {lat_deg, lon_deg} or {north_m, east_m}, not both",
                  _got({**geo, **local}))
        if not geo and not local:
            _fail(path, "must give lat_deg and lon_deg, or north_m and east_m", "neither")
        if geo:
            for key, other in (("lat_deg", "lon_deg"), ("lon_deg", "lat_deg")):
                if key not in geo:
                    _fail(f"{path}.{key}", f"is required with {other}", "nothing")
            if self.origin is None:
                _fail(path, "geographic positions need a top-level 'origin' "
                      "{lat_deg, lon_deg}", "no origin")
            ne = geodetic_to_ne(p.lat_deg, p.lon_deg, self.origin,
                                altitude_m=self.doc.altitude_m)
            if not np.all(np.abs(ne) <= limits.COORD_LIMIT_M):
                _fail(path, f"must lie within {limits.COORD_LIMIT_M:g} m of the origin (the "
                      "local frame's validity)", f"north_m={ne[0]:.0f}, east_m={ne[1]:.0f}")
            return ne
        for key, other in (("north_m", "east_m"), ("east_m", "north_m")):
            if key not in local:
                _fail(f"{path}.{key}", f"is required with {other}", "nothing")
        return np.array([p.north_m, p.east_m], dtype=float)

    def points(self, ps: list[PositionModel], path: str) -> np.ndarray:
        return np.array([self.position(p, f"{path}[{i}]") for i, p in enumerate(ps)])

    def polygon(self, ps: list[PositionModel], path: str) -> tuple[np.ndarray, Polygon]:
        pts = self.points(ps, path)
        if np.array_equal(pts[0], pts[-1]):
            _fail(f"{path}[{len(ps) - 1}]",
                  "must not repeat the first point (polygons are open)", _ne_text(pts[-1]))
        poly = Polygon(pts)
        if not poly.is_valid or not poly.area > 0:
            reason = explain_validity(poly) if not poly.is_valid else "zero area"
            m = re.match(r"([A-Za-z -]+?)\s*\[\s*([-+0-9.eE]+)\s+([-+0-9.eE]+)\s*\]", reason)
            if m:
                reason = (f"{m.group(1).lower()} at north_m={float(m.group(2)):.1f}, "
                          f"east_m={float(m.group(3)):.1f}")
            _fail(path, "must be a simple polygon (not self-intersecting, non-zero area)", reason)
        return pts, poly

    # airspace -----------------------------------------------------------------------------
    def require_free(self, pts: np.ndarray, path: str, *, zones: bool = True) -> None:
        """``pts`` (a point (2,) or a path (n, 2)) must lie in the area and clear of zones."""
        assert self.area is not None
        is_path = pts.ndim == 2
        geom = LineString(pts) if is_path else Point(pts)
        if not self.area.covers(geom):
            if is_path:
                outside = [i for i, q in enumerate(pts) if not self.area.covers(Point(q))]
                got = (f"vertex {outside[0]} at {_ne_text(pts[outside[0]])} outside it" if outside
                       else "a segment that crosses its boundary")
            else:
                got = f"{_ne_text(pts)}, {self.area.exterior.distance(geom):.1f} m outside it"
            _fail(path, "must be inside area", got)
        if not zones:
            return
        for name, poly, buffer_m, zpath in self.zones:
            dist = poly.distance(geom)
            if geom.relate_pattern(poly, "T********") or dist < buffer_m:
                where = "inside it" if dist == 0 else f"{dist:.1f} m from it"
                what = "a path" if is_path else f"{_ne_text(pts)},"
                _fail(path, f"must be outside no-fly zone {name!r} ({zpath}) and its "
                      f"{_fmt(buffer_m)} m buffer", f"{what} {where}")

    # pieces -------------------------------------------------------------------------------
    def airframe(self, spec: str | AirframeModel, path: str, vehicle_id: str) -> Airframe:
        if isinstance(spec, str):
            if spec not in PRESETS:
                _fail(path, f"must be a preset ({', '.join(sorted(PRESETS))}) or a mapping of "
                      "airframe parameters", repr(spec))
            return PRESETS[spec]
        if not spec.min_speed_mps <= spec.max_speed_mps:
            _fail(f"{path}.min_speed_mps", f"must be <= max_speed_mps ({spec.max_speed_mps})",
                  repr(spec.min_speed_mps))
        if not spec.min_speed_mps <= spec.speed_mps <= spec.max_speed_mps:
            _fail(f"{path}.speed_mps", f"must be in [min_speed_mps, max_speed_mps] = "
                  f"[{spec.min_speed_mps}, {spec.max_speed_mps}]", repr(spec.speed_mps))
        try:
            return Airframe(
                name=spec.name or f"{vehicle_id}-airframe",
                speed_mps=spec.speed_mps,
                min_speed_mps=spec.min_speed_mps,
                max_speed_mps=spec.max_speed_mps,
                max_bank_rad=math.radians(spec.max_bank_deg),
                max_roll_rate_radps=math.radians(spec.max_roll_rate_dps),
                roll_time_constant_s=spec.roll_time_constant_s,
                roll_control_derivative=spec.roll_control_derivative,
            )
        except InputError as exc:  # Airframe names its fields "airframe.<field>"
            raise MissionFileError([f"{path.rsplit('.', 1)[0]}.{exc}"]) from None

    def reachable(self, v: VehicleModel, airframe: Airframe, start: np.ndarray,
                  goal: np.ndarray | None, vp: str) -> None:
        """The wind must leave the aircraft a ground speed, and the budget reach the goal."""
        wind = self.doc.wind.speed_mps
        if not wind < airframe.speed_mps:
            _fail("wind.speed_mps", f"must be below the airspeed of {v.id} "
                  f"({_fmt(airframe.speed_mps)} m/s): a wind at or above the airspeed leaves "
                  "no ground speed upwind", _fmt(wind))
        try:
            limits.check_gust(wind, self.doc.wind.gust_mps,
                              {v.id: airframe.min_speed_mps}, "wind.gust_mps")
        except InputError as exc:
            raise MissionFileError([str(exc)]) from None
        if goal is not None:
            straight_m = float(np.hypot(*(goal - start)))
            need_s = straight_m / (airframe.max_speed_mps + wind)
            if not v.time_budget_s >= need_s:
                _fail(f"{vp}.time_budget_s", f"must be >= {need_s:.1f} s (the straight "
                      f"{straight_m:.0f} m from start to goal at the top speed "
                      f"{_fmt(airframe.max_speed_mps)} m/s with the wind behind)",
                      _fmt(v.time_budget_s))

    @staticmethod
    def unique_ids(items: list, key: str, attr: str = "id") -> None:
        seen: dict[str, int] = {}
        for i, item in enumerate(items):
            value = getattr(item, attr)
            if value in seen:
                _fail(f"{key}[{i}].{attr}", "must be unique",
                      f"{value!r} (as {key}[{seen[value]}].{attr})")
            seen[value] = i

    def build(self) -> Mission:
        doc = self.doc
        area_ne_m, self.area = self.polygon(doc.area, "area")

        zones = []
        self.unique_ids(doc.no_fly_zones, "no_fly_zones", "name")
        for i, z in enumerate(doc.no_fly_zones):
            pts, poly = self.polygon(z.polygon, f"no_fly_zones[{i}].polygon")
            self.zones.append((z.name, poly, z.buffer_m, f"no_fly_zones[{i}]"))
            zones.append(NoFlyZone(z.name, pts, z.buffer_m))

        self.unique_ids(doc.vehicles, "vehicles")
        vehicles = []
        for i, v in enumerate(doc.vehicles):
            vp = f"vehicles[{i}]"
            airframe = self.airframe(v.airframe, f"{vp}.airframe", v.id)
            start = self.position(v.start, f"{vp}.start")
            self.require_free(start, f"{vp}.start")
            goal = None
            if v.goal is not None:
                goal = self.position(v.goal, f"{vp}.goal")
                self.require_free(goal, f"{vp}.goal")
            self.reachable(v, airframe, start, goal, vp)
            vehicles.append(Vehicle(
                id=v.id, airframe=airframe, start_ne_m=start,
                start_heading_rad=math.radians(v.start.heading_deg),
                time_budget_s=v.time_budget_s, goal_ne_m=goal,
                sensor=Sensor(v.sensor.footprint_radius_m, v.sensor.detection_probability),
                altitude_m=v.altitude_m,
            ))

        self.unique_ids(doc.targets, "targets")
        targets = []
        for i, t in enumerate(doc.targets):
            tp = f"targets[{i}]"
            locations = []
            for j, loc in enumerate(t.locations):
                lp = f"{tp}.locations[{j}]"
                if loc.path is not None:
                    if any(getattr(loc, k) is not None
                           for k in ("lat_deg", "lon_deg", "north_m", "east_m")):
                        _fail(lp, "must be either a position or {path: [...]}, not both",
                              "both")
                    path = self.points(loc.path, f"{lp}.path")
                    self.require_free(path, f"{lp}.path")
                    locations.append(Location(path))
                else:
                    pos = self.position(loc, lp)
                    self.require_free(pos, lp)
                    locations.append(Location.point(pos))
            truth = None
            if t.true_location is not None:
                truth = self.position(t.true_location, f"{tp}.true_location")
                self.require_free(truth, f"{tp}.true_location", zones=False)
            targets.append(Target(t.id, tuple(locations), truth, t.confirm_orbit_s))

        ids = [v.id for v in doc.vehicles]
        self.unique_ids(doc.faults, "faults", "vehicle")
        for i, f in enumerate(doc.faults):
            if f.vehicle not in ids:
                _fail(f"faults[{i}].vehicle", f"must be one of the vehicle ids {ids}",
                      repr(f.vehicle))
        faults = tuple(Fault(f.vehicle, f.lost_at_s) for f in doc.faults)

        return Mission(
            name=doc.name,
            area_ne_m=area_ne_m,
            vehicles=tuple(vehicles),
            targets=tuple(targets),
            zones=tuple(zones),
            wind=Wind(doc.wind.speed_mps, math.radians(doc.wind.from_deg), doc.wind.gust_mps),
            network=Network(doc.network.rate_hz, doc.network.packet_loss, doc.network.range_m),
            faults=faults,
            altitude_m=doc.altitude_m,
            origin=self.origin,
            separation=Separation(doc.separation.horizontal_m, doc.separation.vertical_m,
                                  doc.separation.altitude_layers),
        )


# --------------------------------------------------------------------------------------------
# Public entry points
# --------------------------------------------------------------------------------------------

def parse_mission(data: Any) -> Mission:
    """Check an already-parsed mission document (a mapping) and build the :class:`Mission`.

    Raises
    ------
    MissionFileError
        With every schema error (pass 1) or the first semantic error (pass 2), each naming
        its key path.
    """
    if not isinstance(data, Mapping):
        raise MissionFileError([f"mission: must be a mapping of keys, got {_got(data)}"])
    try:
        limits.check_tree(dict(data), "mission")
    except InputError as exc:
        raise MissionFileError([str(exc)]) from None
    if "format" not in data:
        raise MissionFileError([f"format: is required but missing (must be {FORMAT!r})"])
    if data["format"] != FORMAT:
        raise MissionFileError([f"format: must be {FORMAT!r}, got {_got(data['format'])}"])
    try:
        doc = MissionFile.model_validate(dict(data))
    except ValidationError as exc:
        raise MissionFileError([_format_error(e) for e in exc.errors()]) from None
    return _Builder(doc).build()


def load_mission(source: str | os.PathLike | Mapping) -> Mission:
    """Load a mission file (``aerospline.mission/1``, YAML or JSON) into a :class:`Mission`.

    Parameters
    ----------
    source : path, str or mapping
        A path (``Path`` or a one-line string), the YAML/JSON text itself (text containing a
        newline or starting with ``{``), or an already-parsed mapping.

    Raises
    ------
    MissionFileError
        An :class:`~aerospline.errors.InputError` whose message names the key path, e.g.
        ``vehicles[1].start.lat_deg: must be in [-90, 90], got 123.0``.
    """
    data, _ = _read(source)
    return parse_mission(data)


def default_mission_text() -> str:
    """The text of the embedded default mission (``aerospline/data/default_mission.yaml``)."""
    return resources.files("aerospline").joinpath("data/default_mission.yaml").read_text(
        encoding="utf-8")


@lru_cache(maxsize=1)
def default_mission() -> Mission:
    """The embedded default mission shared by every command (cached; Mission is immutable)."""
    return parse_mission(_parse_text(default_mission_text(), "default_mission.yaml"))
