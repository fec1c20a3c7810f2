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
(``h = 0.5`` m by default) and simplified by Douglas–Peucker (``shapely.simplify``, GEOS) with
tolerance ``tolerance_m - h``.
Every sample is then within ``tolerance_m - h`` of the waypoint polyline and every curve point
within ``h / 2`` of a sample, so the curve stays within ``tolerance_m`` of the polyline (the
distance to a set is 1-Lipschitz). Coordinates are written with 8 decimals of a degree (about
1 mm). :func:`polyline_distance_m` measures the result; the tests measure it back from the file.

Antimeridian crossings are not split (RFC 7946 §3.1.9); a mission a few kilometres wide only
meets one if it straddles 180° longitude.

The package: :mod:`~aerospline.io.export.inputs` (the plain inputs and options),
:mod:`~aerospline.io.export.geometry` (waypoints, distances, WGS-84), one module per format
(:mod:`~aerospline.io.export.geojson`, :mod:`~aerospline.io.export.kml`,
:mod:`~aerospline.io.export.qgc`) and :mod:`~aerospline.io.export.from_result` (the inputs of a
mission run, and every file at once). The public names are importable from here.
"""

from __future__ import annotations

from aerospline.io.export.from_result import exports_from_result, write_all, write_exports
from aerospline.io.export.geojson import geojson_document, write_geojson
from aerospline.io.export.geometry import polyline_distance_m, simplify_polyline, waypoint_path_ne_m
from aerospline.io.export.inputs import (
    COORD_DECIMALS,
    JUNCTION_M,
    SAMPLE_SPACING_M,
    WAYPOINT_TOLERANCE_M,
    DetectionExport,
    Firmware,
    Leg,
    LoiterCommand,
    OrbitExport,
    TrajectorySpan,
    VehicleExport,
)
from aerospline.io.export.kml import KML_NS, kml_document, write_kml
from aerospline.io.export.qgc import plan_file_name, qgc_plan, write_qgc_plan

__all__ = [
    "COORD_DECIMALS",
    "JUNCTION_M",
    "KML_NS",
    "Leg",
    "SAMPLE_SPACING_M",
    "WAYPOINT_TOLERANCE_M",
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
