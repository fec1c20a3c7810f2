"""Geographic exports of a mission and its flights: GeoJSON, KML and QGroundControl plans.

Three writers, all pure (no plotting, no network), all driven by plain inputs so they do not
depend on how the mission was flown:

- ``mission.geojson`` — RFC 7946: WGS-84, positions ``[lon, lat]``, polygons closed with the
  exterior ring counter-clockwise (the right-hand rule of RFC 7946 §3.1.6).
- ``mission.kml`` — KML 2.2 (``http://www.opengis.net/kml/2.2``) for Google Earth: coordinates
  ``lon,lat,alt``, closed outer rings (counter-clockwise, as the KML reference asks), one line
  style per vehicle; flight lines are ``relativeToGround`` at the planning altitude, areas and
  points are clamped to the ground.
- ``<vehicle>.plan`` — a QGroundControl plan (fileType "Plan", version 1): NAV_WAYPOINT items
  whose polyline stays within ``tolerance_m`` (5 m) of the trajectory, a LOITER item per orbit,
  DO_CHANGE_SPEED for the cruise speed, a geofence (the area as the inclusion polygon, each zone
  an exclusion polygon; polygons NOT closed, as QGC stores them) and rally points. Positions are
  ``[lat, lon]`` / ``[lat, lon, alt]`` and ``params[4..6]`` are lat, lon, alt.

Altitudes: the mission flies at ``Mission.altitude_m`` above its origin. The QGC items use
frame 3 (global, altitude relative to home) with home at the origin, so their altitude is
``altitude_m``; KML lines are relative to the ground at ``altitude_m`` (the file's origin
height is often 0, which would bury "absolute" lines under real terrain).

Waypoint selection (the ``tolerance_m`` bound): the trajectory is sampled every ``h`` metres
(``h = 0.5`` m by default) and simplified by Douglas–Peucker with tolerance ``tolerance_m - h``.
Every sample is then within ``tolerance_m - h`` of the waypoint polyline and every curve point
within ``h / 2`` of a sample, so the curve stays within ``tolerance_m`` of the polyline (the
distance to a set is 1-Lipschitz). Coordinates are written with 8 decimals of a degree (about
1 mm). :func:`polyline_distance_m` measures the result; the tests measure it back from the file.

Antimeridian crossings are not split (RFC 7946 §3.1.9); a mission a few kilometres wide only
meets one if it straddles 180° longitude.
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum, IntEnum
from pathlib import Path

import numpy as np

from aerospline.errors import InputError
from aerospline.io.geodesy import ne_to_geodetic, origin_to_deg
from aerospline.mission.spec import LocationKind, Mission
from aerospline.spline import Trajectory

__all__ = [
    "DetectionExport",
    "Firmware",
    "TrajectorySpan",
    "LoiterCommand",
    "OrbitExport",
    "VehicleExport",
    "geojson_document",
    "kml_document",
    "plan_file_name",
    "polyline_distance_m",
    "qgc_plan",
    "simplify_polyline",
    "waypoint_path_ne_m",
    "exports_from_result",
    "write_all",
    "write_exports",
    "write_geojson",
    "write_kml",
    "write_qgc_plan",
]

KML_NS = "http://www.opengis.net/kml/2.2"
#: Decimal places of a degree written to every file (1e-8 deg is about 1.1 mm).
COORD_DECIMALS = 8
#: Default waypoint tolerance of the QGC plans, m.
WAYPOINT_TOLERANCE_M = 5.0
#: Default spacing of the dense trajectory samples the waypoints are chosen from, m.
SAMPLE_SPACING_M = 0.5
#: Legs that meet closer than this share one waypoint, m.
JUNCTION_M = 0.5

# MAVLink command and frame numbers (common.xml)
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_TURNS = 18
MAV_CMD_NAV_LOITER_TIME = 19
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_MISSION = 2               # a command without a position (DO_* items)
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3   # lat, lon in degrees, altitude relative to home
MAV_TYPE_FIXED_WING = 1

# RGB colours cycled over the vehicles (KML styles, GeoJSON "stroke" hints)
_PALETTE = ("1f77b4", "d62728", "2ca02c", "9467bd", "ff7f0e", "8c564b", "e377c2", "17becf")


class Firmware(IntEnum):
    """MAV_AUTOPILOT value written as the plan's ``firmwareType``."""

    GENERIC = 0
    ARDUPILOT = 3
    PX4 = 12


class LoiterCommand(Enum):
    """Which MAVLink loiter item stands for an orbit."""

    TIME = MAV_CMD_NAV_LOITER_TIME
    TURNS = MAV_CMD_NAV_LOITER_TURNS


# -- plain inputs -------------------------------------------------------------------------------

def _finite(value, fld: str, *, positive: bool = False, non_negative: bool = False) -> float:
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    if not (ok and math.isfinite(float(value))):
        raise InputError(f"{fld}: must be a finite number, got {value!r}")
    v = float(value)
    if positive and not v > 0:
        raise InputError(f"{fld}: must be > 0, got {v!r}")
    if non_negative and not v >= 0:
        raise InputError(f"{fld}: must be >= 0, got {v!r}")
    return v


def _ne_array(value, fld: str, *, min_points: int = 1) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{fld}: must be (north_m, east_m) points, got {value!r}") from None
    if arr.shape == (2,):
        arr = arr[None, :]
    if not (arr.ndim == 2 and arr.shape[1] == 2 and arr.shape[0] >= min_points):
        raise InputError(f"{fld}: must have shape (n, 2) with n >= {min_points}, "
                         f"got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{fld}: must be finite, got NaN or inf")
    return arr


