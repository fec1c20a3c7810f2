"""``mission.kml``: KML 2.2 for Google Earth (``lon,lat,alt``, one line style per vehicle)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

from aerospline.io.export import geometry
from aerospline.io.export.inputs import COORD_DECIMALS, DetectionExport, VehicleExport
from aerospline.mission.spec import LocationKind, Mission

KML_NS = "http://www.opengis.net/kml/2.2"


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
    and detections. One style per vehicle. InputError as for
    :func:`~aerospline.io.export.geojson.geojson_document`.
    """
    geo, vehicles, detections, tol = geometry.checked_inputs(mission, vehicles, detections,
                                                            line_tolerance_m)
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
            ll = geometry.ccw_ring(ll)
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
        sub(ls, "coordinates", coords(geometry.line_of(ne), altitude=alt if flown else 0.0))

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
        rgb = geometry.colour(mission, vid)
        style(doc, f"vehicle-{vid}", line_rgb=rgb, width=3, icon_rgb=rgb)
        style(doc, f"planned-{vid}", line_rgb=rgb, width=1.5)

    air = sub(doc, "Folder")
    sub(air, "name", "Airspace")
    polygon(air, "area", "area", mission.area_ne_m, mission.name)
    for z in mission.zones:
        polygon(air, z.name, "zone", z.vertices_ne_m, f"no-fly zone, buffer {z.buffer_m:g} m")
        grown = geometry.buffered_ne_m(z.vertices_ne_m, z.buffer_m)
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
    for d in detections:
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
                     geometry.thinned(traj.sample(planned_spacing_m), tol), flown=True,
                     description=f"{traj.length_m:.0f} m at {traj.speed_mps:g} m/s")
            if v.track_ne_m is not None:
                line(fo, f"{vid} track", f"vehicle-{vid}", geometry.thinned(v.track_ne_m, tol),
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
