"""Plain inputs of the exports: orbits, detections, trajectory spans, one vehicle's part, and
the options (firmware, loiter item, tolerances)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum, IntEnum

import numpy as np

from aerospline.errors import InputError
from aerospline.spline import Trajectory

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