@dataclass(frozen=True, eq=False)
class OrbitExport:
    """A confirmation orbit (Sec. 2): a circle flown around ``center_ne_m`` for ``duration_s``.

    Parameters
    ----------
    center_ne_m : array (2,)
        Orbit centre (north_m, east_m), usually the detected target.
    radius_m : float
        Orbit radius, m (> 0).
    duration_s : float
        Time spent on the orbit, s (>= 0).
    speed_mps : float or None
        Speed on the orbit, m/s (> 0); only needed for LOITER_TURNS (turns = V t / (2 pi r)).
    clockwise : bool
        Turn direction seen from above (a right turn is clockwise).
    target_id : str or None
        The target being confirmed.
    start_s : float or None
        Mission time the orbit starts, s.
    """

    center_ne_m: np.ndarray
    radius_m: float
    duration_s: float
    speed_mps: float | None = None
    clockwise: bool = True
    target_id: str | None = None
    start_s: float | None = None

    def __post_init__(self) -> None:
        c = _ne_array(self.center_ne_m, "orbit.center_ne_m")
        if c.shape[0] != 1:
            raise InputError(f"orbit.center_ne_m: must be one point, got shape {c.shape}")
        object.__setattr__(self, "center_ne_m", c[0])
        object.__setattr__(self, "radius_m", _finite(self.radius_m, "orbit.radius_m",
                                                     positive=True))
        object.__setattr__(self, "duration_s", _finite(self.duration_s, "orbit.duration_s",
                                                       non_negative=True))
        if self.speed_mps is not None:
            object.__setattr__(self, "speed_mps", _finite(self.speed_mps, "orbit.speed_mps",
                                                          positive=True))
        if self.start_s is not None:
            st = self.start_s
            known = isinstance(st, (int, float, np.floating)) and math.isfinite(st)
            object.__setattr__(self, "start_s", float(st) if known else None)  # NaN: unknown

    def circle_ne_m(self, n: int = 72) -> np.ndarray:
        """``n + 1`` points on the circle, first repeated last, in flying order, (n+1, 2)."""
        a = np.linspace(0.0, 2 * np.pi, n + 1)
        # heading-like angle clockwise from north: north = cos, east = sin turns clockwise
        if not self.clockwise:
            a = -a
        ring = self.center_ne_m + self.radius_m * np.stack([np.cos(a), np.sin(a)], axis=1)
        ring[-1] = ring[0]
        return ring


@dataclass(frozen=True, eq=False)
class DetectionExport:
    """A target detection: ``vehicle_id`` saw ``target_id`` at ``pos_ne_m`` at ``time_s``.

    ``range_m`` (vehicle to target, m) and ``confirmed_s`` (mission time of confirmation, s)
    are optional; NaN is read as unknown.
    """

    time_s: float
    vehicle_id: str
    target_id: str
    pos_ne_m: np.ndarray
    range_m: float | None = None
    confirmed_s: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", _finite(self.time_s, "detection.time_s"))
        for name in ("range_m", "confirmed_s"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float, np.floating))
                                      and math.isfinite(v)):
                object.__setattr__(self, name, None)   # NaN: not (yet) known
        p = _ne_array(self.pos_ne_m, "detection.pos_ne_m")
        if p.shape[0] != 1:
            raise InputError(f"detection.pos_ne_m: must be one point, got shape {p.shape}")
        object.__setattr__(self, "pos_ne_m", p[0])


@dataclass(frozen=True, eq=False)
class TrajectorySpan:
    """The part of ``trajectory`` between arc lengths ``start_m`` and ``end_m`` (what was flown).

    ``end_m`` None means to the end; both are clipped to [0, trajectory.length_m].
    """

    trajectory: Trajectory
    start_m: float = 0.0
    end_m: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.trajectory, Trajectory):
            raise InputError(f"span.trajectory: must be a Trajectory, "
                             f"got {type(self.trajectory).__name__}")
        total = self.trajectory.length_m
        s0 = min(max(_finite(self.start_m, "span.start_m"), 0.0), total)
        s1 = total if self.end_m is None else min(max(_finite(self.end_m, "span.end_m"), s0),
                                                  total)
        object.__setattr__(self, "start_m", s0)
        object.__setattr__(self, "end_m", s1)

    @property
    def length_m(self) -> float:
        return self.end_m - self.start_m

    def sample(self, spacing_m: float) -> np.ndarray:
        """Points (n, 2) at most ``spacing_m`` apart along the span, ends included."""
        n = max(2, int(np.ceil(self.length_m / spacing_m)) + 1)
        return self.trajectory.position_at_length(np.linspace(self.start_m, self.end_m, n))


Leg = Trajectory | TrajectorySpan | np.ndarray | OrbitExport


