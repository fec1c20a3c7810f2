"""Multi-vehicle simulation of coordinated path following in wind (Sec. 5, 7; Figs. 11-12).

Each vehicle flies Eqs. 1-5 (:func:`aerospline.model.dynamics.rk4_step`, with wind) along its
:class:`~aerospline.spline.trajectory.Trajectory`. Per step of ``dt_s``: the follower
(virtual target or L1) gives a bank command, the roll loop the aileron; every
``coordination_dt_s`` each vehicle computes xi_i = eta_i(l_i), broadcasts it over the network model
and the PI consensus law sets its airspeed command; a first-order, rate-limited speed loop tracks
it. Each vehicle flies its own airframe: its roll dynamics, its bank limit phi_max (never
exceeded: the roll loop's bank envelope, :func:`aerospline.sim._kernels.roll_aileron`) and its speed
band. Wind is a constant mean plus optional first-order Gauss-Markov gusts (independent per
vehicle and component, seeded; ``mission.spec.Wind.simulator_wind`` makes it from a mission's
wind).
Everything is vectorized over vehicles; a vehicle whose virtual target reaches the end of its
path finishes and stops.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from aerospline.coordination import _kernels as _ck
from aerospline.coordination.consensus import ConsensusGains, consensus_step, speed_command
from aerospline.coordination.maps import (
    CoordinationMaps,
    coordination_maps,
    coordination_state,
    desired_speed_at,
)
from aerospline.coordination.network import NeighbourEstimates, PerfectNetwork
from aerospline.coordination.segments import TURN_BANK_FRACTION, team_airframes
from aerospline.errors import InputError
from aerospline.model.airframe import Airframe
from aerospline.model.dynamics import rk4_step
from aerospline.sim import _kernels as _k
from aerospline.sim.follower import (
    ApproachKind,
    FollowerKind,
    L1Gains,
    RollLoopGains,
    VirtualTargetGains,
    bank_command,
    l1_distance,
    l1_lateral_accel,
    path_errors,
    roll_loop,
    virtual_target_law,
)
from aerospline.sim.path import PathTable
from aerospline.spline.trajectory import Trajectory
from aerospline.units import G_MPS2


@dataclass(frozen=True)
class WindModel:
    """Constant mean wind plus first-order Gauss-Markov gusts.

    Parameters
    ----------
    mean_ne_mps : (2,)
        Mean wind velocity (north, east), m/s (the direction it blows TO; see
        :func:`aerospline.units.wind_vector`).
    gust_std_mps : float
        Standard deviation of each gust component, m/s (>= 0).
    gust_time_constant_s : float
        Correlation time of the gusts, s (> 0); about L_u / V for a Dryden length scale L_u.
    """

    mean_ne_mps: tuple[float, float] = (0.0, 0.0)
    gust_std_mps: float = 0.0
    gust_time_constant_s: float = 8.0

    def __post_init__(self) -> None:
        if not self.gust_std_mps >= 0:
            raise InputError(f"wind.gust_std_mps: must be >= 0, got {self.gust_std_mps!r}")
        if not self.gust_time_constant_s > 0:
            raise InputError("wind.gust_time_constant_s: must be > 0, "
                             f"got {self.gust_time_constant_s!r}")


@dataclass(frozen=True)
class SimConfig:
    """Simulation settings (fixed step).

    Parameters
    ----------
    dt_s : float
        Dynamics and guidance step, s (0.02-0.1 typical).
    coordination_dt_s : float
        Coordination tick, s (rounded to a multiple of ``dt_s``).
    follower : FollowerKind
    coordinate : bool
        False: every vehicle flies its desired speed profile (u = 1), no consensus.
    leader : int
        Index of the leader (no integrator).
    speed_time_constant_s, max_accel_mps2 : float
        First-order speed loop and its acceleration limit.
    capture_threshold_m : float
        A vehicle is captured once |y_F| falls below this, m; metrics count from then.
    turn_bank_fraction : float or None
        The speed command never asks for a ground speed above sqrt(g tan(f phi_max) / kappa)
        on a path curvature kappa, there or ahead (within the distance the speed loop needs to
        slow down to it, :meth:`_Run.ground_speed_cap`), so that catching up never widens a
        turn beyond the bank limit; f in (0, 1], None: no cap.
    turn_look_ahead_s : float
        The speed loop's lag allowed for in that cap, s of flight at v_max + wind.
    max_duration_s : float or None
        Stop time; default 1.5 x the last nominal end time + 120 s.
    seed : int
        Seed of the gusts.
    """

    dt_s: float = 0.05
    coordination_dt_s: float = 0.2
    follower: FollowerKind = FollowerKind.VIRTUAL_TARGET
    coordinate: bool = True
    leader: int = 0
    vt_gains: VirtualTargetGains = field(default_factory=VirtualTargetGains)
    l1_gains: L1Gains = field(default_factory=L1Gains)
    roll_gains: RollLoopGains = field(default_factory=RollLoopGains)
    consensus_gains: ConsensusGains = field(default_factory=ConsensusGains)
    speed_time_constant_s: float = 2.0
    max_accel_mps2: float = 1.5
    capture_threshold_m: float = 5.0
    turn_bank_fraction: float | None = TURN_BANK_FRACTION
    turn_look_ahead_s: float = 3.0
    max_duration_s: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0 < self.dt_s <= 0.5:
            raise InputError(f"sim.dt_s: must be in (0, 0.5] s, got {self.dt_s!r}")
        if not self.coordination_dt_s >= self.dt_s:
            raise InputError(f"sim.coordination_dt_s: must be >= dt_s ({self.dt_s}), "
                             f"got {self.coordination_dt_s!r}")
        for name in ("speed_time_constant_s", "max_accel_mps2", "capture_threshold_m"):
            if not getattr(self, name) > 0:
                raise InputError(f"sim.{name}: must be > 0, got {getattr(self, name)!r}")
        f = self.turn_bank_fraction
        if f is not None and not 0 < f <= 1:
            raise InputError(f"sim.turn_bank_fraction: must be in (0, 1] or None, got {f!r}")
        if not self.turn_look_ahead_s >= 0:
            raise InputError(f"sim.turn_look_ahead_s: must be >= 0 s, "
                             f"got {self.turn_look_ahead_s!r}")


@dataclass(frozen=True)
class SimMetrics:
    """Figures of a run; times in s, lengths in m.

    cross_track_* count each vehicle from its capture on; coordination_error_max_s from the time
    all vehicles are captured; arrival spreads are per segment end (NaN where fewer than two
    vehicles arrive); saturation_s is per vehicle time at the bank or roll-rate limit.
    """

    cross_track_rms_m: float
    cross_track_max_m: float
    coordination_error_max_s: float
    coordination_error_final_s: float
    arrival_spread_s: np.ndarray
    arrival_spread_max_s: float
    capture_time_s: np.ndarray
    saturation_s: np.ndarray
    wall_time_s: float
    realtime_factor: float

    def as_dict(self) -> dict:
        """Plain-JSON view (NaN as None)."""
        def f(x):
            return None if not np.isfinite(x) else float(x)
        return {
            "cross_track_rms_m": f(self.cross_track_rms_m),
            "cross_track_max_m": f(self.cross_track_max_m),
            "coordination_error_max_s": f(self.coordination_error_max_s),
            "coordination_error_final_s": f(self.coordination_error_final_s),
            "arrival_spread_s": [f(x) for x in self.arrival_spread_s],
            "arrival_spread_max_s": f(self.arrival_spread_max_s),
            "capture_time_s": [f(x) for x in self.capture_time_s],
            "saturation_s": [f(x) for x in self.saturation_s],
            "wall_time_s": f(self.wall_time_s),
            "realtime_factor": f(self.realtime_factor),
        }


@dataclass(frozen=True)
class SimResult:
    """Time histories, shape (m,) for time and (m, n[, 2]) per vehicle, plus metrics.

    Attributes: time_s, pos_ne_m, heading_rad, bank_rad, roll_rate_radps, speed_mps,
    speed_command_mps, cross_track_m, along_track_m, xi_s, length_m, neighbours (count heard at
    the last tick), active, gust_ne_mps (m, n, 2: each vehicle's gust at each step, m/s, to
    start a following run from); finish_time_s (n,) (NaN if not finished), finish_pos_ne_m (n, 2),
    segment_arrival_s (n, K) (virtual target crossing each segment end, NaN if not reached).
    """

    time_s: np.ndarray
    pos_ne_m: np.ndarray
    heading_rad: np.ndarray
    bank_rad: np.ndarray
    roll_rate_radps: np.ndarray
    speed_mps: np.ndarray
    speed_command_mps: np.ndarray
    cross_track_m: np.ndarray
    along_track_m: np.ndarray
    xi_s: np.ndarray
    length_m: np.ndarray
    neighbours: np.ndarray
    active: np.ndarray
    finish_time_s: np.ndarray
    finish_pos_ne_m: np.ndarray
    segment_arrival_s: np.ndarray
    maps: CoordinationMaps
    metrics: SimMetrics
    gust_ne_mps: np.ndarray | None = None


def maps_from_pieces(trajectories: Sequence[Trajectory], *, rtol: float = 1e-6
                     ) -> CoordinationMaps:
    """Coordination maps taking each trajectory's pieces as its segments.

    The pieces must already have equal nominal durations across the team (length / speed), as
    after equal-duration subdivision; a vehicle may have fewer pieces than the longest plan.
    """
    durs = [np.array([p.length_m for p in t.pieces]) / t.speed_mps for t in trajectories]
    ref = max(durs, key=len)
    for i, d in enumerate(durs):
        if not np.allclose(d, ref[: d.size], rtol=rtol, atol=1e-6):
            raise InputError(
                f"trajectories[{i}]: piece durations must match the team's segment durations "
                f"{np.round(ref, 3).tolist()} s, got {np.round(d, 3).tolist()} s; "
                "pass maps= built from an equal-duration segment table")
    return coordination_maps([[p.length_m for p in t.pieces] for t in trajectories], ref)


class Engine(enum.Enum):
    """How the inner loop runs: compiled (fast, default) or plain numpy (reference)."""

    COMPILED = "compiled"
    NUMPY = "numpy"


def simulate_team(trajectories: Sequence[Trajectory], airframes: Airframe | Sequence[Airframe],
                  *,
                  maps: CoordinationMaps | None = None,
                  network: NeighbourEstimates | None = None,
                  wind: WindModel | None = None,
                  config: SimConfig | None = None,
                  initial_states=None,
                  initial_length_m=None,
                  initial_speed_mps=None,
                  initial_gust_ne_mps=None,
                  engine: Engine = Engine.COMPILED) -> SimResult:
    """Fly a team along its trajectories with path following and coordination.

    Parameters
    ----------
    trajectories : sequence of n Trajectory
    airframes : sequence of n Airframe, or one Airframe
        Each vehicle's airframe (one Airframe: shared by a homogeneous team). Vehicle i flies
        Eqs. 1-5 with its own roll dynamics, its bank stays within its own phi_max and its
        speed commands within its own band.
    maps : CoordinationMaps, optional
        Coordination maps; by default :func:`maps_from_pieces`.
    network : NeighbourEstimates, optional
        Network model; default a perfect, full network.
    wind : WindModel, optional
    config : SimConfig, optional
    initial_states : array (n, 5), optional
        (p, phi, psi, north, east) at t = 0; default on the path at ``initial_length_m``,
        aligned with it, wings level.
    initial_length_m : array (n,), optional
        Where on its path each vehicle's virtual target starts, m (default 0, or the projection
        of ``initial_states`` when those are given).
    initial_speed_mps : array (n,), optional
        Initial airspeed; default the first desired speed.
    initial_gust_ne_mps : array (n, 2), optional
        Each vehicle's gust at t = 0, m/s (default calm): a run that continues another one
        (the next phase of a mission) starts from the gust where that one was cut, so the wind
        does not jump at the switch.
    engine : Engine
        COMPILED (numba inner loop) or NUMPY (reference built on ``model.rk4_step``).

    Returns
    -------
    SimResult
    """
    cfg = config or SimConfig()
    wind = wind or WindModel()
    trajs = list(trajectories)
    n = len(trajs)
    if n == 0:
        raise InputError("trajectories: must hold at least one trajectory, got none")
    if not 0 <= cfg.leader < n:
        raise InputError(f"sim.leader: must be in [0, {n - 1}], got {cfg.leader}")
    maps = maps or maps_from_pieces(trajs)
    if maps.n_vehicles != n:
        raise InputError(f"maps: must describe {n} vehicles, got {maps.n_vehicles}")
    table = PathTable.from_trajectories(trajs, spacing_m=1.0)
    if np.any(np.abs(maps.total_length_m - table.length_m) > 1e-3 * table.length_m + 0.5):
        raise InputError(f"maps: segment lengths must add up to the trajectory lengths "
                         f"{np.round(table.length_m, 1).tolist()} m, got "
                         f"{np.round(maps.total_length_m, 1).tolist()} m")
    afs = team_airframes(airframes, n)
    run = _Run(cfg, wind, afs, maps, table, n, compiled_tick=engine is Engine.COMPILED)
    run.init_state(initial_states, initial_length_m, initial_speed_mps)
    if initial_gust_ne_mps is not None:
        g0 = np.array(initial_gust_ne_mps, dtype=float)
        if g0.shape != (n, 2) or not np.all(np.isfinite(g0)):
            raise InputError(f"initial_gust_ne_mps: must be a finite ({n}, 2) array, "
                             f"got shape {g0.shape}")
        run.gust = g0
    net = network if network is not None else PerfectNetwork(n)
    wall0 = time.perf_counter()
    if engine is Engine.COMPILED:
        k_done = _loop_compiled(run, net)
    else:
        k_done = _loop_numpy(run, net)
    wall = time.perf_counter() - wall0
    return run.result(k_done, wall)


class TurnSpeedCap:
    """Each vehicle's largest ground speed for the turns ahead, m/s (SimConfig).

    Parameters
    ----------
    table : PathTable
        The team's paths.
    max_bank_rad, max_speed_mps : array (n,)
        Each vehicle's bank limit and top airspeed.
    fraction : float or None
        Bank fraction f (None: no cap, inf).
    look_ahead_s : float
        Lag of the speed loop t_a, s.
    max_accel_mps2 : float
        Acceleration limit a of the speed loop, m/s^2.
    wind_speed_mps : float
        Mean wind speed, m/s.

    Calling it with the arc lengths l_i (n,) returns the caps (n,); the braking envelopes are
    computed once, on the first call.
    """

    def __init__(self, table: PathTable, max_bank_rad, max_speed_mps, *,
                 fraction: float | None, look_ahead_s: float, max_accel_mps2: float,
                 wind_speed_mps: float = 0.0) -> None:
        n = table.n_paths
        self.table = table
        self.fraction = fraction
        self.max_bank = np.broadcast_to(np.asarray(max_bank_rad, dtype=float), (n,))
        v_max = np.broadcast_to(np.asarray(max_speed_mps, dtype=float), (n,))
        self.lag_m = (v_max + float(wind_speed_mps)) * look_ahead_s
        self.max_accel_mps2 = float(max_accel_mps2)
        self._envelope = None

    def __call__(self, length_m) -> np.ndarray:
        """Each vehicle's largest ground speed for the turns ahead, m/s (SimConfig).

        A turn of curvature kappa at distance d ahead allows the ground speed
        v_turn = sqrt(g tan(f phi_max) / kappa) when the vehicle gets there; the speed loop
        (acceleration limit a) must be able to slow down to it in the distance left after the
        loop's lag, so the cap now is min over the turns ahead of
        sqrt(v_turn^2 + a (d - V_g t_a)+) (braking at half the limit, t_a =
        ``turn_look_ahead_s``, V_g at v_max + wind). The part beyond the lag is a braking
        envelope computed once per path (:meth:`_braking_envelope`). A cap taken over the next
        3 s only could let the coordination ask for top speed just before an orbit.
        """
        ell = np.asarray(length_m, dtype=float).reshape(self.table.n_paths)
        cap = np.full(self.table.n_paths, np.inf)
        if self.fraction is None:
            return cap
        if self._envelope is None:
            self._envelope = self._braking_envelope()
        tb = self.table
        h = tb.spacing_m
        for i in range(self.table.n_paths):
            v2, env = self._envelope[i]
            j0 = min(int(ell[i] / h), v2.size - 1)
            j1 = min(int((ell[i] + self.lag_m[i]) / h) + 1, v2.size - 1)
            c2 = min(float(np.min(v2[j0: j1 + 1])), float(env[j1]))
            if math.isfinite(c2):
                cap[i] = math.sqrt(c2)
        return cap

    def _braking_envelope(self):
        """Per vehicle: v_turn^2 on its path samples (inf on straights) and the braking
        envelope E[j] = min over k >= j of v_turn^2[k] + 2 a h (k - j), m^2/s^2."""
        tb = self.table
        h = tb.spacing_m
        two_a_h = self.max_accel_mps2 * h  # 2 (a / 2) h: braking at half the limit
        frac = self.fraction
        out = []
        for i in range(self.table.n_paths):
            off, cnt = int(tb.offset[i]), int(tb.count[i])
            k = np.abs(tb.kappa_per_m[off: off + cnt + 1])
            with np.errstate(divide="ignore"):
                v2 = np.where(k > 1e-9, G_MPS2 * math.tan(frac * self.max_bank[i])
                              / np.maximum(k, 1e-300), np.inf)
            j = np.arange(v2.size) * two_a_h
            env = np.minimum.accumulate((v2 + j)[::-1])[::-1] - j
            out.append((v2, env))
        return out


def arrival_spreads(arrival_s, n_segments) -> tuple[np.ndarray, float]:
    """Arrival spread at each segment end and its maximum, s.

    ``arrival_s`` (n, K): when vehicle i's path-following state crossed the end of segment k
    (NaN where not reached); ``n_segments`` (n,): how many segments each vehicle has. The
    spread at k is max - min over the vehicles that reached it, NaN where fewer than two did.
    """
    arrival = np.asarray(arrival_s, dtype=float)
    n_seg = np.asarray(n_segments)
    k_all = arrival.shape[1]
    spread = np.full(k_all, np.nan)
    for k in range(k_all):
        a = arrival[n_seg > k, k]
        a = a[np.isfinite(a)]
        if a.size >= 2:
            spread[k] = a.max() - a.min()
    spread_max = float(np.nanmax(spread)) if np.any(np.isfinite(spread)) else math.nan
    return spread, spread_max


class _Run:
    """Mutable state and logs of one simulation (shared by both engines)."""

    def __init__(self, cfg: SimConfig, wind: WindModel, airframes: tuple[Airframe, ...],
                 maps: CoordinationMaps, table: PathTable, n: int, *,
                 compiled_tick: bool = False) -> None:
        self.cfg, self.wind, self.airframes, self.maps, self.table, self.n = (
            cfg, wind, airframes, maps, table, n)
        # per-vehicle limits
        self.v_min = np.array([a.min_speed_mps for a in airframes])
        self.v_max = np.array([a.max_speed_mps for a in airframes])
        self.max_bank = np.array([a.max_bank_rad for a in airframes])
        self.aileron_limit = np.array([a.max_aileron_radps for a in airframes])
        # the compiled twins of the coordination functions (coordination._kernels) for the
        # compiled engine; the numpy engine keeps the reference functions
        self.map_args = _ck.as_map_args(maps) if compiled_tick else None
        self.dt = cfg.dt_s
        self.n_coord = max(1, int(round(cfg.coordination_dt_s / cfg.dt_s)))
        t_end = cfg.max_duration_s or 1.5 * float(np.max(maps.end_time_s)) + 120.0
        self.n_steps = int(math.ceil(t_end / cfg.dt_s))
        self.rng = np.random.default_rng(cfg.seed)
        self.use_vt = cfg.follower is FollowerKind.VIRTUAL_TARGET
        self.k_l = cfg.vt_gains.k_l_per_s if self.use_vt else 0.0
        self.is_leader = np.arange(n) == cfg.leader
        self.wind_mean = np.asarray(wind.mean_ne_mps, dtype=float)
        self.decay = math.exp(-cfg.dt_s / wind.gust_time_constant_s)
        self.kick = wind.gust_std_mps * math.sqrt(1 - self.decay**2)
        m = self.n_steps + 1
        self.log_f = np.zeros((m, n, 8))
        self.log_pos = np.zeros((m, n, 2))
        self.log_gust = np.zeros((m, n, 2))
        self.log_act = np.zeros((m, n), dtype=bool)
        self.log_heard = np.zeros((m, n), dtype=np.int64)
        self.sat_time = np.zeros(n)
        self.arrival = np.full((n, maps.segment_durations_s.size), np.nan)
        self.finish_t = np.full(n, np.nan)
        self.finish_p = np.full((n, 2), np.nan)
        self.chi = np.ones(n)
        self.gust = np.zeros((n, 2))
        self.heard = np.zeros(n, dtype=np.int64)
        self.xi_prev: np.ndarray | None = None
        self._turn_cap = TurnSpeedCap(table, self.max_bank, self.v_max,
                                      fraction=cfg.turn_bank_fraction,
                                      look_ahead_s=cfg.turn_look_ahead_s,
                                      max_accel_mps2=cfg.max_accel_mps2,
                                      wind_speed_mps=float(np.hypot(*self.wind_mean)))

    def init_state(self, initial_states, initial_length_m, initial_speed_mps) -> None:
        n, table, maps = self.n, self.table, self.maps
        if initial_length_m is None:
            ell = np.zeros(n)
        else:
            ell = np.array(initial_length_m, dtype=float).reshape(-1)
            if ell.shape != (n,) or not np.all(np.isfinite(ell)):
                raise InputError(f"initial_length_m: must be {n} finite lengths, "
                                 f"got {np.asarray(initial_length_m).tolist()}")
        if initial_states is None:
            p0, psi0, _ = table.evaluate(ell)
            state = np.column_stack([np.zeros(n), np.zeros(n), psi0, p0[:, 0], p0[:, 1]])
        else:
            state = np.array(initial_states, dtype=float)
            if state.shape != (n, 5) or not np.all(np.isfinite(state)):
                raise InputError(f"initial_states: must be a finite ({n}, 5) array, "
                                 f"got shape {state.shape}")
            if initial_length_m is None:
                ell = table.project(state[:, 3:5])
        v_d = desired_speed_at(maps, coordination_state(maps, ell))
        v0 = v_d if initial_speed_mps is None else np.asarray(initial_speed_mps, float) * np.ones(n)
        self.state = np.ascontiguousarray(state)
        self.ell = np.clip(ell, 0.0, table.length_m)
        self.speed = np.clip(v0, self.v_min, self.v_max)
        self.v_cmd = self.speed.copy()
        self.active = self.ell < table.length_m - 1e-6
        cum, n_seg = maps.cumulative_length_m, maps.n_segments
        self.next_b = np.array([int(np.sum(cum[i, 1: n_seg[i] + 1] <= self.ell[i] + 1e-6))
                                for i in range(n)], dtype=np.int64)

    def tick(self, k: int, net: NeighbourEstimates, x_f, psi_e, course) -> None:
        """Coordination tick at step k: broadcast, consensus, speed command."""
        cfg, maps = self.cfg, self.maps
        t = k * self.dt
        if self.map_args is not None:
            cum, start, speed, n_seg = self.map_args
            xi, v_d = np.empty(self.n), np.empty(self.n)
            _ck.coordination_state(cum, start, speed, n_seg, self.ell, xi)
            _ck.desired_speed(start, speed, n_seg, xi, v_d)
        else:
            xi = coordination_state(maps, self.ell)
            v_d = desired_speed_at(maps, xi)
        net.broadcast(t, xi, self.state[:, 3:5], self.active)
        g_max = self.ground_speed_cap()
        # own xi rates over the last tick (1 before the first): the consensus damps them
        rate = np.ones(self.n) if self.xi_prev is None else (xi - self.xi_prev) / (
            self.n_coord * self.dt)
        self.xi_prev = xi.copy()
        if cfg.coordinate:
            act = self.active
            est = np.where(act[None, :] & act[:, None], net.estimates(t), np.nan)
            if self.map_args is not None:
                g = cfg.consensus_gains
                v_c, chi = np.empty(self.n), np.empty(self.n)
                heard = np.empty(self.n, np.int64)
                _ck.consensus_tick(xi, np.ascontiguousarray(est), self.chi, self.is_leader, v_d,
                                   x_f, psi_e, course, self.n_coord * self.dt, g.a_per_s,
                                   g.b_per_s2, g.acquisition_angle_rad, self.v_min,
                                   self.v_max, self.k_l, self.wind_mean[0],
                                   self.wind_mean[1], g_max, rate, g.rate_damping, v_c, chi,
                                   heard)
            else:
                step = consensus_step(xi, est, self.chi, self.is_leader, v_d, x_f, psi_e,
                                      course, self.n_coord * self.dt, cfg.consensus_gains,
                                      min_speed_mps=self.v_min, max_speed_mps=self.v_max,
                                      k_l_per_s=self.k_l, wind_ne_mps=self.wind_mean,
                                      ground_speed_max_mps=g_max, rate=rate)
                v_c, chi, heard = step.speed_command_mps, step.chi, step.neighbours
            self.v_cmd = np.where(act, v_c, self.v_cmd)
            self.chi = np.where(act, chi, self.chi)
            self.heard = heard
        else:
            v_c, _ = speed_command(np.ones(self.n), v_d, x_f, psi_e, course,
                                   min_speed_mps=self.v_min,
                                   max_speed_mps=self.v_max, k_l_per_s=self.k_l,
                                   gains=cfg.consensus_gains, wind_ne_mps=self.wind_mean,
                                   ground_speed_max_mps=g_max)
            self.v_cmd = np.where(self.active, v_c, self.v_cmd)

    def ground_speed_cap(self) -> np.ndarray:
        """Each vehicle's largest ground speed for the turns ahead, m/s (SimConfig;
        :class:`TurnSpeedCap`)."""
        return self._turn_cap(self.ell)

    def noise(self, k0: int, k1: int) -> np.ndarray:
        return self.rng.standard_normal((k1 - k0, self.n, 2))

    def result(self, k_done: int, wall: float) -> SimResult:
        m = k_done + 1
        f = self.log_f[:m]
        times = np.arange(m) * self.dt
        ell = f[:, :, 7]
        xi = coordination_state(self.maps, ell) if m else np.zeros((0, self.n))
        act = self.log_act[:m]
        metrics = _metrics(times, f[:, :, 5], xi, act, self.arrival, self.maps.n_segments,
                           self.cfg.capture_threshold_m, self.sat_time, wall)
        return SimResult(times, self.log_pos[:m], f[:, :, 0], f[:, :, 1], f[:, :, 2],
                         f[:, :, 3], f[:, :, 4], f[:, :, 5], f[:, :, 6], xi, ell,
                         self.log_heard[:m], act, self.finish_t, self.finish_p,
                         self.arrival, self.maps, metrics, self.log_gust[:m])


def _param_arrays(run: _Run):
    cfg = run.cfg
    g = cfg.vt_gains
    vt = np.array([g.k_l_per_s, g.theta_a_rad, g.k_delta_per_m, g.k_psi_per_s, g.gamma_per_m2,
                   0.0 if g.approach is ApproachKind.TANH else 1.0, g.look_ahead_m])
    l1p = np.array([cfg.l1_gains.period_s, cfg.l1_gains.damping])
    roll = np.array([cfg.roll_gains.omega_radps, cfg.roll_gains.zeta])
    omega = cfg.roll_gains.omega_radps
    air = np.array([[a.roll_damping_per_s, a.roll_control_per_s, a.max_aileron_radps,
                     a.max_bank_rad, *_k.envelope_rates(a.roll_time_constant_s,
                                           a.max_roll_rate_radps, omega)]
                    for a in run.airframes])
    sl = np.array([cfg.speed_time_constant_s, cfg.max_accel_mps2])
    return vt, l1p, roll, air, sl


def _loop_compiled(run: _Run, net: NeighbourEstimates) -> int:
    vt, l1p, roll, air, sl = _param_arrays(run)
    targs = _k.as_table_args(run.table)
    follower = 0 if run.use_vt else 1
    cum = np.ascontiguousarray(run.maps.cumulative_length_m)
    n_seg = np.ascontiguousarray(run.maps.n_segments, dtype=np.int64)
    meas = np.zeros((run.n, 4))

    def chunk(k0, k1, noise):
        return _k.fly_chunk(k0, k1, run.dt, run.state, run.speed, run.v_cmd, run.ell,
                            run.active, run.gust, noise, run.decay, run.kick, run.wind_mean,
                            follower, vt, l1p, roll, air, sl, *targs, cum, n_seg, run.next_b,
                            run.arrival, run.finish_t, run.finish_p, run.sat_time, run.log_f,
                            run.log_pos, run.log_act, meas)

    chunk(0, 0, np.zeros((0, run.n, 2)))
    k = 0
    while k <= run.n_steps:
        run.tick(k, net, meas[:, 0], meas[:, 2], meas[:, 3])
        run.v_cmd = np.ascontiguousarray(run.v_cmd, dtype=float)
        k1 = min(k + run.n_coord, run.n_steps + 1)
        noise = run.noise(k, k1)
        _log_gusts(run, k, noise)
        r = chunk(k, k1, noise)
        run.log_heard[k:k1] = run.heard
        if r >= 0:
            return int(r)
        k = k1
    return run.n_steps


def _log_gusts(run: _Run, k0: int, noise: np.ndarray) -> None:
    """The gusts of rows k0.. of a chunk, from the gust at k0 and the chunk's noise (the
    kernel's recursion; a vehicle that stops keeps its last gust, which nothing reads)."""
    g = run.gust.copy()
    for j in range(noise.shape[0]):
        run.log_gust[k0 + j] = g
        g = run.decay * g + run.kick * noise[j]


