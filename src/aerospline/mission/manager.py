"""The mission manager (Sec. 2): plan, fit, coordinate, fly, discover and re-task to the end.

Entry point: :func:`run_mission` ``(mission, *, seed=0, figures=False, progress=None,
capture_errors=False) -> MissionResult``. It is a pure function of (mission, seed): no I/O, no
printing; ``progress(fraction, text)`` is called as the mission unfolds. ``aerospline run``
(cli/run.py) writes its outputs from the result; campaigns call it without figures and
keep :meth:`MissionResult.row`.

The result types (:class:`~aerospline.mission.results.MissionResult` and the records it
holds) live in :mod:`aerospline.mission.results`; they are re-exported here.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from aerospline.coordination.maps import nominal_length_at
from aerospline.mission.events import Event, EventKind
from aerospline.mission.fleet import (
    Fleet,
    Orders,
    ReportKind,
    SimulatedFleet,
    phase_rows,
    real_time,
    senses_on_board,
    simulator_wind,
)
from aerospline.mission.plan import ConfirmMark, SubGoalVisit
from aerospline.mission.results import (
    DENSE_POINT_BYTES,
    DENSE_SPACING_M,
    PIECE_MESSAGE_BYTES,
    Detection,
    Leg,
    LegKind,
    LinkTraffic,
    MissionResult,
    Orbit,
    Phase,
    Replan,
    TargetOutcome,
    TargetStatus,
    Track,
    result_row,
)
from aerospline.mission.sensing import footprint_looks, inside_footprint
from aerospline.mission.spec import Fault, Mission
from aerospline.spline.trajectory import Mark, Trajectory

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
    "result_row",
    "run_mission",
]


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
    resolve_separation : bool
        Check every dispatch's plans at their nominal timing against the mission's separation
        plus the flight margin, and resolve conflicts before sending them
        (:mod:`aerospline.mission.separation`; docs/separation.md). False flies them as planned
        (the in-flight monitor still counts the losses).
    """

    look_interval_s: float | None = None
    replan_latency_s: float = 1.0
    adaptive_latency: bool = True
    planner_time_limit_s: float = 0.3
    dt_s: float = 0.05
    min_segment_s: float = 10.0
    max_mission_s: float | None = None
    resolve_separation: bool = True


def run_mission(mission: Mission, *, seed: int = 0, figures: bool = False,
                progress: Callable[[float, str], None] | None = None,
                capture_errors: bool = False,
                config: ManagerConfig | None = None,
                encoder: Callable[..., bytes] | None = None,
                fleet: Fleet | None = None) -> MissionResult:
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
    fleet : Fleet, optional, keyword-only
        The aircraft (:mod:`aerospline.mission.fleet`); default a :class:`SimulatedFleet` of
        the mission, seeded with ``seed``.

    Returns
    -------
    MissionResult
    """
    t0 = time.perf_counter()
    try:
        flow = _Flow(mission, seed=int(seed), config=config or ManagerConfig(),
                     keep_phases=figures, progress=progress, encoder=encoder, fleet=fleet)
        flow.run()
        return flow.result(time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - a failed campaign run is a row
        if not capture_errors:
            raise
        return MissionResult(mission, int(seed), (), {}, (), (), (), (), {}, (), {}, {},
                             wall_time_s=time.perf_counter() - t0,
                             error=f"{type(exc).__name__}: {exc}")


# -- the flow ----------------------------------------------------------------------------------
class VehicleStatus(enum.Enum):
    """Where a vehicle is in the mission flow."""

    FLY = "fly"  # flying a search or homing path
    ORBIT = "orbit"  # flying a confirmation orbit
    DONE = "done"  # finished (home or end of its plan)
    LOST = "lost"


class TriggerKind(enum.Enum):
    """What ends a phase and starts a re-plan at its switch."""

    FREED = "freed"  # a vehicle's route is complete and there is work left
    CONFIRMED = "confirmed"  # an orbit confirmed its target
    FAULT = "fault"  # a vehicle was lost
    DETECTED = "detected"  # a sensor look found a target
    END = "end"  # no trigger: the phase flies to its end


class PassKind(enum.Enum):
    """What a vehicle passes along its reported rows; the first three are marks of its path."""

    SUB_GOAL = "sub_goal"
    ORBIT_ENTRY = "orbit_entry"
    CONFIRM = "confirm"
    PATH_END = "path_end"
    FAULT = "fault"
    LOOK = "look"
    REPORT = "report"  # a detection or confirmation reported by an aircraft that senses


class ReplanStart(enum.Enum):
    """Where a re-tasked vehicle's new path starts (Sec. 6.1)."""

    CURRENT = "current"  # its pose at the switch (it had nothing left to fly)
    FUTURE_POINT = "future_point"  # a point ahead on its unfolding path
    TERMINAL_POINT = "terminal_point"  # the end of the route it is still flying


class FinishReason(enum.Enum):
    """Why a vehicle's flight ended (or why it was freed, for the last two)."""

    HOME = "home"
    END_OF_PLAN = "end_of_plan"
    NOTHING_TO_DO = "nothing_to_do"
    MISSION_TIME_LIMIT = "mission_time_limit"
    ROUTE_COMPLETE = "route_complete"
    ORBIT_COMPLETE = "orbit_complete"


_FLYING = (VehicleStatus.FLY, VehicleStatus.ORBIT)
_RETASKING = (TriggerKind.FREED, TriggerKind.CONFIRMED)  # the trigger vehicle is re-tasked
_TRIGGER_EVENT = {TriggerKind.FREED: EventKind.FREED, TriggerKind.CONFIRMED: EventKind.CONFIRMED,
                  TriggerKind.FAULT: EventKind.VEHICLE_LOST,
                  TriggerKind.DETECTED: EventKind.DETECTED}
_SNAP_M = 0.05  # a cut this close to a piece end is made at the end


@dataclass(frozen=True, eq=False)
class _Goal:
    """A point along a vehicle's current path: a sub-goal, orbit entry or confirmation end
    (a view of the path's marks, made afresh whenever it is read)."""

    id: str
    target: int
    loc: int  # location index; -1 for orbit marks
    s_m: float
    kind: PassKind = PassKind.SUB_GOAL  # or ORBIT_ENTRY, CONFIRM


@dataclass
class _Veh:
    idx: int
    spec: object
    status: VehicleStatus = VehicleStatus.FLY
    path: Trajectory | None = None
    orbit_entry_s: float | None = None  # arc length of the orbit circle's start on ``path``
    kind: LegKind = LegKind.SEARCH
    target: int | None = None
    state: np.ndarray | None = None
    speed: float = 0.0
    orbit: int | None = None  # index into flow.orbits while orbiting
    home: bool = False  # current path ends at the vehicle's goal
    seg_counter: int = 0


def warm_planner() -> float:
    """Compile or load the planner's numba kernels with their warm-ups (the spline fit and the
    team search, :mod:`aerospline.warmup`), once per process; returns the seconds spent."""
    from aerospline import warmup

    return sum(warmup.warm(g) for g in ("spline", "team"))


def _search_stopped(mp) -> bool:
    """Whether the team search of plan ``mp`` stopped at its time limit (its best so far)."""
    return bool(mp.stats.get("search_stopped_at_limit", False))


def _end_reason(v: _Veh) -> FinishReason:
    """Why a vehicle that flew to the end of its path finished."""
    return FinishReason.HOME if v.home else FinishReason.END_OF_PLAN