@dataclass(frozen=True, eq=False)
class VehicleExport:
    """What one vehicle contributes to the exports.

    Parameters
    ----------
    vehicle_id : str
        A vehicle of the mission.
    track_ne_m : array (n, 2) or None
        Flown positions (simulation log), (north_m, east_m).
    planned : sequence of Trajectory
        Planned trajectories in the order they were issued (GeoJSON/KML lines).
    legs : sequence of Trajectory, TrajectorySpan, array (n, 2) or OrbitExport
        What the QGC plan flies, in order: trajectories, spans of them and dense paths become
        waypoints, orbits become loiter items. Empty: the planned trajectories in order.
    orbits : sequence of OrbitExport
        Orbits to draw (GeoJSON/KML); empty: the orbits among ``legs``.
    planned_properties : sequence of dict
        Extra JSON-ready properties of each planned line (e.g. phase, kind, target, start_s),
        one mapping per entry of ``planned``, or empty.
    """

    vehicle_id: str
    track_ne_m: np.ndarray | None = None
    planned: tuple[Trajectory, ...] = ()
    legs: tuple[Leg, ...] = ()
    orbits: tuple[OrbitExport, ...] = field(default=())
    planned_properties: tuple[dict, ...] = ()

    def __post_init__(self) -> None:
        vid = self.vehicle_id
        if self.track_ne_m is not None:
            object.__setattr__(self, "track_ne_m",
                               _ne_array(self.track_ne_m, f"vehicle {vid!r}.track_ne_m"))
        planned = tuple(self.planned)
        for k, t in enumerate(planned):
            if not isinstance(t, Trajectory):
                raise InputError(f"vehicle {vid!r}.planned[{k}]: must be a Trajectory, "
                                 f"got {type(t).__name__}")
        legs = []
        for k, leg in enumerate(self.legs):
            if isinstance(leg, (Trajectory, TrajectorySpan, OrbitExport)):
                legs.append(leg)
            else:
                legs.append(_ne_array(leg, f"vehicle {vid!r}.legs[{k}]", min_points=1))
        if not legs:
            legs = list(planned)
        orbits = tuple(self.orbits) or tuple(x for x in legs if isinstance(x, OrbitExport))
        for k, o in enumerate(orbits):
            if not isinstance(o, OrbitExport):
                raise InputError(f"vehicle {vid!r}.orbits[{k}]: must be an OrbitExport, "
                                 f"got {type(o).__name__}")
        props = tuple(dict(x) for x in self.planned_properties)
        if props and len(props) != len(planned):
            raise InputError(f"vehicle {vid!r}.planned_properties: must have one mapping per "
                             f"planned trajectory ({len(planned)}), got {len(props)}")
        object.__setattr__(self, "planned_properties", props or tuple({} for _ in planned))
        object.__setattr__(self, "planned", planned)
        object.__setattr__(self, "legs", tuple(legs))
        object.__setattr__(self, "orbits", orbits)


# -- kernels ------------------------------------------------------------------------------------

def _segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (n,) of ``points`` (n, 2) to the segment a-b."""
    ab = b - a
    den = float(ab @ ab)
    if den == 0.0:
        return np.linalg.norm(points - a, axis=1)
    t = np.clip((points - a) @ ab / den, 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def simplify_polyline(points_ne_m, tolerance_m: float) -> np.ndarray:
    """Douglas–Peucker: indices of the points kept so every point is within the tolerance.

    Parameters
    ----------
    points_ne_m : array (n, 2)
        Polyline vertices, m.
    tolerance_m : float
        Largest distance, m (>= 0), of any dropped vertex to the kept polyline (segment
        distance, so closed loops and reversals are handled).

    Returns
    -------
    ndarray of int, increasing, first 0 and last n - 1 (a single point gives ``[0]``).

    Examples
    --------
    >>> simplify_polyline([[0, 0], [1, 0.1], [2, 0], [3, 5]], 0.5).tolist()
    [0, 2, 3]
    >>> simplify_polyline([[0, 0]], 1.0).tolist()
    [0]
    """
    p = np.asarray(points_ne_m, dtype=float)
    n = p.shape[0]
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        d = _segment_distances(p[i + 1:j], p[i], p[j])
        k = int(np.argmax(d))
        if d[k] > tolerance_m:
            m = i + 1 + k
            keep[m] = True
            stack.append((i, m))
            stack.append((m, j))
    return np.flatnonzero(keep)


def polyline_distance_m(points_ne_m, polyline_ne_m, *, chunk: int = 4096) -> np.ndarray:
    """Distance (n,) of each point to the polyline (nearest segment), m.

    >>> polyline_distance_m([[1.0, 3.0], [5.0, 0.0]], [[0.0, 0.0], [2.0, 0.0]]).tolist()
    [3.0, 3.0]
    """
    q = np.asarray(points_ne_m, dtype=float).reshape(-1, 2)
    v = np.asarray(polyline_ne_m, dtype=float).reshape(-1, 2)
    if v.shape[0] == 1:
        return np.linalg.norm(q - v[0], axis=1)
    a, b = v[:-1], v[1:]
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    den_safe = np.where(den > 0, den, 1.0)
    out = np.empty(q.shape[0])
    for s in range(0, q.shape[0], chunk):
        qq = q[s:s + chunk, None, :]                               # (c, 1, 2)
        t = np.clip(np.einsum("cmk,mk->cm", qq - a, ab) / den_safe, 0.0, 1.0)
        t = np.where(den > 0, t, 0.0)
        near = a + t[..., None] * ab                               # (c, m, 2)
        out[s:s + chunk] = np.min(np.linalg.norm(qq - near, axis=2), axis=1)
    return out


def waypoint_path_ne_m(path, *, tolerance_m: float = WAYPOINT_TOLERANCE_M,
                       spacing_m: float = SAMPLE_SPACING_M) -> np.ndarray:
    """Waypoints (k, 2) whose polyline stays within ``tolerance_m`` of a trajectory or path.

    A :class:`Trajectory` or :class:`TrajectorySpan` is sampled every ``spacing_m`` and
    simplified with tolerance ``tolerance_m - spacing_m`` (see the module notes); a dense path
    (n, 2) is simplified with ``tolerance_m`` itself (the bound then holds for its vertices).
    The first and last points are always kept.
    """
    tol = _finite(tolerance_m, "tolerance_m", positive=True)
    h = _finite(spacing_m, "spacing_m", positive=True)
    if isinstance(path, (Trajectory, TrajectorySpan)):
        if not h < tol:
            raise InputError(f"spacing_m: must be < tolerance_m = {tol}, got {h}")
        pts, dp_tol = path.sample(h), tol - h
    else:
        pts, dp_tol = _ne_array(path, "path"), tol
    return pts[simplify_polyline(pts, dp_tol)]


# -- geography ----------------------------------------------------------------------------------

def _require_origin(mission: Mission):
    if not isinstance(mission, Mission):
        raise InputError(f"mission: must be a Mission, got {type(mission).__name__}")
    if mission.origin is None:
        raise InputError("origin: geographic export needs `origin` (lat_deg, lon_deg) in the "
                         "mission file, got None")
    return mission.origin


class _Geo:
    """Local -> WGS-84 conversion at the mission's planning altitude, rounded for files."""

    def __init__(self, mission: Mission) -> None:
        self.origin = _require_origin(mission)
        self.altitude_m = mission.altitude_m

    def latlon(self, pos_ne_m) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(pos_ne_m, dtype=float).reshape(-1, 2)
        lat, lon = ne_to_geodetic(p, self.origin, altitude_m=self.altitude_m)
        return np.round(lat, COORD_DECIMALS), np.round(lon, COORD_DECIMALS)

    def lonlat_list(self, pos_ne_m) -> list[list[float]]:
        lat, lon = self.latlon(pos_ne_m)
        return [[float(x), float(y)] for x, y in zip(lon, lat, strict=True)]

    def latlon_list(self, pos_ne_m) -> list[list[float]]:
        lat, lon = self.latlon(pos_ne_m)
        return [[float(x), float(y)] for x, y in zip(lat, lon, strict=True)]


