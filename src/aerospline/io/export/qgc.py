"""``<vehicle>.plan``: QGroundControl plans (fileType "Plan", version 1)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from aerospline.errors import InputError
from aerospline.io.export.geometry import _Geo, waypoint_path_ne_m
from aerospline.io.export.inputs import (
    COORD_DECIMALS,
    JUNCTION_M,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_MISSION,
    MAV_TYPE_FIXED_WING,
    SAMPLE_SPACING_M,
    WAYPOINT_TOLERANCE_M,
    Firmware,
    LoiterCommand,
    OrbitExport,
    VehicleExport,
)
from aerospline.io.geodesy import origin_to_deg
from aerospline.mission.spec import Mission
from aerospline.spline import Trajectory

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
    fence += [{"inclusion": False, "polygon": geo.latlon_list(z.vertices_ne_m), "version": 1}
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
