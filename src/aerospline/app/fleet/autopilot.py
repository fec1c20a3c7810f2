"""The simulated aircraft as a fixed-wing autopilot in guided mode (``aerospline autopilot``).

The guided-mode logic (:class:`GuidedAircraft`) flies an aircraft model through one interface,
:class:`AircraftModel` (hold a bank and an airspeed command for one step, report the state as
:class:`aerospline.sim.autopilot.AircraftState`), in the mission's mean wind plus first-order
Gauss-Markov gusts:

- :class:`PlanarModel` (``--aircraft model``, default): the planar model of Eqs. 1-5
  (RK4, the scalar twin of :func:`aerospline.model.dynamics.rk4_step` that the team simulator
  steps, ``sim._kernels.rk4``) with the second-order roll loop of
  :func:`aerospline.sim.follower.roll_loop` (bank command -> aileron, Eq. 1; its kernel
  ``sim._kernels.roll_aileron``) and a
  first-order, rate-limited airspeed loop (the speed loop of the team simulator), at the
  mission's constant altitude;
- :class:`aerospline.sim.jsbsim_backend.JSBSimFlight` (``--aircraft jsbsim``): JSBSim's 6-DOF
  model of the airframe (the backend of ``aerospline fly``, with its loops and bank envelope),
  holding the mission's altitude with its own pitch and throttle loops.

Towards its companion computer it behaves as ArduPlane does in GUIDED mode:

- ``SET_ATTITUDE_TARGET``: the roll of the quaternion (ZYX Euler angles) is the bank target,
  clipped to the airframe's bank limit; pitch, rates and thrust are ignored (the model flies at
  constant altitude). A message whose type mask sets ATTITUDE_IGNORE is ignored.
- ``COMMAND_LONG`` ``MAV_CMD_DO_CHANGE_SPEED``: param1 0 (airspeed) or 1 (ground speed, taken as
  airspeed as ArduPlane does without a ground-speed controller), param2 the speed, m/s; accepted
  inside the airframe's speed band, otherwise ``MAV_RESULT_DENIED``; -1 or 0 leaves the speed
  unchanged. Every COMMAND_LONG is answered with COMMAND_ACK.
- Guided timeout: without a fresh attitude target for ``guided_timeout_s`` (1 s of mission
  time) it loiters where it is, on a right-hand circle of radius 1.5 r_min at the top of the
  speed band, entered tangentially from the current position and heading, until a target comes.

It sends HEARTBEAT (MAV_TYPE_FIXED_WING; custom mode 15, ArduPlane's GUIDED, or 12, LOITER),
GLOBAL_POSITION_INT, LOCAL_POSITION_NED (the mission's local frame), ATTITUDE and VFR_HUD at the
rates of :class:`TelemetryRates` to its companion (signed link) and, plain, to a ground-control
program. ``time_boot_ms`` of every message is the mission time in milliseconds.

The aircraft is stepped on mission time (``dt_s`` steps, catching up to the clock), so its flight
does not depend on how the process is scheduled, only on the commands and when they arrive.
"""

from __future__ import annotations

import csv
import math
import signal
import time
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Protocol

import numpy as np

from aerospline.app.fleet.clock import MissionClock
from aerospline.app.fleet.profiling import profiled
from aerospline.errors import InputError
from aerospline.io.geodesy import PointToGeodetic
from aerospline.io.mavlink import Link, write_link_json
from aerospline.io.mavlink import generated as mavlink
from aerospline.mission.spec import GeoOrigin
from aerospline.model.airframe import Airframe
from aerospline.sim import _kernels as laws
from aerospline.sim.autopilot import AircraftState
from aerospline.sim.follower import (
    RollLoopGains,
    VirtualTargetGains,
    bank_command,
    path_errors,
    virtual_target_law,
)
from aerospline.sim.simulate import WindModel
from aerospline.units import G_MPS2

#: ArduPlane's custom-mode numbers reported in HEARTBEAT.
CUSTOM_MODE_GUIDED = 15
CUSTOM_MODE_LOITER = 12
#: Component id of the autopilot (MAV_COMP_ID_AUTOPILOT1).
COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
_BASE_MODE = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
              | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
