"""The exports of a mission run: plain export inputs from the manager's result, and every file
at once."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from aerospline.errors import InputError
from aerospline.io.export.geojson import write_geojson
from aerospline.io.export.geometry import _check_vehicles, _require_origin
from aerospline.io.export.inputs import (
    SAMPLE_SPACING_M,
    WAYPOINT_TOLERANCE_M,
    DetectionExport,
    Firmware,
    OrbitExport,
    TrajectorySpan,
    VehicleExport,
)
from aerospline.io.export.kml import write_kml
from aerospline.io.export.qgc import plan_file_name, write_qgc_plan
from aerospline.mission.spec import Mission
from aerospline.spline import Trajectory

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
