"""The on-board companion computer of one aircraft (``aerospline onboard --vehicle ID``).

It holds the trajectory pieces the ground sends (AS_TRAJECTORY_PIECE, acknowledged one by one;
AS_RETASK replaces the pieces from a time on; pieces of a later phase, sent ahead of their start,
are held apart and flown from their start time on, the current phase until then), flies them
with the virtual-target path follower
of :mod:`aerospline.sim.follower` on its autopilot's telemetry (LOCAL_POSITION_NED, ATTITUDE,
VFR_HUD), and keeps the team on schedule with the PI consensus of
:mod:`aerospline.coordination.consensus`: every 1 / ``network.rate_hz`` mission seconds it
evaluates its coordination state xi = t_0 + eta(l) (the coordination map of its pieces, each piece
one segment of the team's equal-duration table), broadcasts it (AS_COORDINATION_STATE) and turns
the disagreement with the states heard into an airspeed command. Neighbour estimates age at rate
1 (xi_hat_j = xi_j + (t - t_j)) and are dropped after 2 s unheard, as in the team simulator.

Commands to the autopilot are standard MAVLink: SET_ATTITUDE_TARGET (the bank of the follower)
at every tick and MAV_CMD_DO_CHANGE_SPEED (the consensus airspeed) at every coordination tick.
When the path ends, or no path is held, it stops commanding and the autopilot loiters.

The loop runs at a fixed mission-time rate (``tick_hz``): a tick whose time has passed runs at
once (late ticks are caught up, none is skipped), and the worst lateness is reported. At start it
asks the ground for its pieces from the current time on (AS_PIECES_REQUEST, repeated every
mission second until an AS_RETASK answers it), and takes its virtual target's position from the
telemetry (the path point nearest the aircraft around the nominal progress), so a restarted
companion rejoins where its aircraft is.

It also carries the aircraft's sensor (:mod:`aerospline.app.fleet.sensing`): the looks of
``aerospline run`` on its own autopilot's positions and the mission file's truth, a detection or
the confirmation at the end of a confirmation orbit (the piece marked ``confirm_target``) sent
to the ground as AS_TARGET_REPORT until its AS_REPORT_ACK comes.
"""

from __future__ import annotations

import json
import math
import signal
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from aerospline.app.fleet.autopilot import quaternion_from_euler
from aerospline.app.fleet.clock import MissionClock
from aerospline.app.fleet.profiling import profiled
from aerospline.app.fleet.sensing import OnboardSensor, SensorSetup
from aerospline.coordination import _kernels as _ck
from aerospline.coordination.consensus import (
    TEAM_GAINS,
    ConsensusGains,
    disagreement,
    rate_command,
)
from aerospline.coordination.maps import (
    coordination_maps,
    nominal_length_at,
)
from aerospline.coordination.segments import TURN_BANK_FRACTION
from aerospline.errors import InputError
from aerospline.io.mavlink import Link, WirePiece, coordination_message, piece_from_message
from aerospline.io.mavlink import generated as mavlink
from aerospline.model.airframe import Airframe
from aerospline.sim import _kernels as laws
from aerospline.sim.follower import VirtualTargetGains, vt_gains_args
from aerospline.sim.path import PathTable
from aerospline.sim.simulate import TurnSpeedCap
from aerospline.spline import Trajectory

#: Component id of the companion (MAV_COMP_ID_ONBOARD_COMPUTER).
COMPONENT_ID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
_STALE_S = 2.0
_TELEMETRY_STALE_S = 1.0
_REQUEST_WALL_S = 0.2  # least wall time between two pieces requests (the ground's resend period)