def _signed_area(xy: list[list[float]]) -> float:
    """Shoelace area of a closed ring in its own (x, y) axes (> 0: counter-clockwise)."""
    a = np.asarray(xy, dtype=float)
    x, y = a[:, 0], a[:, 1]
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def _ccw_ring(lonlat: list[list[float]]) -> list[list[float]]:
    """Close the ring and make it counter-clockwise in (lon, lat)."""
    ring = list(lonlat)
    if ring[0] != ring[-1]:
        ring.append(list(ring[0]))
    if _signed_area(ring) < 0:
        ring = ring[::-1]
    return ring


def _buffered_ne_m(polygon_ne_m: np.ndarray, buffer_m: float) -> np.ndarray | None:
    if buffer_m <= 0:
        return None
    import shapely  # runtime dependency; imported here so the writers stay light to import

    poly = shapely.Polygon(polygon_ne_m).buffer(buffer_m, quad_segs=8)
    if poly.is_empty or poly.geom_type != "Polygon":
        return None
    return np.asarray(poly.exterior.coords)[:-1]


def _light(points_ne_m: np.ndarray, tolerance_m: float) -> np.ndarray:
    """A lighter copy of a dense line for maps (Douglas–Peucker, 0 keeps everything)."""
    if tolerance_m <= 0 or len(points_ne_m) <= 2:
        return points_ne_m
    return points_ne_m[simplify_polyline(points_ne_m, tolerance_m)]


def _line_of(points_ne_m: np.ndarray) -> np.ndarray:
    """A LineString needs two positions: a single point is repeated."""
    return points_ne_m if len(points_ne_m) >= 2 else np.vstack([points_ne_m, points_ne_m])


def _check_vehicles(mission: Mission, vehicles: Sequence[VehicleExport]) -> list[VehicleExport]:
    out = []
    for k, v in enumerate(vehicles):
        if not isinstance(v, VehicleExport):
            raise InputError(f"vehicles[{k}]: must be a VehicleExport, got {type(v).__name__}")
        mission.vehicle(v.vehicle_id)
        out.append(v)
    return out


def _colour(mission: Mission, vehicle_id: str) -> str:
    return _PALETTE[mission.vehicle_ids.index(vehicle_id) % len(_PALETTE)]


# -- GeoJSON ------------------------------------------------------------------------------------

def _feature(geometry: dict, **properties) -> dict:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def geojson_document(mission: Mission, vehicles: Sequence[VehicleExport] = (),
                     detections: Sequence[DetectionExport] = (), *, buffers: bool = True,
                     line_tolerance_m: float = 0.5,
                     planned_spacing_m: float = 5.0) -> dict:
    """The mission as an RFC 7946 FeatureCollection (positions ``[lon, lat]``, WGS-84).

    Every feature's ``properties.kind`` says what it is: ``area``, ``no_fly_zone``,
    ``no_fly_buffer`` (the zone grown by its buffer, when ``buffers``), ``start``, ``goal``,
    ``location`` (Point, or LineString for a traverse), ``true_location``, ``planned``
    (one LineString per planned trajectory), ``track`` (the flown track), ``orbit`` (a closed
    LineString), ``detection`` (Point with ``time_s``, ``vehicle``, ``target``).

    Lines are thinned by Douglas–Peucker to ``line_tolerance_m`` (0 keeps every sample).

    Raises
    ------
    InputError
        The mission has no ``origin``, a vehicle id is unknown.
    """
    geo = _Geo(mission)
    vehicles = _check_vehicles(mission, vehicles)
    tol = _finite(line_tolerance_m, "line_tolerance_m", non_negative=True)
    feats: list[dict] = []

    def polygon(ne, **props):
        feats.append(_feature({"type": "Polygon",
                               "coordinates": [_ccw_ring(geo.lonlat_list(ne))]}, **props))

    def point(ne, **props):
        feats.append(_feature({"type": "Point", "coordinates": geo.lonlat_list(ne)[0]},
                              **props))

    def line(ne, **props):
        feats.append(_feature({"type": "LineString",
                               "coordinates": geo.lonlat_list(_line_of(ne))}, **props))

    polygon(mission.area_ne_m, kind="area", name=mission.name)
    for z in mission.zones:
        polygon(z.polygon_ne_m, kind="no_fly_zone", name=z.name, buffer_m=z.buffer_m)
        grown = _buffered_ne_m(z.polygon_ne_m, z.buffer_m) if buffers else None
        if grown is not None:
            polygon(grown, kind="no_fly_buffer", name=z.name, buffer_m=z.buffer_m)
    for v in mission.vehicles:
        point(v.start_ne_m, kind="start", vehicle=v.id,
              heading_deg=math.degrees(v.start_heading_rad) % 360.0)
        if v.goal_ne_m is not None:
            point(v.goal_ne_m, kind="goal", vehicle=v.id)
    for priority, t in enumerate(mission.targets):
        for k, loc in enumerate(t.locations):
            props = dict(kind="location", target=t.id, location=f"{t.id}.L{k + 1}",
                         priority=priority, location_kind=loc.kind.value)
            if loc.kind is LocationKind.POINT:
                point(loc.path_ne_m[0], **props)
            else:
                line(loc.path_ne_m, **props)
        if t.true_location_ne_m is not None:
            point(t.true_location_ne_m, kind="true_location", target=t.id, priority=priority)
    for v in vehicles:
        stroke = "#" + _colour(mission, v.vehicle_id)
        for k, (traj, extra) in enumerate(zip(v.planned, v.planned_properties, strict=True)):
            line(_light(traj.sample(planned_spacing_m), tol), **{
                **extra, "kind": "planned", "vehicle": v.vehicle_id, "index": k,
                "length_m": traj.length_m, "speed_mps": traj.speed_mps, "stroke": stroke})
        if v.track_ne_m is not None:
            line(_light(v.track_ne_m, tol), kind="track", vehicle=v.vehicle_id, stroke=stroke)
        for o in v.orbits:
            line(o.circle_ne_m(), kind="orbit", vehicle=v.vehicle_id, target=o.target_id,
                 radius_m=o.radius_m, duration_s=o.duration_s, start_s=o.start_s,
                 clockwise=o.clockwise, stroke=stroke)
    for k, d in enumerate(detections):
        if not isinstance(d, DetectionExport):
            raise InputError(f"detections[{k}]: must be a DetectionExport, "
                             f"got {type(d).__name__}")
        point(d.pos_ne_m, kind="detection", time_s=d.time_s, vehicle=d.vehicle_id,
              target=d.target_id, range_m=d.range_m, confirmed_s=d.confirmed_s)
    lat0, lon0 = origin_to_deg(geo.origin)
    return {"type": "FeatureCollection", "name": mission.name,
            "properties": {"origin_lat_deg": lat0, "origin_lon_deg": lon0,
                           "altitude_m": mission.altitude_m},
            "features": feats}


