"""What a mission run produced (Sec. 2): the result of the mission manager and its records.

All positions are local (north_m, east_m) of ``result.mission`` (``mission.origin`` anchors them
for GeoJSON / KML / QGroundControl), times are mission times in s from the start, angles rad.

``MissionResult``
    ``mission`` (Mission), ``seed`` (int), ``events`` (tuple of :class:`~aerospline.mission.
    events.Event`, in time order), ``tracks`` (dict vehicle id -> :class:`Track`, what was flown),
    ``legs`` (tuple of :class:`Leg`: every trajectory a vehicle was sent, per vehicle and phase,
    with the part of it flown), ``detections`` (tuple of :class:`Detection`), ``orbits`` (tuple
    of :class:`Orbit`), ``targets`` (tuple of :class:`TargetOutcome`, priority order),
    ``link`` (dict vehicle id -> :class:`LinkTraffic`), ``replans`` (tuple of :class:`Replan`,
    with the measured planning time of each), ``lost`` (dict vehicle id -> time lost, s),
    ``metrics`` (dict of coordination and path-following figures, see :meth:`MissionResult.row`),
    ``phases`` (tuple of :class:`Phase`, only with ``figures=True``: each phase's segment table
    and simulator result, for Figs. 1, 11, 12), ``wall_time_s``, ``error`` (None, or the message
    of a run that failed with ``capture_errors=True``).

``Track`` (one vehicle): ``time_s`` (m,), ``pos_ne_m`` (m, 2), ``heading_rad``, ``bank_rad``,
    ``speed_mps``, ``speed_command_mps``, ``cross_track_m``, ``phase`` (m,) int; one row per
    simulator step while the vehicle flies (every phase appended, no duplicate switch rows).

``Leg`` (a trajectory sent to a vehicle): ``vehicle``, ``phase``, ``kind`` (:class:`LegKind`:
    SEARCH, ORBIT, HOME), ``target`` (id or None), ``sub_goal_ids``, ``trajectory`` (the
    coordinated, subdivided Trajectory the vehicle received), ``start_s`` (when it began flying
    it), ``end_s`` (when it was replaced or finished), ``flown_length_m``, ``messages`` (tuple of
    the 122-byte link messages, one per piece, :func:`aerospline.io.messages.encode_piece` layout),
    ``segment_start_s`` (mission time at which each table segment starts, nominal).

``Orbit``: ``vehicle``, ``target``, ``center_ne_m`` (2,), ``radius_m``, ``clockwise`` (bool),
    ``start_s`` (circle entry, nominal), ``duration_s`` (confirm_orbit_s), ``end_s`` (confirmed,
    NaN if not reached), ``trajectory`` (entry + circle pieces), ``feasible`` (bool).

``Detection``: ``target``, ``vehicle``, ``time_s``, ``vehicle_ne_m`` (2,), ``target_ne_m`` (2,),
    ``range_m``, ``confirmed_s`` (NaN until confirmed).

``TargetOutcome``: ``target``, ``status`` (:class:`TargetStatus`: CONFIRMED, DETECTED (orbit not
    finished), ABANDONED, NOT_FOUND (the mission ended first)), ``present`` (has a true location),
    ``detected_s``, ``confirmed_s`` (NaN when not), ``vehicle`` (None when not detected),
    ``covered`` (location ids covered, with the time each was reached: tuple of (id, time_s)).

``LinkTraffic``: ``messages``, ``bytes`` (sum of the message sizes received),
    ``dense_points``, ``dense_bytes`` (the same trajectories as waypoints every
    :data:`DENSE_SPACING_M` m at :data:`DENSE_POINT_BYTES` bytes each).

``Replan``: ``time_s`` (event), ``switch_s`` (when the new plans take over), ``trigger``
    (EventKind), ``target`` (id or None), ``vehicles``, ``planning_s`` (measured wall time of
    the planner and fit), ``latency_budget_s`` (the look-ahead used for the future point).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from aerospline.mission.events import Event, EventKind
from aerospline.mission.spec import Mission
from aerospline.spline.trajectory import Trajectory

#: Waypoint spacing of the dense path the link figures compare against, m (the planner's).
DENSE_SPACING_M = 1.0
#: Bytes per dense waypoint: north and east as int32 centimetres, like the message's points.
DENSE_POINT_BYTES = 8
#: Size of one piece message of ``aerospline.io.messages`` (fixed layout, 12-point quartic), bytes.
#: The mission layer may not import io; without an ``encoder`` the link is counted with this
#: (tests/mission check it against io.messages.MESSAGE_SIZE_BYTES).
PIECE_MESSAGE_BYTES = 122


class LegKind(enum.Enum):
    """What a trajectory sent to a vehicle is for."""

    SEARCH = "search"
    ORBIT = "orbit"
    HOME = "home"


class TargetStatus(enum.Enum):
    """How a target ended."""

    CONFIRMED = "confirmed"
    DETECTED = "detected"
    ABANDONED = "abandoned"
    NOT_FOUND = "not_found"


@dataclass(frozen=True, eq=False)
class Track:
    """What one vehicle flew: per simulator step while it flies (see module docs)."""

    vehicle: str
    time_s: np.ndarray
    pos_ne_m: np.ndarray
    heading_rad: np.ndarray
    bank_rad: np.ndarray
    speed_mps: np.ndarray
    speed_command_mps: np.ndarray
    cross_track_m: np.ndarray
    phase: np.ndarray

    @property
    def distance_m(self) -> float:
        """Length of the flown polyline, m."""
        if self.pos_ne_m.shape[0] < 2:
            return 0.0
        return float(np.sum(np.linalg.norm(np.diff(self.pos_ne_m, axis=0), axis=1)))


@dataclass(frozen=True, eq=False)
class Leg:
    """A trajectory sent to a vehicle in one phase, and how much of it was flown."""

    vehicle: str
    phase: int
    kind: LegKind
    target: str | None
    sub_goal_ids: tuple[str, ...]
    trajectory: Trajectory
    start_s: float
    end_s: float
    flown_length_m: float
    messages: tuple[bytes, ...]
    segment_start_s: tuple[float, ...]


@dataclass(frozen=True, eq=False)
class Orbit:
    """A confirmation orbit around a detected target (radius >= r_min of the airframe)."""

    vehicle: str
    target: str
    center_ne_m: np.ndarray
    radius_m: float
    clockwise: bool
    start_s: float
    duration_s: float
    end_s: float
    trajectory: Trajectory
    feasible: bool


@dataclass(frozen=True, eq=False)
class Detection:
    """A target seen by a vehicle's sensor."""

    target: str
    vehicle: str
    time_s: float
    vehicle_ne_m: np.ndarray
    target_ne_m: np.ndarray
    range_m: float
    confirmed_s: float = math.nan


