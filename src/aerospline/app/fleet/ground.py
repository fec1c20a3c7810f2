"""The ground station's side of the fleet seam: :class:`LinkFleet`, the aircraft over the link.

:func:`aerospline.mission.manager.run_mission` drives a :class:`LinkFleet` exactly as it drives
the in-process :class:`~aerospline.mission.fleet.SimulatedFleet` (the mission logic is the same
code). The two calls of the seam become messages:

``dispatch(orders)``
    Each vehicle of the orders gets ``AS_RETASK`` (from mission time 0, so the new phase
    replaces every piece held; with the phase and its number of pieces), then one
    ``AS_TRAJECTORY_PIECE`` per piece of its part of the segment table, each with its own start
    time: the segment's start time plus the segment's duration times the fraction of the
    segment's length before the piece (the start times of the messages ``aerospline run``
    writes). Pieces are numbered from 0 in every phase; a piece not acknowledged
    (``AS_PIECE_ACK``) is sent again (every 0.2 wall s, at most 45 times). An
    ``AS_PIECES_REQUEST`` of a (re)started companion is answered with an ``AS_RETASK`` carrying
    its request id and the pieces that end after the requested time.
``advance(until_s)``
    Waits while mission time (the shared :class:`~aerospline.app.fleet.clock.MissionClock`)
    runs, listening to every autopilot's telemetry directly (the ground sends each autopilot a
    signed HEARTBEAT every wall second on its companion port, and the autopilot answers every
    signed peer it hears) and to the companions' coordination states (the ground's team port is
    one of every companion's peers). Rows are resampled on a fixed grid of ``dt_s`` from the
    phase start by linear interpolation of the telemetry (position, heading, bank, roll rate,
    airspeed, stamped with their mission time). Progress ``length_m`` is the companion's own:
    its last broadcast xi of this phase (at most 2 s old) advanced at its commanded rate and
    mapped back through the map the companion builds of its pieces; before one is heard (a
    re-task not yet taken up) it is the projection of the position on the pieces. Cross-track
    is y_F of the position in the path frame there (Eq. 6). A call returns once rows reach
    ``until_s`` or after at most ``max_block_s`` wall seconds with the rows so far (the manager
    asks again), so events are acted on soon after they happen.

A vehicle's path ends when its progress reaches the end of its pieces (1 m); it is lost when its
autopilot has been silent for ``lost_after_s`` mission seconds, and at least
``MIN_SILENCE_WALL_S`` wall seconds (never heard: 60 s more), while the ground listened: a pause
of the ground's own (a plan) does not count. A companion killed and restarted does not silence
the autopilot, so it is not a loss.

Sensing is on board (``senses_on_board``): each companion runs the sensor model on its own
aircraft and sends ``AS_TARGET_REPORT`` (a detection, or the confirmation at the end of the
piece that carries a ``confirm_target``: the end of its confirmation orbit, from
:attr:`~aerospline.mission.fleet.Orders.confirms`). A report whose fields check out is answered
with ``AS_REPORT_ACK`` every time it comes and handed to the mission logic once
(:attr:`~aerospline.mission.fleet.FleetUpdate.reports`, de-duplicated by vehicle and report
id); one naming another vehicle than its link's, an unknown target or kind is counted and
dropped, unanswered. Unsigned and wrongly signed packets never get that far (the link rejects
them).

A real fleet cannot fly ahead of the clock, so a LinkFleet is a
:class:`~aerospline.mission.fleet.RealTimeFleet`: the manager re-plans from the predicted point
at the switch as soon as a trigger comes and :meth:`LinkFleet.announce` sends the new phase
ahead of its start (the switch); the companions keep flying the current phase until then (see
:mod:`aerospline.app.fleet.onboard`) and the rows stay those of the current phase up to the
switch. ``delivery_s`` is the margin the manager adds to the look-ahead for the pieces to reach
the companions; each dispatch's ``lead_s`` (start time minus the mission time it was sent) is
kept in :attr:`LinkFleet.dispatches`. A plan sent too late for its start (a dispatch with a
negative lead) is taken up by the companion at once, joining the new path at the point nearest
its aircraft around the nominal progress.
"""

from __future__ import annotations

import math
import select
import time
from dataclasses import dataclass, field

import numpy as np

from aerospline.app.fleet.clock import MissionClock
from aerospline.coordination.maps import (
    coordination_maps,
    coordination_state,
    nominal_length_at,
)
from aerospline.io.mavlink import Link, piece_message, report_kind
from aerospline.io.mavlink import generated as mavlink
from aerospline.mission.fleet import ROW_FIELDS, FleetUpdate, Orders, ReportKind, SensorReport
from aerospline.sim.follower import path_errors
from aerospline.sim.path import PathTable