def _heading_at(traj: Trajectory, s: float) -> float:
    d1 = traj.derivatives_at_length([s], order=1)[0, 1]
    return math.atan2(d1[1], d1[0])


def _pose_at(traj: Trajectory, s: float) -> tuple[float, float, float]:
    p = traj.position_at_length([s])[0]
    return float(p[0]), float(p[1]), _heading_at(traj, s)


def _turning_pose_at(traj: Trajectory, s: float) -> tuple[float, float, float, float]:
    """(north_m, east_m, psi_rad, kappa_per_m) at arc length s: a re-plan starts with the
    curvature the aircraft flies there (plan_mission's start_poses)."""
    d = traj.derivatives_at_length([s], order=2)[0]
    v1, v2 = d[1], d[2]
    kappa = (v1[0] * v2[1] - v1[1] * v2[0]) / max(float(np.hypot(*v1)) ** 3, 1e-12)
    return (*_pose_at(traj, s), float(kappa))


class _Flow:
    """The manager's state machine: phases of coordinated flight between re-plans."""

    def __init__(self, mission: Mission, *, seed: int, config: ManagerConfig,
                 keep_phases: bool, progress, encoder=None, fleet=None) -> None:
        from aerospline.mission.planner import mission_airspace, planning_radius_m

        self.m, self.seed, self.cfg, self.keep, self.progress = (
            mission, seed, config, keep_phases, progress)
        self.encoder = encoder
        self.fleet = fleet if fleet is not None else SimulatedFleet(
            mission, seed, config.dt_s, keep_records=keep_phases)
        self.rng = np.random.default_rng(seed)
        self.airspace = mission_airspace(mission)
        self.wind = simulator_wind(mission)
        self.r_plan = {v.id: planning_radius_m(v, mission) for v in mission.vehicles}
        self.vs = [_Veh(i, v) for i, v in enumerate(mission.vehicles)]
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
        self.link = {v.spec.id: [0, 0, 0] for v in self.vs}  # messages, bytes, dense points
        self.alt = {v.id: float(mission.altitude_of(v.id)) for v in mission.vehicles}
        self.alt_changes = {v.id: [] for v in mission.vehicles}  # (time, new altitude)
        self.sep_parts = {"resolved": 0, "unresolved": 0, "cost_s": 0.0}
        self.ahead = None  # orders sent ahead of their start (a real-time fleet)
        self.pending: list = []  # triggers that came after an early re-plan (same)
        self.abandoned_s: dict[int, float] = {}  # when each abandoned target was given up
        self.rt_plan_s = 0.0  # last planning time, wall s (a real-time fleet)
        self.rt_post_s = 0.2  # last time from a plan to its orders sent, wall s (same)
        # a fleet that senses on board: its reports replace the looks and confirmation marks
        self.onboard = senses_on_board(self.fleet)
        self.inbox: list = []  # reports heard, in arrival order
        self.reports_done: set = set()  # (vehicle id, report id) acted on (or passed over)

    # -- bookkeeping -------------------------------------------------------------------------
    def log(self, t, vehicle, kind, **data) -> None:
        self.events.append(Event(float(t), vehicle, kind, data))

    def unresolved(self) -> list[int]:
        return [j for j, st in enumerate(self.status) if st is None]

    def target_id(self, j):
        return None if j is None else self.m.targets[j].id

    def goals(self, v: _Veh) -> list[_Goal]:
        """The sub-goals, orbit entry and confirmation along v's path, in order."""
        if v.path is None:
            return []
        out = []
        ids = self.m.target_ids
        for mk in v.path.marks:
            lab = mk.label
            s_m = v.path.mark_length_m(mk)
            if isinstance(lab, SubGoalVisit):
                out.append(_Goal(lab.id, ids.index(lab.target_id), lab.location_index, s_m))
            elif isinstance(lab, ConfirmMark):
                out.append(_Goal(f"{lab.target_id}.confirm", ids.index(lab.target_id), -1,
                                 s_m, PassKind.CONFIRM))
        if v.orbit_entry_s is not None:
            j = out[-1].target if out else -1
            out.append(_Goal(f"{self.target_id(j)}.orbit", j, -1, v.orbit_entry_s,
                             PassKind.ORBIT_ENTRY))
            out.sort(key=lambda g: g.s_m)
        return out

    def excluded(self, j) -> set[int]:
        return set(self.covered[j]) | self.dropped[j]

    def cover(self, j: int, loc: int, t: float) -> None:
        if loc in self.covered[j]:
            return
        self.covered[j][loc] = t
        self.check_abandon(j, t)

    def revive(self, j: int) -> None:
        """Target ``j`` again unresolved: it was abandoned at the switch of an early re-plan
        (its last locations predicted covered by then), and a look before that switch comes
        in later (a real-time fleet's rows); its abandonment event is withdrawn."""
        t = self.abandoned_s.pop(j)
        self.status[j] = None
        tid = self.m.targets[j].id
        self.events = [e for e in self.events if not (
            e.kind is EventKind.TARGET_ABANDONED and e.data.get("target") == tid
            and e.time_s == t)]

    def check_abandon(self, j: int, t: float) -> None:
        n_loc = len(self.m.targets[j].locations)
        if self.status[j] is None and len(self.excluded(j)) >= n_loc:
            self.status[j] = TargetStatus.ABANDONED
            self.abandoned_s[j] = float(t)
            self.log(t, None, EventKind.TARGET_ABANDONED, target=self.m.targets[j].id,
                     covered=[f"{self.m.targets[j].id}.L{k + 1}" for k in sorted(self.covered[j])],
                     unreachable=[f"{self.m.targets[j].id}.L{k + 1}"
                                  for k in sorted(self.dropped[j])])

    # -- planning ----------------------------------------------------------------------------
    def plan(self, target: int | None, starts: dict, budgets: dict, *, first: bool = False):
        """plan_mission for ``target`` (None: home) from poses; (MissionPlan, seconds).

        ``first``: the mission's first plan, which must give some vehicle a location (an
        InfeasibleError naming the budgets otherwise) and has no fall-back home."""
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
                  seed=self.seed, require_work=first and target is not None)
        t0 = time.perf_counter()
        if first:
            return plan_mission(self.m, budgets_s=budgets, **kw), time.perf_counter() - t0, target
        try:
            mp = plan_mission(self.m, budgets_s=budgets, **kw)
        except InfeasibleError:
            # a budget too short to get home: fly home anyway (the row shows budget used)
            kw["exclude_locations"] = set(range(len(self.m.targets[ti].locations)))
            mp = plan_mission(self.m, budgets_s={k: 1e6 for k in budgets}, **kw)
            target = None
        return mp, time.perf_counter() - t0, target

    def assign(self, v: _Veh, mp, target, prefix: Trajectory | None) -> list[str]:
        """Give v its part of plan ``mp`` after ``prefix`` (the rest of its current path that it
        keeps, with its marks); returns its new sub-goal ids."""
        vp = mp.vehicle_plan(v.spec.id)
        parts = ([prefix] if prefix is not None else []) + ([vp.trajectory] if vp else [])
        new_ids = list(vp.sub_goal_ids) if vp is not None else []
        v.orbit_entry_s = None
        v.path = Trajectory.join(parts, v.spec.airframe.speed_mps) if parts else None
        goals = self.goals(v)
        v.kind = LegKind.SEARCH if goals else LegKind.HOME
        v.target = target if new_ids else (goals[0].target if goals else None)
        v.home = v.spec.goal_ne_m is not None
        if v.path is None:
            self.finish(v, self.t, FinishReason.NOTHING_TO_DO)
        return new_ids

    def finish(self, v: _Veh, t: float, reason: FinishReason) -> None:
        if v.status in (VehicleStatus.DONE, VehicleStatus.LOST):
            return
        v.status = VehicleStatus.DONE
        pos = v.state[3:5] if v.state is not None else v.spec.start_ne_m
        self.log(t, v.spec.id, EventKind.FINISHED, north_m=float(pos[0]), east_m=float(pos[1]),
                 reason=reason.value)
        v.path = None

    # -- the main loop -----------------------------------------------------------------------
    def run(self) -> None:
        from aerospline.mission.planner import mission_start_pose

        for v in self.vs:
            af = v.spec.airframe
            v.state = np.array([0.0, 0.0, v.spec.start_heading_rad, *v.spec.start_ne_m])
            v.speed = af.speed_mps
        first = self.unresolved()[0] if self.unresolved() else None
        starts = {v.spec.id: mission_start_pose(v.spec, self.m) for v in self.vs}
        budgets = {v.spec.id: v.spec.time_budget_s for v in self.vs}
        if real_time(self.fleet) is not None:
            # load the planner's kernels first, so that the first plan's time is planning
            # alone: it is the first re-plan's expected time (a re-plan is no larger a problem
            # than the first plan: its vehicles, the locations left), on this machine as loaded
            warm_planner()
        mp, secs, first = self.plan(first, starts, budgets, first=True)
        self.mark_unassigned(mp, first, 0.0)
        self.rt_plan_s = secs
        for v in self.vs:
            ids = self.assign(v, mp, first, None)
            if v.path is not None:
                self.log(0.0, v.spec.id, EventKind.PLANNED, target=self.target_id(first),
                         sub_goals=ids, planning_s=secs,
                         search_stopped_at_limit=_search_stopped(mp), length_m=v.path.length_m,
                         duration_s=v.path.duration_s)
        self.replans.append(Replan(0.0, 0.0, EventKind.PLANNED, self.target_id(first),
                                   tuple(mp.mission.vehicle_ids), secs, 0.0,
                                   _search_stopped(mp)))
        while self.t < self.t_max - 1e-9:
            if not any(v.path is not None and v.status in _FLYING for v in self.vs):
                break
            self.fly_phase()
            if self.progress is not None:
                self.progress(min(1.0, self.t / self.t_max), f"t={self.t:.0f} s")
        for v in self.vs:
            if v.status in _FLYING:
                self.finish(v, self.t, FinishReason.MISSION_TIME_LIMIT)
        for j, st in enumerate(self.status):
            if st is None:
                self.status[j] = TargetStatus.NOT_FOUND
        if self.progress is not None:
            self.progress(1.0, "done")

    def mark_unassigned(self, mp, target, t) -> None:
        if target is None:
            return
        self.dropped[target].update(mp.unassigned)
        self.check_abandon(target, t)

    def next_orders(self):
        """The flying vehicles' coordinated pieces from ``self.t`` on: (orders, the phase's
        vehicles, table, its trajectories, the paths, sub-goal pieces, length scale)."""
        from aerospline.coordination.segments import segment_table

        cfg = self.cfg
        fl = [v for v in self.vs if v.path is not None and v.status in _FLYING]
        timing = self.deconflict(fl)  # may re-route a vehicle: its path is read again
        trajs = [v.path for v in fl]
        sgp = [[mk.piece_end for mk in v.path.marks] for v in fl]
        table = segment_table(trajs, sgp, min_duration_s=cfg.min_segment_s,
                              airframes=[v.spec.airframe for v in fl],
                              wind_ne_mps=self.wind.mean_ne_mps,
                              measure=False, timing=timing)
        tt = table.trajectories()
        scale = np.array([a.length_m / b.length_m for a, b in zip(tt, trajs, strict=True)])
        confirms = tuple((i, g.target, g.s_m * float(scale[i])) for i, v in enumerate(fl)
                         for g in self.goals(v) if g.kind is PassKind.CONFIRM)
        orders = Orders(self.t, tuple(v.spec.id for v in fl), table, self.t_max, confirms)
        return orders, fl, table, tt, trajs, sgp, scale

    def fly_phase(self) -> None:
        """Send the flying vehicles their coordinated pieces and follow them to the next switch:
        the first trigger (a freed vehicle with work to plan, a detection, a confirmation, a
        loss) plus the planner's look-ahead, or the end of the flight."""
        cfg = self.cfg
        if self.ahead is not None:  # sent ahead of its start by the previous phase
            orders, fl, table, tt, trajs, sgp, scale = self.ahead
            self.ahead = None
        else:
            orders, fl, table, tt, trajs, sgp, scale = self.next_orders()
        t0 = self.t
        self.fleet.dispatch(orders)
        rows = _PhaseRows(self.fleet, t0, cfg.dt_s, self.inbox)
        scan = _Scan(self, fl, scale, t0)
        rt = real_time(self.fleet)
        if rt is not None:
            scan.hold_after_trigger = True
            scan.start_pending()
        while True:
            rows.more(rows.last_s + ADVANCE_STEP_S)
            trig = scan.process(rows.view)
            if trig is not None and rt is not None and not rows.complete:
                self.fly_ahead(rt, trig, rows, scan, fl, table, tt, trajs, sgp, scale, t0)
                return
            if rows.complete or (trig is not None and rows.last_s >= trig["t_sw"] - 1e-9):
                break
        trig = scan.finish(rows)
        decision, planned = None, None
        for _ in range(4):
            res = rows.view
            T = res.phase_time_s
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
            if planned[1] <= look_ahead + 1e-9 or (rows.complete and k_sw == T.size - 1) or \
                    not self.cfg.adaptive_latency:
                break
            # the planner took longer than the look-ahead: plan again from further ahead
            trig = dict(trig, t_sw=trig["t_e"] + 1.25 * planned[1])
            rows.reach(trig["t_sw"])
            trig = rows.snap(trig)
        scan.remember_inside(rows.view, trig["k_sw"])
        self.record_phase(fl, rows.view, table, tt, trajs, sgp, scale, t0, trig["k_sw"])
        k_sw = trig["k_sw"]
        res = rows.view
        for i, v in enumerate(fl):
            v.state = np.array([res.roll_rate_radps[k_sw, i], res.bank_rad[k_sw, i],
                                res.heading_rad[k_sw, i], *res.pos_ne_m[k_sw, i]])
            v.speed = float(res.speed_mps[k_sw, i])
        self.phase += 1
        self.commit(trig, fl, s_sw, ended, decision, planned)

    def deconflict(self, fl) -> list | None:
        """Check the paths about to be dispatched at their nominal (wind-aware) timing and
        resolve conflicts (:func:`~aerospline.mission.separation.resolve_dispatch`,
        docs/separation.md): a vehicle flies slower until it is late enough (within the lower
        half of its speed band), else, where the mission allows layers, moves to another
        altitude, else one vehicle of the pair is re-routed around the other (its path here is
        replaced). Returns the timing per vehicle for the segment table (None: unchanged) and
        logs ``separation_resolved``."""
        if not self.cfg.resolve_separation or len(fl) < 2:
            return None
        from aerospline.mission.separation import ResolutionKind, resolve_dispatch

        sep = self.m.separation
        ids = [v.spec.id for v in fl]
        res = resolve_dispatch(
            {v.spec.id: v.path for v in fl}, {v.spec.id: v.spec.airframe for v in fl},
            {vid: self.alt[vid] for vid in ids}, horizontal_m=sep.horizontal_m,
            vertical_m=sep.vertical_m, allow_layers=sep.altitude_layers,
            wind_ne_mps=self.wind.mean_ne_mps,
            fixed={v.spec.id for v in fl if v.status is VehicleStatus.ORBIT},
            turn_radius_m={vid: 2.0 * self.r_plan[vid] for vid in ids}, airspace=self.airspace)
        if not res.actions:
            return None
        for v in fl:
            vid = v.spec.id
            v.path = res.paths[vid]
            if res.altitudes_m[vid] != self.alt[vid]:
                self.alt[vid] = res.altitudes_m[vid]
                self.alt_changes[vid].append((self.t, res.altitudes_m[vid]))
        self.sep_parts["resolved"] += sum(a.kind is not ResolutionKind.UNRESOLVED
                                          for a in res.actions)
        self.sep_parts["unresolved"] += sum(a.kind is ResolutionKind.UNRESOLVED
                                            for a in res.actions)
        self.sep_parts["cost_s"] += res.cost_s
        self.log(self.t, None, EventKind.SEPARATION_RESOLVED, phase=self.phase,
                 **res.event_data())
        return [res.timing[vid] for vid in ids]

    def fly_ahead(self, rt, trig, rows, scan, fl, table, tt, trajs, sgp, scale, t0) -> None:
        """A fleet in real time (:class:`~aerospline.mission.fleet.RealTimeFleet`): re-plan
        from the predicted point at the switch as soon as the trigger comes (Sec. 2: from a
        future point on the current plan, the look-ahead covering the planner's time), send
        the new orders before the switch, then record the phase from the rows up to it.

        The switch is ``max(trigger, now) + look-ahead``, the look-ahead covering the
        planning time expected (1.25 x the last one, at time scale) plus the fleet's delivery
        time; a plan that finishes too late for its switch is redone from further ahead."""
        dt = self.cfg.dt_s
        maps = table.coordination_maps()
        decision = planned = None
        for attempt in range(4):
            now_l = rt.now_s() - t0
            look_ahead = self.rt_look_ahead_s(rt)
            t_sw = max(trig["t_e"], now_l) + look_ahead
            t_sw = dt * math.ceil(t_sw / dt - 1e-9)  # on the row grid
            trig = dict(trig, t_sw=t_sw, k_sw=None)
            s_sw, ended, poses = self.predict(rows.view, fl, maps, tt, trajs, scale, t_sw)
            self.t = t0 + t_sw
            decision = self.decide(trig, fl, s_sw)
            if decision is None or not decision["team"]:
                break
            planned = self.plan(decision["target"], decision["starts"], decision["budgets"])
            self.rt_plan_s = planned[1]
            ready_s = rt.now_s() + 1.25 * self.rt_post_s * rt.time_scale + rt.delivery_s
            if ready_s <= self.t + 1e-9 or attempt == 3:
                break
            # the plan came too late to reach the aircraft before its switch: plan again
            # from further ahead (the look-ahead follows the planning time just measured)
        w_post = time.perf_counter()
        n_events = len(self.events)
        # an orbit's hold after its confirmation covers this look-ahead (start_orbit)
        self.latency_s = max(self.latency_s, t_sw - trig["t_e"])
        for i, v in enumerate(fl):  # predicted (the rows up to the switch replace them)
            v.state = np.array([0.0, 0.0, poses[i][2], poses[i][0], poses[i][1]])
        phase_fl = list(fl)
        lost_rows = trig["kind"] is TriggerKind.FAULT
        loss_pos = None
        if lost_rows:
            res = rows.view
            keep = t0 + res.phase_time_s <= trig["fault"].lost_at_s + 1e-9
            if np.any(keep):
                loss_pos = res.pos_ne_m[keep, trig["i"]][-1].copy()
        self.commit(trig, fl, s_sw, ended, decision, planned, rows_recorded=False,
                    late=False, loss_pos=loss_pos)
        if any(v.path is not None and v.status in _FLYING for v in self.vs) and \
                self.t < self.t_max - 1e-9:
            self.ahead = self.next_orders()
            rt.announce(self.ahead[0])
        # late: the new pieces left after their start time
        late = rt.now_s() > self.t + 1e-9
        for e in self.events[n_events:]:
            if e.kind == EventKind.RETASKED:
                e.data["late"] = late
        self.rt_post_s = time.perf_counter() - w_post
        self.latency_s = self.rt_look_ahead_s(rt)
        # the rest of the phase: events up to the switch still count (sub-goals reached,
        # orbit entries, confirmations), the rows are recorded up to it
        scan.reopen(trig)
        scan.process(rows.view)
        while not rows.complete and rows.last_s < t_sw - 1e-9:
            rows.more(t_sw)
            scan.process(rows.view)
        trig = rows.snap(trig)
        k_sw = trig["k_sw"]
        scan.remember_inside(rows.view, k_sw)
        self.record_phase(phase_fl, rows.view, table, tt, trajs, sgp, scale, t0, k_sw)
        res = rows.view
        for i, v in enumerate(phase_fl):
            v.state = np.array([res.roll_rate_radps[k_sw, i], res.bank_rad[k_sw, i],
                                res.heading_rad[k_sw, i], *res.pos_ne_m[k_sw, i]])
            v.speed = float(res.speed_mps[k_sw, i])
        if lost_rows:
            self.trim_lost_rows(fl[trig["i"]].spec.id, trig["fault"].lost_at_s)
        self.phase += 1

    def rt_look_ahead_s(self, rt) -> float:
        """Mission seconds from the trigger to the switch for a real-time fleet."""
        return max(self.cfg.replan_latency_s,
                   1.25 * (self.rt_plan_s + self.rt_post_s) * rt.time_scale) + rt.delivery_s

    def predict(self, res, fl, maps, tt, trajs, scale, t_sw: float):
        """Each vehicle's predicted arc length on its path at phase time ``t_sw`` (its last
        reported coordination state advanced at rate 1 through the phase's coordination
        maps), whether its path has ended by then, and its pose there."""
        T = res.phase_time_s
        s_sw, ended, poses = {}, {}, []
        for i, v in enumerate(fl):
            vid = v.spec.id
            ell = float(res.length_m[-1, i]) if T.size else 0.0
            xi = float(res.xi_s[-1, i]) if T.size else math.nan
            if math.isfinite(xi):
                xi_l = xi + (t_sw - float(T[-1]))  # xi counts from the phase start
                ell = max(ell, float(nominal_length_at(maps, xi_l)[i]))
            s = min(ell / scale[i], trajs[i].length_m)
            s_sw[vid] = s
            ended[vid] = bool(np.isfinite(res.finish_time_s[i]) and
                              res.finish_time_s[i] <= t_sw + 1e-9) or \
                s >= trajs[i].length_m - _SNAP_M
            poses.append(_pose_at(trajs[i], s))
        return s_sw, ended, poses

    def trigger(self, kind: TriggerKind, i: int, tl: float, **extra) -> dict:
        """A trigger at phase time tl: it takes effect after the planner's look-ahead."""
        return dict(extra, kind=kind, i=i, t_e=tl, t_sw=tl + self.latency_s)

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
        if kind is TriggerKind.END:
            return None
        trig_v = fl[trig["i"]]
        skip = {trig_v.spec.id} if kind in (TriggerKind.FAULT, TriggerKind.DETECTED) else set()
        team = [v for v in fl if v.status is VehicleStatus.FLY and v.spec.id not in skip]
        if kind is TriggerKind.CONFIRMED and trig_v not in team:
            team.append(trig_v)
        heir = self.orbit_heir(trig_v, team, s_sw) if kind is TriggerKind.FAULT else None
        if heir is not None:  # it takes over the lost vehicle's confirmation orbit
            team = [v for v in team if v is not heir]
        c = self.next_target()
        target, starts, budgets, prefix = c, {}, {}, {}
        busy = []
        if kind in _RETASKING and c is not None:
            busy = [v for v in team if v is not trig_v and any(
                g.kind is PassKind.SUB_GOAL and g.target == c and g.s_m > s_sw[v.spec.id]
                for g in self.goals(v))]
            if busy:
                later = [j for j in self.unresolved() if j > c]
                target = later[0] if later else None
                if target is None:  # the busy ones finish their routes home as planned
                    team, busy = [trig_v], []
        if target is None:
            # nothing left to search: only a vehicle off its way home needs a plan (one that
            # has finished an orbit, or still holds sub-goals of targets now resolved)
            team = [v for v in team if (v is trig_v and kind is TriggerKind.CONFIRMED) or any(
                g.kind is PassKind.SUB_GOAL and g.s_m > s_sw[v.spec.id] for g in self.goals(v))]
        for v in team:
            vid = v.spec.id
            if v in busy:
                last = max(g.s_m for g in self.goals(v)
                           if g.kind is PassKind.SUB_GOAL and g.target == c)
                pre = v.path.between(s_sw[vid], last)
                prefix[vid] = pre
                # the new plan starts where the cut prefix really ends (a subdivided piece's
                # end can sit centimetres off the original's)
                starts[vid] = _turning_pose_at(pre, pre.length_m)
                used = self.t + (last - s_sw[vid]) / v.path.speed_mps
            else:
                starts[vid] = _turning_pose_at(v.path, s_sw[vid])
                used = self.t
            budgets[vid] = max(1.0, v.spec.time_budget_s - used)
        return {"team": team, "target": target, "starts": starts, "budgets": budgets,
                "prefix": prefix, "heir": heir}

    def orbit_heir(self, lost: _Veh, team: list, s_sw: dict) -> _Veh | None:
        """Who takes over the confirmation orbit of ``lost`` (lost while flying to its orbit or
        on it, the target detected, not yet confirmed): the searching vehicle nearest to the
        target at the switch; None when ``lost`` had no such orbit or nobody searches."""
        if lost.orbit is None or not team:
            return None
        j = lost.target
        if j is None or self.status[j] is not TargetStatus.DETECTED:
            return None
        c = self.m.targets[j].true_location_ne_m
        return min(team, key=lambda v: float(np.hypot(
            *(np.asarray(_pose_at(v.path, s_sw[v.spec.id])[:2]) - c))))

    def trim_lost_rows(self, vid: str, lost_at_s: float):
        """Keep the rows of the last recorded phase of ``vid`` up to its loss; its last
        position there (None: no row)."""
        last = self.rows[vid][-1]
        keep = last[0] <= lost_at_s + 1e-9
        self.rows[vid][-1] = tuple(c[keep] for c in last)
        return last[1][keep][-1] if np.any(keep) else None

    def commit(self, trig: dict, fl, s_sw: dict, ended: dict, decision, planned, *,
               rows_recorded: bool = True, late: bool | None = None,
               loss_pos=None) -> None:
        """Apply the trigger at the switch: losses, orbits, new and continuing paths.

        ``rows_recorded`` False: the phase's rows are recorded after this (a real-time fleet,
        :meth:`fly_ahead`); the loss is logged at ``loss_pos``. ``late``: whether the plan
        reached the fleet after its switch (default: planning time above the look-ahead)."""
        kind = trig["kind"]
        t_e = self.t - (trig["t_sw"] - trig["t_e"])
        trig_v = fl[trig["i"]] if trig["i"] >= 0 else None
        if kind is TriggerKind.FAULT:
            f = trig["fault"]
            released = [g.id for g in self.goals(trig_v) if g.kind is PassKind.SUB_GOAL
                        and g.s_m > s_sw[trig_v.spec.id]]
            trig_v.status = VehicleStatus.LOST
            self.lost[trig_v.spec.id] = f.lost_at_s
            # this phase's rows: keep those up to the loss
            pos = self.trim_lost_rows(trig_v.spec.id, f.lost_at_s) if rows_recorded \
                else loss_pos
            if pos is None:
                pos = trig_v.state[3:5]
            self.log(f.lost_at_s, trig_v.spec.id, EventKind.VEHICLE_LOST, north_m=float(pos[0]),
                     east_m=float(pos[1]), released=released)
            if trig_v.orbit is not None:
                self.orbits[trig_v.orbit]["end_s"] = math.nan
            trig_v.path = None
        if kind is TriggerKind.CONFIRMED:
            trig_v.status = VehicleStatus.FLY
            trig_v.orbit = None
        team = decision["team"] if decision else []
        detect_v = trig_v if kind is TriggerKind.DETECTED else None
        heir = decision.get("heir") if decision else None
        for v in fl:
            if v.status in _FLYING and v not in team and v is not detect_v and v is not heir:
                if ended[v.spec.id]:
                    self.finish(v, self.t, _end_reason(v))
                    continue
                self.continue_path(v, s_sw[v.spec.id])
        if detect_v is not None:
            self.start_orbit(detect_v, trig["target"], s_sw[detect_v.spec.id], t_e)
        if heir is not None:
            j = trig_v.target
            self.start_orbit(heir, j, s_sw[heir.spec.id], t_e)
            self.log(self.t, heir.spec.id, EventKind.ORBIT_HANDED_OVER,
                     target=self.m.targets[j].id, lost=trig_v.spec.id)
        if not team:
            return
        mp, secs, target = planned
        if self.cfg.adaptive_latency:
            self.latency_s = max(self.cfg.replan_latency_s, 1.25 * secs)
        self.mark_unassigned(mp, target, self.t)
        trigger_kind = _TRIGGER_EVENT[kind]
        look_ahead = trig["t_sw"] - trig["t_e"]
        self.replans.append(Replan(t_e, self.t, trigger_kind, self.target_id(target),
                                   tuple(decision["starts"]), secs, look_ahead,
                                   _search_stopped(mp)))
        prefix = decision["prefix"]
        for v in team:
            vid = v.spec.id
            for g in self.goals(v):  # sub-goals passed while the planner ran
                if g.kind is PassKind.SUB_GOAL and g.s_m <= s_sw[vid] + 1e-6 and \
                        self.status[g.target] is None:
                    self.cover(g.target, g.loc, self.t)
            pre = prefix.get(vid)
            if pre is not None:
                frm = ReplanStart.TERMINAL_POINT
            else:
                frm = ReplanStart.CURRENT if v is trig_v and kind in _RETASKING \
                    else ReplanStart.FUTURE_POINT
            ids = self.assign(v, mp, target, pre)
            self.log(self.t, vid, EventKind.RETASKED, target=self.target_id(target),
                     trigger=trigger_kind.value, **{"from": frm.value}, sub_goals=ids,
                     planning_s=secs, search_stopped_at_limit=_search_stopped(mp),
                     switch_s=self.t, budget_s=decision["budgets"][vid],
                     look_ahead_s=look_ahead,
                     late=bool(secs > look_ahead + 1e-9) if late is None else late)

    def continue_path(self, v: _Veh, s0: float) -> None:
        """v keeps its path from arc length s0 on (re-cut for the next phase's table)."""
        for g in self.goals(v):
            if g.kind is PassKind.SUB_GOAL and g.s_m <= s0 + 1e-6 and self.status[g.target] is None:
                self.cover(g.target, g.loc, self.t)
        v.path = v.path.between(s0)
        if v.orbit_entry_s is not None:
            v.orbit_entry_s = v.orbit_entry_s - s0 if v.orbit_entry_s > s0 + 1e-6 else None

    def start_orbit(self, v: _Veh, j: int, s_now: float, t_e: float) -> None:
        from aerospline.mission.orbit import orbit_radius_m, plan_orbit

        tgt = self.m.targets[j]
        af = v.spec.airframe
        r = orbit_radius_m(af, planning_radius_m=self.r_plan[v.spec.id],
                           footprint_radius_m=v.spec.sensor.footprint_radius_m)
        pose = _turning_pose_at(v.path, s_now)
        op = plan_orbit(pose, tgt.true_location_ne_m, airframe=af, radius_m=r,
                        orbit_s=tgt.confirm_orbit_s,
                        entry_radius_m=max(r, self.r_plan[v.spec.id]),
                        hold_s=max(30.0, 3 * self.latency_s),
                        airspace=self.airspace, wind_ne_mps=self.m.wind.vector_ne_mps,
                        gust_mps=self.m.wind.gust_mps)
        v.status = VehicleStatus.ORBIT
        v.path = op.trajectory.with_marks([Mark(op.confirm_piece, ConfirmMark(tgt.id))])
        v.orbit_entry_s = op.entry_length_m
        v.kind = LegKind.ORBIT
        v.target = j
        v.home = False
        v.orbit = len(self.orbits)
        self.orbits.append(dict(vehicle=v.spec.id, target=tgt.id, center=op.center_ne_m,
                                radius_m=op.radius_m, clockwise=op.clockwise,
                                start_s=math.nan, duration_s=tgt.confirm_orbit_s,
                                end_s=math.nan, trajectory=op.trajectory,
                                feasible=op.feasible, switch_s=self.t))

    # -- records -----------------------------------------------------------------------------
    def record_phase(self, fl, res, table, tt, trajs, sgp, scale, t0, k_sw) -> None:
        """Tracks, legs with link messages, segment events and metric parts of a phase."""
        T = res.phase_time_s
        # the switch row opens the next phase, except at the end of the flight
        last_phase_row = k_sw + 1 if res.complete and k_sw == T.size - 1 else k_sw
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
                                 tuple(g.id for g in self.goals(v) if g.kind is PassKind.SUB_GOAL),
                                 tt[i],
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
        sat = res.saturation_s  # over the rows reported: scaled to the rows up to the switch
        for i, v in enumerate(fl):
            self.metric_parts["sat"][v.idx] += float(sat[i]) * min(1.0, (k_sw + 1) / T.size)
        if self.keep:
            self.phases.append(Phase(self.phase, t0, t0 + float(T[k_sw]),
                                     tuple(v.spec.id for v in fl), tuple(trajs),
                                     tuple(tuple(x) for x in sgp), table, res.record))

    def separation(self, tracks: dict):
        """Least separation per pair over the flown tracks and the losses (mission.separation),
        on the simulator's time grid (NaN where a vehicle is not flying)."""
        from aerospline.mission.separation import track_separation

        dt = self.cfg.dt_s
        n = 1 + max((int(round(tr.time_s[-1] / dt)) for tr in tracks.values()
                     if tr.time_s.size), default=0)
        pos = {}
        for vid, tr in tracks.items():
            p = np.full((n, 2), np.nan)
            if tr.time_s.size:
                p[np.rint(tr.time_s / dt).astype(np.int64)] = tr.pos_ne_m
            pos[vid] = p
        sep = self.m.separation
        t = np.arange(n) * dt
        alt = {}
        for v in self.m.vehicles:
            a = np.full(n, float(self.m.altitude_of(v.id)))
            for t_c, z in self.alt_changes[v.id]:
                a[t >= t_c - 1e-9] = z
            alt[v.id] = a
        return track_separation(t, pos, horizontal_m=sep.horizontal_m,
                                vertical_m=sep.vertical_m,
                                altitudes_m={vid: alt[vid] for vid in pos})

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
        sep = self.separation(tracks)
        metrics.update(sep.summary())
        metrics.update(separation_resolutions=self.sep_parts["resolved"],
                       separation_unresolved=self.sep_parts["unresolved"],
                       separation_cost_s=self.sep_parts["cost_s"])
        for loss in sep.losses:
            self.log(loss.start_s, None, EventKind.SEPARATION_LOSS, **loss.to_dict())
        events = tuple(sorted(self.events, key=lambda e: e.time_s))
        return MissionResult(m, self.seed, events, tracks, tuple(self.legs), tuple(dets),
                             orbits, tuple(outs), link, tuple(self.replans), dict(self.lost),
                             metrics, tuple(self.phases), wall_s, None)