@dataclass(frozen=True)
class TargetOutcome:
    """How a target of the list ended (see module docs)."""

    target: str
    status: TargetStatus
    present: bool
    detected_s: float
    confirmed_s: float
    vehicle: str | None
    covered: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class LinkTraffic:
    """Bytes a vehicle received as piece messages, against the dense path of the same plans."""

    messages: int
    bytes: int
    dense_points: int
    dense_bytes: int


@dataclass(frozen=True)
class Replan:
    """One call of the planner during the mission, with its measured latency."""

    time_s: float
    switch_s: float
    trigger: EventKind
    target: str | None
    vehicles: tuple[str, ...]
    planning_s: float
    latency_budget_s: float
    search_stopped_at_limit: bool = False  # the team search ran into its time limit


@dataclass(frozen=True, eq=False)
class Phase:
    """One stretch of coordinated flight between two re-plans (figures only)."""

    index: int
    start_s: float
    end_s: float
    vehicles: tuple[str, ...]
    planned: tuple[Trajectory, ...]
    sub_goal_pieces: tuple[tuple[int, ...], ...]
    table: object  # coordination.segments.SegmentTable
    sim: object  # sim.simulate.SimResult, over the whole phase as simulated (times from 0)


@dataclass(frozen=True, eq=False)
class MissionResult:
    """Everything a mission run produced (see the module docs for each field)."""

    mission: Mission
    seed: int
    events: tuple[Event, ...]
    tracks: dict
    legs: tuple[Leg, ...]
    detections: tuple[Detection, ...]
    orbits: tuple[Orbit, ...]
    targets: tuple[TargetOutcome, ...]
    link: dict
    replans: tuple[Replan, ...]
    lost: dict
    metrics: dict
    phases: tuple[Phase, ...] = ()
    wall_time_s: float = 0.0
    error: str | None = None

    @property
    def end_s(self) -> float:
        """Mission time of the last event, s."""
        return max((e.time_s for e in self.events), default=0.0)

    def row(self) -> dict:
        """One flat dict of figures (campaign row); see :func:`result_row`."""
        return result_row(self)