_ATTITUDE_IGNORE = 128  # ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE


@dataclass(frozen=True)
class TelemetryRates:
    """Telemetry rates, Hz: mission time for the state messages, wall time for the heartbeat."""

    position_hz: float = 10.0  # GLOBAL_POSITION_INT and LOCAL_POSITION_NED
    attitude_hz: float = 10.0  # ATTITUDE
    vfr_hud_hz: float = 4.0  # VFR_HUD
    heartbeat_hz: float = 1.0  # HEARTBEAT, wall clock (liveness for ground programs)


class AircraftKind(StrEnum):
    """The aircraft model an autopilot flies."""

    MODEL = "model"  # the planar Eqs. 1-5 model
    JSBSIM = "jsbsim"  # JSBSim's 6-DOF model (sim.jsbsim_backend)


def bank_from_quaternion(q) -> float:
    """Roll angle, rad, of the attitude quaternion ``q`` = (w, x, y, z) (ZYX Euler)."""
    w, x, y, z = (float(v) for v in q)
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))


def quaternion_from_euler(roll_rad: float, pitch_rad: float = 0.0, yaw_rad: float = 0.0):
    """(w, x, y, z) of ZYX Euler angles, rad."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


class AircraftModel(Protocol):
    """What :class:`GuidedAircraft` flies: the planar model or JSBSim, one interface.

    ``dt_s`` is the step; ``state`` the current state (ground velocity, true airspeed,
    attitude and body rates, altitude); ``step`` holds the commands for one step; ``close``
    frees what the model holds.
    """

    dt_s: float
    state: AircraftState

    def step(self, bank_cmd_rad: float, airspeed_cmd_mps: float) -> AircraftState: ...

    def close(self) -> None: ...


class PlanarModel:
    """Eqs. 1-5 with the roll loop and a first-order, rate-limited airspeed loop, in gusts.

    ``x0`` is the Eq. 6 state ``p, phi, psi, north, east`` (rad/s, rad, rad, m, m); the model
    flies at the constant ``altitude_m``.
    """

    def __init__(self, airframe: Airframe, x0, airspeed_mps: float, *,
                 wind: WindModel | None = None, seed: int = 0, dt_s: float = 0.05,
                 altitude_m: float = 0.0, speed_time_constant_s: float = 2.0,
                 max_accel_mps2: float = 1.5, roll_gains: RollLoopGains | None = None) -> None:
        self.airframe = airframe
        self.x = np.asarray(x0, dtype=float).copy()
        self.airspeed_mps = float(airspeed_mps)
        self.wind = wind or WindModel()
        self.dt_s = float(dt_s)
        self.altitude_m = float(altitude_m)
        self.speed_time_constant_s = speed_time_constant_s
        self.max_accel_mps2 = max_accel_mps2
        self.roll_gains = roll_gains or RollLoopGains()
        self._rng = np.random.default_rng(seed)
        self.gust_ne_mps = np.zeros(2)
        self._decay = math.exp(-self.dt_s / self.wind.gust_time_constant_s)
        self._kick = self.wind.gust_std_mps * math.sqrt(1.0 - self._decay**2)
        self._t = 0.0
        # the simulator's scalar kernels (sim._kernels: roll_aileron, rk4) on a (1, 5) state
        g, af = self.roll_gains, airframe
        self._roll_args = (g.omega_radps, g.zeta, af.roll_damping_per_s, af.roll_control_per_s,
                           af.max_aileron_radps, af.max_bank_rad,
                           *laws.envelope_rates(af.roll_time_constant_s,
                                                af.max_roll_rate_radps, g.omega_radps))
        self._x2 = self.x.reshape(1, 5)
        self.x = self._x2[0]
        # load (or compile) both kernels now, not at the first step of the loop
        laws.roll_aileron(0.0, 0.0, 0.0, *self._roll_args)
        laws.rk4(self._x2.copy(), 0, 0.0, float(airspeed_mps), af.roll_damping_per_s,
                 af.roll_control_per_s, 0.0, 0.0, self.dt_s)
        self.state = self._state()

    @property
    def wind_now_ne_mps(self) -> np.ndarray:
        return np.asarray(self.wind.mean_ne_mps, dtype=float) + self.gust_ne_mps

    def _state(self) -> AircraftState:
        p, phi, psi = self.x[0], self.x[1], self.x[2]
        v = self.airspeed_mps
        vel = v * np.array([math.cos(psi), math.sin(psi)]) + self.wind_now_ne_mps
        return AircraftState(time_s=self._t, pos_ne_m=self.x[3:5].copy(), vel_ne_mps=vel,
                             altitude_m=self.altitude_m, climb_rate_mps=0.0, airspeed_mps=v,
                             phi_rad=float(phi), theta_rad=0.0, psi_rad=float(psi),
                             p_radps=float(p), q_radps=0.0,
                             r_radps=G_MPS2 * math.tan(phi) / v,  # Eq. 3
                             beta_rad=0.0)

    def step(self, bank_cmd_rad: float, airspeed_cmd_mps: float) -> AircraftState:
        dt, af = self.dt_s, self.airframe
        aileron = laws.roll_aileron(float(bank_cmd_rad), float(self.x[1]), float(self.x[0]),
                                    *self._roll_args)
        w = self.wind_now_ne_mps
        laws.rk4(self._x2, 0, aileron, self.airspeed_mps, af.roll_damping_per_s,
                 af.roll_control_per_s, float(w[0]), float(w[1]), dt)
        dv = (airspeed_cmd_mps - self.airspeed_mps) / self.speed_time_constant_s
        dv = min(max(dv, -self.max_accel_mps2), self.max_accel_mps2)
        self.airspeed_mps += dv * dt
        if self._kick > 0:
            self.gust_ne_mps = self._decay * self.gust_ne_mps + \
                self._kick * self._rng.standard_normal(2)
        self._t += dt
        self.state = self._state()
        return self.state

    def close(self) -> None:
        pass


def make_aircraft_model(kind: AircraftKind, airframe: Airframe, *, start_ne_m,
                        heading_rad: float, altitude_m: float, wind: WindModel,
                        seed: int = 0) -> AircraftModel:
    """The model of ``kind`` at the start pose, flying the airframe's planning speed."""
    kind = AircraftKind(kind)
    if kind is AircraftKind.MODEL:
        x0 = [0.0, 0.0, heading_rad, float(start_ne_m[0]), float(start_ne_m[1])]
        return PlanarModel(airframe, x0, airframe.speed_mps, wind=wind, seed=seed,
                           altitude_m=altitude_m)
    from aerospline.sim.jsbsim_backend import JSBSimFlight, aircraft_config, jsbsim_model_for

    if not (math.isfinite(altitude_m) and altitude_m >= 50.0):
        raise InputError(f"MISSION.altitude_m: must be >= 50 m to fly JSBSim, got {altitude_m!r}")
    cfg = aircraft_config(jsbsim_model_for(airframe), airframe=airframe)
    return JSBSimFlight(cfg, start_ne_m=start_ne_m, heading_rad=heading_rad,
                        airspeed_mps=airframe.speed_mps, altitude_m=altitude_m, wind=wind,
                        seed=seed)


