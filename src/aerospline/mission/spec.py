"""The mission as plain domain data (Sec. 2): area, zones, wind, network, vehicles, targets.

Everything here is SI and radians in the local frame of :mod:`aerospline.units` (x north, y east,
metres; heading clockwise from north). Positions are float arrays, ``(2,)`` for one point and
``(n, 2)`` for polygons and paths, columns (north_m, east_m); they are copied and made read-only at
construction, so a :class:`Mission` can be shared between planner, simulator and manager.

The geodetic origin is kept only as metadata for exports (GeoJSON, KML, QGroundControl plans): it
is a :class:`GeoOrigin` in radians. Conversions between WGS-84 and the local frame live in
``aerospline.io.geodesy``; this module does no I/O and knows no degrees.

Polygons are stored open (the first vertex is not repeated). Objects check their input once, at
construction, with ``<field>: <what it must be>, got <value>`` messages; the mission file loader
(``aerospline.io.mission_file``) checks files earlier and names the key path in the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from aerospline.errors import InputError
from aerospline.model import Airframe
from aerospline.planning.airspace import NoFlyZone
from aerospline.units import wind_vector

__all__ = [
    "Fault",
    "GeoOrigin",
    "Location",
    "LocationKind",
    "Mission",
    "Network",
    "NoFlyZone",
    "Sensor",
    "Separation",
    "Target",
    "Vehicle",
    "Wind",
]


def _check(ok: bool, fld: str, must: str, got: object) -> None:
    if not ok:
        raise InputError(f"{fld}: {must}, got {got!r}")


def _finite_number(value: object, fld: str, *, positive: bool = False,
                   non_negative: bool = False) -> float:
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    _check(ok and math.isfinite(float(value)), fld, "must be a finite number", value)
    v = float(value)
    if positive:
        _check(v > 0, fld, "must be > 0", v)
    if non_negative:
        _check(v >= 0, fld, "must be >= 0", v)
    return v


def _points(value: object, fld: str, *, min_points: int = 1) -> np.ndarray:
    """A read-only float copy of ``value`` with shape (n, 2), n >= min_points, all finite."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{fld}: must be an array of (north_m, east_m) points, "
                         f"got {value!r}") from None
    _check(arr.ndim == 2 and arr.shape[1] == 2 and arr.shape[0] >= min_points, fld,
           f"must have shape (n, 2) with n >= {min_points}", arr.shape)
    _check(bool(np.all(np.isfinite(arr))), fld, "must be finite", arr.tolist())
    arr.setflags(write=False)
    return arr