def _loop_numpy(run: _Run, net: NeighbourEstimates) -> int:
    """Reference engine: the numpy kernels of sim.follower and model.rk4_step, step by step."""
    cfg, afs, table = run.cfg, run.airframes, run.table
    vt, l1g = cfg.vt_gains, cfg.l1_gains
    n, dt = run.n, run.dt
    path_len = table.length_m
    noise = np.zeros((0, n, 2))
    for k in range(run.n_steps + 1):
        t = k * dt
        wind_now = run.wind_mean + run.gust
        state = run.state
        psi = state[:, 2]
        vel = np.column_stack([run.speed * np.cos(psi), run.speed * np.sin(psi)]) + wind_now
        vg = np.hypot(vel[:, 0], vel[:, 1])
        course = np.arctan2(vel[:, 1], vel[:, 0])
        pos = state[:, 3:5]
        ell_prev = run.ell.copy()
        if run.use_vt:
            ref, psi_t, kappa = table.evaluate(run.ell)
            x_f, y_f, psi_e = path_errors(pos, course, ref, psi_t)
            l_dot, r_c = virtual_target_law(x_f, y_f, psi_e, kappa, vg, vt)
        else:
            # Closest-point projection kept by one Newton step along the tangent per step.
            ref, psi_t, _ = table.evaluate(run.ell)
            x_f, _, _ = path_errors(pos, course, ref, psi_t)
            run.ell = np.where(run.active, np.clip(run.ell + x_f, 0.0, path_len), run.ell)
            ref, psi_t, _ = table.evaluate(run.ell)
            x_f, y_f, psi_e = path_errors(pos, course, ref, psi_t)
            l1 = l1_distance(vg, l1g)
            s_ref = run.ell + np.sqrt(np.maximum(l1 * l1 - y_f * y_f, 0.0))
            for _ in range(2):
                p_ref, psi_ref, _ = table.evaluate(s_ref)
                dn, de = p_ref[:, 0] - pos[:, 0], p_ref[:, 1] - pos[:, 1]
                f = dn * dn + de * de - l1 * l1
                fp = 2 * (dn * np.cos(psi_ref) + de * np.sin(psi_ref))
                fp = np.where(np.abs(fp) < 1e-3, 1e-3, fp)
                s_ref = np.clip(s_ref - f / fp, run.ell, path_len)
            p_ref, _, _ = table.evaluate(s_ref)
            acc = l1_lateral_accel(pos, vel, p_ref, y_f, psi_e, psi_t, l1g)
            r_c = acc / np.maximum(vg, 1.0)
            l_dot = np.zeros(n)
        phi_c = bank_command(r_c, vg, course, psi, run.max_bank)
        aileron = roll_loop(phi_c, state[:, 1], state[:, 0], afs, cfg.roll_gains)
        if k % run.n_coord == 0:
            run.tick(k, net, x_f, psi_e, course)
            noise = run.noise(k, min(k + run.n_coord, run.n_steps + 1))
        run.log_f[k] = np.column_stack([psi, state[:, 1], state[:, 0], run.speed, run.v_cmd,
                                        y_f, x_f, run.ell])
        run.log_pos[k] = pos
        run.log_gust[k] = run.gust
        run.log_act[k] = run.active
        run.log_heard[k] = run.heard
        act = run.active
        if not np.any(act):
            return k
        if not run.use_vt and k > 0:
            _record_crossings(run, ell_prev, run.ell, t - dt)
        at_limit = (np.abs(phi_c) >= run.max_bank * (1 - 1e-9)) | (
            np.abs(aileron) >= run.aileron_limit)
        run.sat_time += np.where(act & at_limit, dt, 0.0)
        dv = np.clip((run.v_cmd - run.speed) / cfg.speed_time_constant_s,
                     -cfg.max_accel_mps2, cfg.max_accel_mps2)
        new_state = np.vstack([
            rk4_step(state[i:i + 1], aileron[i:i + 1], dt, afs[i], speed_mps=run.speed[i:i + 1],
                     wind_ne_mps=(wind_now[i:i + 1, 0], wind_now[i:i + 1, 1]))
            for i in range(n)])
        run.state = np.where(act[:, None], new_state, state)
        run.speed = np.where(act, run.speed + dv * dt, run.speed)
        if run.use_vt:
            raw = run.ell + l_dot * dt
            _record_crossings(run, run.ell, raw, t)
            run.ell = np.where(act, np.clip(raw, 0.0, path_len), run.ell)
        g = run.decay * run.gust + run.kick * noise[k % run.n_coord]
        run.gust = np.where(act[:, None], g, run.gust)
        done = act & (run.ell >= path_len - 1e-6)
        if np.any(done):
            run.finish_t[done] = t + dt
            run.finish_p[done] = run.state[done, 3:5]
            run.active = act & ~done
    return run.n_steps