class GuidedAircraft:
    """Guided-mode logic on an aircraft model, stepped on mission time; no I/O.

    Holds the bank and airspeed targets (clipped to the airframe's bank limit, accepted inside
    its speed band), the guided timeout and the loiter; ``model`` flies them.
    """

    def __init__(self, airframe: Airframe, model: AircraftModel, *,
                 loiter_guidance_period_s: float = 0.1, guided_timeout_s: float = 1.0,
                 loiter_gains: VirtualTargetGains | None = None) -> None:
        self.airframe = airframe
        self.model = model
        self.dt_s = float(model.dt_s)
        # the loiter's guidance runs every loiter_guidance_period_s, held in between
        self.loiter_guidance_steps = max(1, int(round(loiter_guidance_period_s / self.dt_s)))
        self.guided_timeout_s = guided_timeout_s
        self.loiter_gains = loiter_gains or VirtualTargetGains()
        self.step_index = 0
        self.airspeed_cmd_mps = float(model.state.airspeed_mps)
        self.bank_cmd_rad = 0.0
        self.last_target_s = -math.inf
        self.loitering = False
        self.loiter_center_ne_m = np.zeros(2)
        self.loiter_radius_m = 1.5 * self.airframe.turn_radius_at(self.airframe.max_speed_mps)
        self.targets_received = 0
        self._phi_cmd_now = 0.0
        self._loiter_phi = 0.0
        self._loiter_fresh = False

    # -- commands ---------------------------------------------------------------------------
    def set_bank_target(self, bank_rad: float) -> None:
        """A fresh bank target (clipped to the bank limit) at the current mission time."""
        if not math.isfinite(bank_rad):
            return
        lim = self.airframe.max_bank_rad
        self.bank_cmd_rad = min(max(bank_rad, -lim), lim)
        self.last_target_s = self.time_s
        self.targets_received += 1
        self.loitering = False

    def set_airspeed(self, airspeed_mps: float) -> bool:
        """Airspeed command, m/s; False (unchanged) outside the speed band."""
        af = self.airframe
        if not (math.isfinite(airspeed_mps)
                and af.min_speed_mps <= airspeed_mps <= af.max_speed_mps):
            return False
        self.airspeed_cmd_mps = float(airspeed_mps)
        return True

    # -- derived ----------------------------------------------------------------------------
    @property
    def pose(self) -> AircraftState:
        """The model's current state."""
        return self.model.state

    @property
    def airspeed_mps(self) -> float:
        return float(self.model.state.airspeed_mps)

    @property
    def ground_velocity_ne_mps(self) -> np.ndarray:
        return np.asarray(self.model.state.vel_ne_mps, dtype=float)

    @property
    def pos_ne_m(self) -> np.ndarray:
        return np.asarray(self.model.state.pos_ne_m, dtype=float).copy()

    @property
    def heading_rate_radps(self) -> float:
        return float(self.model.state.r_radps)

    # -- loiter -----------------------------------------------------------------------------
    def _enter_loiter(self) -> None:
        psi = self.pose.psi_rad
        right = np.array([math.cos(psi + math.pi / 2), math.sin(psi + math.pi / 2)])
        self.loiter_center_ne_m = self.pos_ne_m + self.loiter_radius_m * right
        self.loitering = True

    def _loiter_bank(self) -> float:
        """Bank command of the virtual-target law on the clockwise loiter circle (closest
        point as the reference, curvature 1/R)."""
        pos = self.pos_ne_m
        d = pos - self.loiter_center_ne_m
        theta = math.atan2(d[1], d[0])
        ref = self.loiter_center_ne_m + self.loiter_radius_m * np.array(
            [math.cos(theta), math.sin(theta)])
        psi_t = theta + math.pi / 2
        vel = self.ground_velocity_ne_mps
        course = math.atan2(vel[1], vel[0])
        vg = float(np.hypot(vel[0], vel[1]))
        x_f, y_f, psi_e = path_errors(pos[None, :], np.array([course]), ref[None, :],
                                      np.array([psi_t]))
        _, r_c = virtual_target_law(0.0 * x_f, y_f, psi_e, 1.0 / self.loiter_radius_m, vg,
                                    self.loiter_gains)
        return float(bank_command(r_c, vg, course, self.pose.psi_rad,
                                  self.airframe.max_bank_rad)[0])

    # -- integration ------------------------------------------------------------------------
    def step(self) -> None:
        """Advance by ``dt_s``: guided timeout, then the model under the bank target (or the
        loiter's) and the airspeed target."""
        if not self.loitering and self.time_s - self.last_target_s > self.guided_timeout_s:
            self._enter_loiter()
        if self.loitering:
            if self.step_index % self.loiter_guidance_steps == 0 or not self._loiter_fresh:
                self._loiter_phi = self._loiter_bank()
                self._loiter_fresh = True
            phi_c = self._loiter_phi
        else:
            self._loiter_fresh = False
            phi_c = self.bank_cmd_rad
        self._phi_cmd_now = phi_c
        self.model.step(phi_c, self.airspeed_cmd_mps)
        self.step_index += 1

    @property
    def time_s(self) -> float:
        """Mission time of the state, s (``step_index`` x ``dt_s``)."""
        return self.step_index * self.dt_s

    def advance_to(self, mission_s: float, max_steps: int) -> int:
        """Step until the next step would pass ``mission_s`` (at most ``max_steps``)."""
        n = 0
        while n < max_steps and self.time_s + self.dt_s <= mission_s + 1e-9:
            self.step()
            n += 1
        return n

    def close(self) -> None:
        self.model.close()