def write_geojson(path, mission: Mission, vehicles: Sequence[VehicleExport] = (),
                  detections: Sequence[DetectionExport] = (), **options) -> Path:
    """Write :func:`geojson_document` to ``path`` (UTF-8 JSON); returns the path."""
    doc = geojson_document(mission, vehicles, detections, **options)
    path = Path(path)
    path.write_text(json.dumps(doc, separators=(",", ":"), allow_nan=False) + "\n",
                    encoding="utf-8")
    return path


# -- KML ----------------------------------------------------------------------------------------

def _kml_colour(rgb: str, alpha: str = "ff") -> str:
    """KML colours are aabbggrr."""
    return alpha + rgb[4:6] + rgb[2:4] + rgb[0:2]


def kml_document(mission: Mission, vehicles: Sequence[VehicleExport] = (),
                 detections: Sequence[DetectionExport] = (), *, line_tolerance_m: float = 0.5,
                 planned_spacing_m: float = 5.0) -> str:
    """The mission as a KML 2.2 document for Google Earth (coordinates ``lon,lat,alt``).

    Folders: the airspace (area and zones with closed, counter-clockwise outer rings, clamped
    to the ground), the targets' probable locations, and one folder per vehicle with its planned
    trajectories and flown track (``relativeToGround`` at ``Mission.altitude_m``), its orbits
    and detections. One style per vehicle.

    Raises
    ------
    InputError
        The mission has no ``origin``, a vehicle id is unknown.
    """
    geo = _Geo(mission)
    vehicles = _check_vehicles(mission, vehicles)
    tol = _finite(line_tolerance_m, "line_tolerance_m", non_negative=True)
    alt = mission.altitude_m
    ET.register_namespace("", KML_NS)

    def q(tag: str) -> str:
        return f"{{{KML_NS}}}{tag}"

    def sub(parent, tag, text=None, **attrib):
        el = ET.SubElement(parent, q(tag), attrib)
        if text is not None:
            el.text = str(text)
        return el

    def coords(ne, *, altitude: float, ring: bool = False) -> str:
        ll = geo.lonlat_list(ne)
        if ring:
            ll = _ccw_ring(ll)
        return " ".join(f"{lon:.{COORD_DECIMALS}f},{lat:.{COORD_DECIMALS}f},{altitude:g}"
                        for lon, lat in ll)

    def placemark(parent, name, style, description=None):
        pm = sub(parent, "Placemark")
        sub(pm, "name", name)
        if description:
            sub(pm, "description", description)
        sub(pm, "styleUrl", f"#{style}")
        return pm

    def polygon(parent, name, style, ne, description=None):
        pm = placemark(parent, name, style, description)
        pg = sub(pm, "Polygon")
        sub(pg, "altitudeMode", "clampToGround")
        ob = sub(pg, "outerBoundaryIs")
        lr = sub(ob, "LinearRing")
        sub(lr, "coordinates", coords(ne, altitude=0.0, ring=True))

    def line(parent, name, style, ne, *, flown: bool, description=None):
        pm = placemark(parent, name, style, description)
        ls = sub(pm, "LineString")
        if flown:
            sub(ls, "tessellate", 0)
            sub(ls, "altitudeMode", "relativeToGround")
        else:
            sub(ls, "tessellate", 1)
            sub(ls, "altitudeMode", "clampToGround")
        sub(ls, "coordinates", coords(_line_of(ne), altitude=alt if flown else 0.0))

    def point(parent, name, style, ne, description=None):
        pm = placemark(parent, name, style, description)
        pt = sub(pm, "Point")
        sub(pt, "altitudeMode", "clampToGround")
        sub(pt, "coordinates", coords(ne, altitude=0.0))

    def style(doc, sid, *, line_rgb=None, width=2.0, poly_rgb=None, poly_alpha="40",
              icon_rgb=None):
        st = sub(doc, "Style", id=sid)
        if icon_rgb:
            ic = sub(st, "IconStyle")
            sub(ic, "color", _kml_colour(icon_rgb))
        if line_rgb:
            ls = sub(st, "LineStyle")
            sub(ls, "color", _kml_colour(line_rgb))
            sub(ls, "width", f"{width:g}")
        if poly_rgb:
            ps = sub(st, "PolyStyle")
            sub(ps, "color", _kml_colour(poly_rgb, poly_alpha))
        elif line_rgb:
            ps = sub(st, "PolyStyle")
            sub(ps, "fill", 0)

    root = ET.Element(q("kml"))
    doc = sub(root, "Document")
    sub(doc, "name", mission.name)
    style(doc, "area", line_rgb="000000", width=2)
    style(doc, "zone", line_rgb="cc0000", poly_rgb="cc0000", poly_alpha="55")
    style(doc, "zone-buffer", line_rgb="ff9999", width=1)
    style(doc, "location", line_rgb="ffaa00", width=3, icon_rgb="ffaa00")
    style(doc, "truth", icon_rgb="000000")
    for vid in mission.vehicle_ids:
        rgb = _colour(mission, vid)
        style(doc, f"vehicle-{vid}", line_rgb=rgb, width=3, icon_rgb=rgb)
        style(doc, f"planned-{vid}", line_rgb=rgb, width=1.5)

    air = sub(doc, "Folder")
    sub(air, "name", "Airspace")
    polygon(air, "area", "area", mission.area_ne_m, mission.name)
    for z in mission.zones:
        polygon(air, z.name, "zone", z.polygon_ne_m, f"no-fly zone, buffer {z.buffer_m:g} m")
        grown = _buffered_ne_m(z.polygon_ne_m, z.buffer_m)
        if grown is not None:
            polygon(air, f"{z.name} (buffer)", "zone-buffer", grown)
    tg = sub(doc, "Folder")
    sub(tg, "name", "Targets")
    for priority, t in enumerate(mission.targets):
        for k, loc in enumerate(t.locations):
            name = f"{t.id}.L{k + 1}"
            desc = f"target {t.id}, priority {priority + 1}, {loc.kind.value}"
            if loc.kind is LocationKind.POINT:
                point(tg, name, "location", loc.path_ne_m[0], desc)
            else:
                line(tg, name, "location", loc.path_ne_m, flown=False, description=desc)
        if t.true_location_ne_m is not None:
            point(tg, f"{t.id} (truth)", "truth", t.true_location_ne_m)
    by_vehicle = {v.vehicle_id: v for v in vehicles}
    dets: dict[str, list[DetectionExport]] = {}
    for k, d in enumerate(detections):
        if not isinstance(d, DetectionExport):
            raise InputError(f"detections[{k}]: must be a DetectionExport, "
                             f"got {type(d).__name__}")
        mission.vehicle(d.vehicle_id)
        dets.setdefault(d.vehicle_id, []).append(d)
    for mv in mission.vehicles:
        vid = mv.id
        fo = sub(doc, "Folder")
        sub(fo, "name", vid)
        point(fo, f"{vid} start", f"vehicle-{vid}", mv.start_ne_m)
        if mv.goal_ne_m is not None:
            point(fo, f"{vid} goal", f"vehicle-{vid}", mv.goal_ne_m)
        v = by_vehicle.get(vid)
        if v is not None:
            for k, traj in enumerate(v.planned):
                line(fo, f"{vid} planned {k}", f"planned-{vid}",
                     _light(traj.sample(planned_spacing_m), tol), flown=True,
                     description=f"{traj.length_m:.0f} m at {traj.speed_mps:g} m/s")
            if v.track_ne_m is not None:
                line(fo, f"{vid} track", f"vehicle-{vid}", _light(v.track_ne_m, tol),
                     flown=True)
            for k, o in enumerate(v.orbits):
                line(fo, f"{vid} orbit {k}" + (f" ({o.target_id})" if o.target_id else ""),
                     f"vehicle-{vid}", o.circle_ne_m(), flown=True,
                     description=f"radius {o.radius_m:.0f} m, {o.duration_s:.0f} s")
        for d in dets.get(vid, []):
            point(fo, f"{d.target_id} detected", f"vehicle-{vid}", d.pos_ne_m,
                  f"{d.target_id} detected by {vid} at t = {d.time_s:.1f} s")
    ET.indent(root, space=" ")
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_kml(path, mission: Mission, vehicles: Sequence[VehicleExport] = (),
              detections: Sequence[DetectionExport] = (), **options) -> Path:
    """Write :func:`kml_document` to ``path`` (UTF-8); returns the path."""
    path = Path(path)
    path.write_text(kml_document(mission, vehicles, detections, **options), encoding="utf-8")
    return path