def _f(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def run_succeeded(row) -> bool:
    """A run succeeded when it did not fail and every present target was confirmed.

    The one definition of success: :func:`result_row` writes it as the row's ``success``,
    ``aerospline run`` exits 0 on it, and campaign summaries count it. ``row`` is a result row
    (a mapping with ``error``, ``targets_present`` and ``targets_confirmed``).
    """
    if row.get("error"):
        return False
    present, confirmed = row.get("targets_present"), row.get("targets_confirmed")
    if present is None or confirmed is None:
        return False
    return int(confirmed) >= int(present)


def result_row(result: MissionResult) -> dict:
    """Flat metrics of a run (one campaign row); every value a number, string, bool or None.

    Keys: ``seed``, ``error``, ``targets_present``, ``targets_confirmed``, ``targets_detected``,
    ``targets_abandoned``, ``success`` (every present target confirmed), per target
    ``<id>_status``, ``<id>_detected_s``, ``<id>_confirmed_s``, ``<id>_vehicle``;
    ``first_detection_s``, ``last_confirmation_s``, ``mission_time_s``, ``distance_m`` (team),
    ``distance_<vehicle>_m``, ``budget_used_<vehicle>_s``; each aircraft against its own airframe:
    ``max_bank_<vehicle>_deg`` and ``bank_excess_<vehicle>_deg`` (largest flown bank magnitude
    and its excess over the airframe's bank limit; <= 0 within it), ``speed_min_<vehicle>_mps``,
    ``speed_max_<vehicle>_mps`` (flown airspeed) and ``speed_excess_<vehicle>_mps`` (how far
    the flown speed or its command left the airframe's band; 0 inside), with the team's worst
    ``bank_excess_max_deg`` and ``speed_excess_max_mps``; the coordination and path-following
    figures of :attr:`MissionResult.metrics` (``cross_track_rms_m``, ``cross_track_max_m``,
    ``coordination_error_max_s``, ``arrival_spread_max_s``, ``saturation_max_s``); separation
    ``min_separation_<a>_<b>_m`` per pair, ``min_separation_m``, ``separation_losses``, and
    the plan-time resolutions ``separation_resolutions`` (actions taken),
    ``separation_unresolved`` (pairs left in conflict) and ``separation_cost_s`` (delays
    added) (docs/separation.md); link figures
    ``link_messages``, ``link_bytes``, ``dense_bytes``, ``link_ratio``; ``replans``,
    ``replan_max_s``, ``replan_mean_s``; faults ``faults`` (count in the mission),
    ``vehicles_lost`` (comma-separated ids) and ``lost_at_s`` (earliest); ``wall_time_s``.
    """
    row: dict = {"seed": int(result.seed), "error": result.error}
    present = [t for t in result.targets if t.present]
    conf = [t for t in result.targets if t.status is TargetStatus.CONFIRMED]
    row["targets_present"] = len(present)
    row["targets_confirmed"] = len(conf)
    row["targets_detected"] = sum(t.status in (TargetStatus.CONFIRMED, TargetStatus.DETECTED)
                                  for t in result.targets)
    row["targets_abandoned"] = sum(t.status is TargetStatus.ABANDONED for t in result.targets)
    row["success"] = run_succeeded(row)
    for t in result.targets:
        row[f"{t.target}_status"] = t.status.value
        row[f"{t.target}_detected_s"] = _f(t.detected_s)
        row[f"{t.target}_confirmed_s"] = _f(t.confirmed_s)
        row[f"{t.target}_vehicle"] = t.vehicle
    det = [t.detected_s for t in result.targets if math.isfinite(t.detected_s)]
    cf = [t.confirmed_s for t in result.targets if math.isfinite(t.confirmed_s)]
    row["first_detection_s"] = min(det) if det else None
    row["last_confirmation_s"] = max(cf) if cf else None
    row["mission_time_s"] = float(result.end_s)
    total = 0.0
    for vid, tr in result.tracks.items():
        d = tr.distance_m
        total += d
        row[f"distance_{vid}_m"] = d
        row[f"budget_used_{vid}_s"] = float(tr.time_s[-1]) if tr.time_s.size else 0.0
    row["distance_m"] = total
    airframes = {v.id: v.airframe for v in result.mission.vehicles}
    bank_excess, speed_excess = [], []
    for vid, tr in result.tracks.items():
        af = airframes.get(vid)
        if af is None or not tr.time_s.size:
            continue
        bank = float(np.max(np.abs(tr.bank_rad)))
        row[f"max_bank_{vid}_deg"] = math.degrees(bank)
        row[f"bank_excess_{vid}_deg"] = math.degrees(bank - af.max_bank_rad)
        lo = float(min(np.min(tr.speed_mps), np.min(tr.speed_command_mps)))
        hi = float(max(np.max(tr.speed_mps), np.max(tr.speed_command_mps)))
        row[f"speed_min_{vid}_mps"] = float(np.min(tr.speed_mps))
        row[f"speed_max_{vid}_mps"] = float(np.max(tr.speed_mps))
        row[f"speed_excess_{vid}_mps"] = max(0.0, af.min_speed_mps - lo, hi - af.max_speed_mps)
        bank_excess.append(row[f"bank_excess_{vid}_deg"])
        speed_excess.append(row[f"speed_excess_{vid}_mps"])
    row["bank_excess_max_deg"] = max(bank_excess) if bank_excess else None
    row["speed_excess_max_mps"] = max(speed_excess) if speed_excess else None
    for k in ("cross_track_rms_m", "cross_track_max_m", "coordination_error_max_s",
              "arrival_spread_max_s", "saturation_max_s"):
        v = result.metrics.get(k)
        row[k] = None if v is None else _f(v)
    for k, v in result.metrics.items():  # separation: least per pair, least, losses
        if k.startswith("min_separation_"):
            row[k] = None if v is None else _f(v)
    for k in ("separation_losses", "separation_resolutions", "separation_unresolved",
              "separation_cost_s"):
        row[k] = result.metrics.get(k)
    msgs = sum(x.messages for x in result.link.values())
    nb = sum(x.bytes for x in result.link.values())
    dense = sum(x.dense_bytes for x in result.link.values())
    row.update(link_messages=msgs, link_bytes=nb, dense_bytes=dense,
               link_ratio=(nb / dense) if dense else None)
    lat = [r.planning_s for r in result.replans]
    row["replans"] = len(lat)
    row["replan_max_s"] = max(lat) if lat else None
    row["replan_mean_s"] = float(np.mean(lat)) if lat else None
    row["replans_search_stopped"] = sum(r.search_stopped_at_limit for r in result.replans)
    row["faults"] = len(result.mission.faults)
    row["vehicles_lost"] = ",".join(sorted(result.lost)) or None
    row["lost_at_s"] = min(result.lost.values()) if result.lost else None
    row["wall_time_s"] = float(result.wall_time_s)
    return row


