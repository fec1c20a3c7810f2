"""``mission.geojson``: RFC 7946 (WGS-84, ``[lon, lat]``, counter-clockwise exterior rings)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

from aerospline.io.export import geometry
from aerospline.io.export.inputs import DetectionExport, VehicleExport
from aerospline.io.geodesy import origin_to_deg
from aerospline.mission.spec import LocationKind, Mission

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
    Raises InputError where the input is not what the exports take (the mission has no
    ``origin``, a vehicle id is unknown).
    """
    geo, vehicles, detections, tol = geometry.checked_inputs(mission, vehicles, detections,
                                                            line_tolerance_m)
    feats: list[dict] = []

    def polygon(ne, **props):
        feats.append(_feature({"type": "Polygon",
                               "coordinates": [geometry.ccw_ring(geo.lonlat_list(ne))]}, **props))

    def point(ne, **props):
        feats.append(_feature({"type": "Point", "coordinates": geo.lonlat_list(ne)[0]},
                              **props))

    def line(ne, **props):
        feats.append(_feature({"type": "LineString",
                               "coordinates": geo.lonlat_list(geometry.line_of(ne))}, **props))

    polygon(mission.area_ne_m, kind="area", name=mission.name)
    for z in mission.zones:
        polygon(z.vertices_ne_m, kind="no_fly_zone", name=z.name, buffer_m=z.buffer_m)
        grown = geometry.buffered_ne_m(z.vertices_ne_m, z.buffer_m) if buffers else None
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
        stroke = "#" + geometry.colour(mission, v.vehicle_id)
        for k, (traj, extra) in enumerate(zip(v.planned, v.planned_properties, strict=True)):
            line(geometry.thinned(traj.sample(planned_spacing_m), tol), **{
                **extra, "kind": "planned", "vehicle": v.vehicle_id, "index": k,
                "length_m": traj.length_m, "speed_mps": traj.speed_mps, "stroke": stroke})
        if v.track_ne_m is not None:
            line(geometry.thinned(v.track_ne_m, tol), kind="track", vehicle=v.vehicle_id,
                 stroke=stroke)
        for o in v.orbits:
            line(o.circle_ne_m(), kind="orbit", vehicle=v.vehicle_id, target=o.target_id,
                 radius_m=o.radius_m, duration_s=o.duration_s, start_s=o.start_s,
                 clockwise=o.clockwise, stroke=stroke)
    for d in detections:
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