def _point(value: object, fld: str) -> np.ndarray:
    """A read-only float copy of one (north_m, east_m) point, shape (2,)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{fld}: must be a (north_m, east_m) point, got {value!r}") from None
    _check(arr.shape == (2,), fld, "must have shape (2,)", arr.shape)
    _check(bool(np.all(np.isfinite(arr))), fld, "must be finite", arr.tolist())
    arr.setflags(write=False)
    return arr


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


@dataclass(frozen=True)
class GeoOrigin:
    """The WGS-84 point at which the local frame is anchored (export metadata only).

    Parameters
    ----------
    lat_rad, lon_rad : float
        Geodetic latitude in [-pi/2, pi/2] and longitude in [-pi, pi], rad.
    height_m : float
        Ellipsoidal height of the origin, m (0 when the file gives none). The planning plane lies
        ``Mission.altitude_m`` above it.
    """

    lat_rad: float
    lon_rad: float
    height_m: float = 0.0

    def __post_init__(self) -> None:
        lat = _finite_number(self.lat_rad, "origin.lat_rad")
        lon = _finite_number(self.lon_rad, "origin.lon_rad")
        _check(abs(lat) <= math.pi / 2, "origin.lat_rad", "must be in [-pi/2, pi/2]", lat)
        _check(abs(lon) <= math.pi, "origin.lon_rad", "must be in [-pi, pi]", lon)
        _set(self, "lat_rad", lat)
        _set(self, "lon_rad", lon)
        _set(self, "height_m", _finite_number(self.height_m, "origin.height_m"))


@dataclass(frozen=True)
class Wind:
    """A steady wind with gusts.

    Parameters
    ----------
    speed_mps : float
        Mean wind speed, m/s (>= 0).
    from_rad : float
        Direction the wind blows FROM, clockwise from north, rad, wrapped to [0, 2 pi).
    gust_mps : float
        Gust amplitude, m/s (>= 0).
    """

    speed_mps: float = 0.0
    from_rad: float = 0.0
    gust_mps: float = 0.0

    def __post_init__(self) -> None:
        _set(self, "speed_mps", _finite_number(self.speed_mps, "wind.speed_mps",
                                               non_negative=True))
        _set(self, "from_rad", _finite_number(self.from_rad, "wind.from_rad") % (2 * math.pi))
        _set(self, "gust_mps", _finite_number(self.gust_mps, "wind.gust_mps",
                                              non_negative=True))

    @property
    def vector_ne_mps(self) -> np.ndarray:
        """Mean wind velocity (north, east), m/s, shape (2,): where the air moves TO."""
        return wind_vector(self.speed_mps, self.from_rad)

    def simulator_wind(self, *, gust_mps: float | None = None):
        """The simulator's wind (:class:`aerospline.sim.simulate.WindModel`) of this wind.

        The mean is :attr:`vector_ne_mps`; the gust standard deviation per component is
        ``gust_mps`` when given (a command-line override), else :attr:`gust_mps`. The one
        conversion from a mission's wind to the simulator's (mission manager, ``simulate``,
        ``fly``).
        """
        from aerospline.sim.simulate import WindModel

        vec = self.vector_ne_mps
        return WindModel((float(vec[0]), float(vec[1])),
                         self.gust_mps if gust_mps is None else float(gust_mps))


@dataclass(frozen=True)
class Network:
    """The inter-vehicle and ground link.

    Parameters
    ----------
    rate_hz : float
        Message rate per vehicle, Hz (> 0).
    packet_loss : float
        Probability that a message is dropped, in [0, 1].
    range_m : float or None
        Link range, m (> 0); None means unlimited.
    """

    rate_hz: float = 5.0
    packet_loss: float = 0.1
    range_m: float | None = None

    def __post_init__(self) -> None:
        _set(self, "rate_hz", _finite_number(self.rate_hz, "network.rate_hz", positive=True))
        p = _finite_number(self.packet_loss, "network.packet_loss")
        _check(0.0 <= p <= 1.0, "network.packet_loss", "must be in [0, 1]", p)
        _set(self, "packet_loss", p)
        if self.range_m is not None:
            _set(self, "range_m", _finite_number(self.range_m, "network.range_m", positive=True))


@dataclass(frozen=True)
class Sensor:
    """A downward sensor with a circular footprint.

    Parameters
    ----------
    footprint_radius_m : float
        Ground radius around the vehicle within which a target can be seen, m (> 0).
    detection_probability : float
        Probability of detecting a target inside the footprint, per pass, in [0, 1].
    """

    footprint_radius_m: float = 150.0
    detection_probability: float = 0.9

    def __post_init__(self) -> None:
        _set(self, "footprint_radius_m", _finite_number(
            self.footprint_radius_m, "sensor.footprint_radius_m", positive=True))
        p = _finite_number(self.detection_probability, "sensor.detection_probability")
        _check(0.0 <= p <= 1.0, "sensor.detection_probability", "must be in [0, 1]", p)
        _set(self, "detection_probability", p)


#: Default horizontal separation minimum E for small fixed-wing teams, m (docs/separation.md).
DEFAULT_HORIZONTAL_SEPARATION_M = 50.0
#: Default vertical separation minimum, m (docs/separation.md).
DEFAULT_VERTICAL_SEPARATION_M = 15.0


@dataclass(frozen=True)
class Separation:
    """Separation minima between aircraft of the team (docs/separation.md).

    Parameters
    ----------
    horizontal_m : float
        E: least horizontal distance two aircraft may come at equal times, m (> 0).
    vertical_m : float
        Aircraft at least this far apart in altitude are clear whatever their horizontal
        distance, m (> 0).
    altitude_layers : bool
        The plan may move a vehicle to another altitude layer (``vertical_m`` above the
        highest in use) to resolve a conflict that timing does not.
    """

    horizontal_m: float = DEFAULT_HORIZONTAL_SEPARATION_M
    vertical_m: float = DEFAULT_VERTICAL_SEPARATION_M
    altitude_layers: bool = False

    def __post_init__(self) -> None:
        _set(self, "horizontal_m", _finite_number(self.horizontal_m, "separation.horizontal_m",
                                                  positive=True))
        _set(self, "vertical_m", _finite_number(self.vertical_m, "separation.vertical_m",
                                                positive=True))
        _check(isinstance(self.altitude_layers, bool), "separation.altitude_layers",
               "must be true or false", self.altitude_layers)


@dataclass(frozen=True, eq=False)
class Vehicle:
    """One aircraft of the team with its start, optional goal and time budget (Sec. 4).

    Parameters
    ----------
    id : str
        Unique vehicle id.
    airframe : Airframe
        Flight envelope and roll dynamics.
    start_ne_m : array (2,)
        Start position S_i (north_m, east_m).
    start_heading_rad : float
        Start heading, clockwise from north, rad, wrapped to [-pi, pi).
    time_budget_s : float
        T_MAX_i, s (> 0).
    goal_ne_m : array (2,) or None
        Where the route must end (G_i); None: the route may end anywhere.
    sensor : Sensor
        The vehicle's sensor.
    altitude_m : float or None
        The vehicle's flight altitude, m (> 0); None: the mission's
        (:meth:`Mission.altitude_of`).
    """

    id: str
    airframe: Airframe
    start_ne_m: np.ndarray
    start_heading_rad: float
    time_budget_s: float
    goal_ne_m: np.ndarray | None = None
    sensor: Sensor = field(default_factory=Sensor)
    altitude_m: float | None = None

    def __post_init__(self) -> None:
        _check(isinstance(self.id, str) and self.id != "", "vehicle.id",
               "must be a non-empty string", self.id)
        _check(isinstance(self.airframe, Airframe), f"vehicle {self.id!r}.airframe",
               "must be an Airframe", type(self.airframe).__name__)
        _set(self, "start_ne_m", _point(self.start_ne_m, f"vehicle {self.id!r}.start_ne_m"))
        psi = _finite_number(self.start_heading_rad, f"vehicle {self.id!r}.start_heading_rad")
        _set(self, "start_heading_rad", (psi + math.pi) % (2 * math.pi) - math.pi)
        _set(self, "time_budget_s", _finite_number(
            self.time_budget_s, f"vehicle {self.id!r}.time_budget_s", positive=True))
        if self.goal_ne_m is not None:
            _set(self, "goal_ne_m", _point(self.goal_ne_m, f"vehicle {self.id!r}.goal_ne_m"))
        if self.altitude_m is not None:
            _set(self, "altitude_m", _finite_number(self.altitude_m,
                                                    f"vehicle {self.id!r}.altitude_m",
                                                    positive=True))
        _check(isinstance(self.sensor, Sensor), f"vehicle {self.id!r}.sensor",
               "must be a Sensor", type(self.sensor).__name__)


class LocationKind(Enum):
    """What a probable target location is: a sub-goal point or a traverse to fly along."""

    POINT = "point"
    TRAVERSE = "traverse"


@dataclass(frozen=True, eq=False)
class Location:
    """A probable location of a target: a point (n = 1) or a traverse polyline (n >= 2).

    Parameters
    ----------
    path_ne_m : array (n, 2)
        The point (n = 1) or the traverse vertices in flying order (n >= 2), (north_m, east_m).

    Examples
    --------
    >>> Location.point([100.0, 50.0]).kind
    <LocationKind.POINT: 'point'>
    >>> Location([[0.0, 0.0], [0.0, 300.0], [400.0, 300.0]]).length_m
    700.0
    """

    path_ne_m: np.ndarray

    def __post_init__(self) -> None:
        _set(self, "path_ne_m", _points(self.path_ne_m, "location.path_ne_m"))

    @classmethod
    def point(cls, pos_ne_m) -> Location:
        """A point location at ``pos_ne_m`` (2,)."""
        return cls(np.reshape(np.asarray(pos_ne_m, dtype=float), (1, 2)))

    @property
    def kind(self) -> LocationKind:
        """POINT for one vertex, TRAVERSE for two or more."""
        return LocationKind.POINT if len(self.path_ne_m) == 1 else LocationKind.TRAVERSE

    @property
    def start_ne_m(self) -> np.ndarray:
        """Where covering this location starts, (2,)."""
        return self.path_ne_m[0]

    @property
    def end_ne_m(self) -> np.ndarray:
        """Where covering this location ends, (2,) (the point itself for a point)."""
        return self.path_ne_m[-1]

    @property
    def length_m(self) -> float:
        """Length of the traverse polyline, m (0 for a point)."""
        return float(np.sum(np.linalg.norm(np.diff(self.path_ne_m, axis=0), axis=1)))


@dataclass(frozen=True, eq=False)
class Target:
    """A target with its probable locations and, for simulation, where it truly is.

    Parameters
    ----------
    id : str
        Unique target id.
    locations : tuple of Location
        Probable locations (at least one), the sub-goals when this target is planned for.
    true_location_ne_m : array (2,) or None
        Simulation truth; None means the target is not present.
    confirm_orbit_s : float
        Orbit time around a detection before it counts as confirmed, s (>= 0).
    """

    id: str
    locations: tuple[Location, ...]
    true_location_ne_m: np.ndarray | None = None
    confirm_orbit_s: float = 60.0

    def __post_init__(self) -> None:
        _check(isinstance(self.id, str) and self.id != "", "target.id",
               "must be a non-empty string", self.id)
        locs = tuple(self.locations)
        _check(len(locs) >= 1 and all(isinstance(x, Location) for x in locs),
               f"target {self.id!r}.locations", "must be one or more Location", self.locations)
        _set(self, "locations", locs)
        if self.true_location_ne_m is not None:
            _set(self, "true_location_ne_m",
                 _point(self.true_location_ne_m, f"target {self.id!r}.true_location_ne_m"))
        _set(self, "confirm_orbit_s", _finite_number(
            self.confirm_orbit_s, f"target {self.id!r}.confirm_orbit_s", non_negative=True))


@dataclass(frozen=True)
class Fault:
    """A simulated loss: vehicle ``vehicle`` drops out at mission time ``lost_at_s`` (>= 0)."""

    vehicle: str
    lost_at_s: float

    def __post_init__(self) -> None:
        _set(self, "lost_at_s", _finite_number(self.lost_at_s, f"fault {self.vehicle!r}.lost_at_s",
                                               non_negative=True))


@dataclass(frozen=True, eq=False)
class Mission:
    """A surveillance mission (Sec. 2): a team, prioritized targets and the airspace.

    Parameters
    ----------
    name : str
        Mission name.
    area_ne_m : array (n, 2), n >= 3
        Operating area polygon (open), (north_m, east_m); nothing may leave it.
    vehicles : tuple of Vehicle
        The team, ids unique, at least one.
    targets : tuple of Target
        In priority order: ``targets[0]`` is planned for first. Ids unique.
    zones : tuple of NoFlyZone
        Stationary obstacles with their buffers.
    wind : Wind
        Steady wind (calm by default).
    network : Network
        Link model.
    faults : tuple of Fault
        Simulated vehicle losses (simulation only).
    altitude_m : float
        Constant planning altitude above the origin, m (> 0).
    origin : GeoOrigin or None
        Geodetic anchor of the local frame, for exports; None for a purely local mission.
    separation : Separation
        Separation minima between the team's aircraft.
    """

    name: str
    area_ne_m: np.ndarray
    vehicles: tuple[Vehicle, ...]
    targets: tuple[Target, ...]
    zones: tuple[NoFlyZone, ...] = ()
    wind: Wind = field(default_factory=Wind)
    network: Network = field(default_factory=Network)
    faults: tuple[Fault, ...] = ()
    altitude_m: float = 120.0
    origin: GeoOrigin | None = None
    separation: Separation = field(default_factory=Separation)

    def __post_init__(self) -> None:
        _check(isinstance(self.name, str) and self.name != "", "mission.name",
               "must be a non-empty string", self.name)
        _set(self, "area_ne_m", _points(self.area_ne_m, "mission.area_ne_m", min_points=3))
        for attr, cls in (("vehicles", Vehicle), ("targets", Target), ("zones", NoFlyZone),
                          ("faults", Fault)):
            items = tuple(getattr(self, attr))
            _check(all(isinstance(x, cls) for x in items), f"mission.{attr}",
                   f"must contain only {cls.__name__}", [type(x).__name__ for x in items])
            _set(self, attr, items)
        _check(len(self.vehicles) >= 1, "mission.vehicles", "must have at least one vehicle", 0)
        for attr in ("vehicles", "targets"):
            ids = [x.id for x in getattr(self, attr)]
            dup = sorted({i for i in ids if ids.count(i) > 1})
            _check(not dup, f"mission.{attr}", "ids must be unique", dup)
        known = {v.id for v in self.vehicles}
        for f in self.faults:
            _check(f.vehicle in known, "fault.vehicle", f"must be one of {sorted(known)}",
                   f.vehicle)
        _set(self, "altitude_m", _finite_number(self.altitude_m, "mission.altitude_m",
                                                positive=True))
        _check(isinstance(self.wind, Wind), "mission.wind", "must be a Wind", self.wind)
        _check(isinstance(self.network, Network), "mission.network", "must be a Network",
               self.network)
        _check(self.origin is None or isinstance(self.origin, GeoOrigin), "mission.origin",
               "must be a GeoOrigin or None", self.origin)
        _check(isinstance(self.separation, Separation), "mission.separation",
               "must be a Separation", self.separation)

    def altitude_of(self, vehicle_id: str) -> float:
        """The flight altitude of a vehicle, m: its own, else the mission's."""
        v = self.vehicle(vehicle_id)
        return float(self.altitude_m if v.altitude_m is None else v.altitude_m)

    @property
    def vehicle_ids(self) -> tuple[str, ...]:
        """Vehicle ids in file order."""
        return tuple(v.id for v in self.vehicles)

    @property
    def target_ids(self) -> tuple[str, ...]:
        """Target ids in priority order."""
        return tuple(t.id for t in self.targets)

    def vehicle(self, vehicle_id: str) -> Vehicle:
        """The vehicle called ``vehicle_id``; InputError listing the ids otherwise."""
        for v in self.vehicles:
            if v.id == vehicle_id:
                return v
        raise InputError(f"vehicle: must be one of {list(self.vehicle_ids)}, got {vehicle_id!r}")

    def target(self, target_id: str) -> Target:
        """The target called ``target_id``; InputError listing the ids otherwise."""
        for t in self.targets:
            if t.id == target_id:
                return t
        raise InputError(f"target: must be one of {list(self.target_ids)}, got {target_id!r}")