#: Mission time by which the manager advances the fleet at a time, s. Events are acted on at
#: their own times whatever the step; rows a step brings past a switch are dropped (a new
#: dispatch starts the aircraft from their state at the switch).
ADVANCE_STEP_S = 25.0


class _PhaseRows:
    """The rows a fleet reported since the current phase's dispatch (phase times)."""

    def __init__(self, fleet, t0_s: float, dt_s: float, inbox: list | None = None) -> None:
        self.fleet, self.t0, self.dt = fleet, t0_s, dt_s
        self.inbox = inbox  # the flow's reports heard (a fleet that senses on board)
        self.updates: list = []
        self.view = None
        self.complete = False
        self.last_s = 0.0

    def more(self, until_local_s: float) -> None:
        """Advance the fleet to phase time ``until_local_s``."""
        if self.complete:
            return
        upd = self.fleet.advance(self.t0 + until_local_s)
        if self.inbox is not None:
            self.inbox.extend(upd.reports)
        self.updates.append(upd)
        self.view = phase_rows(self.updates)
        self.complete = bool(upd.complete)
        if self.view.phase_time_s.size:
            self.last_s = float(self.view.phase_time_s[-1])

    def reach(self, t_local_s: float) -> None:
        """Advance until the rows reach phase time ``t_local_s`` or the phase ends."""
        while not self.complete and self.last_s < t_local_s - 1e-9:
            self.more(max(t_local_s, self.last_s + self.dt))

    def snap(self, trig: dict) -> dict:
        """The trigger's switch on the first row at or after its time (the last row at most)."""
        out = _snap_switch(trig, self.view.phase_time_s, self.dt)
        if out["k_sw"] >= self.view.phase_time_s.size and self.complete:
            T = self.view.phase_time_s
            out = dict(trig, k_sw=T.size - 1, t_sw=float(T[-1]))
        return out