@dataclass(frozen=True)
class OnboardSetup:
    """Everything ``aerospline onboard`` needs, already checked."""

    vehicle_id: str
    vehicle_index: int
    n_vehicles: int
    system_id: int
    airframe: Airframe
    wind_mean_ne_mps: tuple[float, float]
    network_rate_hz: float
    clock: MissionClock
    key: bytes
    autopilot: tuple[str, int]
    ground_listen: tuple[str, int]
    ground: tuple[str, int] | None
    coord_listen: tuple[str, int]
    coord_peers: tuple[tuple[str, int], ...]
    out_dir: Path
    leader_index: int = 0
    tick_hz: float = 20.0
    duration_s: float | None = None
    loss: float = 0.0
    outages: tuple[tuple[float, float], ...] = ()
    seed: int = 0
    network_loss: float = 0.0  # the mission's network loss, on the team link (on top of loss)
    vt_gains: VirtualTargetGains = field(default_factory=VirtualTargetGains)
    #: the gains of ``aerospline run``'s team simulator (rate damping included)
    consensus_gains: ConsensusGains = TEAM_GAINS
    #: the simulator's turn speed cap: bank fraction f (None: no cap), the speed loop's lag (s)
    #: and acceleration limit (m/s^2) it allows for (sim.simulate.SimConfig)
    turn_bank_fraction: float | None = TURN_BANK_FRACTION
    turn_look_ahead_s: float = 3.0
    max_accel_mps2: float = 1.5
    sensor: SensorSetup | None = None  # None: no sensor on board (no target reports)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tick_hz) and 1 <= self.tick_hz <= 100):
            raise InputError(f"--tick-rate: must be a number in [1, 100] Hz, got {self.tick_hz}")


class FlightPlan:
    """The pieces held for the current phase, as one path with its coordination map."""

    def __init__(self) -> None:
        self.phase = -1
        self.pieces: dict[int, WirePiece] = {}
        self.version = 0
        self._built = -1
        self.table: PathTable | None = None
        self.maps = None
        self.t0_s = 0.0
        self.first_segment = 0
        self.first_expected = 0  # the first piece of the last re-task
        self.complete = False
        self.confirms: list[tuple[float, int]] = []  # (arc length m, target) on the path

    def add(self, wp: WirePiece) -> bool:
        """Store a piece; False (stale) when it belongs to an older phase."""
        if wp.phase < self.phase:
            return False
        if wp.phase > self.phase:
            self.phase, self.pieces = wp.phase, {}
        held = self.pieces.get(wp.segment_index)
        if held is not None and held.start_time_s == wp.start_time_s and \
                np.array_equal(held.piece.control_points_ne_m, wp.piece.control_points_ne_m):
            return True  # the same piece again (a resend): nothing changes
        self.pieces[wp.segment_index] = wp
        self.version += 1
        return True

    def retask(self, *, phase: int, from_time_s: float, first: int = 0) -> None:
        """Drop the pieces that start at or after ``from_time_s``; ``phase`` from now on, its
        pieces from number ``first`` on. A re-task of an older phase changes nothing."""
        if phase < self.phase:
            return
        self.first_expected = int(first)
        if phase != self.phase:
            self.pieces = {k: replace(p, phase=phase) for k, p in self.pieces.items()
                           if p.start_time_s < from_time_s}
            self.phase = phase
        else:
            self.pieces = {k: p for k, p in self.pieces.items() if p.start_time_s < from_time_s}
        self.version += 1

    def build(self) -> bool:
        """(Re)build the path of the contiguous pieces from the first one held; False: none."""
        if self._built == self.version:
            return self.table is not None
        self._built = self.version
        if not self.pieces:
            self.table = None
            return False
        first = min(self.pieces)
        chain = []
        k = first
        while k in self.pieces:
            chain.append(self.pieces[k])
            if chain[-1].last:
                break
            k += 1
        self.complete = chain[-1].last  # False: a piece is missing (lost, still to come)
        ends = np.cumsum([p.piece.length_m for p in chain])
        self.confirms = [(float(e), p.confirm_target) for e, p in zip(ends, chain, strict=True)
                         if p.confirm_target is not None]
        traj = Trajectory.of([p.piece for p in chain], chain[0].speed_mps)
        lengths = [p.piece.length_m for p in chain]
        starts = [p.start_time_s for p in chain]
        durs = [b - a for a, b in zip(starts[:-1], starts[1:], strict=True)]
        durs.append(lengths[-1] / chain[-1].speed_mps)
        if any(d <= 0 for d in durs):
            raise InputError(f"pieces: start times must increase with the segment index, "
                             f"got {starts}")
        self.table = PathTable.from_trajectories([traj])
        self.maps = coordination_maps([lengths], durs)
        self.map_args = _ck.as_map_args(self.maps)
        self.t0_s = starts[0]
        self.first_segment = first
        return True

    @property
    def length_m(self) -> float:
        return float(self.table.length_m[0]) if self.table is not None else 0.0

    @property
    def empty(self) -> bool:
        return not self.pieces

    def ready(self, t: float) -> bool:
        """The path starts with its re-task's first piece and its start time has come."""
        return self.build() and self.first_segment <= self.first_expected and \
            t >= self.t0_s - 1e-9


