"""The mission manager (Sec. 2): plan, fit, coordinate, fly, discover and re-task to the end.

Entry point: :func:`run_mission` ``(mission, *, seed=0, figures=False, progress=None,
capture_errors=False) -> MissionResult``. It is a pure function of (mission, seed): no I/O, no
printing; ``progress(fraction, text)`` is called as the mission unfolds. ``aerospline run``
(cli/run.py) writes its outputs from the result; campaigns (issue 7) call it without figures and
keep :meth:`MissionResult.row`.

The result (stable; exports read it)
------------------------------------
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
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from aerospline.mission.events import Event, EventKind
from aerospline.mission.spec import Mission
from aerospline.spline.trajectory import Trajectory

__all__ = [
    "DENSE_POINT_BYTES",
    "DENSE_SPACING_M",
    "Detection",
    "Leg",
    "LegKind",
    "LinkTraffic",
    "ManagerConfig",
    "PIECE_MESSAGE_BYTES",
    "MissionResult",
    "Orbit",
    "Phase",
    "Replan",
    "TargetOutcome",
    "TargetStatus",
    "Track",
    "run_mission",
]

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


@dataclass(frozen=True)
class ManagerConfig:
    """Settings of the mission manager.

    Parameters
    ----------
    look_interval_s : float or None
        None: one sensor look per pass through the footprint (at entry), with the sensor's
        detection probability. A number: one look every this many seconds while inside.
    replan_latency_s : float
        Look-ahead of the future point from which vehicles are re-planned, s (Sec. 2: "from a
        future point on their current plan based on the time required for the solver").
    adaptive_latency : bool
        True: the look-ahead follows the measured planning time (1.25 x the last one, at least
        ``replan_latency_s``), and a plan that took longer than its look-ahead is redone from
        further ahead; runs then depend slightly on the machine's speed. False: always
        ``replan_latency_s`` (reproducible for a seed; a late plan is flagged ``late`` in its
        ``retasked`` events).
    planner_time_limit_s : float
        Team orienteering search limit per re-plan, s.
    dt_s : float
        Simulator step, s.
    min_segment_s : float
        Minimum segment duration (Sec. 2 footnote b), s.
    max_mission_s : float or None
        Stop the mission at this time; default the largest budget + 300 s.
    """

    look_interval_s: float | None = None
    replan_latency_s: float = 1.0
    adaptive_latency: bool = True
    planner_time_limit_s: float = 0.3
    dt_s: float = 0.05
    min_segment_s: float = 10.0
    max_mission_s: float | None = None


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


def result_row(result: MissionResult) -> dict:
    """Flat metrics of a run (one campaign row); every value a number, string, bool or None.

    Keys: ``seed``, ``error``, ``targets_present``, ``targets_confirmed``, ``targets_detected``,
    ``targets_abandoned``, ``success`` (every present target confirmed), per target
    ``<id>_status``, ``<id>_detected_s``, ``<id>_confirmed_s``, ``<id>_vehicle``;
    ``first_detection_s``, ``last_confirmation_s``, ``mission_time_s``, ``distance_m`` (team),
    ``distance_<vehicle>_m``, ``budget_used_<vehicle>_s``; the coordination and path-following
    figures of :attr:`MissionResult.metrics` (``cross_track_rms_m``, ``cross_track_max_m``,
    ``coordination_error_max_s``, ``arrival_spread_max_s``, ``saturation_max_s``); link figures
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
    row["success"] = result.error is None and all(
        t.status is TargetStatus.CONFIRMED for t in present)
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
    for k in ("cross_track_rms_m", "cross_track_max_m", "coordination_error_max_s",
              "arrival_spread_max_s", "saturation_max_s"):
        v = result.metrics.get(k)
        row[k] = None if v is None else _f(v)
    msgs = sum(x.messages for x in result.link.values())
    nb = sum(x.bytes for x in result.link.values())
    dense = sum(x.dense_bytes for x in result.link.values())
    row.update(link_messages=msgs, link_bytes=nb, dense_bytes=dense,
               link_ratio=(nb / dense) if dense else None)
    lat = [r.planning_s for r in result.replans]
    row["replans"] = len(lat)
    row["replan_max_s"] = max(lat) if lat else None
    row["replan_mean_s"] = float(np.mean(lat)) if lat else None
    row["faults"] = len(result.mission.faults)
    row["vehicles_lost"] = ",".join(sorted(result.lost)) or None
    row["lost_at_s"] = min(result.lost.values()) if result.lost else None
    row["wall_time_s"] = float(result.wall_time_s)
    return row


def run_mission(mission: Mission, *, seed: int = 0, figures: bool = False,
                progress: Callable[[float, str], None] | None = None,
                capture_errors: bool = False,
                config: ManagerConfig | None = None,
                encoder: Callable[..., bytes] | None = None) -> MissionResult:
    """Fly ``mission`` to the end with discovery and re-tasking (Sec. 2).

    Parameters
    ----------
    mission : Mission
    seed : int
        Seeds detections (one ``numpy.random.Generator``), gusts, packet drops and the planner.
    figures : bool, keyword-only
        Keep every phase's segment table and simulator result (:attr:`MissionResult.phases`).
    progress : callable(fraction, text), optional
        Called as mission time advances (fraction of the largest budget), with text
        ``"t=... s"``, and before every plan (``"planning at t=... s"``); last ``(1.0, "done")``.
    capture_errors : bool, keyword-only
        Return a result whose ``error`` holds the message instead of raising (campaign rows).
    config : ManagerConfig, optional
    encoder : callable, optional
        ``aerospline.io.messages.encode_piece`` (same signature): the link messages are encoded
        and kept in each :class:`Leg` (``aerospline run`` passes it; the mission layer cannot
        import io). Without it the link bytes are counted as :data:`PIECE_MESSAGE_BYTES` per
        piece and ``Leg.messages`` is empty.

    Returns
    -------
    MissionResult
    """
    t0 = time.perf_counter()
    try:
        flow = _Flow(mission, seed=int(seed), config=config or ManagerConfig(),
                           keep_phases=figures, progress=progress, encoder=encoder)
        flow.run()
        return flow.result(time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - a failed campaign run is a row
        if not capture_errors:
            raise
        return MissionResult(mission, int(seed), (), {}, (), (), (), (), {}, (), {}, {},
                             wall_time_s=time.perf_counter() - t0,
                             error=f"{type(exc).__name__}: {exc}")


# -- the flow ----------------------------------------------------------------------------------
# Vehicle status inside the flow.
_FLY, _ORBIT, _DONE, _LOST = "fly", "orbit", "done", "lost"
_SNAP_M = 0.05  # a cut this close to a piece end is made at the end


@dataclass
class _Goal:
    """A point along a vehicle's current path: a sub-goal, orbit entry or confirmation end."""

    id: str
    target: int
    loc: int  # location index; -1 for orbit marks
    s_m: float
    kind: str = "sub_goal"  # or "orbit_entry", "confirm"


@dataclass
class _Veh:
    idx: int
    spec: object
    status: str = _FLY
    path: Trajectory | None = None
    goals: list = None
    kind: LegKind = LegKind.SEARCH
    target: int | None = None
    state: np.ndarray | None = None
    speed: float = 0.0
    orbit: int | None = None  # index into flow.orbits while orbiting
    home: bool = False  # current path ends at the vehicle's goal
    seg_counter: int = 0


def _heading_at(traj: Trajectory, s: float) -> float:
    d1 = traj.derivatives_at_length([s], order=1)[0, 1]
    return math.atan2(d1[1], d1[0])


def _pose_at(traj: Trajectory, s: float) -> tuple[float, float, float]:
    p = traj.position_at_length([s])[0]
    return float(p[0]), float(p[1]), _heading_at(traj, s)


def _cut(traj: Trajectory, s_a: float, s_b: float | None = None) -> list:
    """Pieces of ``traj`` between arc lengths s_a and s_b (default its end), cut by subdivision."""
    from aerospline.spline.subdivision import subdivide

    ends = traj.piece_start_m
    s_b = traj.length_m if s_b is None else s_b
    out = []
    for k, pc in enumerate(traj.pieces):
        a, b = ends[k], ends[k + 1]
        if b <= s_a + _SNAP_M or a >= s_b - _SNAP_M:
            continue
        if s_a - a > _SNAP_M:
            pc = subdivide(pc, float(s_a - a))[1]
            a = s_a
        if b - s_b > _SNAP_M:
            pc = subdivide(pc, float(s_b - a))[0]
        out.append(pc)
    return out


def _piece_ends_at(traj: Trajectory, s_list) -> list[int]:
    ends = traj.piece_start_m[1:]
    out = []
    for s in s_list:
        k = int(np.argmin(np.abs(ends - s)))
        if abs(ends[k] - s) < 0.5 and (not out or k > out[-1]):
            out.append(k)
    return out


def _snap_goals(v) -> None:
    """Put sub-goal and confirmation marks back on the piece ends they belong to (cuts by
    subdivision change lengths by millimetres, which would otherwise add up)."""
    ends = v.path.piece_start_m
    for g in v.goals:
        if g.kind == "orbit_entry":
            continue
        k = int(np.argmin(np.abs(ends - g.s_m)))
        if abs(ends[k] - g.s_m) < 1.0:
            g.s_m = float(ends[k])


class _Flow:
    """The manager's state machine: phases of coordinated flight between re-plans."""

    def __init__(self, mission: Mission, *, seed: int, config: ManagerConfig,
                 keep_phases: bool, progress, encoder=None) -> None:
        from aerospline.mission.planner import mission_airspace, planning_radius_m
        from aerospline.sim.simulate import WindModel

        self.m, self.seed, self.cfg, self.keep, self.progress = (
            mission, seed, config, keep_phases, progress)
        self.encoder = encoder
        self.rng = np.random.default_rng(seed)
        self.airspace = mission_airspace(mission)
        w = mission.wind
        vec = w.vector_ne_mps
        self.wind = WindModel((float(vec[0]), float(vec[1])), w.gust_mps)
        self.r_plan = {v.id: planning_radius_m(v, mission) for v in mission.vehicles}
        self.vs = [_Veh(i, v, goals=[]) for i, v in enumerate(mission.vehicles)]
        self.by_id = {v.spec.id: v for v in self.vs}
        self.t = 0.0
        self.t_max = config.max_mission_s or max(v.time_budget_s for v in mission.vehicles) + 300
        nt = len(mission.targets)
        self.status = [None] * nt  # None unresolved, else TargetStatus
        self.covered = [dict() for _ in range(nt)]  # loc index -> time
        self.dropped = [set() for _ in range(nt)]  # unreachable within budgets
        self.detected = [None] * nt  # (time, vehicle id)
        self.confirmed = [math.nan] * nt
        self.events: list[Event] = []
        self.legs: list[Leg] = []
        self.detections: list[Detection] = []
        self.orbits: list[dict] = []
        self.replans: list[Replan] = []
        self.phases: list[Phase] = []
        self.lost: dict = {}
        self.inside = {}  # (vehicle idx, target idx) -> inside the footprint at the switch
        self.next_look = {}
        self.rows = {v.spec.id: [] for v in self.vs}
        self.latency_s = config.replan_latency_s
        self.metric_parts = {"xt": [], "coord": [], "spread": [], "sat": np.zeros(len(self.vs))}
        self.phase = 0
        self.faults = sorted(mission.faults, key=lambda f: f.lost_at_s)
        self.link = {v.spec.id: [0, 0, 0] for v in self.vs}  # messages, bytes, dense points

    # -- bookkeeping -------------------------------------------------------------------------
    def log(self, t, vehicle, kind, **data) -> None:
        self.events.append(Event(float(t), vehicle, kind, data))

    def unresolved(self) -> list[int]:
        return [j for j, st in enumerate(self.status) if st is None]

    def target_id(self, j):
        return None if j is None else self.m.targets[j].id

    def excluded(self, j) -> set[int]:
        return set(self.covered[j]) | self.dropped[j]

    def cover(self, j: int, loc: int, t: float) -> None:
        if loc in self.covered[j]:
            return
        self.covered[j][loc] = t
        self.check_abandon(j, t)

    def check_abandon(self, j: int, t: float) -> None:
        n_loc = len(self.m.targets[j].locations)
        if self.status[j] is None and len(self.excluded(j)) >= n_loc:
            self.status[j] = TargetStatus.ABANDONED
            self.log(t, None, EventKind.TARGET_ABANDONED, target=self.m.targets[j].id,
                     covered=[f"{self.m.targets[j].id}.L{k + 1}" for k in sorted(self.covered[j])],
                     unreachable=[f"{self.m.targets[j].id}.L{k + 1}"
                                  for k in sorted(self.dropped[j])])

    # -- planning ----------------------------------------------------------------------------
    def plan(self, target: int | None, starts: dict, budgets: dict):
        """plan_mission for ``target`` (None: home) from poses; (MissionPlan, seconds)."""
        from aerospline.errors import InfeasibleError
        from aerospline.mission.planner import plan_mission

        if self.progress is not None:  # a plan can take a while (the first one compiles)
            self.progress(min(1.0, self.t / self.t_max), f"planning at t={self.t:.0f} s")
        if target is None:
            ti, excl = 0, set(range(len(self.m.targets[0].locations)))
        else:
            ti, excl = target, self.excluded(target)
        kw = dict(target_index=ti, exclude_locations=excl, start_poses=starts,
                  vehicle_ids=list(starts), time_limit_s=self.cfg.planner_time_limit_s,
                  seed=self.seed)
        t0 = time.perf_counter()
        try:
            mp = plan_mission(self.m, budgets_s=budgets, **kw)
        except InfeasibleError:
            # a budget too short to get home: fly home anyway (the row shows budget used)
            kw["exclude_locations"] = set(range(len(self.m.targets[ti].locations)))
            mp = plan_mission(self.m, budgets_s={k: 1e6 for k in budgets}, **kw)
            target = None
        return mp, time.perf_counter() - t0, target

    def assign(self, v: _Veh, mp, target, prefix: list, prefix_goals: list) -> list[str]:
        """Give v its part of plan ``mp`` after ``prefix`` pieces; returns its new sub-goal ids."""
        vp = next((x for x in mp.vehicles if x.vehicle.id == v.spec.id), None)
        if vp is None:
            pieces = list(prefix)
            new_goals = []
        else:
            off = sum(p.length_m for p in prefix)
            pieces = list(prefix) + list(vp.trajectory.pieces)
            ends = vp.trajectory.piece_start_m[1:]
            new_goals = []
            for gid, k in zip(vp.sub_goal_ids, vp.sub_goal_pieces, strict=True):
                loc = int(gid.rsplit(".L", 1)[1]) - 1
                new_goals.append(_Goal(gid, target, loc, float(off + ends[k])))
        v.goals = list(prefix_goals) + new_goals
        if pieces:
            v.path = Trajectory(tuple(pieces), v.spec.airframe.speed_mps)
            _snap_goals(v)
        v.kind = LegKind.SEARCH if v.goals else LegKind.HOME
        v.target = target if new_goals else (prefix_goals[0].target if prefix_goals else None)
        v.home = v.spec.goal_ne_m is not None
        if pieces:
            v.path = Trajectory(tuple(pieces), v.spec.airframe.speed_mps)
        else:
            v.path = None
            self.finish(v, self.t, "nothing_to_do")
        return [g.id for g in new_goals]

    def finish(self, v: _Veh, t: float, reason: str) -> None:
        if v.status in (_DONE, _LOST):
            return
        v.status = _DONE
        pos = v.state[3:5] if v.state is not None else v.spec.start_ne_m
        self.log(t, v.spec.id, EventKind.FINISHED, north_m=float(pos[0]), east_m=float(pos[1]),
                 reason=reason)
        v.path = None

    # -- the main loop -----------------------------------------------------------------------
    def run(self) -> None:
        for v in self.vs:
            af = v.spec.airframe
            v.state = np.array([0.0, 0.0, v.spec.start_heading_rad, *v.spec.start_ne_m])
            v.speed = af.speed_mps
        first = self.unresolved()[0] if self.unresolved() else None
        starts = {v.spec.id: (*v.spec.start_ne_m, v.spec.start_heading_rad) for v in self.vs}
        budgets = {v.spec.id: v.spec.time_budget_s for v in self.vs}
        mp, secs, first = self.plan(first, starts, budgets)
        self.mark_unassigned(mp, first, 0.0)
        for v in self.vs:
            ids = self.assign(v, mp, first, [], [])
            if v.path is not None:
                self.log(0.0, v.spec.id, EventKind.PLANNED, target=self.target_id(first),
                         sub_goals=ids, planning_s=secs, length_m=v.path.length_m,
                         duration_s=v.path.duration_s)
        self.replans.append(Replan(0.0, 0.0, EventKind.PLANNED, self.target_id(first),
                                   tuple(mp.mission.vehicle_ids), secs, 0.0))
        while self.t < self.t_max - 1e-9:
            if not any(v.path is not None and v.status in (_FLY, _ORBIT) for v in self.vs):
                break
            self.fly_phase()
            if self.progress is not None:
                self.progress(min(1.0, self.t / self.t_max), f"t={self.t:.0f} s")
        for v in self.vs:
            if v.status in (_FLY, _ORBIT):
                self.finish(v, self.t, "mission_time_limit")
        for j, st in enumerate(self.status):
            if st is None:
                self.status[j] = TargetStatus.NOT_FOUND
        if self.progress is not None:
            self.progress(1.0, "done")

    def mark_unassigned(self, mp, target, t) -> None:
        if target is None:
            return
        for gid in mp.unassigned_ids:
            self.dropped[target].add(int(gid.rsplit(".L", 1)[1]) - 1)
        self.check_abandon(target, t)

    def fly_phase(self) -> None:
        from aerospline.coordination.consensus import TEAM_GAINS
        from aerospline.coordination.network import LossyNetwork, RangeTopology
        from aerospline.coordination.segments import segment_table
        from aerospline.sim.simulate import SimConfig, simulate_team

        cfg, m = self.cfg, self.m
        fl = [v for v in self.vs if v.path is not None and v.status in (_FLY, _ORBIT)]
        trajs = [v.path for v in fl]
        sgp = [_piece_ends_at(v.path, [g.s_m for g in v.goals if g.kind != "orbit_entry"])
               for v in fl]
        table = segment_table(trajs, sgp, min_duration_s=cfg.min_segment_s,
                              airframe=fl[0].spec.airframe, wind_ne_mps=self.wind.mean_ne_mps,
                              measure=False)
        tt = table.trajectories()
        maps = table.coordination_maps()
        scale = np.array([a.length_m / b.length_m for a, b in zip(tt, trajs, strict=True)])
        n = len(fl)
        t0 = self.t
        horizon = self.t_max - t0
        for f in self.faults:
            if f.lost_at_s > t0 + 1e-9 and self.by_id[f.vehicle].status in (_FLY, _ORBIT):
                horizon = min(horizon, f.lost_at_s - t0 + 2 * cfg.dt_s)
                break
        net_m = m.network
        net = LossyNetwork(n, rate_hz=net_m.rate_hz, drop_probability=net_m.packet_loss,
                           topology=RangeTopology(net_m.range_m) if net_m.range_m else None,
                           rng=self.seed * 7919 + self.phase + 1)
        scfg = SimConfig(dt_s=cfg.dt_s, seed=self.seed * 1000 + self.phase,
                         consensus_gains=TEAM_GAINS,
                         max_duration_s=max(horizon, 2 * cfg.dt_s))
        states = np.array([v.state for v in fl])
        res = simulate_team(tt, fl[0].spec.airframe, maps=maps, network=net, wind=self.wind,
                            config=scfg, initial_states=states, initial_length_m=np.zeros(n),
                            initial_speed_mps=np.array([v.speed for v in fl]))
        trig = self.scan(fl, res, scale, t0)
        T = res.time_s
        decision, planned = None, None
        for _ in range(4):
            k_sw = trig["k_sw"]
            self.t = t0 + float(T[k_sw])
            s_sw = {v.spec.id: min(float(res.length_m[k_sw, i]) / scale[i], trajs[i].length_m)
                    for i, v in enumerate(fl)}
            ended = {v.spec.id: not bool(res.active[k_sw, i]) for i, v in enumerate(fl)}
            decision = self.decide(trig, fl, s_sw)
            if decision is None or not decision["team"]:
                break
            planned = self.plan(decision["target"], decision["starts"], decision["budgets"])
            look_ahead = float(T[k_sw]) - trig["t_e"]
            if planned[1] <= look_ahead + 1e-9 or k_sw == T.size - 1 or \
                    not self.cfg.adaptive_latency:
                break
            # the planner took longer than the look-ahead: plan again from further ahead
            trig = self.trigger(trig["kind"], trig["i"], trig["t_e"], T,
                                look_ahead_s=1.25 * planned[1], extra=trig)
        self.record_phase(fl, res, table, tt, trajs, sgp, scale, t0, k_sw)
        for i, v in enumerate(fl):
            v.state = np.array([res.roll_rate_radps[k_sw, i], res.bank_rad[k_sw, i],
                                res.heading_rad[k_sw, i], *res.pos_ne_m[k_sw, i]])
            v.speed = float(res.speed_mps[k_sw, i])
        self.phase += 1
        self.commit(trig, fl, s_sw, ended, decision, planned)

    # -- phase scan --------------------------------------------------------------------------
    def scan(self, fl, res, scale, t0) -> dict:
        """Walk the phase's events in time order up to the first trigger; returns the trigger."""
        m, cfg = self.m, self.cfg
        T = res.time_s
        n_rows = T.size
        queue = []  # (local time, order, kind, i, payload)
        for i, v in enumerate(fl):
            ell = res.length_m[:, i]
            for g in v.goals:
                s_tab = g.s_m * scale[i]
                hit = np.nonzero(ell >= s_tab - 0.5)[0]
                if hit.size:
                    queue.append((float(T[hit[0]]), 1, g.kind, i, g))
            fin = res.finish_time_s[i]
            if np.isfinite(fin):
                queue.append((float(fin), 3, "path_end", i, None))
        for f in self.faults:
            if f.vehicle in [v.spec.id for v in fl] and t0 - 1e-9 < f.lost_at_s <= t0 + T[-1]:
                i = [v.spec.id for v in fl].index(f.vehicle)
                queue.append((f.lost_at_s - t0, 0, "fault", i, f))
        # sensor looks
        present = [j for j in self.unresolved() if m.targets[j].true_location_ne_m is not None]
        for i, v in enumerate(fl):
            act = res.active[:, i].copy()
            act[0] = True
            r_fp = v.spec.sensor.footprint_radius_m
            for j in present:
                d = np.linalg.norm(res.pos_ne_m[:, i] - m.targets[j].true_location_ne_m, axis=1)
                inside = (d <= r_fp) & act
                prev = np.r_[self.inside.get((v.idx, j), False), inside[:-1]]
                if cfg.look_interval_s is None:
                    ks = np.nonzero(inside & ~prev)[0]
                else:
                    ks = []
                    nxt = self.next_look.get((v.idx, j), 0.0) - t0
                    for k in np.nonzero(inside)[0]:
                        if not prev[k]:
                            nxt = T[k]
                        if T[k] >= nxt - 1e-9:
                            ks.append(k)
                            nxt = T[k] + cfg.look_interval_s
                for k in ks:
                    queue.append((float(T[k]), 2, "look", i, (j, float(d[k]), int(k))))
        queue.sort(key=lambda e: (e[0], e[1], e[3]))
        sub_goal_left = {i: [g for g in v.goals if g.kind == "sub_goal"]
                         for i, v in enumerate(fl)}
        trig = None
        for tl, _, kind, i, pay in queue:
            if trig is not None and tl > trig["t_sw"] + 1e-9:
                break
            v = fl[i]
            if v.status in (_LOST, _DONE):
                continue
            t_abs = t0 + tl
            if kind == "sub_goal":
                sub_goal_left[i] = [g for g in sub_goal_left[i] if g is not pay]
                if self.status[pay.target] is None:
                    self.cover(pay.target, pay.loc, t_abs)
                if trig is None and not sub_goal_left[i] and v.status == _FLY:
                    self.log(t_abs, v.spec.id, EventKind.FREED, reason="route_complete")
                    if self.freed_wants_replan(v, fl):
                        trig = self.trigger("freed", i, tl, T)
            elif kind == "orbit_entry":
                o = self.orbits[v.orbit]
                o["start_s"] = t_abs
                self.log(t_abs, v.spec.id, EventKind.ORBIT_STARTED, target=o["target"],
                         radius_m=o["radius_m"], center_north_m=float(o["center"][0]),
                         center_east_m=float(o["center"][1]), orbit_s=o["duration_s"],
                         entry_s=t_abs - o["switch_s"])
            elif kind == "confirm" and self.status[pay.target] is not TargetStatus.CONFIRMED:
                # A confirmation between an earlier trigger and its switch still counts (the
                # orbit was flown); only the re-tasking it would start waits for that switch.
                o = self.orbits[v.orbit]
                o["end_s"] = t_abs
                j = pay.target
                self.status[j] = TargetStatus.CONFIRMED
                self.confirmed[j] = t_abs
                self.log(t_abs, v.spec.id, EventKind.CONFIRMED, target=m.targets[j].id,
                         orbit_s=t_abs - o.get("start_s", t_abs))
                self.log(t_abs, v.spec.id, EventKind.FREED, reason="orbit_complete")
                if trig is None:
                    trig = self.trigger("confirmed", i, tl, T)
            elif kind == "fault" and trig is None:
                trig = self.trigger("fault", i, tl, T)
                trig["fault"] = pay
            elif kind == "look" and trig is None:
                j, rng_m, k = pay
                if self.status[j] is not None:
                    continue
                p = v.spec.sensor.detection_probability
                if self.rng.random() < p:
                    tgt = m.targets[j]
                    self.status[j] = TargetStatus.DETECTED
                    self.detected[j] = (t_abs, v.spec.id)
                    pos = res.pos_ne_m[k, i]
                    self.detections.append(Detection(tgt.id, v.spec.id, t_abs, pos.copy(),
                                                     tgt.true_location_ne_m.copy(), rng_m))
                    self.log(t_abs, v.spec.id, EventKind.DETECTED, target=tgt.id,
                             target_north_m=float(tgt.true_location_ne_m[0]),
                             target_east_m=float(tgt.true_location_ne_m[1]), range_m=rng_m,
                             look=self.cfg.look_interval_s or "pass")
                    trig = self.trigger("detected", i, tl, T)
                    trig["target"] = j
            elif kind == "path_end":
                if trig is not None and tl >= trig["t_sw"] - 1e-9:
                    continue
                if v.status == _FLY and (trig is None or tl < trig["t_e"]):
                    v.state = np.array([0.0, 0.0, res.heading_rad[-1, i],
                                        *res.finish_pos_ne_m[i]])
                    self.finish(v, t_abs, "home" if v.home else "end_of_plan")
        if trig is None:
            trig = {"kind": "end", "k_sw": n_rows - 1, "t_e": float(T[-1]),
                    "t_sw": float(T[-1]), "i": -1}
        # remember who is inside a footprint at the switch, for the next phase's passes
        k_sw = trig["k_sw"]
        for i, v in enumerate(fl):
            for j in present:
                d = np.linalg.norm(res.pos_ne_m[k_sw, i] - m.targets[j].true_location_ne_m)
                self.inside[(v.idx, j)] = bool(d <= v.spec.sensor.footprint_radius_m)
        return trig

    def trigger(self, kind: str, i: int, tl: float, T, *, look_ahead_s: float | None = None,
                extra: dict | None = None) -> dict:
        """The switch row for an event at local time tl: now + the planner's look-ahead."""
        dt = self.cfg.dt_s
        t_sw = tl + (self.latency_s if look_ahead_s is None else look_ahead_s)
        k_sw = int(min(T.size - 1, math.ceil(t_sw / dt - 1e-9)))
        out = dict(extra or {})
        out.update(kind=kind, i=i, t_e=tl, t_sw=float(T[k_sw]), k_sw=k_sw)
        return out

    def freed_wants_replan(self, v: _Veh, fl) -> bool:
        """A vehicle whose route is complete is re-tasked when there is a target to plan."""
        c = self.next_target(exclude_holders_of=None)
        return c is not None

    def next_target(self, exclude_holders_of=None):
        un = self.unresolved()
        return un[0] if un else None

    # -- applying a trigger ------------------------------------------------------------------
    def decide(self, trig: dict, fl, s_sw: dict) -> dict | None:
        """Who is re-planned for which target, from which poses, with which budgets (no change
        of state: the caller may ask again for a later switch)."""
        kind = trig["kind"]
        if kind == "end":
            return None
        trig_v = fl[trig["i"]]
        skip = {trig_v.spec.id} if kind in ("fault", "detected") else set()
        team = [v for v in fl if v.status == _FLY and v.spec.id not in skip]
        if kind == "confirmed" and trig_v not in team:
            team.append(trig_v)
        c = self.next_target()
        target, starts, budgets, prefix = c, {}, {}, {}
        busy = []
        if kind in ("freed", "confirmed") and c is not None:
            busy = [v for v in team if v is not trig_v and any(
                g.kind == "sub_goal" and g.target == c and g.s_m > s_sw[v.spec.id]
                for g in v.goals)]
            if busy:
                later = [j for j in self.unresolved() if j > c]
                target = later[0] if later else None
                if target is None:  # the busy ones finish their routes home as planned
                    team, busy = [trig_v], []
        if target is None:
            # nothing left to search: only a vehicle off its way home needs a plan (one that
            # has finished an orbit, or still holds sub-goals of targets now resolved)
            team = [v for v in team if (v is trig_v and kind == "confirmed") or any(
                g.kind == "sub_goal" and g.s_m > s_sw[v.spec.id] for g in v.goals)]
        for v in team:
            vid = v.spec.id
            if v in busy:
                last = max(g.s_m for g in v.goals if g.kind == "sub_goal" and g.target == c)
                pre = _cut(v.path, s_sw[vid], last)
                prefix[vid] = (s_sw[vid], last, pre)
                # the new plan starts where the cut prefix really ends (a subdivided piece's
                # end can sit centimetres off the original's)
                end = Trajectory(tuple(pre), v.path.speed_mps)
                starts[vid] = _pose_at(end, end.length_m)
                used = self.t + (last - s_sw[vid]) / v.path.speed_mps
            else:
                starts[vid] = _pose_at(v.path, s_sw[vid])
                used = self.t
            budgets[vid] = max(1.0, v.spec.time_budget_s - used)
        return {"team": team, "target": target, "starts": starts, "budgets": budgets,
                "prefix": prefix}

    def commit(self, trig: dict, fl, s_sw: dict, ended: dict, decision, planned) -> None:
        """Apply the trigger at the switch: losses, orbits, new and continuing paths."""
        kind = trig["kind"]
        t_e = self.t - (trig["t_sw"] - trig["t_e"])
        trig_v = fl[trig["i"]] if trig["i"] >= 0 else None
        if kind == "fault":
            f = trig["fault"]
            released = [g.id for g in trig_v.goals if g.kind == "sub_goal"
                        and g.s_m > s_sw[trig_v.spec.id]]
            trig_v.status = _LOST
            self.lost[trig_v.spec.id] = f.lost_at_s
            last = self.rows[trig_v.spec.id][-1]  # this phase's rows: keep those up to the loss
            keep = last[0] <= f.lost_at_s + 1e-9
            self.rows[trig_v.spec.id][-1] = tuple(c[keep] for c in last)
            pos = last[1][keep][-1] if np.any(keep) else trig_v.state[3:5]
            self.log(f.lost_at_s, trig_v.spec.id, EventKind.VEHICLE_LOST, north_m=float(pos[0]),
                     east_m=float(pos[1]), released=released)
            if trig_v.orbit is not None:
                self.orbits[trig_v.orbit]["end_s"] = math.nan
            trig_v.path = None
        if kind == "confirmed":
            trig_v.status = _FLY
            trig_v.orbit = None
        team = decision["team"] if decision else []
        detect_v = trig_v if kind == "detected" else None
        for v in fl:
            if v.status in (_FLY, _ORBIT) and v not in team and v is not detect_v:
                if ended[v.spec.id]:
                    self.finish(v, self.t, "home" if v.home else "end_of_plan")
                    continue
                self.continue_path(v, s_sw[v.spec.id])
        if detect_v is not None:
            self.start_orbit(detect_v, trig["target"], s_sw[detect_v.spec.id], t_e)
        if not team:
            return
        mp, secs, target = planned
        if self.cfg.adaptive_latency:
            self.latency_s = max(self.cfg.replan_latency_s, 1.25 * secs)
        self.mark_unassigned(mp, target, self.t)
        trigger_kind = {"freed": EventKind.FREED, "confirmed": EventKind.CONFIRMED,
                        "fault": EventKind.VEHICLE_LOST,
                        "detected": EventKind.DETECTED}[kind]
        look_ahead = trig["t_sw"] - trig["t_e"]
        self.replans.append(Replan(t_e, self.t, trigger_kind, self.target_id(target),
                                   tuple(decision["starts"]), secs, look_ahead))
        prefix = decision["prefix"]
        for v in team:
            vid = v.spec.id
            for g in v.goals:  # sub-goals passed while the planner ran
                if g.kind == "sub_goal" and g.s_m <= s_sw[vid] + 1e-6 and \
                        self.status[g.target] is None:
                    self.cover(g.target, g.loc, self.t)
            if vid in prefix:
                a, b, pre = prefix[vid]
                goals = [_Goal(g.id, g.target, g.loc, g.s_m - a, g.kind) for g in v.goals
                         if a < g.s_m <= b + 0.5]
                frm = "terminal_point"
            else:
                pre, goals = [], []
                frm = "current" if v is trig_v and kind in ("freed", "confirmed") \
                    else "future_point"
            ids = self.assign(v, mp, target, pre, goals)
            self.log(self.t, vid, EventKind.RETASKED, target=self.target_id(target),
                     trigger=trigger_kind.value, **{"from": frm}, sub_goals=ids,
                     planning_s=secs, switch_s=self.t, budget_s=decision["budgets"][vid],
                     look_ahead_s=look_ahead, late=bool(secs > look_ahead + 1e-9))

    def continue_path(self, v: _Veh, s0: float) -> None:
        """v keeps its path from arc length s0 on (re-cut for the next phase's table)."""
        for g in v.goals:
            if g.kind == "sub_goal" and g.s_m <= s0 + 1e-6 and self.status[g.target] is None:
                self.cover(g.target, g.loc, self.t)
        v.path = Trajectory(tuple(_cut(v.path, s0)), v.path.speed_mps)
        self.shift_goals(v, s0)
        _snap_goals(v)

    def shift_goals(self, v: _Veh, s0: float) -> None:
        v.goals = [_Goal(g.id, g.target, g.loc, g.s_m - s0, g.kind) for g in v.goals
                   if g.s_m > s0 + 1e-6]

    def start_orbit(self, v: _Veh, j: int, s_now: float, t_e: float) -> None:
        from aerospline.mission.orbit import orbit_radius_m, plan_orbit

        tgt = self.m.targets[j]
        af = v.spec.airframe
        r = orbit_radius_m(af, planning_radius_m=self.r_plan[v.spec.id],
                           footprint_radius_m=v.spec.sensor.footprint_radius_m)
        pose = _pose_at(v.path, s_now)
        op = plan_orbit(pose, tgt.true_location_ne_m, airframe=af, radius_m=r,
                        orbit_s=tgt.confirm_orbit_s,
                        entry_radius_m=max(r, self.r_plan[v.spec.id]),
                        hold_s=max(30.0, 3 * self.latency_s),
                        airspace=self.airspace)
        v.status = _ORBIT
        v.path = op.trajectory
        v.kind = LegKind.ORBIT
        v.target = j
        v.home = False
        v.goals = [_Goal(f"{tgt.id}.orbit", j, -1, op.entry_length_m, "orbit_entry"),
                   _Goal(f"{tgt.id}.confirm", j, -1, op.confirm_length_m, "confirm")]
        v.orbit = len(self.orbits)
        self.orbits.append(dict(vehicle=v.spec.id, target=tgt.id, center=op.center_ne_m,
                                radius_m=op.radius_m, clockwise=op.clockwise,
                                start_s=math.nan, duration_s=tgt.confirm_orbit_s,
                                end_s=math.nan, trajectory=op.trajectory,
                                feasible=op.feasible, switch_s=self.t))

    # -- records -----------------------------------------------------------------------------
    def record_phase(self, fl, res, table, tt, trajs, sgp, scale, t0, k_sw) -> None:
        """Tracks, legs with link messages, segment events and metric parts of a phase."""
        T = res.time_s
        last_phase_row = k_sw + 1 if k_sw == T.size - 1 else k_sw
        ends = table.map_segment_ends()
        bounds = table.boundaries_s
        for i, v in enumerate(fl):
            vid = v.spec.id
            act = res.active[:last_phase_row, i].copy()
            if last_phase_row:
                act[0] = True
            rows = np.nonzero(act)[0]
            self.rows[vid].append((t0 + T[rows], res.pos_ne_m[rows, i].copy(),
                                   res.heading_rad[rows, i].copy(), res.bank_rad[rows, i].copy(),
                                   res.speed_mps[rows, i].copy(),
                                   res.speed_command_mps[rows, i].copy(),
                                   res.cross_track_m[rows, i].copy(),
                                   np.full(rows.size, self.phase)))
            # segment starts reached before the switch
            k_i = int(table.vehicle_segments[i])
            starts = [0.0] + [float(res.segment_arrival_s[i, ends[k]]) for k in range(k_i - 1)]
            t_sw = float(T[k_sw])
            for k, ts in enumerate(starts):
                if np.isfinite(ts) and ts <= t_sw + 1e-9 and (ts < t_sw or k == 0):
                    self.log(t0 + ts, vid, EventKind.SEGMENT_STARTED, phase=self.phase,
                             segment=k, duration_s=float(bounds[k + 1] - bounds[k]))
            # the uplink: every piece of the vehicle's coordinated trajectory
            msgs, seg_t = [], []
            for k, seg in enumerate(table.pieces[i]):
                ts = t0 + float(bounds[k])
                seg_t.append(ts)
                tot = sum(p.length_m for p in seg)
                acc = 0.0
                for pc in seg:
                    start = ts + (bounds[k + 1] - bounds[k]) * (acc / tot if tot > 0 else 0.0)
                    acc += pc.length_m
                    if self.encoder is not None:
                        msgs.append(self.encoder(pc, vehicle_id=v.idx,
                                                 segment_index=v.seg_counter,
                                                 start_time_s=float(start),
                                                 speed_mps=float(tt[i].speed_mps)))
                v.seg_counter += 1
            n_pc = len(tt[i].pieces)
            lk = self.link[vid]
            lk[0] += n_pc
            lk[1] += sum(len(b) for b in msgs) if self.encoder is not None \
                else n_pc * PIECE_MESSAGE_BYTES
            lk[2] += int(math.ceil(tt[i].length_m / DENSE_SPACING_M)) + 1
            flown = min(float(res.length_m[k_sw, i]), tt[i].length_m)
            self.legs.append(Leg(vid, self.phase, v.kind, self.target_id(v.target),
                                 tuple(g.id for g in v.goals if g.kind == "sub_goal"), tt[i],
                                 t0, t0 + t_sw, flown, tuple(msgs), tuple(seg_t)))
            # path following: after capture (|y| < 5 m) within this phase, up to the switch
            y = res.cross_track_m[:k_sw + 1, i]
            a = res.active[:k_sw + 1, i]
            cap = np.nonzero(a & (np.abs(y) < 5.0))[0]
            if cap.size:
                self.metric_parts["xt"].append(y[cap[0]:][a[cap[0]:]])
        # coordination: spread of xi over the active vehicles once all are captured
        if len(fl) >= 2:
            act = res.active[:k_sw + 1]
            y = np.abs(res.cross_track_m[:k_sw + 1])
            caps = [np.nonzero(act[:, i] & (y[:, i] < 5.0))[0] for i in range(len(fl))]
            if all(c.size for c in caps):
                k0 = max(int(c[0]) for c in caps)
                xi = res.xi_s[k0:k_sw + 1]
                ac = act[k0:]
                both = ac.sum(axis=1) >= 2
                if np.any(both):
                    hi = np.max(np.where(ac, xi, -np.inf), axis=1)
                    lo = np.min(np.where(ac, xi, np.inf), axis=1)
                    self.metric_parts["coord"].append(float(np.max((hi - lo)[both])))
            t_sw = float(T[k_sw])
            for k, col in enumerate(ends):
                arr = res.segment_arrival_s[table.vehicle_segments > k, col]
                arr = arr[np.isfinite(arr) & (arr <= t_sw)]
                if arr.size >= 2:
                    self.metric_parts["spread"].append(float(arr.max() - arr.min()))
        sat = res.metrics.saturation_s
        for i, v in enumerate(fl):
            self.metric_parts["sat"][v.idx] += float(sat[i]) * min(1.0, (k_sw + 1) / T.size)
        if self.keep:
            self.phases.append(Phase(self.phase, t0, t0 + float(T[k_sw]),
                                     tuple(v.spec.id for v in fl), tuple(trajs),
                                     tuple(tuple(x) for x in sgp), table, res))

    def result(self, wall_s: float) -> MissionResult:
        m = self.m
        tracks = {}
        for v in self.vs:
            parts = self.rows[v.spec.id]
            if parts:
                cols = [np.concatenate([p[c] for p in parts]) for c in range(8)]
            else:
                cols = [np.zeros(0), np.zeros((0, 2))] + [np.zeros(0)] * 5 + [np.zeros(0, int)]
            tracks[v.spec.id] = Track(v.spec.id, *cols[:7], cols[7].astype(np.int64))
        orbits = tuple(Orbit(o["vehicle"], o["target"], o["center"], o["radius_m"],
                             o["clockwise"], o["start_s"], o["duration_s"], o["end_s"],
                             o["trajectory"], o["feasible"]) for o in self.orbits)
        dets = []
        for d in self.detections:
            j = m.target_ids.index(d.target)
            dets.append(Detection(d.target, d.vehicle, d.time_s, d.vehicle_ne_m, d.target_ne_m,
                                  d.range_m, self.confirmed[j]))
        outs = []
        for j, t in enumerate(m.targets):
            det = self.detected[j]
            outs.append(TargetOutcome(
                t.id, self.status[j], t.true_location_ne_m is not None,
                det[0] if det else math.nan, self.confirmed[j], det[1] if det else None,
                tuple((f"{t.id}.L{k + 1}", float(tc))
                      for k, tc in sorted(self.covered[j].items()))))
        link = {vid: LinkTraffic(x[0], x[1], x[2], x[2] * DENSE_POINT_BYTES)
                for vid, x in self.link.items()}
        mp = self.metric_parts
        xt = np.concatenate(mp["xt"]) if mp["xt"] else np.zeros(0)
        metrics = {
            "cross_track_rms_m": float(np.sqrt(np.mean(xt * xt))) if xt.size else math.nan,
            "cross_track_max_m": float(np.max(np.abs(xt))) if xt.size else math.nan,
            "coordination_error_max_s": max(mp["coord"]) if mp["coord"] else math.nan,
            "arrival_spread_max_s": max(mp["spread"]) if mp["spread"] else math.nan,
            "saturation_max_s": float(np.max(mp["sat"])) if mp["sat"].size else 0.0,
            "phases": self.phase,
        }
        events = tuple(sorted(self.events, key=lambda e: e.time_s))
        return MissionResult(m, self.seed, events, tracks, tuple(self.legs), tuple(dets),
                             orbits, tuple(outs), link, tuple(self.replans), dict(self.lost),
                             metrics, tuple(self.phases), wall_s, None)