# -- QGroundControl plan ------------------------------------------------------------------------

def _item(command: int, params: list, *, frame: int, jump_id: int, altitude_m=None) -> dict:
    item = {"autoContinue": True, "command": int(command), "doJumpId": jump_id,
            "frame": frame, "params": params, "type": "SimpleItem"}
    if altitude_m is not None:
        # QGC's own keys for the item's altitude (AltitudeMode 1: relative to home)
        item.update({"AMSLAltAboveTerrain": None, "Altitude": altitude_m, "AltitudeMode": 1})
    return item


def qgc_plan(mission: Mission, vehicle: VehicleExport, *,
             tolerance_m: float = WAYPOINT_TOLERANCE_M, spacing_m: float = SAMPLE_SPACING_M,
             firmware: Firmware = Firmware.PX4,
             loiter: LoiterCommand = LoiterCommand.TIME) -> dict:
    """One vehicle's QGroundControl plan (fileType "Plan", version 1) as a JSON-ready dict.

    Items, in order: DO_CHANGE_SPEED (178) to the airframe's cruise airspeed; then for each leg
    the NAV_WAYPOINT (16) items of :func:`waypoint_path_ne_m` (the junction point shared by two
    legs is written once), a further DO_CHANGE_SPEED where a trajectory's speed differs from
    the current one, and a loiter item per orbit at its centre: LOITER_TIME (19; params
    [time_s, 0, radius_m, 0, lat, lon, alt], radius > 0 clockwise) or LOITER_TURNS (18; params
    [turns, 0, radius_m, 0, lat, lon, alt]). Positional items use frame 3 (altitude relative
    to home = ``Mission.altitude_m``); DO_CHANGE_SPEED has no position and uses frame 2
    (MAV_FRAME_MISSION), as QGC writes it.

    Home (``plannedHomePosition``) is the mission origin at its height. The geofence holds the
    area (inclusion) and every zone (exclusion) as open ``[lat, lon]`` polygons; rally points are
    the vehicle's goal (when it has one) and start.

    Raises
    ------
    InputError
        No ``origin``, an unknown vehicle, no legs to fly, LOITER_TURNS without orbit speed.
    """
    geo = _Geo(mission)
    if not isinstance(vehicle, VehicleExport):
        raise InputError(f"vehicle: must be a VehicleExport, got {type(vehicle).__name__}")
    mv = mission.vehicle(vehicle.vehicle_id)
    if not vehicle.legs:
        raise InputError(f"vehicle {vehicle.vehicle_id!r}.legs: must hold at least one "
                         f"trajectory, path or orbit, got none")
    firmware = Firmware(firmware)
    loiter = LoiterCommand(loiter)
    alt = mission.altitude_m
    cruise = mv.airframe.speed_mps
    items: list[dict] = []

    def add(command, params, frame, altitude=None):
        items.append(_item(command, params, frame=frame, jump_id=len(items) + 1,
                           altitude_m=altitude))

    def change_speed(speed_mps):
        # param1 0: airspeed; param3 -1: throttle unchanged
        add(MAV_CMD_DO_CHANGE_SPEED, [0, float(speed_mps), -1, 0, 0, 0, 0], MAV_FRAME_MISSION)

    change_speed(cruise)
    speed = cruise
    last_ne: np.ndarray | None = None
    for leg in vehicle.legs:
        if isinstance(leg, OrbitExport):
            lat, lon = geo.latlon(leg.center_ne_m)
            r = leg.radius_m if leg.clockwise else -leg.radius_m
            if loiter is LoiterCommand.TIME:
                p1 = leg.duration_s
            else:
                v = leg.speed_mps or speed
                p1 = leg.duration_s * v / (2 * math.pi * leg.radius_m)
            add(loiter.value, [p1, 0, r, 0, float(lat[0]), float(lon[0]), alt],
                MAV_FRAME_GLOBAL_RELATIVE_ALT, alt)
            last_ne = None
            continue
        if isinstance(leg, Trajectory) and not math.isclose(leg.speed_mps, speed, rel_tol=1e-6):
            change_speed(leg.speed_mps)
            speed = leg.speed_mps
        wps = waypoint_path_ne_m(leg, tolerance_m=tolerance_m, spacing_m=spacing_m)
        if last_ne is not None and np.linalg.norm(wps[0] - last_ne) < JUNCTION_M:
            wps = wps[1:]
        if len(wps) == 0:
            continue
        lat, lon = geo.latlon(wps)
        for la, lo in zip(lat, lon, strict=True):
            # params: hold 0 s, acceptance radius 0 (autopilot default), pass-through 0,
            # yaw NaN -> null (unchanged), lat, lon, alt
            add(MAV_CMD_NAV_WAYPOINT, [0, 0, 0, None, float(la), float(lo), alt],
                MAV_FRAME_GLOBAL_RELATIVE_ALT, alt)
        last_ne = wps[-1]

    lat0, lon0 = origin_to_deg(geo.origin)
    fence = [{"inclusion": True, "polygon": geo.latlon_list(mission.area_ne_m), "version": 1}]
    fence += [{"inclusion": False, "polygon": geo.latlon_list(z.polygon_ne_m), "version": 1}
              for z in mission.zones]
    rally_ne = [mv.goal_ne_m] if mv.goal_ne_m is not None else []
    rally_ne.append(mv.start_ne_m)
    rally = [ll + [alt] for ll in geo.latlon_list(np.array(rally_ne))]
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "aerospline",
        "mission": {
            "version": 2,
            "firmwareType": int(firmware),
            "vehicleType": MAV_TYPE_FIXED_WING,
            "globalPlanAltitudeMode": 1,
            "cruiseSpeed": cruise,
            "hoverSpeed": cruise,
            "plannedHomePosition": [round(lat0, COORD_DECIMALS), round(lon0, COORD_DECIMALS),
                                    geo.origin.height_m],
            "items": items,
        },
        "geoFence": {"version": 2, "polygons": fence, "circles": []},
        "rallyPoints": {"version": 2, "points": rally},
    }


