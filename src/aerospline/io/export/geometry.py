"""Geometry of the exports: waypoint selection (``shapely.simplify``), distances to polylines,
local -> WGS-84 conversion at the planning altitude, rings and buffers; and what the map
formats (GeoJSON, KML) share: their checked inputs, vehicle colours and thinned lines."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from aerospline.errors import InputError
from aerospline.io.export.inputs import (
    _PALETTE,
    COORD_DECIMALS,
    SAMPLE_SPACING_M,
    WAYPOINT_TOLERANCE_M,
    DetectionExport,
    TrajectorySpan,
    VehicleExport,
    _finite,
    _ne_array,
)
from aerospline.io.geodesy import ne_to_geodetic
from aerospline.mission.spec import Mission
from aerospline.spline import Trajectory

# -- waypoints and distances --------------------------------------------------------------------

def simplify_polyline(points_ne_m, tolerance_m: float) -> np.ndarray:
    """Douglas–Peucker (``shapely.simplify``): indices of the points kept so every point is
    within the tolerance.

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

    Notes
    -----
    GEOS's simplifier (``preserve_topology=False``: plain Douglas–Peucker) returns coordinates;
    they are copies of input vertices in order, mapped back here to the first index after the
    previous one. GEOS also drops a vertex equal to the one before it, which is within any
    tolerance.

    Examples
    --------
    >>> simplify_polyline([[0, 0], [1, 0.1], [2, 0], [3, 5]], 0.5).tolist()
    [0, 2, 3]
    >>> simplify_polyline([[0, 0]], 1.0).tolist()
    [0]
    """
    import shapely  # runtime dependency; imported here so the writers stay light to import

    p = np.asarray(points_ne_m, dtype=float)
    n = p.shape[0]
    if n <= 2:
        return np.arange(n)
    kept = shapely.get_coordinates(shapely.simplify(shapely.LineString(p), float(tolerance_m),
                                                    preserve_topology=False))
    if kept.shape[0] < 2:  # every vertex is one point
        return np.array([0, n - 1])
    # vertices that may be kept ones (both coordinates among the kept), then an ordered scan
    inner = kept[1:-1]
    cand = np.flatnonzero(np.isin(p[1:-1, 0], inner[:, 0]) & np.isin(p[1:-1, 1], inner[:, 1]))
    idx = [0]
    j = 0
    for x, y in inner.tolist():
        while p[cand[j] + 1, 0] != x or p[cand[j] + 1, 1] != y:
            j += 1
        idx.append(int(cand[j]) + 1)
        j += 1
    idx.append(n - 1)
    return np.asarray(idx, dtype=np.intp)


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


def ccw_ring(lonlat: list[list[float]]) -> list[list[float]]:
    """Close the ring and make it counter-clockwise in (lon, lat)."""
    ring = list(lonlat)
    if ring[0] != ring[-1]:
        ring.append(list(ring[0]))
    if _signed_area(ring) < 0:
        ring = ring[::-1]
    return ring


def buffered_ne_m(polygon_ne_m: np.ndarray, buffer_m: float) -> np.ndarray | None:
    """The polygon grown by ``buffer_m`` (open ring, m), None without a buffer or when the
    grown outline is not one polygon."""
    if buffer_m <= 0:
        return None
    import shapely  # runtime dependency; imported here so the writers stay light to import

    poly = shapely.Polygon(polygon_ne_m).buffer(buffer_m, quad_segs=8)
    if poly.is_empty or poly.geom_type != "Polygon":
        return None
    return np.asarray(poly.exterior.coords)[:-1]


def thinned(points_ne_m: np.ndarray, tolerance_m: float) -> np.ndarray:
    """A lighter copy of a dense line for maps (:func:`simplify_polyline`, 0 keeps everything)."""
    if tolerance_m <= 0 or len(points_ne_m) <= 2:
        return points_ne_m
    return points_ne_m[simplify_polyline(points_ne_m, tolerance_m)]


def line_of(points_ne_m: np.ndarray) -> np.ndarray:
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


def checked_inputs(mission: Mission, vehicles: Sequence[VehicleExport],
                   detections: Sequence[DetectionExport], line_tolerance_m: float):
    """The common set-up of the map exports: (geodetic frame, vehicles, detections,
    line tolerance m), each checked. InputError when the mission has no origin, a vehicle is
    not a VehicleExport or names a vehicle the mission lacks, a detection is not a
    DetectionExport, or the tolerance is not a finite number >= 0."""
    geo = _Geo(mission)
    vehicles = _check_vehicles(mission, vehicles)
    tol = _finite(line_tolerance_m, "line_tolerance_m", non_negative=True)
    detections = list(detections)
    for k, d in enumerate(detections):
        if not isinstance(d, DetectionExport):
            raise InputError(f"detections[{k}]: must be a DetectionExport, "
                             f"got {type(d).__name__}")
    return geo, vehicles, detections, tol


def colour(mission: Mission, vehicle_id: str) -> str:
    """The vehicle's map colour (``rrggbb``), by its index in the mission."""
    return _PALETTE[mission.vehicle_ids.index(vehicle_id) % len(_PALETTE)]