#: System id of the ground station.
GROUND_SYSTEM_ID = 255
_RESEND_WALL_S = 0.2
_MAX_SENDS = 45
_END_TOLERANCE_M = 1.0
#: Receive buffer each ground link asks for (the system caps it at net.core.rmem_max).
RECEIVE_BUFFER_BYTES = 8 << 20
_NEVER_HEARD_S = 60.0  # a vehicle never heard is lost this long after mission time 0
#: Least silence, wall s, that makes a vehicle lost: a link timeout is a matter of wall time
#: (at K = 20 the 10 mission s of ``lost_after_s`` are half a wall second, which a loaded
#: machine's scheduler alone can take from an autopilot process).
MIN_SILENCE_WALL_S = 2.0
#: A pause between two services of the links longer than this, wall s, is the ground's own
#: (a plan, a stalled process): the autopilots' silence in it is not counted.
_PAUSE_WALL_S = 0.25


@dataclass
class _Telemetry:
    """Everything heard from one autopilot, stamped with mission time (from time_boot_ms)."""

    pos_t: list = field(default_factory=list)
    pos: list = field(default_factory=list)
    att_t: list = field(default_factory=list)
    att: list = field(default_factory=list)  # bank, heading, roll rate
    hud_t: list = field(default_factory=list)
    hud: list = field(default_factory=list)  # airspeed
    heard_s: float = -math.inf  # ground's mission time of the last position report

    def last_s(self) -> float:
        return self.pos_t[-1] if self.pos_t else -math.inf


@dataclass(frozen=True)
class VehicleLinks:
    """Addresses of one vehicle for the ground: its companion's ground port, its autopilot's
    companion port, and the ground's own ports for both."""

    companion: tuple[str, int]
    autopilot: tuple[str, int]
    ground_companion: tuple[str, int] = ("127.0.0.1", 0)
    ground_autopilot: tuple[str, int] = ("127.0.0.1", 0)