def _warm_up() -> None:
    """Build a path once, so the compiled spline kernels are loaded (or compiled) before the
    loop runs and before the signal handlers are installed: the compiler installs handlers of its
    own for SIGTERM and SIGINT the first time it runs, which would replace ours."""
    from aerospline.spline import SplinePiece, clamped_uniform_knots

    cp = np.c_[np.linspace(0.0, 110.0, 12), np.zeros(12)]
    plan = FlightPlan()
    plan.add(WirePiece(0, 0, 0, 0.0, 20.0, "search", True,
                       SplinePiece(4, clamped_uniform_knots(4, 12), cp)))
    plan.build()
    plan.table.evaluate(np.array([10.0]))
    # and the tick's kernels (the simulator's), with the argument types of the tick: loaded
    # later, at the first tick, they held it for seconds on a loaded machine and the
    # autopilots loitered after their guided timeout
    tab = plan.table
    laws.path_eval(0, 10.0, tab.spacing_m, tab.length_m, tab.offset, tab.count, tab.pos_ne_m,
                   tab.psi_rad, tab.kappa_per_m)
    laws.wrap(0.1)
    laws.vt_law(0.0, 1.0, 0.1, 0.0, 20.0, *vt_gains_args(VirtualTargetGains()))
    laws.bank_from_course_rate(0.01, 20.0, 0.0, 0.0, 0.5)
    cum, start, speed, n_seg = plan.map_args
    out = np.empty(1)
    _ck.coordination_state(cum, start, speed, n_seg, np.array([10.0]), out)
    _ck.desired_speed(start, speed, n_seg, np.array([1.0]), out)
    n = 2
    est = np.full((n, n), np.nan)
    g = TEAM_GAINS
    _ck.consensus_tick(np.zeros(n), est, np.ones(n), np.arange(n) == 0, np.full(n, 20.0),
                       np.zeros(n), np.zeros(n), np.zeros(n), 0.2, g.a_per_s, g.b_per_s2,
                       g.acquisition_angle_rad, np.full(n, 15.0), np.full(n, 25.0), 0.1, 0.0,
                       0.0, np.full(n, np.inf), np.ones(n), g.rate_damping, np.empty(n),
                       np.empty(n), np.empty(n, np.int64))