_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")


def plan_file_name(vehicle_id: str) -> str:
    """``<vehicle_id>.plan`` with characters unsafe in file names replaced by ``_``.

    >>> plan_file_name("uav 1/a")
    'uav_1_a.plan'
    """
    name = _UNSAFE.sub("_", vehicle_id).lstrip(".") or "vehicle"
    return f"{name}.plan"


def write_qgc_plan(path, mission: Mission, vehicle: VehicleExport, **options) -> Path:
    """Write :func:`qgc_plan` to ``path`` (indented JSON, nulls for unset params)."""
    path = Path(path)
    doc = qgc_plan(mission, vehicle, **options)
    path.write_text(json.dumps(doc, indent=4, allow_nan=False) + "\n", encoding="utf-8")
    return path


# -- everything at once -------------------------------------------------------------------------

def write_all(directory, mission: Mission, vehicles: Sequence[VehicleExport] = (),
              detections: Sequence[DetectionExport] = (), *,
              tolerance_m: float = WAYPOINT_TOLERANCE_M,
              firmware: Firmware = Firmware.PX4) -> list[Path]:
    """Write ``mission.geojson``, ``mission.kml`` and ``<id>.plan`` for each vehicle with legs.

    Returns the paths written. The origin is checked before anything is written.
    """
    _require_origin(mission)
    vehicles = _check_vehicles(mission, vehicles)
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_geojson(out / "mission.geojson", mission, vehicles, detections),
             write_kml(out / "mission.kml", mission, vehicles, detections)]
    names: set[str] = set()
    for v in vehicles:
        if not v.legs:
            continue
        name = plan_file_name(v.vehicle_id)
        if name in names:
            raise InputError(f"vehicle {v.vehicle_id!r}.id: must map to a unique file name, "
                             f"got {name!r} twice")
        names.add(name)
        paths.append(write_qgc_plan(out / name, mission, v, tolerance_m=tolerance_m,
                                    firmware=firmware))
    return paths