class LinkFleet:
    """The aircraft of a mission over the signed MAVLink link (see the module docs).

    Parameters
    ----------
    mission : Mission
    clock : MissionClock
    key : bytes
        The 32-byte mission key.
    vehicles : dict vehicle id -> VehicleLinks
    team_listen : (host, port)
        The ground's team port (coordination states from the companions).
    dt_s : float
        Row grid, mission s (pass the same ``ManagerConfig(dt_s=...)`` to ``run_mission``).
    loss, outages, seed
        Artificial loss and outage windows of the ground's links.
    lost_after_s : float
        A vehicle whose autopilot is silent this long (mission s, and at least
        ``MIN_SILENCE_WALL_S`` wall seconds) while the ground listens is lost.
    max_block_s : float
        Longest wall time one ``advance`` waits before returning the rows so far.
    idle : callable () -> None, optional
        Called about every 50 ms while waiting (the supervisor's watch).
    """

    def __init__(self, mission, *, clock: MissionClock, key: bytes,
                 vehicles: dict[str, VehicleLinks], team_listen=("127.0.0.1", 0),
                 dt_s: float = 0.1, loss: float = 0.0, outages=(), seed: int = 0,
                 lost_after_s: float = 10.0, max_block_s: float = 0.1, idle=None) -> None:
        self.mission, self.clock, self.dt = mission, clock, float(dt_s)
        self.ids = [v.id for v in mission.vehicles]
        self.lost_after_s, self.max_block_s, self.idle = lost_after_s, max_block_s, idle
        # large receive buffers: while the manager plans (seconds of wall time, hundreds of
        # mission seconds at K = 20) the telemetry and coordination states wait in them; with
        # the system's default (about 200 kB, some 300 packets) they were dropped and the
        # rows interpolated across the gap (false cross-track and arrival times)
        common = dict(key=key, system_id=GROUND_SYSTEM_ID,
                      component_id=mavlink.MAV_COMP_ID_MISSIONPLANNER, loss=loss,
                      outages=tuple(outages), clock=clock.now,
                      receive_buffer_bytes=RECEIVE_BUFFER_BYTES)
        self.to_companion: dict[str, Link] = {}
        self.to_autopilot: dict[str, Link] = {}
        for i, vid in enumerate(self.ids):
            a = vehicles[vid]
            self.to_companion[vid] = Link(f"ground<->{vid}:companion", local=a.ground_companion,
                                          peers=[a.companion], link_id=10, seed=seed + 11 * i,
                                          **common)
            self.to_autopilot[vid] = Link(f"ground<-{vid}:autopilot", local=a.ground_autopilot,
                                          peers=[a.autopilot], link_id=11,
                                          seed=seed + 11 * i + 5, **common)
        self.team = Link("ground<-team", local=team_listen, link_id=12, seed=seed + 7, **common)
        self.links = [*self.to_companion.values(), *self.to_autopilot.values(), self.team]
        self._by_fd = {ln.fileno(): ln for ln in self.links}
        self.tel = {vid: _Telemetry() for vid in self.ids}
        # vid -> [(mission time, xi, u)] of the current phase, as broadcast by the companion
        self.xi_heard: dict[str, list] = {vid: [] for vid in self.ids}
        self.lost: dict[str, float] = {}
        self.phase = -1  # the phase flown (rows, coordination states)
        self.sent_phase = -1  # the last phase sent (announced ahead of its start, or flown)
        self.orders: Orders | None = None
        self._ahead: tuple[Orders, int] | None = None  # announced, not yet dispatched
        self._pending: dict[tuple[str, int, int], list] = {}  # (vid, phase, k) -> [msg,..]
        self._wire: dict[str, list] = {vid: [] for vid in self.ids}  # (piece, bytes) sent
        self._next_hb = 0.0
        self._pieces_cache: dict[int, tuple[Orders, list]] = {}  # i -> (orders, its pieces)
        self._first_hb_s: float | None = None  # mission time of the first heartbeats sent
        self._serviced_s: float | None = None  # mission time of the last service of the links
        self._answered: dict[str, tuple[int, float]] = {}  # vid -> (request id, monotonic s)
        self.counts = {"pieces_sent": 0, "pieces_resent": 0, "pieces_acked": 0,
                       "requests_answered": 0, "states_heard": 0, "positions_heard": 0,
                       "reports_heard": 0, "reports_duplicate": 0, "reports_invalid": 0,
                       "report_acks_sent": 0}
        self.reports: list[SensorReport] = []  # every report, in the order first heard
        self._report_keys: set[tuple[str, int]] = set()
        self._reports_new: list[SensorReport] = []  # heard since the last advance
        self.dispatches: list[dict] = []  # phase, start and the mission time it was sent
        self.requests: list[dict] = []  # restarted companions' requests (mission and wall s)
        self.closed = False

    #: The companions run the sensor model and report (module docs).
    senses_on_board = True

    # -- dispatch ---------------------------------------------------------------------------
    def _confirm_pieces(self, i: int, orders: Orders) -> dict[int, int]:
        """Piece number -> target index of the pieces of vehicle i that end at a confirmation
        mark of ``orders`` (the piece end nearest the mark, within 1 m)."""
        marks = [(j, s) for col, j, s in orders.confirms if col == i]
        if not marks:
            return {}
        ends = np.cumsum([pc.length_m for pc, _t, _v in self._pieces(i, orders)])
        out = {}
        for j, s_m in marks:
            k = int(np.argmin(np.abs(ends - s_m)))
            if abs(float(ends[k]) - s_m) <= 1.0:
                out[k] = j
        return out

    def _pieces(self, i: int, orders: Orders | None = None):
        """(piece, start time, speed) of vehicle i's part of the orders' table.

        The companion takes a piece's duration from the next piece's start time, and the last
        piece's from its length over its speed: so the last piece carries the speed the team's
        coordination map gives it (its length over the map's time from its start to the path's
        end), not the trajectory's nominal speed. With the nominal speed a vehicle whose path
        ended before its team mate's flew its last segment on its own clock (7.5 s late at the
        end of a home leg on small_search, where ``run`` arrives within 0.05 s).
        """
        o = orders if orders is not None else self.orders
        hit = self._pieces_cache.get(i)
        if hit is not None and hit[0] is o:
            return hit[1]
        out = self._table_pieces(i, o)
        maps = o.table.coordination_maps()
        ell = np.zeros(maps.cumulative_length_m.shape[0])
        ell[i] = float(maps.cumulative_length_m[i, int(maps.n_segments[i])])
        end_s = o.start_s + float(coordination_state(maps, ell)[i])
        pc, start, speed = out[-1]
        if end_s > start + 1e-6:
            out[-1] = (pc, start, pc.length_m / (end_s - start))
        self._pieces_cache[i] = (o, out)
        return out

    def _table_pieces(self, i: int, o: Orders):
        table = o.table
        bounds = table.boundaries_s
        speed = float(table.trajectories()[i].speed_mps)
        out = []
        for k, seg in enumerate(table.pieces[i]):
            ts = o.start_s + float(bounds[k])
            tot = sum(p.length_m for p in seg)
            acc = 0.0
            for pc in seg:
                out.append((pc, ts + (bounds[k + 1] - bounds[k]) * (acc / tot if tot > 0
                                                                    else 0.0), speed))
                acc += pc.length_m
        return out

    # -- real time (mission.fleet.RealTimeFleet) ---------------------------------------------
    @property
    def time_scale(self) -> float:
        """Mission seconds per wall second."""
        return float(self.clock.time_scale)

    @property
    def delivery_s(self) -> float:
        """Mission seconds for orders to reach the companions: the manager's step of waiting
        (``max_block_s``), one resend and 0.1 wall s of sending, at time scale."""
        return self.time_scale * (self.max_block_s + _RESEND_WALL_S + 0.1)

    def now_s(self) -> float:
        return self.clock.now()

    def announce(self, orders: Orders) -> None:
        """Send ``orders`` now, ahead of their start; the rows stay those of the current phase
        until the :meth:`dispatch` of the same orders (module docs)."""
        self.sent_phase += 1
        self._ahead = (orders, self.sent_phase)
        self._send_orders(orders, self.sent_phase)

    def dispatch(self, orders: Orders) -> None:
        """Send every vehicle of ``orders`` its pieces (module docs); orders announced before
        are not sent again."""
        announced = self._ahead is not None and self._ahead[0] is orders
        if announced:
            self.phase, sent_s = self._ahead[1], self._ahead_sent_s
        else:
            self.sent_phase += 1
            self.phase, sent_s = self.sent_phase, self.clock.now()
        self._ahead = None
        self.orders = orders
        self.dispatches.append({"phase": self.phase, "start_s": round(orders.start_s, 3),
                                "sent_s": round(sent_s, 3),
                                "lead_s": round(orders.start_s - sent_s, 3)})
        self._start_phase()
        if not announced:
            self._send_orders(orders, self.phase)

    def _send_orders(self, orders: Orders, phase: int) -> None:
        self._ahead_sent_s = self.clock.now()
        for i, vid in enumerate(orders.vehicle_ids):
            pieces = self._pieces(i, orders)
            self._wire[vid].append((phase, []))
            # from time 0: the new phase replaces every piece held (its pieces are numbered
            # from 0 and start at the switch, so no piece of the old phase may stay in the chain)
            self._send_pieces(vid, i, pieces, 0, 0.0, request_id=0, record=True, phase=phase,
                              orders=orders)

    def _send_pieces(self, vid, i, pieces, first, from_s, *, request_id, record=False,
                     phase=None, orders=None) -> None:
        ln = self.to_companion[vid]
        vi = self.ids.index(vid)
        phase = self.phase if phase is None else phase
        confirm = self._confirm_pieces(i, orders or self.orders)
        ln.send(mavlink.MAVLink_as_retask_message(float(from_s), first, vi, phase,
                                                  len(pieces) - first, request_id))
        for k in range(first, len(pieces)):
            pc, start, speed = pieces[k]
            msg = piece_message(pc, vehicle=vi, phase=phase, segment_index=k,
                                start_time_s=float(start), speed_mps=speed,
                                last=k == len(pieces) - 1, confirm_target=confirm.get(k))
            buf = ln.pack(msg)
            ln.send_bytes(buf)
            self.counts["pieces_sent"] += 1
            if record:
                self._wire[vid][-1][1].append((pc, buf))
            # a resend is packed again: the same bytes twice are a replay to the receiver
            self._pending[(vid, phase, k)] = [msg, time.monotonic() + _RESEND_WALL_S, 1]

    def wire_bytes(self, piece, *, vehicle_id: int, **_kw) -> bytes:
        """The signed bytes first sent for ``piece`` (an ``encoder`` for ``run_mission``: the
        ``messages/`` of the run folder are what went on the wire)."""
        vid = self.ids[vehicle_id]
        for _phase, sent in reversed(self._wire[vid]):
            for pc, buf in sent:
                if pc is piece:
                    return buf
        raise KeyError(f"piece of {vid} never sent")  # a bug: the manager records its orders

    # -- rows -------------------------------------------------------------------------------
    def _start_phase(self) -> None:
        o = self.orders
        self.paths = PathTable.from_trajectories(o.table.trajectories(), spacing_m=1.0)
        self.maps = o.table.coordination_maps()
        n = len(o.vehicle_ids)
        self.k_next = 0  # next grid row of the phase
        self.ell = np.full(n, np.nan)
        self.finish_t = np.full(n, np.nan)
        self.finish_p = np.full((n, 2), np.nan)
        self.arrival = np.full((n, self.maps.segment_durations_s.size), np.nan)
        self.sat_s = np.zeros(n)
        self.complete = False
        self.reported_lost: set[str] = set()
        self.cmaps = []  # the map each companion builds of its pieces (one segment per piece)
        for i, vid in enumerate(o.vehicle_ids):
            self.xi_heard[vid] = []
            pcs = self._pieces(i)
            starts = [st for _p, st, _v in pcs]
            durs = [b - a for a, b in zip(starts[:-1], starts[1:], strict=True)]
            durs.append(pcs[-1][0].length_m / pcs[-1][2])
            self.cmaps.append(coordination_maps([[p.length_m for p, _s, _v in pcs]], durs))

    def _project(self, i: int, p: np.ndarray, t_phase_s: float) -> float:
        tab = self.paths
        a = int(tab.offset[i])
        m = int(tab.count[i])
        L = float(tab.length_m[i])
        if np.isnan(self.ell[i]):
            # first row: around the nominal progress (an orbit's laps pass the same points)
            nom = float(nominal_length_at(self.maps, t_phase_s)[i]) / tab.spacing_m
            lo, hi = max(0, int(nom) - 300), min(m, int(nom) + 300)
        else:
            j = int(self.ell[i] / tab.spacing_m)
            lo, hi = max(0, j - 20), min(m, j + 200)
        d2 = np.sum((tab.pos_ne_m[a + lo: a + hi + 1] - p) ** 2, axis=1)
        s = min((lo + int(np.argmin(d2))) * tab.spacing_m, L)
        for _ in range(2):  # refine along the tangent
            q, psi, _k = self._eval(i, s)
            s = float(np.clip(s + (p[0] - q[0]) * math.cos(psi) + (p[1] - q[1]) * math.sin(psi),
                              0.0, L))
        return s

    def _eval(self, i: int, s: float):
        n = self.paths.n_paths
        ell = np.zeros(n)
        ell[i] = s
        q, psi, k = self.paths.evaluate(ell)
        return q[i], float(psi[i]), float(k[i])

    def _rows(self, t_hi: float) -> dict:
        """Grid rows from the next one up to mission time ``t_hi``."""
        o = self.orders
        n = len(o.vehicle_ids)
        k0 = self.k_next
        k1 = k0 if not t_hi >= o.start_s else \
            max(k0, int(math.floor((t_hi - o.start_s) / self.dt + 1e-9)) + 1)
        T = np.arange(k0, k1) * self.dt
        m = T.size
        rows = {"pos_ne_m": np.zeros((m, n, 2))}
        for name in ROW_FIELDS[1:]:
            rows[name] = np.zeros((m, n))
        rows["active"] = np.zeros((m, n), dtype=bool)
        cum = self.maps.cumulative_length_m
        nseg = self.maps.n_segments
        bank_max = np.array([self.mission.vehicle(v).airframe.max_bank_rad
                             for v in o.vehicle_ids])
        for i, vid in enumerate(o.vehicle_ids):
            tl = self.tel[vid]
            tt = o.start_s + T
            if not tl.pos_t:
                p = np.tile(self.mission.vehicle(vid).start_ne_m, (m, 1))
                hdg = np.full(m, self.mission.vehicle(vid).start_heading_rad)
                bank = rr = np.zeros(m)
                v = np.full(m, self.mission.vehicle(vid).airframe.speed_mps)
            else:
                pt, pv = np.asarray(tl.pos_t), np.asarray(tl.pos)
                p = np.c_[np.interp(tt, pt, pv[:, 0]), np.interp(tt, pt, pv[:, 1])]
                at, av = np.asarray(tl.att_t), np.asarray(tl.att) if tl.att else None
                if av is None:
                    hdg = bank = rr = np.zeros(m)
                else:
                    bank = np.interp(tt, at, av[:, 0])
                    hdg = np.interp(tt, at, np.unwrap(av[:, 1]))
                    rr = np.interp(tt, at, av[:, 2])
                v = np.interp(tt, tl.hud_t, tl.hud) if tl.hud else np.full(m, np.nan)
            rows["pos_ne_m"][:, i] = p
            rows["heading_rad"][:, i] = hdg
            rows["bank_rad"][:, i] = bank
            rows["roll_rate_radps"][:, i] = rr
            rows["speed_mps"][:, i] = v
            rows["speed_command_mps"][:, i] = np.nan  # not on the link (the companion's)
            L = float(self.paths.length_m[i])
            hist = self.xi_heard.get(vid, [])
            ht = np.array([h[0] for h in hist])
            t0_i = self._pieces(i)[0][1]
            for r in range(m):
                lost_at = self.lost.get(vid)
                if np.isfinite(self.finish_t[i]) or (lost_at is not None and tt[r] > lost_at):
                    rows["length_m"][r, i] = L if np.isfinite(self.finish_t[i]) else self.ell[i]
                    rows["xi_s"][r, i] = np.nan
                    rows["cross_track_m"][r, i] = 0.0
                    continue
                # the companion's own progress: its last broadcast xi of this phase (within
                # 2 s), advanced at its commanded rate, through its map; before one is heard
                # (a re-task not yet taken up) the projection of the position on the pieces
                k = int(np.searchsorted(ht, tt[r] + 1e-9, side="right")) - 1
                if k >= 0 and tt[r] - ht[k] <= 2.0:
                    t_h, xi_h, u_h = hist[k]
                    xi = xi_h + u_h * (tt[r] - t_h)
                    s_m = float(nominal_length_at(self.cmaps[i], xi - t0_i)[0])
                    s_m = max(s_m, 0.0 if np.isnan(self.ell[i]) else self.ell[i] - 5.0)
                else:
                    s_m = self._project(i, p[r], T[r])
                    sub = np.zeros(self.paths.n_paths)
                    sub[i] = s_m
                    xi = o.start_s + float(coordination_state(self.maps, sub)[i])
                self.ell[i] = s_m
                q, psi, _k = self._eval(i, s_m)
                _x, y, _e = path_errors(p[r][None, :], np.array([hdg[r]]), q[None, :],
                                        np.array([psi]))
                rows["length_m"][r, i] = s_m
                rows["cross_track_m"][r, i] = float(y[0])
                rows["active"][r, i] = True
                rows["xi_s"][r, i] = xi - o.start_s  # from the phase start, as the simulator's
                s = s_m
                if abs(bank[r]) >= bank_max[i] - 1e-3:
                    self.sat_s[i] += self.dt
                for kk in range(int(nseg[i])):  # segment ends crossed (map intervals)
                    if np.isnan(self.arrival[i, kk]) and s >= cum[i, kk + 1] - 0.5:
                        self.arrival[i, kk] = T[r]
                if s >= L - _END_TOLERANCE_M:
                    self.finish_t[i] = T[r]
                    self.finish_p[i] = p[r]
        self.k_next = k1
        return T, rows

    # -- the seam ---------------------------------------------------------------------------
    def advance(self, until_s: float) -> FleetUpdate:
        """Rows of the current phase up to mission time ``until_s`` (module docs)."""
        o = self.orders
        if o is None:
            raise RuntimeError("advance before any dispatch")  # a bug of the caller
        until_s = min(until_s, o.until_s)
        wall_end = time.monotonic() + self.max_block_s
        while True:
            self.service(0.02)
            t_avail = self._available()
            if t_avail >= until_s - 1e-9 or time.monotonic() >= wall_end:
                break
        t_hi = min(until_s, t_avail)
        T, rows = self._rows(t_hi)
        lost = tuple((vid, t) for vid, t in self.lost.items()
                     if vid in o.vehicle_ids and vid not in self.reported_lost
                     and t <= o.start_s + (T[-1] if T.size else -1.0) + 1e-9)
        self.reported_lost.update(v for v, _t in lost)
        alive = [i for i, vid in enumerate(o.vehicle_ids) if vid not in self.lost]
        done = all(np.isfinite(self.finish_t[i]) for i in alive)
        t_last = o.start_s + (self.k_next - 1) * self.dt
        complete = done or t_last >= o.until_s - 1e-9 or not alive
        reports, self._reports_new = tuple(self._reports_new), []
        return FleetUpdate(o.start_s, T, rows, self.finish_t.copy(), self.finish_p.copy(),
                           self.arrival.copy(), self.sat_s.copy(), complete, lost, None,
                           reports)

    def _available(self) -> float:
        """Mission time up to which every flying vehicle's telemetry has come."""
        o = self.orders
        now = self.clock.now()
        t = now
        for vid in o.vehicle_ids:
            tl = self.tel[vid]
            if vid in self.lost:
                continue
            # never heard: counted from the first heartbeats (an autopilot talks to the ground
            # once it hears them), not from mission time 0, which a slow first plan may pass
            asked = max(0.0, self._first_hb_s if self._first_hb_s is not None else now)
            silent = now - tl.heard_s if tl.pos_t else now - asked - _NEVER_HEARD_S
            if silent > max(self.lost_after_s, MIN_SILENCE_WALL_S * self.clock.time_scale):
                self.lost[vid] = max(tl.last_s(), 0.0)
                continue
            t = min(t, tl.last_s())
        return t

    # -- messages ---------------------------------------------------------------------------
    def service(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` for packets and handle them; heartbeats, resends.

        After a pause of the ground's own (more than ``_PAUSE_WALL_S`` since the last
        service: a plan), every vehicle's silence is counted from before the pause as if the
        pause had not been: what the autopilots sent meanwhile waits in the receive buffers."""
        t_m = self.clock.now()
        if self._serviced_s is not None:
            pause = t_m - self._serviced_s
            if pause > _PAUSE_WALL_S * self.clock.time_scale:
                for tl in self.tel.values():
                    tl.heard_s += pause
                if self._first_hb_s is not None:
                    self._first_hb_s += pause
        self._serviced_s = t_m
        ready, _, _ = select.select(self.links, [], [], max(timeout_s, 0.0))
        for ln in ready:
            for msg in ln.poll(0.0, max_datagrams=500):
                self._handle(ln, msg)
        now = time.monotonic()
        if now >= self._next_hb:
            self._next_hb = now + 1.0
            if self._first_hb_s is None:
                self._first_hb_s = self.clock.now()
            hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS,
                                                   mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                   mavlink.MAV_STATE_ACTIVE, 3)
            for ln in self.to_autopilot.values():
                ln.send(hb)
            for ln in self.to_companion.values():
                ln.send(hb)
        for key, ent in list(self._pending.items()):
            if now >= ent[1]:
                if ent[2] >= _MAX_SENDS or key[1] < self.phase:
                    del self._pending[key]
                    continue
                self.to_companion[key[0]].send(ent[0])
                ent[1], ent[2] = now + _RESEND_WALL_S, ent[2] + 1
                self.counts["pieces_resent"] += 1
        if self.idle is not None:
            self.idle()

    def _handle(self, ln: Link, msg) -> None:
        kind = msg.get_type()
        if ln is self.team:
            if kind == "AS_COORDINATION_STATE" and 0 <= msg.vehicle < len(self.ids) and \
                    msg.phase == self.phase and math.isfinite(msg.xi):
                hist = self.xi_heard[self.ids[msg.vehicle]]
                if not hist or msg.mission_time > hist[-1][0]:
                    hist.append((float(msg.mission_time), float(msg.xi), float(msg.xi_rate)))
                self.counts["states_heard"] += 1
            return
        for vid, a in self.to_autopilot.items():
            if ln is a:
                self._telemetry(vid, msg, kind)
                return
        vid = next(v for v, c in self.to_companion.items() if c is ln)
        if kind == "AS_PIECE_ACK" and self._pending.pop((vid, msg.phase, msg.segment_index),
                                                        None) is not None:
            self.counts["pieces_acked"] += 1
        elif kind == "AS_TARGET_REPORT":
            self._report(vid, ln, msg)
        elif kind == "AS_PIECES_REQUEST" and self.orders is not None and \
                vid in self.orders.vehicle_ids and self._fresh_request(vid, msg.request_id):
            i = self.orders.vehicle_ids.index(vid)
            pieces = self._pieces(i)
            ends = [pieces[k + 1][1] if k + 1 < len(pieces) else math.inf
                    for k in range(len(pieces))]
            first = next((k for k, e in enumerate(ends) if e > msg.from_time), len(pieces) - 1)
            self._send_pieces(vid, i, pieces, first, msg.from_time, request_id=msg.request_id)
            if self._ahead is not None and vid in self._ahead[0].vehicle_ids:
                # and the next phase, sent ahead of its start
                orders, phase = self._ahead
                j = orders.vehicle_ids.index(vid)
                self._send_pieces(vid, j, self._pieces(j, orders), 0, 0.0, request_id=0,
                                  phase=phase, orders=orders)
            self.counts["requests_answered"] += 1
            self.requests.append({"vehicle": vid, "from_s": round(float(msg.from_time), 3),
                                  "answered_mission_s": round(self.clock.now(), 3),
                                  "first_piece": first, "wall_unix_s": time.time()})

    def _report(self, vid: str, ln: Link, msg) -> None:
        """A companion's AS_TARGET_REPORT: checked, acknowledged, handed on once."""
        targets = self.mission.targets
        try:
            kind = ReportKind(report_kind(msg))
        except Exception:  # noqa: BLE001 - an unknown kind code
            kind = None
        vi = self.ids.index(vid)
        t = float(msg.mission_time)
        if kind is None or msg.vehicle != vi or not 0 <= msg.target < len(targets) or \
                not 0 <= msg.location < len(targets[msg.target].locations) or \
                not (math.isfinite(t) and t >= 0):
            self.counts["reports_invalid"] += 1
            return
        ln.send(mavlink.MAVLink_as_report_ack_message(vi, msg.report_id))
        self.counts["report_acks_sent"] += 1
        key = (vid, int(msg.report_id))
        if key in self._report_keys:  # sent again (our ack lost): acknowledged, not repeated
            self.counts["reports_duplicate"] += 1
            return
        self._report_keys.add(key)
        rep = SensorReport(kind, vid, int(msg.target), int(msg.location), t,
                           (msg.north / 100.0, msg.east / 100.0), int(msg.report_id),
                           self.clock.now())
        self.reports.append(rep)
        self._reports_new.append(rep)
        self.counts["reports_heard"] += 1

    def _fresh_request(self, vid: str, request_id: int) -> bool:
        """A pieces request to answer: a new request id of the vehicle, or one answered more
        than a resend period ago (the answer's re-task may have been lost; its pieces are
        resent until acknowledged). Requests that waited while the ground was busy (planning)
        are answered once, not once each."""
        now = time.monotonic()
        last = self._answered.get(vid)
        if last is not None and last[0] == request_id and now - last[1] < _RESEND_WALL_S:
            return False
        self._answered[vid] = (request_id, now)
        return True

    def _telemetry(self, vid: str, msg, kind: str) -> None:
        tl = self.tel[vid]
        if kind == "LOCAL_POSITION_NED":
            t = msg.time_boot_ms / 1000.0
            if tl.pos_t and t <= tl.pos_t[-1]:
                return
            tl.pos_t.append(t)
            tl.pos.append((msg.x, msg.y))
            tl.heard_s = self.clock.now()
            self.counts["positions_heard"] += 1
        elif kind == "ATTITUDE":
            t = msg.time_boot_ms / 1000.0
            if tl.att_t and t <= tl.att_t[-1]:
                return
            tl.att_t.append(t)
            tl.att.append((msg.roll, msg.yaw, msg.rollspeed))
        elif kind == "VFR_HUD" and tl.pos_t:
            t = tl.pos_t[-1]
            if tl.hud_t and t <= tl.hud_t[-1]:
                return
            tl.hud_t.append(t)
            tl.hud.append(msg.airspeed)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        for ln in self.links:
            ln.close()


def default_vehicle_links(n: int, base_port: int, host: str = "127.0.0.1") -> list:
    """The :class:`VehicleLinks` of the default port layout (docs/flying-system.md)."""
    out = []
    for i in range(n):
        b = base_port + 10 * i
        out.append(VehicleLinks((host, b + 1), (host, b), (host, b + 3), (host, b + 4)))
    return out


def fly(mission, fleet: LinkFleet, *, seed: int, dt_s: float, progress=None):
    """The mission logic of ``aerospline run`` over ``fleet``: a MissionResult whose
    ``messages/`` are the pieces as sent on the wire."""
    from aerospline.mission.manager import ManagerConfig, run_mission

    return run_mission(mission, seed=seed, config=ManagerConfig(dt_s=dt_s), fleet=fleet,
                       encoder=fleet.wire_bytes, progress=progress)


def write_ground_outputs(result, fleet: LinkFleet, out_dir, *, more_links=None) -> dict:
    """The run folder of ``aerospline run`` plus ``link.json`` (the ground's links and
    ``more_links``, {name: counters}); returns the summary (written again by callers that add
    to it)."""
    import json
    from pathlib import Path

    from aerospline.io.run_dir import write_run_dir

    out = Path(out_dir)
    summary = write_run_dir(result, out)
    links = {ln.counters.name: ln.counters.as_dict() for ln in fleet.links}
    links.update(more_links or {})
    (out / "link.json").write_text(json.dumps(links, indent=1, sort_keys=True) + "\n")
    summary["ground"] = {"counts": dict(fleet.counts), "dispatches": fleet.dispatches,
                         "requests": [{k: v for k, v in r.items() if k != "wall_unix_s"}
                                      for r in fleet.requests],
                         "lost": {k: round(v, 2) for k, v in fleet.lost.items()},
                         "reports": [{"vehicle": r.vehicle_id, "report_id": r.report_id,
                                      "kind": r.kind.value,
                                      "target": fleet.mission.targets[r.target_index].id,
                                      "time_s": round(r.time_s, 3),
                                      "received_s": round(r.received_s, 3)}
                                     for r in fleet.reports]}
    return summary