class OnboardProgram:
    """The companion process: ground link, autopilot link, coordination link, fixed-rate loop."""

    def __init__(self, setup: OnboardSetup) -> None:
        s = self.setup = setup
        common = dict(key=s.key, system_id=s.system_id, component_id=COMPONENT_ID,
                      loss=s.loss, outages=s.outages, clock=s.clock.now)
        self.ap_link = Link(f"{s.vehicle_id}:companion->autopilot", peers=[s.autopilot],
                            link_id=2, seed=s.seed + 201, **common)
        self.ground_link = Link(f"{s.vehicle_id}:companion<-ground", local=s.ground_listen,
                                peers=[s.ground] if s.ground else [], learn_peers=True,
                                link_id=3, seed=s.seed + 202, **common)
        team = dict(common, loss=1.0 - (1.0 - s.loss) * (1.0 - s.network_loss))
        self.coord_link = Link(f"{s.vehicle_id}:companion<->team", local=s.coord_listen,
                               peers=list(s.coord_peers), link_id=4, seed=s.seed + 203,
                               **team)
        self.links = [self.ap_link, self.ground_link, self.coord_link]
        self.plan = FlightPlan()
        self.next_plan: FlightPlan | None = None  # a later phase, flown from its start time
        self.ell_m = None  # virtual target's arc length on the path
        self.chi = 1.0
        self.speed_cmd_mps = s.airframe.speed_mps
        self.xi_s = math.nan
        self.neighbours: dict[int, tuple[float, float]] = {}  # vehicle -> (xi, mission time)
        self.telemetry: dict[str, object] = {}
        self.telemetry_time_s = -math.inf
        self._xi_prev = None  # (path key, mission time, xi) at the last coordination tick
        self._vt_args = vt_gains_args(s.vt_gains)
        self._cap = None  # (path table, its TurnSpeedCap)
        self.late_max_s = 0.0
        self.late_ticks = 0
        self.ticks = 0
        self.finished = False
        self._request_id = 0
        self._answered = False
        self._next_request_s = -math.inf
        self._next_heartbeat = 0.0
        self._stop = False
        self.counts = {"pieces_accepted": 0, "pieces_stale": 0, "pieces_invalid": 0,
                       "retasks": 0, "phases_started": 0, "bank_commands": 0,
                       "speed_commands": 0,
                       "states_sent": 0, "states_heard": 0}
        s.out_dir.mkdir(parents=True, exist_ok=True)
        self.sensor = None if s.sensor is None else OnboardSensor(
            s.sensor, s.out_dir / f"{s.vehicle_id}_reports.json",
            (round(s.clock.epoch_unix_s, 6), s.seed, s.vehicle_id), send=self._send_report)
        _warm_up()

    # -- messages in ------------------------------------------------------------------------
    def handle(self, msg, link: Link, t: float) -> None:
        kind = msg.get_type()
        s = self.setup
        if link is self.ap_link:
            if kind in ("LOCAL_POSITION_NED", "ATTITUDE", "VFR_HUD", "HEARTBEAT"):
                self.telemetry[kind] = msg
                if kind == "LOCAL_POSITION_NED":
                    self.telemetry_time_s = t  # when it came, by this computer's clock
                    if self.sensor is not None:
                        self.sensor.position(msg.time_boot_ms / 1000.0, msg.x, msg.y)
        elif link is self.ground_link:
            if kind == "AS_TRAJECTORY_PIECE" and msg.vehicle == s.vehicle_index:
                try:
                    wp = piece_from_message(msg)
                    plan = self._plan_for(wp.phase)
                    result = mavlink.AS_PIECE_RESULT_ACCEPTED if plan.add(wp) else \
                        mavlink.AS_PIECE_RESULT_STALE
                except InputError:
                    result = mavlink.AS_PIECE_RESULT_INVALID
                name = {mavlink.AS_PIECE_RESULT_ACCEPTED: "pieces_accepted",
                        mavlink.AS_PIECE_RESULT_STALE: "pieces_stale"}.get(result,
                                                                          "pieces_invalid")
                self.counts[name] += 1
                link.send(mavlink.MAVLink_as_piece_ack_message(
                    msg.segment_index, s.vehicle_index, msg.phase, result))
            elif kind == "AS_RETASK" and msg.vehicle == s.vehicle_index:
                plan = self._plan_for(msg.phase)
                plan.retask(phase=msg.phase, from_time_s=msg.from_time, first=msg.first_segment)
                self.counts["retasks"] += 1
                if plan is self.plan:
                    self.finished = False
                if msg.request_id == self._request_id:
                    self._answered = True
            elif kind == "AS_REPORT_ACK" and msg.vehicle == s.vehicle_index and \
                    self.sensor is not None:
                self.sensor.ack(msg.report_id)
        elif link is self.coord_link:
            if kind == "AS_COORDINATION_STATE" and msg.vehicle != s.vehicle_index and \
                    0 <= msg.vehicle < s.n_vehicles and math.isfinite(msg.xi):
                prev = self.neighbours.get(msg.vehicle)
                if prev is None or msg.mission_time >= prev[1]:
                    self.neighbours[msg.vehicle] = (float(msg.xi), float(msg.mission_time))
                self.counts["states_heard"] += 1

    def _plan_for(self, phase: int) -> FlightPlan:
        """The plan a message of ``phase`` goes to: the one flown, or, for a later phase while
        pieces are held, the next one (flown from its start time on, so pieces sent ahead of
        their start do not cut the path flown now)."""
        if phase <= self.plan.phase or self.plan.empty:
            return self.plan
        if self.next_plan is None or phase > self.next_plan.phase:
            self.next_plan = FlightPlan()
            self.next_plan.phase = phase
        return self.next_plan

    def _promote(self, t: float) -> None:
        """Fly the next phase once its first piece is held and its start time has come."""
        nxt = self.next_plan
        if nxt is None or not nxt.ready(t):
            return
        self.plan, self.next_plan = nxt, None
        self.finished = False
        self.ell_m = None  # the virtual target is taken afresh on the new path
        self.counts["phases_started"] += 1

    def _poll(self, t: float) -> None:
        for ln in self.links:
            for m in ln.poll(0.0, max_datagrams=200):
                self.handle(m, ln, t)

    # -- the control tick -------------------------------------------------------------------
    def _state(self):
        pos = self.telemetry.get("LOCAL_POSITION_NED")
        att = self.telemetry.get("ATTITUDE")
        if pos is None or att is None:
            return None
        return (pos.x, pos.y), (pos.vx, pos.vy), float(att.yaw)

    def _acquire(self, pos: np.ndarray, t: float) -> float:
        """Arc length of the path point nearest ``pos`` within 500 m of the nominal progress."""
        plan = self.plan
        nominal = float(nominal_length_at(plan.maps, t - plan.t0_s)[0])
        tab = plan.table
        samples = tab.pos_ne_m[tab.offset[0]: tab.offset[0] + tab.count[0] + 1]
        s = np.minimum(np.arange(samples.shape[0]) * tab.spacing_m, plan.length_m)
        near = np.abs(s - nominal) <= 500.0
        if not near.any():
            near[:] = True
        d = np.hypot(*(samples[near] - pos).T)
        return float(s[near][int(np.argmin(d))])

    def _send_report(self, msg) -> None:
        self.ground_link.send(msg)

    def _sense(self) -> None:
        """The sensor's looks over the positions heard, and the reports' resends."""
        if self.sensor is not None:
            self.sensor.sense()
            self.sensor.service()

    def _check_confirm(self, t: float, pos: np.ndarray) -> None:
        """Report the confirmation of an orbit whose end the virtual target has passed."""
        if self.sensor is None:
            return
        for s_end, j in self.plan.confirms:
            if self.ell_m >= s_end - 0.5:
                self.sensor.confirm(j, self.plan.phase, t, pos)

    def tick(self, t: float, dt: float, coordinate: bool) -> None:
        s, plan = self.setup, self.plan
        self._promote(t)
        self._sense()
        st = self._state()
        if st is None or t - self.telemetry_time_s > _TELEMETRY_STALE_S or self.finished:
            return
        if not plan.build() or t < plan.t0_s - 1e-9:
            return
        if self.ell_m is not None and self.ell_m >= plan.length_m - 1e-6 and not plan.complete:
            return  # at the end of the pieces held, the next one not yet here: hold
        pos, vel, heading = st
        # a new path (phase, first piece or start time changed): take the virtual target from
        # the aircraft's position; the same path again (a piece sent twice, a request answered)
        # keeps it, so an orbit's laps, which pass the same points, are not confused
        key = (plan.phase, plan.first_segment, round(plan.t0_s, 6), round(plan.length_m, 3))
        if self.ell_m is None or key != getattr(self, "_ell_key", None):
            same = getattr(self, "_ell_key", (None,))[:3] == key[:3]
            if self.ell_m is None or not same:
                self.ell_m = self._acquire(np.asarray(pos, dtype=float), t)
            self._ell_key = key
        vg = math.hypot(vel[0], vel[1])
        course = math.atan2(vel[1], vel[0]) if vg > 1.0 else heading
        # the simulator's guidance (sim._kernels.guide, virtual target), scalar kernels
        tab = plan.table
        r_n, r_e, psi_t, kappa = laws.path_eval(0, self.ell_m, tab.spacing_m, tab.length_m,
                                                 tab.offset, tab.count, tab.pos_ne_m,
                                                 tab.psi_rad, tab.kappa_per_m)
        c, sn = math.cos(psi_t), math.sin(psi_t)
        d_n, d_e = pos[0] - r_n, pos[1] - r_e
        x_f, y_f = c * d_n + sn * d_e, -sn * d_n + c * d_e
        psi_e = laws.wrap(course - psi_t)
        l_dot, r_c = laws.vt_law(x_f, y_f, psi_e, kappa, vg, *self._vt_args)
        phi_c = laws.bank_from_course_rate(r_c, vg, course, heading, s.airframe.max_bank_rad)
        self._send_bank(t, phi_c)
        if coordinate:
            self._coordinate(t, x_f, psi_e, course)
        self.ell_m = min(max(self.ell_m + l_dot * dt, 0.0), plan.length_m)
        self._check_confirm(t, pos)
        if self.ell_m >= plan.length_m - 1e-6 and plan.complete:
            self.finished = True  # stop commanding: the autopilot loiters at the end

    def _send_bank(self, t: float, phi_c: float) -> None:
        q = quaternion_from_euler(phi_c)
        self.ap_link.send(mavlink.MAVLink_set_attitude_target_message(
            int(t * 1000) & 0xFFFFFFFF, self.setup.system_id, mavlink.MAV_COMP_ID_AUTOPILOT1,
            0b00000111, q, 0.0, 0.0, 0.0, 0.5))
        self.counts["bank_commands"] += 1

    def _coordinate(self, t: float, x_f: float, psi_e: float, course: float) -> None:
        s, plan = self.setup, self.plan
        i, n = s.vehicle_index, s.n_vehicles
        # the simulator's compiled consensus tick (coordination._kernels), row i of the team's
        cum, start, speed, n_seg = plan.map_args
        out = np.empty(1)
        _ck.coordination_state(cum, start, speed, n_seg, np.array([self.ell_m]), out)
        xi_local = float(out[0])
        self.xi_s = plan.t0_s + xi_local
        # own xi rate since the last coordination tick on this path (1 on a new path): the
        # team gains damp it, as the simulator's consensus does
        prev = self._xi_prev
        rate = 1.0
        if prev is not None and prev[0] == self._ell_key and t > prev[1] + 1e-9:
            rate = (self.xi_s - prev[2]) / (t - prev[1])
        self._xi_prev = (self._ell_key, t, self.xi_s)
        _ck.desired_speed(start, speed, n_seg, np.array([xi_local]), out)
        v_d = float(out[0])
        xi = np.full(n, self.xi_s)
        est = np.full((n, n), np.nan)
        for j, (xj, tj) in self.neighbours.items():
            if t - tj <= _STALE_S:
                est[i, j] = xj + (t - tj)
        leader = np.arange(n) == s.leader_index
        af, g = s.airframe, s.consensus_gains
        v_c, chi, heard = np.empty(n), np.empty(n), np.empty(n, np.int64)
        _ck.consensus_tick(xi, est, np.full(n, self.chi), leader, np.full(n, v_d),
                           np.full(n, x_f), np.full(n, psi_e), np.full(n, course),
                           1.0 / s.network_rate_hz, g.a_per_s, g.b_per_s2,
                           g.acquisition_angle_rad, np.full(n, af.min_speed_mps),
                           np.full(n, af.max_speed_mps), s.vt_gains.k_l_per_s,
                           float(s.wind_mean_ne_mps[0]), float(s.wind_mean_ne_mps[1]),
                           np.full(n, self._ground_speed_cap()), np.full(n, rate),
                           g.rate_damping, v_c, chi, heard)
        e, _count = disagreement(xi[i:i + 1], est[i:i + 1])
        self.u = float(rate_command(np.array([self.chi]), e, leader[i:i + 1], g,
                                    np.array([rate]))[0])
        self.chi = float(chi[i])
        self.speed_cmd_mps = float(v_c[i])
        self.ap_link.send(mavlink.MAVLink_command_long_message(
            s.system_id, mavlink.MAV_COMP_ID_AUTOPILOT1, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0,
            0, self.speed_cmd_mps, -1, 0, 0, 0, 0))
        self.counts["speed_commands"] += 1
        self.coord_link.send(coordination_message(vehicle=i, phase=max(plan.phase, 0),
                                                  mission_time_s=t, xi_s=self.xi_s,
                                                  xi_rate=self.u))
        self.counts["states_sent"] += 1

    def _ground_speed_cap(self) -> float:
        """The largest ground speed for the turns ahead of the virtual target, m/s (the team
        simulator's cap, :class:`aerospline.sim.simulate.TurnSpeedCap`, on this path): catching
        up never asks for a speed the next turn cannot be flown at within the bank limit."""
        s, plan = self.setup, self.plan
        if s.turn_bank_fraction is None:
            return math.inf
        if self._cap is None or self._cap[0] is not plan.table:
            af = s.airframe
            self._cap = (plan.table, TurnSpeedCap(
                plan.table, [af.max_bank_rad], [af.max_speed_mps],
                fraction=s.turn_bank_fraction, look_ahead_s=s.turn_look_ahead_s,
                max_accel_mps2=s.max_accel_mps2,
                wind_speed_mps=float(np.hypot(*s.wind_mean_ne_mps))))
        return float(self._cap[1](np.array([self.ell_m]))[0])

    def _heartbeat(self) -> None:
        """HEARTBEAT (onboard controller) to the autopilot and the ground, 1 Hz wall clock:
        an autopilot answers the companion it hears."""
        now = time.monotonic()
        if now < self._next_heartbeat:
            return
        self._next_heartbeat = now + 1.0
        hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                               mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                               mavlink.MAV_STATE_ACTIVE, 3)
        for ln in (self.ap_link, self.ground_link):
            if ln.peers:
                ln.send(hb)

    def _request_pieces(self, t: float) -> None:
        if self._answered or t < self._next_request_s or not self.ground_link.peers:
            return
        if self._request_id == 0:
            self._request_id = 1 + int(time.time() * 1000) % 0xFFFE  # differs after a restart
        self.ground_link.send(mavlink.MAVLink_as_pieces_request_message(
            max(t, 0.0), self.setup.vehicle_index, self._request_id))
        # again after a mission second, and at least the ground's resend period (0.2 wall s):
        # at a large time scale a ground busy planning found dozens of requests waiting (the
        # ground also answers a request id once a resend period); a wall second apart, a lost
        # answer at 30 % loss kept a companion without its pieces for 50 mission s at K = 10
        self._next_request_s = t + max(1.0, self.setup.clock.time_scale * _REQUEST_WALL_S)

    # -- loop -------------------------------------------------------------------------------
    def stop(self, *_args) -> None:
        self._stop = True

    def run(self) -> dict:
        with profiled(self.setup.out_dir, f"{self.setup.vehicle_id}_onboard"):
            return self._run()

    def _run(self) -> dict:
        s = self.setup
        clock = s.clock
        dt = 1.0 / s.tick_hz
        n_coord = max(1, int(round(s.tick_hz / s.network_rate_hz)))
        k = max(0, math.ceil(clock.now() / dt))
        self.first_tick_s = k * dt
        max_ticks = None if s.duration_s is None else int(math.floor(s.duration_s / dt)) + 1
        try:
            while not self._stop and (max_ticks is None or k < max_ticks):
                t_k = k * dt
                wait = clock.wall_at(t_k) - time.time()
                if wait > 0:
                    self._wait(min(wait, 0.05), t_k)
                    continue
                late = clock.now() - t_k
                if late > dt:
                    self.late_ticks += 1
                self.late_max_s = max(self.late_max_s, late)
                self._poll(t_k)
                self._heartbeat()
                self._request_pieces(t_k)
                self.tick(t_k, dt, coordinate=(k % n_coord == 0))
                self.ticks += 1
                k += 1
        finally:
            self.close()
        return self.summary()

    def _wait(self, timeout_s: float, t: float) -> None:
        import select

        ready, _, _ = select.select(self.links, [], [], max(timeout_s, 0.0))
        for ln in ready:
            for m in ln.poll(0.0, max_datagrams=200):
                self.handle(m, ln, t)

    def summary(self) -> dict:
        return {"vehicle": self.setup.vehicle_id, "ticks": self.ticks,
                "first_tick_s": round(getattr(self, "first_tick_s", 0.0), 4),
                "last_tick_s": round(getattr(self, "first_tick_s", 0.0)
                                     + (self.ticks - 1) / self.setup.tick_hz, 4),
                "tick_hz": self.setup.tick_hz, "late_ticks": self.late_ticks,
                "late_max_s": round(self.late_max_s, 4), "phase": self.plan.phase,
                "pieces_held": len(self.plan.pieces), "finished": self.finished,
                "xi_s": None if not math.isfinite(self.xi_s) else round(self.xi_s, 3),
                "along_track_m": None if self.ell_m is None else round(self.ell_m, 2),
                "speed_command_mps": round(self.speed_cmd_mps, 3), **self.counts,
                **({} if self.sensor is None else dict(self.sensor.counts,
                                                       reports_pending=self.sensor.pending)),
                "links": {ln.counters.name: ln.counters.as_dict() for ln in self.links}}

    def close(self) -> None:
        if getattr(self, "_closed", False):
            return
        self._closed = True
        out = self.setup.out_dir
        (out / f"{self.setup.vehicle_id}_onboard.json").write_text(
            json.dumps(self.summary(), indent=2) + "\n", encoding="utf-8")
        for ln in self.links:
            ln.close()


def install_signal_handlers(program: OnboardProgram) -> None:
    """SIGTERM and SIGINT end the loop cleanly (the summary is written)."""
    signal.signal(signal.SIGTERM, program.stop)
    signal.signal(signal.SIGINT, program.stop)
