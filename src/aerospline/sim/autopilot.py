"""Autopilot loops and path guidance for a 6-DOF aircraft (the JSBSim flight check).

The loops follow the usual successive-loop-closure block diagram (Beard & McLain 2012, ch. 6):

    airspeed  -> throttle              PI on true airspeed, trim feed-forward
    altitude  -> pitch  -> elevator   PI + climb-rate damping outer loop; PID + q damping inner
    bank      -> aileron              PD (+ small I) on a shaped bank reference, roll-rate
                                      damping, bank envelope with protection
    sideslip  -> rudder               PI on sideslip (turn coordination) + yaw-rate washout

and the guidance laws of :mod:`aerospline.sim._kernels` (virtual target, ArduPlane L1; the same
functions the planar simulator flies) feed the bank command. Nothing here imports JSBSim: the
loops see an :class:`AircraftState` and return :class:`Controls` in normalised surface units,
so they can be unit-tested without a simulator.

The bank envelope (``Autopilot.max_bank_rad``, the airframe's bank limit) is kept in three
ways: the command is clipped to it; the clipped command is shaped into a reference that moves
towards it at a bounded rate (first order, ``bank_ref_time_constant_s``, at most
``max_bank_ref_rate_radps``) and so never passes it, and the reference's rate is fed forward in
the damping term; and a protection term pushes the aileron back as soon as the bank predicted
``bank_protect_lead_s`` ahead (phi + lead x p) passes the envelope less
``bank_protect_margin_rad``, while the bank integrator is frozen. Roll inertia and gusts
otherwise carry the bank past a saturated command (30.6 deg at a 30 deg limit on the default
mission before the protection; bench/README.md).

Sign conventions of the controls are JSBSim's: positive aileron rolls right, positive elevator
pitches the nose down, positive rudder yaws the nose left; sideslip beta > 0 when the relative
wind comes from the right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from aerospline.errors import InputError
from aerospline.sim import _kernels as laws
from aerospline.sim.follower import (
    FollowerKind,
    L1Gains,
    VirtualTargetGains,
    vt_gains_args,
)
from aerospline.sim.path import PathTable
from aerospline.units import G_MPS2


@dataclass(frozen=True)
class AircraftState:
    """What the loops read from the flight model, SI and radians, frame of :mod:`units`.

    ``pos_ne_m`` and ``vel_ne_mps`` are ground-referenced (north, east); ``airspeed_mps`` is the
    true airspeed; ``climb_rate_mps`` is positive up.
    """

    time_s: float
    pos_ne_m: np.ndarray
    vel_ne_mps: np.ndarray
    altitude_m: float
    climb_rate_mps: float
    airspeed_mps: float
    phi_rad: float
    theta_rad: float
    psi_rad: float
    p_radps: float
    q_radps: float
    r_radps: float
    beta_rad: float


@dataclass(frozen=True)
class Controls:
    """Normalised commands: throttle in [0, 1]; elevator, aileron, rudder in [-1, 1]."""

    throttle: float
    elevator: float
    aileron: float
    rudder: float


@dataclass(frozen=True)
class AutopilotGains:
    """Gains and limits of the four loops; defaults tuned on JSBSim's J3Cub at 25-35 m/s.

    Surface gains are in normalised command per radian (or per rad/s); the outer altitude loop in
    rad of pitch per metre. ``throttle_trim`` and ``pitch_trim_rad`` are the starting values of
    the integrators (level flight at the planning speed); the loops settle without them, slower.
    The bank reference and the bank protection (normalised aileron per radian of predicted
    excess) are described in the module docstring. Underspeed protection: more than
    ``underspeed_margin_mps`` below the commanded airspeed, the pitch command is lowered by
    ``k_underspeed_rad_per_mps`` per m/s of the rest, at most ``underspeed_max_mps`` of it,
    fading out as the height lost reaches ``underspeed_height_loss_m`` (speed before altitude;
    the altitude integrator frozen).
    """

    throttle_trim: float = 0.55
    pitch_trim_rad: float = math.radians(2.0)
    elevator_trim: float = -0.05
    kp_speed_per_mps: float = 0.08
    ki_speed_per_mps_s: float = 0.04
    kp_alt_rad_per_m: float = 0.012
    ki_alt_rad_per_m_s: float = 0.001
    kd_alt_rad_per_mps: float = 0.03
    max_pitch_rad: float = math.radians(15.0)
    underspeed_margin_mps: float = 2.0
    k_underspeed_rad_per_mps: float = 0.06
    underspeed_max_mps: float = 4.0
    underspeed_height_loss_m: float = 30.0
    kp_pitch: float = 2.5
    ki_pitch_per_s: float = 1.5
    kd_pitch_s: float = 0.6
    roll_schedule_speed_mps: float = 30.0
    kp_bank: float = 5.0
    ki_bank_per_s: float = 0.3
    kd_bank_s: float = 0.5
    bank_ref_time_constant_s: float = 0.25
    max_bank_ref_rate_radps: float = math.radians(30.0)
    k_bank_protect: float = 40.0
    bank_protect_lead_s: float = 0.4
    bank_protect_margin_rad: float = math.radians(1.0)
    kp_beta: float = 2.0
    ki_beta_per_s: float = 1.0
    k_yaw_damper_s: float = 0.3
    yaw_washout_s: float = 1.0

    def __post_init__(self) -> None:
        for name, v in self.__dict__.items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                if name == "elevator_trim" and isinstance(v, (int, float)) and -1 <= v <= 1:
                    continue
                raise InputError(f"autopilot.{name}: must be a finite number >= 0, got {v!r}")


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@dataclass
class Autopilot:
    """The four loops with their integrator state; call :meth:`step` at a fixed rate.

    Integrators freeze while their output saturates (conditional integration anti-windup).
    ``max_bank_rad`` is the bank envelope (None: no envelope).
    """

    gains: AutopilotGains = field(default_factory=AutopilotGains)
    max_bank_rad: float | None = None
    _i_speed: float = 0.0
    _i_alt: float = 0.0
    _i_pitch: float = 0.0
    _i_bank: float = 0.0
    _phi_ref: float = 0.0
    _p_ref: float = 0.0
    _ref_started: bool = False
    _i_beta: float = 0.0
    _r_washed: float = 0.0
    _started: bool = False

    def reset(self) -> None:
        g = self.gains
        self._i_speed = g.throttle_trim
        self._i_alt = g.pitch_trim_rad
        self._i_pitch = g.elevator_trim
        self._i_bank = self._i_beta = self._r_washed = 0.0
        self._phi_ref = self._p_ref = 0.0
        self._started = True
        self._ref_started = False

    def step(self, s: AircraftState, *, airspeed_mps: float, altitude_m: float, bank_rad: float,
             dt_s: float) -> Controls:
        """Controls for commanded airspeed (m/s), altitude (m) and bank (rad) over ``dt_s``."""
        if not self._started:
            self.reset()
        g = self.gains
        # airspeed -> throttle
        ev = airspeed_mps - s.airspeed_mps
        thr = self._i_speed + g.kp_speed_per_mps * ev
        if 0.0 < thr < 1.0 or (thr >= 1.0 and ev < 0) or (thr <= 0.0 and ev > 0):
            self._i_speed += g.ki_speed_per_mps_s * ev * dt_s
        thr = _clip(thr, 0.0, 1.0)
        # altitude -> pitch (level-turn lift: the pitch integrator and 1/cos(phi) feed-forward)
        eh = altitude_m - s.altitude_m
        theta_c = (self._i_alt + g.kp_alt_rad_per_m * eh - g.kd_alt_rad_per_mps * s.climb_rate_mps
                   + 0.5 * g.pitch_trim_rad * (1.0 / max(math.cos(s.phi_rad), 0.5) - 1.0))
        # underspeed protection: more than a margin below the commanded airspeed, speed comes
        # before altitude (the nose is lowered, the altitude integrator frozen); bounded, and
        # fading out as the height lost reaches underspeed_height_loss_m
        under = min(ev - g.underspeed_margin_mps, g.underspeed_max_mps)
        fade = 1.0 - max(eh, 0.0) / max(g.underspeed_height_loss_m, 1e-9)
        if under > 0 and g.k_underspeed_rad_per_mps > 0 and fade > 0:
            theta_c -= g.k_underspeed_rad_per_mps * under * fade
        elif abs(theta_c) < g.max_pitch_rad:
            self._i_alt += g.ki_alt_rad_per_m_s * eh * dt_s
        theta_c = _clip(theta_c, -g.max_pitch_rad, g.max_pitch_rad)
        # pitch -> elevator (positive elevator: nose down)
        et = theta_c - s.theta_rad
        elev = self._i_pitch - (g.kp_pitch * et - g.kd_pitch_s * s.q_radps)
        if -1.0 < elev < 1.0:
            self._i_pitch -= g.ki_pitch_per_s * et * dt_s
        elev = _clip(elev, -1.0, 1.0)
        # bank -> aileron (positive: roll right): the command clipped to the envelope, shaped
        # into a reference that approaches it at a bounded rate without overshoot, tracked with
        # its rate as feed-forward
        if not self._ref_started:
            self._phi_ref, self._ref_started = s.phi_rad, True
        if self.max_bank_rad is not None:
            bank_rad = _clip(bank_rad, -self.max_bank_rad, self.max_bank_rad)
        self._p_ref = _clip((bank_rad - self._phi_ref) / max(g.bank_ref_time_constant_s, dt_s),
                            -g.max_bank_ref_rate_radps, g.max_bank_ref_rate_radps)
        self._phi_ref += self._p_ref * dt_s
        ep = self._phi_ref - s.phi_rad
        # aileron authority grows with dynamic pressure: gains tuned at roll_schedule_speed_mps
        # are scaled by (V_tuned / V)^2 (within [0.5, 2.5])
        sched = 1.0
        if g.roll_schedule_speed_mps > 0:
            sched = _clip((g.roll_schedule_speed_mps / max(s.airspeed_mps, 1.0)) ** 2, 0.5, 2.5)
        ail = sched * (g.kp_bank * ep - g.kd_bank_s * (s.p_radps - self._p_ref)) + self._i_bank
        protect = 0.0
        if self.max_bank_rad is not None:
            # bank protection: push back as soon as the bank predicted a lead time ahead
            # passes the envelope less a margin
            lim = self.max_bank_rad - g.bank_protect_margin_rad
            ahead = s.phi_rad + g.bank_protect_lead_s * s.p_radps
            if ahead > lim:
                protect = -sched * g.k_bank_protect * (ahead - lim)
            elif ahead < -lim:
                protect = -sched * g.k_bank_protect * (ahead + lim)
            ail += protect
        if -1.0 < ail < 1.0 and protect == 0.0:
            self._i_bank += g.ki_bank_per_s * ep * dt_s
        ail = _clip(ail, -1.0, 1.0)
        # sideslip -> rudder (positive rudder: nose left, raises beta); yaw damper on washed-out r
        a = dt_s / (g.yaw_washout_s + dt_s)
        self._r_washed += a * (s.r_radps - self._r_washed)
        r_hp = s.r_radps - self._r_washed
        rud = -(g.kp_beta * s.beta_rad + self._i_beta) + g.k_yaw_damper_s * r_hp
        if -1.0 < rud < 1.0:
            self._i_beta += g.ki_beta_per_s * s.beta_rad * dt_s
        rud = _clip(rud, -1.0, 1.0)
        return Controls(thr, elev, ail, rud)


# -- guidance --------------------------------------------------------------------------------

class ScalarPath:
    """Scalar lookups in one path of a :class:`PathTable` (same interpolation as
    ``PathTable.evaluate``), in plain floats: numpy's per-call overhead on size-1 arrays would
    dominate a 40 Hz loop."""

    def __init__(self, table: PathTable, index: int = 0) -> None:
        a = int(table.offset[index])
        m = int(table.count[index])
        self.h = table.spacing_m
        self.length_m = float(table.length_m[index])
        self.count = m
        self._n = table.pos_ne_m[a:a + m + 1, 0].tolist()
        self._e = table.pos_ne_m[a:a + m + 1, 1].tolist()
        self._psi = table.psi_rad[a:a + m + 1].tolist()
        self._k = table.kappa_per_m[a:a + m + 1].tolist()

    def evaluate(self, length_m: float) -> tuple[float, float, float, float]:
        """(north m, east m, psi_T rad, kappa 1/m) at ``length_m`` (clamped to [0, L])."""
        ell = min(max(length_m, 0.0), self.length_m)
        h = self.h
        j = min(int(ell / h), self.count - 1)
        s0 = j * h
        dl = min((j + 1) * h, self.length_m) - s0
        t = (ell - s0) / dl
        psi0, psi1 = self._psi[j], self._psi[j + 1]
        psi = psi0 + t * (psi1 - psi0)
        kappa = self._k[j] + t * (self._k[j + 1] - self._k[j])
        t2 = t * t
        t3 = t2 * t
        h00, h10, h01, h11 = 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t, -2 * t3 + 3 * t2, t3 - t2
        n = (h00 * self._n[j] + h01 * self._n[j + 1]
             + dl * (h10 * math.cos(psi0) + h11 * math.cos(psi1)))
        e = (h00 * self._e[j] + h01 * self._e[j + 1]
             + dl * (h10 * math.sin(psi0) + h11 * math.sin(psi1)))
        return n, e, psi, kappa


def _errors(pn: float, pe: float, chi: float, rn: float, re: float, psi_t: float):
    """Scalar follower.path_errors: x_F, y_F (m), psi_e (rad)."""
    c, s = math.cos(psi_t), math.sin(psi_t)
    dn, de = pn - rn, pe - re
    return c * dn + s * de, -s * dn + c * de, laws.wrap(chi - psi_t)


class Guidance:
    """A guidance law on one path: ``bank(state, dt) -> phi_c`` (rad), clipped to the limit.

    ``s_m`` is the law's arc-length state (virtual target, or the closest point for L1). Both
    laws run on the ground velocity (course chi, speed V_g), as in follower.py.
    """

    kind: FollowerKind

    def __init__(self, table: PathTable, max_bank_rad: float) -> None:
        if table.n_paths != 1:
            raise InputError(f"table: must hold exactly one path, got {table.n_paths}")
        self.table = table
        self.path = ScalarPath(table)
        self.max_bank_rad = float(max_bank_rad)
        self.length_m = self.path.length_m
        self.s_m: float | None = None

    def start(self, s: AircraftState) -> None:
        self.s_m = float(self.table.project(s.pos_ne_m[None, :])[0])

    @property
    def finished(self) -> bool:
        return self.s_m is not None and self.s_m >= self.length_m - 1e-6

    def bank(self, s: AircraftState, dt_s: float) -> float:  # pragma: no cover - interface
        raise NotImplementedError


class VirtualTargetGuidance(Guidance):
    """Virtual-target path following (follower.virtual_target_law) with l integrated here."""

    kind = FollowerKind.VIRTUAL_TARGET

    def __init__(self, table: PathTable, max_bank_rad: float,
                 gains: VirtualTargetGains | None = None) -> None:
        super().__init__(table, max_bank_rad)
        self.gains = gains or VirtualTargetGains()
        self._gains = vt_gains_args(self.gains)

    def bank(self, s: AircraftState, dt_s: float) -> float:
        if self.s_m is None:
            self.start(s)
        rn, re, psi_t, kappa = self.path.evaluate(self.s_m)
        vn, ve = float(s.vel_ne_mps[0]), float(s.vel_ne_mps[1])
        vg = math.hypot(vn, ve)
        chi = math.atan2(ve, vn)
        x_f, y_f, psi_e = _errors(float(s.pos_ne_m[0]), float(s.pos_ne_m[1]), chi, rn, re, psi_t)
        l_dot, r_c = laws.vt_law(x_f, y_f, psi_e, kappa, vg, *self._gains)
        self.s_m = min(self.s_m + max(l_dot, 0.0) * dt_s, self.length_m)
        return laws.bank_from_course_rate(r_c, vg, chi, s.psi_rad, self.max_bank_rad)


class L1Guidance(Guidance):
    """ArduPlane-style L1 guidance (follower.l1_lateral_accel): phi_c = atan(a / g).

    The reference point is the path point at distance L1 from the aircraft ahead of the closest
    point s*: first s* + sqrt(L1^2 - y^2), then two secant corrections so the chord is L1; past
    the end of the path it continues along the final tangent.
    """

    kind = FollowerKind.L1

    def __init__(self, table: PathTable, max_bank_rad: float, gains: L1Gains | None = None
                 ) -> None:
        super().__init__(table, max_bank_rad)
        self.gains = gains or L1Gains(period_s=10.0, damping=0.75)

    def bank(self, s: AircraftState, dt_s: float) -> float:
        if self.s_m is None:
            self.start(s)
        pn, pe = float(s.pos_ne_m[0]), float(s.pos_ne_m[1])
        for _ in range(2):  # closest point, tracked from the previous one
            qn, qe, psi_t, _k = self.path.evaluate(self.s_m)
            along = (pn - qn) * math.cos(psi_t) + (pe - qe) * math.sin(psi_t)
            self.s_m = min(max(self.s_m + along, 0.0), self.length_m)
        qn, qe, psi_t, _k = self.path.evaluate(self.s_m)
        vn, ve = float(s.vel_ne_mps[0]), float(s.vel_ne_mps[1])
        vg = math.hypot(vn, ve)
        chi = math.atan2(ve, vn)
        _x, y_f, psi_e = _errors(pn, pe, chi, qn, qe, psi_t)
        l1 = laws.l1_length(vg, self.gains.period_s, self.gains.damping)
        s_ref = self.s_m + math.sqrt(max(l1 * l1 - y_f * y_f, 0.0))
        for _ in range(2):
            rn, re, psi_r, _k = self.path.evaluate(s_ref)
            over = max(s_ref - self.length_m, 0.0)
            rn, re = rn + over * math.cos(psi_r), re + over * math.sin(psi_r)
            s_ref += l1 - math.hypot(rn - pn, re - pe)
        rn, re, psi_r, _k = self.path.evaluate(s_ref)
        over = max(s_ref - self.length_m, 0.0)
        rn, re = rn + over * math.cos(psi_r), re + over * math.sin(psi_r)
        a = laws.l1_accel(vg, chi, y_f, psi_e, math.atan2(re - pe, rn - pn), l1,
                          self.gains.damping)
        return _clip(math.atan(a / G_MPS2), -self.max_bank_rad, self.max_bank_rad)


def make_guidance(kind: FollowerKind, table: PathTable, max_bank_rad: float, *,
                  vt_gains: VirtualTargetGains | None = None,
                  l1_gains: L1Gains | None = None) -> Guidance:
    """The guidance law of ``kind`` on ``table`` (one path); None gains: the laws' defaults."""
    if kind is FollowerKind.VIRTUAL_TARGET:
        return VirtualTargetGuidance(table, max_bank_rad, vt_gains)
    if kind is FollowerKind.L1:
        return L1Guidance(table, max_bank_rad, l1_gains)
    raise InputError(f"follower: must be one of {[k.value for k in FollowerKind]}, got {kind!r}")