# -- the program ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class AutopilotSetup:
    """Everything ``aerospline autopilot`` needs, already checked."""

    vehicle_id: str
    system_id: int
    airframe: Airframe
    start_ne_m: tuple[float, float]
    start_heading_rad: float
    altitude_m: float
    origin: GeoOrigin
    wind: WindModel
    clock: MissionClock
    key: bytes
    listen: tuple[str, int]
    companion: tuple[str, int] | None
    gcs: tuple[str, int] | None
    out_dir: Path
    seed: int = 0
    duration_s: float | None = None
    rates: TelemetryRates = field(default_factory=TelemetryRates)
    loss: float = 0.0
    outages: tuple[tuple[float, float], ...] = ()
    aircraft: AircraftKind = AircraftKind.MODEL


class _Schedule:
    """Next due times of one periodic message."""

    def __init__(self, period_s: float) -> None:
        self.period = period_s
        self.next = -math.inf

    def due(self, t: float) -> bool:
        if t + 1e-9 >= self.next:
            self.next = t + self.period if self.next == -math.inf else \
                max(self.next + self.period, t - self.period)
            return True
        return False


class AutopilotProgram:
    """The autopilot process: the aircraft, its companion link and its ground-control stream."""

    def __init__(self, setup: AutopilotSetup) -> None:
        s = self.setup = setup
        model = make_aircraft_model(s.aircraft, s.airframe, start_ne_m=s.start_ne_m,
                                    heading_rad=s.start_heading_rad, altitude_m=s.altitude_m,
                                    wind=s.wind, seed=s.seed)
        self.aircraft = GuidedAircraft(s.airframe, model)
        self.links: list[Link] = []
        self.companion = Link(
            f"{s.vehicle_id}:autopilot<-companion", local=s.listen,
            peers=[s.companion] if s.companion else [], key=s.key, system_id=s.system_id,
            component_id=COMPONENT_ID, link_id=1, learn_peers=True, loss=s.loss,
            outages=s.outages, clock=s.clock.now, seed=s.seed + 101)
        self.links.append(self.companion)
        self.gcs = None
        if s.gcs is not None:
            self.gcs = Link(f"{s.vehicle_id}:autopilot->gcs", peers=[s.gcs], key=None,
                            system_id=s.system_id, component_id=COMPONENT_ID, learn_peers=False)
            self.links.append(self.gcs)
        self._sched = {
            "position": _Schedule(1.0 / s.rates.position_hz),
            "attitude": _Schedule(1.0 / s.rates.attitude_hz),
            "vfr_hud": _Schedule(1.0 / s.rates.vfr_hud_hz),
        }
        self._next_heartbeat_wall = 0.0
        self._geo = None  # (altitude, its PointToGeodetic): JSBSim's altitude varies
        self._stop = False
        self.late_max_s = 0.0
        s.out_dir.mkdir(parents=True, exist_ok=True)
        self._track_f = open(s.out_dir / f"{s.vehicle_id}_autopilot.csv", "w", newline="",  # noqa: SIM115
                             encoding="utf-8")
        self._track = csv.writer(self._track_f)
        self._track.writerow(["time_s", "north_m", "east_m", "heading_deg", "bank_deg",
                              "bank_cmd_deg", "airspeed_mps", "airspeed_cmd_mps", "mode",
                              "altitude_m"])
        self._last_flush = time.monotonic()

    # -- messages out -----------------------------------------------------------------------
    def _time_ms(self) -> int:
        return max(0, int(round(self.aircraft.time_s * 1000.0))) & 0xFFFFFFFF

    def _broadcast(self, msg) -> None:
        for ln in self.links:
            if ln.peers:
                ln.send(msg)

    def heartbeat(self):
        mode = CUSTOM_MODE_LOITER if self.aircraft.loitering else CUSTOM_MODE_GUIDED
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_GENERIC, _BASE_MODE, mode,
            mavlink.MAV_STATE_ACTIVE, 3)

    def position_messages(self):
        a, s = self.aircraft, self.setup
        st = a.pose
        alt = float(st.altitude_m)
        if self._geo is None or self._geo[0] != alt:
            self._geo = (alt, PointToGeodetic(s.origin, altitude_m=alt))
        lat, lon = self._geo[1](st.pos_ne_m[0], st.pos_ne_m[1])
        vel = a.ground_velocity_ne_mps
        hdg = int(round(math.degrees(st.psi_rad) * 100.0)) % 36000
        amsl_mm = int(round((s.origin.height_m + alt) * 1000.0))
        vz = -float(st.climb_rate_mps)  # NED: positive down
        return [
            mavlink.MAVLink_global_position_int_message(
                self._time_ms(), int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                amsl_mm, int(round(alt * 1000.0)), int(round(vel[0] * 100.0)),
                int(round(vel[1] * 100.0)), int(round(vz * 100.0)), hdg),
            mavlink.MAVLink_local_position_ned_message(
                self._time_ms(), float(st.pos_ne_m[0]), float(st.pos_ne_m[1]), -alt,
                float(vel[0]), float(vel[1]), vz),
        ]

    def attitude_message(self):
        st = self.aircraft.pose
        yaw = (st.psi_rad + math.pi) % (2 * math.pi) - math.pi
        return mavlink.MAVLink_attitude_message(self._time_ms(), float(st.phi_rad),
                                                float(st.theta_rad), float(yaw),
                                                float(st.p_radps), float(st.q_radps),
                                                float(st.r_radps))

    def vfr_hud_message(self):
        a, s = self.aircraft, self.setup
        st = a.pose
        vg = float(np.hypot(*a.ground_velocity_ne_mps))
        hdg = int(round(math.degrees(st.psi_rad))) % 360
        af = s.airframe
        thr = int(round(100.0 * (a.airspeed_mps - af.min_speed_mps * 0.5)
                        / max(af.max_speed_mps - af.min_speed_mps * 0.5, 1e-6)))
        return mavlink.MAVLink_vfr_hud_message(float(a.airspeed_mps), vg, hdg,
                                               min(max(thr, 0), 100),
                                               float(s.origin.height_m + st.altitude_m),
                                               float(st.climb_rate_mps))

    def _telemetry(self) -> None:
        t = self.aircraft.time_s
        if self._sched["position"].due(t):
            for m in self.position_messages():
                self._broadcast(m)
            self._log()
        if self._sched["attitude"].due(t):
            self._broadcast(self.attitude_message())
        if self._sched["vfr_hud"].due(t):
            self._broadcast(self.vfr_hud_message())
        now = time.monotonic()
        if now >= self._next_heartbeat_wall:
            self._next_heartbeat_wall = now + 1.0 / self.setup.rates.heartbeat_hz
            self._broadcast(self.heartbeat())

    def _log(self) -> None:
        a = self.aircraft
        st = a.pose
        self._track.writerow([f"{a.time_s:.3f}", f"{st.pos_ne_m[0]:.3f}", f"{st.pos_ne_m[1]:.3f}",
                              f"{math.degrees(st.psi_rad) % 360:.3f}",
                              f"{math.degrees(st.phi_rad):.3f}",
                              f"{math.degrees(a._phi_cmd_now):.3f}", f"{a.airspeed_mps:.3f}",
                              f"{a.airspeed_cmd_mps:.3f}",
                              "loiter" if a.loitering else "guided", f"{st.altitude_m:.3f}"])
        if time.monotonic() - self._last_flush > 0.5:
            self._track_f.flush()
            self._last_flush = time.monotonic()

    # -- messages in ------------------------------------------------------------------------
    def _for_us(self, msg) -> bool:
        tgt = getattr(msg, "target_system", 0)
        return tgt in (0, self.setup.system_id)

    def handle(self, msg, link: Link) -> None:
        """Act on one accepted message; the ground-control stream cannot fly the aircraft."""
        kind = msg.get_type()
        trusted = link is self.companion
        if kind == "SET_ATTITUDE_TARGET" and trusted and self._for_us(msg):
            if not msg.type_mask & _ATTITUDE_IGNORE:
                self.aircraft.set_bank_target(bank_from_quaternion(msg.q))
        elif kind == "COMMAND_LONG" and self._for_us(msg):
            result = mavlink.MAV_RESULT_UNSUPPORTED
            if msg.command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
                if not trusted:
                    result = mavlink.MAV_RESULT_DENIED
                elif msg.param2 in (-1.0, 0.0) and int(msg.param1) in (0, 1):
                    result = mavlink.MAV_RESULT_ACCEPTED  # speed unchanged
                elif int(msg.param1) in (0, 1):
                    ok = self.aircraft.set_airspeed(float(msg.param2))
                    result = mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_DENIED
            ack = mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0,
                                                      msg.get_srcSystem(),
                                                      msg.get_srcComponent())
            link.send(ack)

    # -- loop -------------------------------------------------------------------------------
    def stop(self, *_args) -> None:
        self._stop = True

    def run(self) -> dict:
        """Fly until the duration (mission s) is reached or :meth:`stop` is called."""
        with profiled(self.setup.out_dir, f"{self.setup.vehicle_id}_autopilot"):
            return self._run()

    def _run(self) -> dict:
        s, a = self.setup, self.aircraft
        clock = s.clock
        a.step_index = max(0, math.floor(clock.now() / a.dt_s))
        max_steps = max(10, int(1.0 / a.dt_s))  # per pass: links are read in between
        wall_step = a.dt_s / clock.time_scale
        caught_up = False
        try:
            while not self._stop:
                now = clock.now()
                if s.duration_s is not None and a.time_s >= s.duration_s - 0.5 * a.dt_s:
                    break
                target = now if s.duration_s is None else min(now, s.duration_s)
                n = 0
                while a.time_s + a.dt_s <= target + 1e-9 and n < max_steps and not self._stop:
                    a.step()
                    n += 1
                    self._telemetry()
                    for ln in self.links:
                        for m in ln.poll(0.0, max_datagrams=50):
                            self.handle(m, ln)
                # how far the aircraft trails the clock after a pass, counted once it first
                # caught up (the start-up before the first step is not lateness)
                behind = target - a.time_s - a.dt_s
                if behind <= 0:
                    caught_up = True
                if caught_up:
                    self.late_max_s = max(self.late_max_s, behind)
                timeout = max(0.0, clock.wall_at(a.time_s + a.dt_s) - time.time())
                self._wait(min(timeout, wall_step, 0.05))
        finally:
            self.close()
        return self.summary()

    def _wait(self, timeout_s: float) -> None:
        import select

        if timeout_s <= 0:
            return
        ready, _, _ = select.select(self.links, [], [], timeout_s)
        for ln in ready:
            for m in ln.poll(0.0, max_datagrams=200):
                self.handle(m, ln)

    def summary(self) -> dict:
        a = self.aircraft
        return {"vehicle": self.setup.vehicle_id, "aircraft": self.setup.aircraft.value,
                "mission_time_s": round(a.time_s, 3),
                "targets_received": a.targets_received, "loitering": a.loitering,
                "late_max_s": round(self.late_max_s, 3),
                "links": {ln.counters.name: ln.counters.as_dict() for ln in self.links}}

    def close(self) -> None:
        if self._track_f.closed:
            return
        self._track_f.close()
        self.aircraft.close()
        write_link_json(self.setup.out_dir / f"{self.setup.vehicle_id}_autopilot_link.json",
                        self.links)
        for ln in self.links:
            ln.close()


def install_signal_handlers(program: AutopilotProgram) -> None:
    """SIGTERM and SIGINT end the loop cleanly (the outputs are written)."""
    signal.signal(signal.SIGTERM, program.stop)
    signal.signal(signal.SIGINT, program.stop)

