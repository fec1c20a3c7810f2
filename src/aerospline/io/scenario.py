"""Loader of the obstacle-route scenario format (benchmarks/planning/nfz-10km.json).

The file gives start and goal poses (``x`` north m, ``y`` east m, ``heading_deg`` clockwise from
north), the rectangular ``area``, ``obstacles`` (``name``, ``vertices`` [[north, east], ...]),
``buffer_m`` and ``turning_radius_m``; optionally ``aircraft`` (``V_ms``, ``bank_limit_deg``).
Degrees stop here: the returned :class:`RouteScenario` holds radians. Every error names its field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aerospline.errors import InputError
from aerospline.io import limits
from aerospline.planning.airspace import Airspace, NoFlyZone
from aerospline.units import G_MPS2, deg_to_rad

#: Largest area side in turn radii: bounds the lattice search by its input size.
MAX_AREA_IN_RADII = 2000

#: Planning speed used when the file has no ``aircraft.V_ms`` (Rascal cruise), m/s.
DEFAULT_SPEED_MPS = 22.0


@dataclass(frozen=True)
class RouteScenario:
    """A single-vehicle route request among no-fly zones (SI units, radians)."""

    name: str
    airspace: Airspace
    start: tuple[float, float, float]  # (north_m, east_m, psi_rad)
    goal: tuple[float, float, float]
    turning_radius_m: float
    speed_mps: float

    @property
    def max_bank_rad(self) -> float:
        """Bank limit giving ``turning_radius_m`` at ``speed_mps``: atan(V^2 / (g r))."""
        return math.atan(self.speed_mps**2 / (G_MPS2 * self.turning_radius_m))


#: Keys a scenario may hold, per object (anything else is a typo and refused).
KEYS = {
    "scenario": ("name", "units", "frame", "area", "obstacles", "buffer_m", "buffer_style",
                 "start", "goal", "turning_radius_m", "aircraft", "cost"),
    "area": ("x_min", "x_max", "y_min", "y_max", "rule"),
    "pose": ("x", "y", "heading_deg", "yaw_rad"),
    "aircraft": ("V_ms", "g", "bank_limit_deg", "formula"),
    "obstacle": ("name", "vertices"),
}


def _known_keys(obj: dict, kind: str, field: str) -> None:
    for key in obj:
        if key not in KEYS[kind]:
            where = f"{field}.{key}" if field else str(key)
            raise InputError(f"{where}: unknown key; allowed keys are {', '.join(KEYS[kind])}, "
                             f"got {limits.got(key, 40)}")


def _num(obj: dict, key: str, field: str, *, positive: bool = False,
         rng: str = "coordinate_m") -> float:
    if key not in obj:
        raise InputError(f"{field}: is required, got nothing")
    v = limits.check_number(obj[key], field, None)
    if positive and not v > 0:
        raise InputError(f"{field}: must be > 0, got {obj[key]!r}")
    return limits.check_number(v, field, rng)


def _obj(parent: dict, key: str, field: str) -> dict:
    if key not in parent:
        raise InputError(f"{field}: is required, got nothing")
    v = parent[key]
    if not isinstance(v, dict):
        raise InputError(f"{field}: must be an object, got {type(v).__name__}")
    return v


def _pose(doc: dict, key: str) -> tuple[float, float, float]:
    p = _obj(doc, key, key)
    _known_keys(p, "pose", key)
    x = _num(p, "x", f"{key}.x")
    y = _num(p, "y", f"{key}.y")
    h_deg = _num(p, "heading_deg", f"{key}.heading_deg", rng="heading_deg")
    psi = float(deg_to_rad(h_deg))
    if "yaw_rad" in p:
        yaw = _num(p, "yaw_rad", f"{key}.yaw_rad", rng="heading_rad")
        if abs((yaw - psi + math.pi) % (2 * math.pi) - math.pi) > 1e-6:
            raise InputError(f"{key}.yaw_rad: must agree with heading_deg ({h_deg} deg = "
                             f"{psi:.6f} rad modulo 2 pi), got {yaw!r}")
    return (x, y, psi)


def scenario_from_dict(doc: dict) -> RouteScenario:
    """Build a :class:`RouteScenario` from the parsed JSON document."""
    if not isinstance(doc, dict):
        raise InputError(f"scenario: must be a JSON object, got {type(doc).__name__}")
    _known_keys(doc, "scenario", "")
    area = _obj(doc, "area", "area")
    _known_keys(area, "area", "area")
    bounds = tuple(_num(area, k, f"area.{k}") for k in ("x_min", "x_max", "y_min", "y_max"))
    if not (bounds[0] < bounds[1]):
        raise InputError(f"area.x_max: must be > x_min ({bounds[0]}), got {bounds[1]}")
    if not (bounds[2] < bounds[3]):
        raise InputError(f"area.y_max: must be > y_min ({bounds[2]}), got {bounds[3]}")
    obstacles = doc.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise InputError(f"obstacles: must be a list, got {type(obstacles).__name__}")
    limits.check_count(len(obstacles), "obstacles", limits.MAX_ZONES, what="obstacles")
    zones = []
    for i, ob in enumerate(obstacles):
        if not isinstance(ob, dict):
            raise InputError(f"obstacles[{i}]: must be an object, got {type(ob).__name__}")
        _known_keys(ob, "obstacle", f"obstacles[{i}]")
        name = limits.check_label(ob.get("name", f"obstacle {i}"), f"obstacles[{i}].name")
        verts = ob.get("vertices")
        if isinstance(verts, list):
            limits.check_count(len(verts), f"obstacles[{i}].vertices",
                               limits.MAX_POLYGON_POINTS, lo=3, what="vertices")
        try:
            v = np.asarray(verts, dtype=float)
        except (TypeError, ValueError, OverflowError):
            v = None
        if v is None or v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3 or not np.isfinite(
                v).all():
            raise InputError(f"obstacles[{i}].vertices: must be >= 3 finite [north, east] pairs, "
                             f"got {limits.got(verts)}")
        limits.check_coordinates(v, f"obstacles[{i}].vertices")
        zones.append(NoFlyZone(name, v))
    buffer_m = _num(doc, "buffer_m", "buffer_m", rng="buffer_m") if "buffer_m" in doc else 0.0
    radius = _num(doc, "turning_radius_m", "turning_radius_m", positive=True, rng="radius_m")
    # bounded work: a turn wider than the area cannot be flown inside it, and the lattice
    # search grows with the area measured in turn radii
    extent_m = max(bounds[1] - bounds[0], bounds[3] - bounds[2])
    if radius > extent_m:
        raise InputError(f"turning_radius_m: must be at most the area's larger side "
                         f"({extent_m:g} m), got {radius!r}")
    if extent_m / radius > MAX_AREA_IN_RADII:
        raise InputError(f"turning_radius_m: must be at least 1/{MAX_AREA_IN_RADII} of the "
                         f"area's larger side ({extent_m / MAX_AREA_IN_RADII:g} m; the lattice "
                         f"search grows with the area in turn radii), got {radius!r}")
    speed = DEFAULT_SPEED_MPS
    if "aircraft" in doc:
        ac = _obj(doc, "aircraft", "aircraft")
        _known_keys(ac, "aircraft", "aircraft")
        if "V_ms" in ac:
            speed = _num(ac, "V_ms", "aircraft.V_ms", positive=True, rng="airspeed_mps")
    try:
        airspace = Airspace(bounds, zones, buffer_m)
    except InputError as exc:
        text = str(exc)
        raise InputError(f"obstacles: {text if len(text) <= 200 else text[:197] + '...'}"
                         ) from None
    name = limits.check_label(doc.get("name", "scenario"), "name")
    return RouteScenario(str(name), airspace, _pose(doc, "start"), _pose(doc, "goal"), radius,
                         speed)


def load_scenario(path: str | Path) -> RouteScenario:
    """Read a scenario JSON file; InputError naming the file or the field on bad input."""
    text = limits.read_text(path, "scenario", "scenario")
    return scenario_from_dict(limits.load_json_text(text, "scenario"))