def _snap_switch(trig: dict, T: np.ndarray, dt_s: float) -> dict:
    """The switch on the first row at or after the trigger's switch time; past the rows so
    far, provisionally one step per ``dt_s`` after the last row (rows may come at any times)."""
    t_sw = trig["t_sw"]
    k = int(np.searchsorted(T, t_sw - 1e-9 * dt_s, side="left"))
    if k < T.size:
        return dict(trig, k_sw=k, t_sw=float(T[k]))
    last = float(T[-1]) if T.size else 0.0
    extra = int(math.ceil((t_sw - last) / dt_s - 1e-9))
    return dict(trig, k_sw=T.size - 1 + max(extra, 1), t_sw=last + max(extra, 1) * dt_s)


class _Scan:
    """Walks a phase's events in time order as the fleet reports them (mission logic).

    Events: a vehicle reaching a mark of its path (sub-goal, orbit entry, confirmation), the
    end of its path, a loss, and sensor looks. The first trigger (a freed vehicle with work to
    plan, a confirmation, a loss, a detection) sets the switch; events up to the switch still
    count (a sub-goal reached, a confirmation), later ones are not acted on in this phase.
    """

    def __init__(self, flow: _Flow, fl, scale, t0: float) -> None:
        self.f, self.fl, self.scale, self.t0 = flow, fl, scale, t0
        self.goals = {i: flow.goals(v) for i, v in enumerate(fl)}
        self.sub_goal_left = {i: [g for g in self.goals[i] if g.kind is PassKind.SUB_GOAL]
                              for i in range(len(fl))}
        m = flow.m
        self.present = [j for j in flow.unresolved()
                        if m.targets[j].true_location_ne_m is not None]
        self.trig: dict | None = None
        self.done_s = -math.inf
        self.closed = False
        self.window = False  # between an early re-plan and its switch (a real-time fleet)
        # a real-time fleet: events after a new trigger wait (backlog) until the early re-plan
        # has opened its window, so a look in the same batch of rows is not passed over
        self.hold_after_trigger = False
        self.backlog: list = []
        self.rows = None

    def start_pending(self) -> None:
        """A trigger that came between an early re-plan and its switch (a detection, a
        confirmation) is this phase's trigger, from its start."""
        f = self.f
        ids = [v.spec.id for v in self.fl]
        while f.pending and self.trig is None:
            kind, vid, extra = f.pending.pop(0)
            if vid in ids and self.fl[ids.index(vid)].status in _FLYING:
                self.trig = dict(f.trigger(kind, ids.index(vid), 0.0, **extra), k_sw=0)

    def queue(self, res) -> list:
        """Candidate events over the rows so far: (phase time, order, kind, vehicle, payload)."""
        T = res.phase_time_s
        out = []
        ids = [v.spec.id for v in self.fl]
        onboard = self.f.onboard
        for i in range(len(self.fl)):
            ell = res.length_m[:, i]
            for g in self.goals[i]:
                if onboard and g.kind is PassKind.CONFIRM:
                    continue  # the aircraft reports its confirmation
                hit = np.nonzero(ell >= g.s_m * self.scale[i] - 0.5)[0]
                if hit.size:
                    out.append((float(T[hit[0]]), 1, g.kind, i, g))
            fin = res.finish_time_s[i]
            if np.isfinite(fin):
                out.append((float(fin), 3, PassKind.PATH_END, i, None))
        for vid, lost_at_s in res.lost:
            out.append((min(lost_at_s - self.t0, float(T[-1])), 0, PassKind.FAULT, ids.index(vid),
                        Fault(vid, lost_at_s)))
        if onboard:
            return out  # the aircraft report their detections (reports())
        for i in range(len(self.fl)):
            for j in self.present:
                d, ks = self.looks(res, i, j)
                for k in ks:
                    out.append((float(T[k]), 2, PassKind.LOOK, i, (j, float(d[k]), int(k))))
        return out

    def reports(self, t_hi: float, skip: set) -> list:
        """Events of the reports heard and not yet acted on, up to phase time ``t_hi``: at
        their own time (at the phase start for one that came after its phase was left), so a
        report heard after the rows of its time is still acted on."""
        ids = [v.spec.id for v in self.fl]
        out = []
        for rep in self.f.inbox:
            key = (rep.vehicle_id, rep.report_id)
            if key in self.f.reports_done or key in skip:
                continue
            tl = max(rep.time_s - self.t0, 0.0)
            if tl > t_hi + 1e-12:
                continue  # the rows have not reached it yet
            if rep.vehicle_id not in ids:
                self.f.reports_done.add(key)  # a vehicle not flown now
                continue
            order = 1 if rep.kind is ReportKind.CONFIRMED else 2
            out.append((tl, order, PassKind.REPORT, ids.index(rep.vehicle_id), rep))
        return out

    def looks(self, res, i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Distances of vehicle ``i`` to target ``j`` over the rows, and the rows it looks at."""
        f, v = self.f, self.fl[i]
        act = res.active[:, i].copy()
        act[0] = True
        d, inside = inside_footprint(res.pos_ne_m[:, i], f.m.targets[j].true_location_ne_m,
                                     v.spec.sensor.footprint_radius_m)
        ks = footprint_looks(res.phase_time_s, inside & act,
                             inside_before=f.inside.get((v.idx, j), False),
                             look_interval_s=f.cfg.look_interval_s,
                             next_look_s=f.next_look.get((v.idx, j), 0.0) - self.t0)
        return d, ks

    def process(self, res) -> dict | None:
        """Act on the events of the rows that came since the last call; returns the trigger."""
        self.rows = res
        if self.closed or res is None or not res.phase_time_s.size:
            return self.trig
        t_hi = float(res.phase_time_s[-1])
        new = self.backlog + [e for e in self.queue(res) if self.done_s < e[0] <= t_hi + 1e-12]
        if self.f.onboard:
            held = {(e[4].vehicle_id, e[4].report_id) for e in self.backlog
                    if e[2] is PassKind.REPORT}
            new += self.reports(t_hi, held)
        self.backlog = []
        new.sort(key=lambda e: (e[0], e[1], e[3]))
        self.done_s = t_hi
        for n_done, ev in enumerate(new):
            if self.trig is not None and ev[0] > self.trig["t_sw"] + 1e-9:
                self.closed = True
                self.done_s = self.trig["t_sw"] + 1e-9  # later events not acted on (yet)
                break
            had_trigger = self.trig is not None
            self.act(res, *ev)
            if self.hold_after_trigger and not had_trigger and self.trig is not None:
                self.backlog = new[n_done + 1:]
                break
        return self.trig

    def reopen(self, trig: dict) -> None:
        """Move the switch to ``trig``'s (later) one, after an early re-plan: events up to it
        count again; a detection or confirmation among them is the next phase's trigger."""
        self.trig = trig
        self.closed = False
        self.window = True

    def act(self, res, tl, _order, kind, i, pay) -> None:
        f, m = self.f, self.f.m
        v = self.fl[i]
        if kind is PassKind.REPORT:
            f.reports_done.add((pay.vehicle_id, pay.report_id))  # acted on once, or not at all
        if v.status in (VehicleStatus.LOST, VehicleStatus.DONE):
            return
        t_abs = self.t0 + tl
        trig = self.trig
        if kind is PassKind.SUB_GOAL:
            self.sub_goal_left[i] = [g for g in self.sub_goal_left[i] if g is not pay]
            if f.status[pay.target] is None:
                f.cover(pay.target, pay.loc, t_abs)
            if trig is None and not self.sub_goal_left[i] and v.status is VehicleStatus.FLY:
                f.log(t_abs, v.spec.id, EventKind.FREED, reason=FinishReason.ROUTE_COMPLETE.value)
                if f.freed_wants_replan(v, self.fl):
                    self.set_trigger(TriggerKind.FREED, i, tl)
        elif kind is PassKind.ORBIT_ENTRY:
            o = f.orbits[v.orbit]
            o["start_s"] = t_abs
            f.log(t_abs, v.spec.id, EventKind.ORBIT_STARTED, target=o["target"],
                  radius_m=o["radius_m"], center_north_m=float(o["center"][0]),
                  center_east_m=float(o["center"][1]), orbit_s=o["duration_s"],
                  entry_s=t_abs - o["switch_s"])
        elif kind is PassKind.CONFIRM and f.status[pay.target] is not TargetStatus.CONFIRMED:
            self.confirm(i, pay.target, t_abs, tl)
        elif kind is PassKind.FAULT and trig is None:
            self.set_trigger(TriggerKind.FAULT, i, tl, fault=pay)
        elif kind is PassKind.LOOK and (trig is None or self.window):
            j, rng_m, k = pay
            if not self.look_counts(j, t_abs):
                return
            if f.rng.random() < v.spec.sensor.detection_probability:
                self.detect(i, j, t_abs, tl, res.pos_ne_m[k, i], rng_m)
        elif kind is PassKind.REPORT:
            j = pay.target_index
            if not 0 <= j < len(m.targets):
                return
            origin = dict(origin="onboard", report_id=pay.report_id,
                          received_s=round(pay.received_s, 3))
            if pay.kind is ReportKind.CONFIRMED:
                # the orbit this vehicle flies is about the reported target
                if v.status is VehicleStatus.ORBIT and v.orbit is not None and \
                        f.orbits[v.orbit]["target"] == m.targets[j].id and \
                        f.status[j] is not TargetStatus.CONFIRMED:
                    self.confirm(i, j, t_abs, tl, **origin)
            elif (trig is None or self.window) and self.look_counts(j, t_abs, reported=True) and \
                    m.targets[j].true_location_ne_m is not None:
                pos = np.asarray(pay.pos_ne_m, dtype=float)
                rng_m = float(np.linalg.norm(pos - m.targets[j].true_location_ne_m))
                self.detect(i, j, t_abs, tl, pos, rng_m, **origin)
        elif kind is PassKind.PATH_END:
            if trig is not None and tl >= trig["t_sw"] - 1e-9:
                return
            if f.onboard and trig is None and v.status is VehicleStatus.ORBIT:
                # the end of the orbit's hold and no confirmation reported (the aircraft did
                # not fly the orbit: a companion restarted after its nominal end): orbit again
                j = m.target_ids.index(f.orbits[v.orbit]["target"])
                if f.status[j] is TargetStatus.DETECTED:
                    f.orbits[v.orbit]["end_s"] = math.nan
                    self.set_trigger(TriggerKind.DETECTED, i, tl, target=j)
                return
            if v.status is VehicleStatus.FLY and (trig is None or tl < trig["t_e"]):
                v.state = np.array([0.0, 0.0, res.heading_rad[-1, i], *res.finish_pos_ne_m[i]])
                f.finish(v, t_abs, _end_reason(v))

    def look_counts(self, j: int, t_abs: float, *, reported: bool = False) -> bool:
        """Whether a look at target ``j`` at ``t_abs`` can detect it (it is unresolved; one
        given up at the switch of an early re-plan and seen before that switch is revived, and
        so is one given up after a reported look's time: the report came after the rows that
        covered the target's last location)."""
        f = self.f
        if (self.window or reported) and f.status[j] is TargetStatus.ABANDONED and \
                f.abandoned_s.get(j, -math.inf) > t_abs + 1e-9:
            f.revive(j)  # given up at the switch of an early re-plan, seen before it
        return f.status[j] is None

    def detect(self, i: int, j: int, t_abs: float, tl: float, pos, rng_m: float,
               **origin) -> None:
        """Vehicle ``i`` detected target ``j`` at ``t_abs`` from ``pos``: the trigger of an
        orbit (``origin``: who sensed it, in the event; nothing for the mission's own looks)."""
        f, v = self.f, self.fl[i]
        tgt = f.m.targets[j]
        f.status[j] = TargetStatus.DETECTED
        f.detected[j] = (t_abs, v.spec.id)
        f.detections.append(Detection(tgt.id, v.spec.id, t_abs, np.array(pos, dtype=float),
                                      tgt.true_location_ne_m.copy(), rng_m))
        f.log(t_abs, v.spec.id, EventKind.DETECTED, target=tgt.id,
              target_north_m=float(tgt.true_location_ne_m[0]),
              target_east_m=float(tgt.true_location_ne_m[1]), range_m=rng_m,
              look=f.cfg.look_interval_s or "pass", **origin)
        if self.window:
            f.pending.append((TriggerKind.DETECTED, v.spec.id, {"target": j}))
        else:
            self.set_trigger(TriggerKind.DETECTED, i, tl, target=j)

    def confirm(self, i: int, j: int, t_abs: float, tl: float, **origin) -> None:
        """Vehicle ``i``'s orbit confirmed target ``j`` at ``t_abs``. A confirmation between an
        earlier trigger and its switch still counts (the orbit was flown); only the re-tasking
        it would start waits for that switch."""
        f, v = self.f, self.fl[i]
        o = f.orbits[v.orbit]
        o["end_s"] = t_abs
        f.status[j] = TargetStatus.CONFIRMED
        f.confirmed[j] = t_abs
        f.log(t_abs, v.spec.id, EventKind.CONFIRMED, target=f.m.targets[j].id,
              orbit_s=t_abs - o.get("start_s", t_abs), **origin)
        f.log(t_abs, v.spec.id, EventKind.FREED, reason=FinishReason.ORBIT_COMPLETE.value)
        if self.trig is None:
            self.set_trigger(TriggerKind.CONFIRMED, i, tl)
        elif self.window:
            f.pending.append((TriggerKind.CONFIRMED, v.spec.id, {}))

    def set_trigger(self, kind: TriggerKind, i: int, tl: float, **extra) -> None:
        self.trig = self._snap(self.f.trigger(kind, i, tl, **extra))

    def _snap(self, trig: dict) -> dict:
        return _snap_switch(trig, self.rows.phase_time_s, self.f.cfg.dt_s)

    def finish(self, rows: _PhaseRows) -> dict:
        """The phase's trigger on its switch row (the end of the flight when none)."""
        T = rows.view.phase_time_s
        if self.trig is None:
            return {"kind": TriggerKind.END, "k_sw": T.size - 1, "t_e": float(T[-1]),
                    "t_sw": float(T[-1]), "i": -1}
        return rows.snap(self.trig)

    def remember_inside(self, res, k_sw: int) -> None:
        """Who is inside a footprint at the switch, and when periodic looks are next due, for
        the next phase's passes (its first row is the switch row)."""
        m, every_s = self.f.m, self.f.cfg.look_interval_s
        for v_i, v in enumerate(self.fl):
            for j in self.present:
                if every_s is not None:
                    ks = self.looks(res, v_i, j)[1]
                    ks = ks[ks < k_sw]
                    if ks.size:
                        self.f.next_look[(v.idx, j)] = (
                            self.t0 + float(res.phase_time_s[ks[-1]]) + every_s)
                d = np.linalg.norm(res.pos_ne_m[k_sw, v_i] - m.targets[j].true_location_ne_m)
                self.f.inside[(v.idx, j)] = bool(d <= v.spec.sensor.footprint_radius_m)