def _record_crossings(run: _Run, ell0, ell1, t0: float) -> None:
    cum, n_seg = run.maps.cumulative_length_m, run.maps.n_segments
    for i in np.nonzero(run.active)[0]:
        _k._crossings(i, cum, n_seg, run.next_b, run.arrival, ell0[i], ell1[i], t0, run.dt)


def _metrics(times, xtrack, xi, active, arrival, n_seg, capture_m, sat_time, wall
             ) -> SimMetrics:
    n = xtrack.shape[1]
    cap = np.full(n, np.nan)
    sq, mx, cnt = 0.0, 0.0, 0
    for i in range(n):
        ok = np.nonzero((np.abs(xtrack[:, i]) < capture_m) & active[:, i])[0]
        if ok.size:
            cap[i] = times[ok[0]]
            sel = active[ok[0]:, i]
            y = xtrack[ok[0]:, i][sel]
            sq += float(np.sum(y * y))
            cnt += y.size
            mx = max(mx, float(np.max(np.abs(y)))) if y.size else mx
    rms = math.sqrt(sq / cnt) if cnt else math.nan
    if cnt == 0:
        mx = math.nan
    all_cap = np.nanmax(cap) if np.all(np.isfinite(cap)) else math.inf
    both = np.sum(active, axis=1) >= 2
    hi = np.max(np.where(active, xi, -np.inf), axis=1, initial=-np.inf)
    lo = np.min(np.where(active, xi, np.inf), axis=1, initial=np.inf)
    spread_t = np.where(both, hi - lo, np.nan)
    after = (times >= all_cap) & both
    coord_max = float(np.max(spread_t[after])) if np.any(after) else math.nan
    coord_final = float(spread_t[both][-1]) if np.any(both) else math.nan
    spread, spread_max = arrival_spreads(arrival, n_seg)
    sim_t = float(times[-1]) if times.size else 0.0
    return SimMetrics(rms, mx, coord_max, coord_final, spread, spread_max, cap, sat_time,
                      wall, sim_t / wall if wall > 0 else math.inf)
