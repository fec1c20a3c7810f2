"""The fleet seam (Sec. 2, 5, 7): what the mission logic sends to the aircraft, and what it hears.

The mission logic (:mod:`aerospline.mission.manager`) never flies an aircraft itself. It sends
:class:`Orders` — from a mission time on, each listed vehicle flies its part of an
equal-duration segment table (the coordinated pieces of Sec. 6.3, as the link carries them:
pieces per segment with the segment start times) — and it advances a :class:`Fleet` to a
mission time, receiving a :class:`FleetUpdate` with what the aircraft reported since the last
call: telemetry rows, coordination states, progress along the pieces, segment arrivals, path
ends and losses. Every decision stays on the mission side; sensing too, unless the fleet senses
on board (below).

:class:`SimulatedFleet` is the in-process implementation (the paper's nonlinear simulation
step): on each dispatch it flies the whole phase ahead with
:func:`aerospline.sim.simulate.simulate_team` in the mission's wind over its lossy network,
and serves :meth:`~SimulatedFleet.advance` from that flight; a new dispatch at a later time
starts from the aircraft's state at that time, dropping what was flown past it (nothing of it
was reported). A fleet over a real link implements the same two calls with messages.

Contract of a Fleet
-------------------
``dispatch(orders)``
    From ``orders.start_s`` on, the vehicles of ``orders.vehicle_ids`` fly ``orders.table``
    (vehicle i its ``table.trajectories()[i]``, coordinated by ``table.coordination_maps()``);
    vehicles not listed are no longer flown. ``start_s`` is never earlier than the last event
    the mission logic acted on; rows already returned past ``start_s`` are void (a fleet that
    flies ahead of real time, as the simulated one does, drops them).
``advance(until_s)``
    Returns the rows with phase time in (last returned, ``until_s - start_s``], and with
    ``complete`` True once the phase has no further rows (its horizon, a loss, or every
    vehicle at its path end). The first call after a dispatch includes the row at ``start_s``.

A fleet that senses on board
----------------------------
A fleet whose aircraft run the sensor model themselves has ``senses_on_board = True``
(:func:`senses_on_board`). Its updates carry ``reports``: the :class:`SensorReport` s (a
detection at a sensor look, a confirmation at the end of a confirmation orbit) heard since the
last call, each once (the fleet de-duplicates a report sent twice). The mission logic then acts
on those reports instead of drawing its own looks and instead of confirming when the progress
passes the orbit's confirmation mark. So that the aircraft know where a confirmation orbit ends,
:attr:`Orders.confirms` lists, per vehicle column, the target and the arc length (on
``table.trajectories()[i]``) at which its confirmation mark sits. A fleet without the attribute
(the :class:`SimulatedFleet`) leaves sensing to the mission logic.

A fleet in real time
--------------------
A fleet whose aircraft fly on the clock (they cannot fly ahead of it, as the simulated one
does) is a :class:`RealTimeFleet`: besides the two calls it has ``time_scale`` (mission seconds
per wall second), ``delivery_s`` (mission seconds its orders need to reach the aircraft),
``now_s()`` (mission time now) and ``announce(orders)``: send ``orders`` ahead of their
``start_s``, while ``advance`` keeps returning the current phase's rows up to that time; the
``dispatch`` of the same orders object that follows switches the rows to them without sending
again. The mission logic then re-plans from the predicted point at the switch as soon as a
trigger comes, so the new pieces reach the aircraft before their start time
(:meth:`aerospline.mission.manager._Flow.fly_ahead`); with any other fleet it plans from the
reported rows at the switch.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from aerospline.mission.spec import Fault, Mission

__all__ = ["Fleet", "FleetUpdate", "Orders", "RealTimeFleet", "ReportKind", "SensorReport",
           "SimulatedFleet", "real_time", "senses_on_board", "simulator_wind"]

#: Telemetry fields of a :class:`FleetUpdate`, each shape (m, n) or (m, n, 2).
ROW_FIELDS = ("pos_ne_m", "heading_rad", "bank_rad", "roll_rate_radps", "speed_mps",
              "speed_command_mps", "cross_track_m", "xi_s", "length_m", "active")


@dataclass(frozen=True, eq=False)
class Orders:
    """What the vehicles fly from ``start_s`` on: their parts of one segment table.

    Parameters
    ----------
    start_s : float
        Mission time the orders take effect, s.
    vehicle_ids : tuple of str
        Vehicle i flies ``table.trajectories()[i]``.
    table : coordination.segments.SegmentTable
        Equal-duration segments of the team (pieces, boundaries, coordination maps).
    until_s : float
        Mission time limit: nothing is flown past it, s.
    confirms : tuple of (int, int, float)
        (vehicle column, target index, arc length m on ``table.trajectories()[column]``) of
        every confirmation mark in the orders (for a fleet that senses on board).
    """

    start_s: float
    vehicle_ids: tuple[str, ...]
    table: object
    until_s: float
    confirms: tuple[tuple[int, int, float], ...] = ()


class ReportKind(enum.Enum):
    """What an aircraft reports of a target."""

    DETECTED = "detected"  # a sensor look saw it
    CONFIRMED = "confirmed"  # the confirmation orbit about it is complete


@dataclass(frozen=True)
class SensorReport:
    """One report of an aircraft that senses on board, as the fleet heard it.

    Parameters
    ----------
    kind : ReportKind
    vehicle_id : str
    target_index : int
        Index of the target in the mission.
    location_index : int
        The target's probable location nearest the aircraft at the report.
    time_s : float
        Mission time of the look or the confirmation, s.
    pos_ne_m : (float, float)
        The aircraft's position then, m (local frame).
    report_id : int
        The aircraft's number of the report (unique per aircraft and mission).
    received_s : float
        Mission time the fleet heard it, s.
    """

    kind: ReportKind
    vehicle_id: str
    target_index: int
    location_index: int
    time_s: float
    pos_ne_m: tuple[float, float]
    report_id: int
    received_s: float


@dataclass(frozen=True, eq=False)
class FleetUpdate:
    """What the fleet reported since the last call, for the vehicles of the current orders.

    ``phase_time_s`` (m,) is the time since ``start_s`` of each row; per vehicle (column i of
    the orders) ``pos_ne_m`` (m, n, 2), ``heading_rad``, ``bank_rad``, ``roll_rate_radps``,
    ``speed_mps``, ``speed_command_mps``, ``cross_track_m``, ``xi_s`` (coordination state, s
    from ``start_s``),
    ``length_m`` (progress of the virtual target along the vehicle's pieces) and ``active``
    (m, n). Summaries so far: ``finish_time_s`` (n,) phase time of the path end (NaN: not
    yet), ``finish_pos_ne_m`` (n, 2), ``segment_arrival_s`` (n, K) phase time at which the
    virtual target crossed each segment end (NaN: not yet), ``saturation_s`` (n,) time at
    the bank or roll-rate limit. ``lost`` lists (vehicle id, mission time) of vehicles that
    dropped out. ``record`` is the fleet's own record of the phase when it keeps one (the
    simulator's result, for figures), else None. ``reports`` are the :class:`SensorReport` s
    heard since the last call (a fleet that senses on board; module docs).
    """

    start_s: float
    phase_time_s: np.ndarray
    rows: dict
    finish_time_s: np.ndarray
    finish_pos_ne_m: np.ndarray
    segment_arrival_s: np.ndarray
    saturation_s: np.ndarray
    complete: bool
    lost: tuple[tuple[str, float], ...] = ()
    record: object | None = None
    reports: tuple[SensorReport, ...] = ()

    def __getattr__(self, name):  # rows by name: update.pos_ne_m
        rows = self.__dict__.get("rows")
        if rows is not None and name in rows:
            return rows[name]
        raise AttributeError(name)


class Fleet(Protocol):
    """The aircraft as the mission logic sees them (see the module docs for the contract)."""

    def dispatch(self, orders: Orders) -> None: ...

    def advance(self, until_s: float) -> FleetUpdate: ...


class RealTimeFleet(Fleet, Protocol):
    """A fleet flying on the clock (see "A fleet in real time" in the module docs)."""

    time_scale: float
    delivery_s: float

    def now_s(self) -> float: ...

    def announce(self, orders: Orders) -> None: ...


def real_time(fleet) -> RealTimeFleet | None:
    """``fleet`` when it flies in real time (it has ``announce``), else None."""
    return fleet if callable(getattr(fleet, "announce", None)) else None


def senses_on_board(fleet) -> bool:
    """Whether ``fleet``'s aircraft run the sensor model and report (module docs)."""
    return bool(getattr(fleet, "senses_on_board", False))


def simulator_wind(mission: Mission):
    """The mission's mean wind and gusts as the simulator's :class:`~aerospline.sim.simulate.
    WindModel` (:meth:`aerospline.mission.spec.Wind.simulator_wind`)."""
    return mission.wind.simulator_wind()


@dataclass
class _Aircraft:
    """One simulated aircraft between phases: Eqs. 1-5 state and airspeed."""

    state: np.ndarray  # roll rate, bank, heading, north, east
    speed_mps: float
    lost: bool = False
    gust_ne_mps: np.ndarray = field(default_factory=lambda: np.zeros(2))


@dataclass
class SimulatedFleet:
    """The fleet flown in-process by the team simulator (see the module docs).

    Parameters
    ----------
    mission : Mission
        Vehicles (airframes, start poses), wind, network and faults (a fault removes its
        vehicle at ``lost_at_s``).
    seed : int
        Seeds gusts and packet drops (one stream per phase, as the seed's runs always had).
    dt_s : float
        Simulator step, s.
    consensus_gains : optional
        Gains of the coordination law (default: the team gains of
        :mod:`aerospline.coordination.consensus`).
    keep_records : bool
        Keep each phase's simulator result in :attr:`FleetUpdate.record` (figures).
    """

    mission: Mission
    seed: int = 0
    dt_s: float = 0.05
    consensus_gains: object | None = None
    keep_records: bool = False
    _aircraft: dict = field(default_factory=dict, init=False)
    _phase: int = field(default=-1, init=False)
    _orders: Orders | None = field(default=None, init=False)
    _res: object | None = field(default=None, init=False)
    _served: int = field(default=0, init=False)
    _faults: tuple[Fault, ...] = field(default=(), init=False)

    def __post_init__(self) -> None:
        self.wind = simulator_wind(self.mission)
        self._faults = tuple(sorted(self.mission.faults, key=lambda f: f.lost_at_s))
        for v in self.mission.vehicles:
            self._aircraft[v.id] = _Aircraft(
                np.array([0.0, 0.0, v.start_heading_rad, *v.start_ne_m]), v.airframe.speed_mps)

    # -- the seam -----------------------------------------------------------------------------
    def dispatch(self, orders: Orders) -> None:
        """Fly ``orders`` from their start time (the previous phase is cut there)."""
        from aerospline.coordination.consensus import TEAM_GAINS
        from aerospline.coordination.network import LossyNetwork, RangeTopology
        from aerospline.sim.simulate import SimConfig, simulate_team

        self._cut_previous(orders.start_s)
        self._phase += 1
        ids = tuple(orders.vehicle_ids)
        n = len(ids)
        t0 = orders.start_s
        horizon = orders.until_s - t0
        for f in self._faults:
            if f.lost_at_s > t0 + 1e-9 and f.vehicle in ids and \
                    not self._aircraft[f.vehicle].lost:
                horizon = min(horizon, f.lost_at_s - t0 + 2 * self.dt_s)
                break
        net_m = self.mission.network
        net = LossyNetwork(n, rate_hz=net_m.rate_hz, drop_probability=net_m.packet_loss,
                           topology=RangeTopology(net_m.range_m) if net_m.range_m else None,
                           rng=self.seed * 7919 + self._phase + 1)
        scfg = SimConfig(dt_s=self.dt_s, seed=self.seed * 1000 + self._phase,
                         consensus_gains=self.consensus_gains or TEAM_GAINS,
                         max_duration_s=max(horizon, 2 * self.dt_s))
        table = orders.table
        airframes = [self.mission.vehicle(vid).airframe for vid in ids]
        ac = [self._aircraft[vid] for vid in ids]
        self._res = simulate_team(table.trajectories(), airframes,
                                  maps=table.coordination_maps(), network=net, wind=self.wind,
                                  config=scfg, initial_states=np.array([a.state for a in ac]),
                                  initial_length_m=np.zeros(n),
                                  initial_speed_mps=np.array([a.speed_mps for a in ac]),
                                  initial_gust_ne_mps=np.array([a.gust_ne_mps for a in ac]))
        self._orders = orders
        self._served = 0

    def advance(self, until_s: float) -> FleetUpdate:
        """The rows of the current phase up to mission time ``until_s``."""
        res, o = self._res, self._orders
        if res is None:
            raise RuntimeError("advance before any dispatch")  # a bug of the caller
        T = res.time_s
        k1 = int(np.searchsorted(T, until_s - o.start_s + 1e-9, side="right"))
        k0 = self._served
        k1 = max(k1, k0)
        self._served = k1
        complete = k1 >= T.size
        # a loss is reported with the rows that reach it (it happens for good only when the
        # next dispatch comes after it: rows past a switch are dropped)
        lo = o.start_s + T[k0 - 1] + 1e-12 if k0 else o.start_s - 1e-9
        hi = o.start_s + T[k1 - 1] + 1e-12 if k1 else -math.inf
        lost = tuple((f.vehicle, f.lost_at_s) for f in self._faults
                     if f.vehicle in o.vehicle_ids and not self._aircraft[f.vehicle].lost
                     and lo < f.lost_at_s <= hi)
        # finish times and segment arrivals are reported once they have happened
        t_now = T[k1 - 1] if k1 else -math.inf
        fin = np.where(res.finish_time_s <= t_now + 1e-12, res.finish_time_s, np.nan)
        seg = np.where(res.segment_arrival_s <= t_now + 1e-12, res.segment_arrival_s, np.nan)
        sat = res.metrics.saturation_s * min(1.0, k1 / T.size)
        rows = {name: getattr(res, name)[k0:k1] for name in ROW_FIELDS}
        return FleetUpdate(o.start_s, T[k0:k1], rows, fin, res.finish_pos_ne_m.copy(), seg,
                           sat, complete, lost, res if self.keep_records else None)

    # -- between phases -------------------------------------------------------------------------
    def _cut_previous(self, t_s: float) -> None:
        """Keep each aircraft of the current phase at its state at mission time ``t_s``."""
        res, o = self._res, self._orders
        if res is None:
            return
        k = int(np.clip(np.searchsorted(res.time_s, t_s - o.start_s - 1e-9), 0,
                        res.time_s.size - 1))
        for f in self._faults:
            if f.vehicle in o.vehicle_ids and f.lost_at_s <= t_s + 1e-9:
                self._aircraft[f.vehicle].lost = True
        for i, vid in enumerate(o.vehicle_ids):
            a = self._aircraft[vid]
            a.state = np.array([res.roll_rate_radps[k, i], res.bank_rad[k, i],
                                res.heading_rad[k, i], *res.pos_ne_m[k, i]])
            a.speed_mps = float(res.speed_mps[k, i])
            if res.gust_ne_mps is not None:  # the gust goes on where the phase was cut
                a.gust_ne_mps = res.gust_ne_mps[k, i].copy()


def phase_rows(updates: Sequence[FleetUpdate]) -> FleetUpdate:
    """One update holding the rows of several consecutive updates of one phase (the last
    update's summaries)."""
    last = updates[-1]
    if len(updates) == 1:
        return last
    rows = {name: np.concatenate([u.rows[name] for u in updates]) for name in ROW_FIELDS}
    return FleetUpdate(last.start_s, np.concatenate([u.phase_time_s for u in updates]), rows,
                       last.finish_time_s, last.finish_pos_ne_m, last.segment_arrival_s,
                       last.saturation_s, last.complete,
                       tuple(x for u in updates for x in u.lost), last.record,
                       tuple(r for u in updates for r in u.reports))