def write_exports(directory, mission: Mission, result) -> list[Path]:
    """Write the geographic exports of a mission run (see :func:`write_all`).

    ``result`` is the mission manager's result; see :func:`exports_from_result` for what is
    read from it.
    """
    vehicles, detections = exports_from_result(mission, result)
    return write_all(directory, mission, vehicles, detections)


def _circle_entry_m(traj: Trajectory, center_ne_m: np.ndarray, radius_m: float,
                    tolerance_m: float, spacing_m: float) -> float:
    """Arc length where ``traj`` joins its circle for good (within ``tolerance_m``), m."""
    s = np.linspace(0.0, traj.length_m, max(2, int(np.ceil(traj.length_m / spacing_m)) + 1))
    off = np.abs(np.linalg.norm(traj.position_at_length(s) - center_ne_m, axis=1) - radius_m)
    outside = np.flatnonzero(off > tolerance_m)
    return 0.0 if outside.size == 0 else float(s[min(outside[-1] + 1, s.size - 1)])


def _leg_properties(leg) -> dict:
    def num(x):
        x = float(x)
        return x if math.isfinite(x) else None
    return {"phase": int(leg.phase), "leg_kind": getattr(leg.kind, "value", str(leg.kind)),
            "target": leg.target, "sub_goals": list(leg.sub_goal_ids),
            "start_s": num(leg.start_s), "end_s": num(leg.end_s),
            "flown_length_m": num(leg.flown_length_m)}


def exports_from_result(mission: Mission, result, *,
                        tolerance_m: float = WAYPOINT_TOLERANCE_M,
                        spacing_m: float = SAMPLE_SPACING_M,
                        ) -> tuple[list[VehicleExport], list[DetectionExport]]:
    """Plain export inputs from a :class:`~aerospline.mission.manager.MissionResult`.

    Per vehicle (mission order): the track is ``result.tracks[id].pos_ne_m``; the planned lines
    are the trajectories of its ``result.legs`` in the order it flew them; the QGC plan flies
    each leg up to ``flown_length_m`` (the last leg in full: the plan it held at the end), and an
    ORBIT leg as its entry up to where it joins the circle (within ``tolerance_m``) followed by a
    loiter item for the matching ``result.orbits`` entry. Detections are placed at the target
    (``target_ne_m``) with the detecting vehicle and time.

    Only attributes named in the manager's module docs are read (duck typing), so io stays
    below the manager in the layering.
    """
    vehicles: list[VehicleExport] = []
    legs_all = sorted(getattr(result, "legs", ()), key=lambda leg: (leg.start_s, leg.phase))
    orbits_all = list(getattr(result, "orbits", ()))
    tracks = getattr(result, "tracks", {}) or {}
    for vid in mission.vehicle_ids:
        legs = [leg for leg in legs_all if leg.vehicle == vid]
        my_orbits = [o for o in orbits_all if o.vehicle == vid]
        orbit_marks = [OrbitExport(o.center_ne_m, o.radius_m, o.duration_s,
                                   speed_mps=o.trajectory.speed_mps, clockwise=bool(o.clockwise),
                                   target_id=o.target, start_s=o.start_s) for o in my_orbits]
        plan_legs: list = []
        used: set[int] = set()
        for k, leg in enumerate(legs):
            last = k == len(legs) - 1
            kind = getattr(leg.kind, "value", leg.kind)
            if kind == "orbit":
                cands = [j for j, o in enumerate(my_orbits)
                         if j not in used and o.target == leg.target]
                if cands:
                    j = min(cands, key=lambda j: abs(my_orbits[j].start_s - leg.start_s))
                    used.add(j)
                    o = my_orbits[j]
                    entry = _circle_entry_m(leg.trajectory, o.center_ne_m, o.radius_m,
                                            tolerance_m, spacing_m)
                    if entry > 0:
                        plan_legs.append(TrajectorySpan(leg.trajectory, 0.0, entry))
                    plan_legs.append(orbit_marks[j])
                    continue
            end = None if last else float(leg.flown_length_m)
            if end is not None and not math.isfinite(end):
                end = None
            if end is not None and not end > 0:
                continue        # replaced before it was flown
            plan_legs.append(TrajectorySpan(leg.trajectory, 0.0, end))
        track = tracks.get(vid)
        vehicles.append(VehicleExport(
            vid, track_ne_m=None if track is None or len(track.pos_ne_m) == 0 else track.pos_ne_m,
            planned=tuple(leg.trajectory for leg in legs), legs=tuple(plan_legs),
            orbits=tuple(orbit_marks),
            planned_properties=tuple(_leg_properties(leg) for leg in legs)))
    detections = [DetectionExport(d.time_s, d.vehicle, d.target, d.target_ne_m,
                                  range_m=getattr(d, "range_m", None),
                                  confirmed_s=getattr(d, "confirmed_s", None))
                  for d in getattr(result, "detections", ())]
    return vehicles, detections
