"""Independent flight check: fly aerospline trajectories in JSBSim's 6-DOF model.

Only this module imports :mod:`jsbsim` (inside functions), so the rest of the package imports
without it. The loops and guidance are aerospline's own (:mod:`aerospline.sim.autopilot`);
JSBSim supplies the aircraft: nonlinear aerodynamics, engine and propeller, inertia, wind and
turbulence.

How a flight is set up (the pitfalls measured on JSBSim 1.3.3):

- the C++ banner goes to file descriptor 1: it is redirected to /dev/null while the executive is
  built and the model loaded; output directives are pointed at a temporary folder and disabled;
- the initial state is given as attitude plus the *ground* velocity (air velocity + wind) through
  ``ic/vn-fps``/``ic/ve-fps``, because ``ic/vw-*`` is read-only and ``run_ic()`` zeroes
  ``atmosphere/wind-*``; the wind is written after ``run_ic()``;
- there is no JSBSim trim: the loops start from trim guesses and settle in the capture window;
- JSBSim is in feet, knots and pounds; positions come from geodetic latitude/longitude around an
  origin on the equator, mapped to (north, east) metres with the local radii at the flight
  altitude (agrees with pymap3d's NED to centimetres over kilometres; tests).

Properties an aircraft needs (``--jsbsim-root DIR --aircraft NAME``, model file
``DIR/aircraft/NAME/NAME.xml``):
inputs ``fcs/throttle-cmd-norm``, ``fcs/mixture-cmd-norm``, ``fcs/elevator-cmd-norm``,
``fcs/aileron-cmd-norm``, ``fcs/rudder-cmd-norm``, ``propulsion/set-running`` (piston or
electric engine, one or more); outputs JSBSim always defines (``velocities/vt-fps``,
``velocities/v-north-fps``, ``velocities/v-east-fps``, ``velocities/v-down-fps``,
``velocities/p-rad_sec``, ``q-rad_sec``, ``r-rad_sec``, ``attitude/phi-rad``, ``theta-rad``,
``psi-rad``, ``aero/beta-rad``, ``position/h-sl-ft``, ``position/lat-geod-rad``,
``position/long-gc-rad``). Controls must follow JSBSim's sign convention (positive aileron rolls
right, positive elevator pitches down, positive rudder yaws left). :class:`AircraftConfig` holds
the trim guesses and limits; the J3Cub's come from ``tools/identify_j3cub.py``.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aerospline.coordination.consensus import ConsensusGains
from aerospline.coordination.maps import CoordinationMaps
from aerospline.errors import InfeasibleError, InputError
from aerospline.model.airframe import Airframe, airframe_preset
from aerospline.sim._kernels import _crossings
from aerospline.sim.autopilot import (
    AircraftState,
    Autopilot,
    AutopilotGains,
    Controls,
    Guidance,
    make_guidance,
)
from aerospline.sim.follower import FollowerKind, L1Gains, VirtualTargetGains
from aerospline.sim.path import PathTable, path_frame
from aerospline.sim.simulate import WindModel
from aerospline.spline.trajectory import Trajectory

FT_M = 0.3048
#: WGS-84 equatorial radius and first eccentricity squared (local radii at the equator origin).
_A_M = 6378137.0
_E2 = 6.69437999014e-3
#: Meridional and normal radii at latitude 0.
_R_NORTH_M = _A_M * (1 - _E2)
_R_EAST_M = _A_M

#: Capture window excluded from the cross-track statistics, s.
CAPTURE_S = 20.0

#: Guidance gains tuned for the J3Cub in JSBSim (bench/jsbsim_bench.py layout, 5 m/s wind):
#: its fast, well-damped roll allows a stiffer course loop than follower.py's defaults
#: (k_psi 0.8 -> 1.5 1/s, k_delta 0.02 -> 0.04 1/m halved the cross-track; k_psi 2.5 already
#: overshoots) and a shorter L1 period than ArduPlane's 17 s (10 s: 0.79 m RMS, 7 s: 0.39 m).
J3CUB_VT_GAINS = VirtualTargetGains(k_psi_per_s=1.5, k_delta_per_m=0.04)
J3CUB_L1_GAINS = L1Gains(period_s=7.0, damping=0.75)


#: Consensus gains for JSBSim teams: a = 1.2 /s, b = 0.06 /s^2, rate damping c = 8. JSBSim's
#: throttle-and-pitch speed loop lags a command more than the planar simulator's 2 s loop that
#: coordination.consensus.TEAM_GAINS were tuned for (near 19-21 m/s the J3Cub takes seconds to
#: follow a step); with TEAM_GAINS the default plan's arrival spread was 0.79 s. Chosen by a
#: small sweep on the default plan and mixed_three.yaml (bench/README.md, "Coordinated JSBSim
#: flight"): the spread levels off at 0.35-0.5 s whatever the gains.
JSBSIM_TEAM_GAINS = ConsensusGains(a_per_s=1.2, b_per_s2=0.06, rate_damping=8.0)


#: fly_team's airspeed commands stay this far above the model's least airspeed, m/s: in the
#: default plan's turns the J3Cub flown at a 19 m/s command sagged to 16.9 m/s, below the
#: Rascal's 17 m/s band edge (the underspeed protection bounds, does not remove, the sag).
TEAM_FLOOR_MARGIN_MPS = 1.0


@dataclass(frozen=True)
class AircraftConfig:
    """A JSBSim aircraft and how aerospline flies it.

    Parameters
    ----------
    name : str
        JSBSim model name (``aircraft/<name>/<name>.xml`` under ``root_dir``).
    root_dir : str or None
        JSBSim root holding ``aircraft/``; None: the models shipped in the jsbsim wheel.
    airframe : Airframe
        Eqs. 1-5 parameters used to plan for this aircraft (bank limit feeds the guidance).
    gains : AutopilotGains
        Loop gains and trim guesses.
    guidance_max_bank_rad : float or None
        Bank the guidance may command and envelope of the roll loop, rad; None: the airframe's
        bank limit (the flown bank stays within it; sim.autopilot).
    vt_gains, l1_gains : VirtualTargetGains, L1Gains
        Guidance gains (defaults: :data:`J3CUB_VT_GAINS`, :data:`J3CUB_L1_GAINS`).
    min_airspeed_mps : float
        Least airspeed the loops hold this model at, m/s: lower commands are raised to it
        (the J3Cub's 19 m/s; at 17 m/s it cannot hold its height with full up elevator).
    """

    name: str
    root_dir: str | None
    airframe: Airframe
    gains: AutopilotGains = field(default_factory=AutopilotGains)
    guidance_max_bank_rad: float | None = None
    vt_gains: VirtualTargetGains = field(default_factory=lambda: J3CUB_VT_GAINS)
    l1_gains: L1Gains = field(default_factory=lambda: J3CUB_L1_GAINS)
    min_airspeed_mps: float = 19.0

    @property
    def bank_limit_rad(self) -> float:
        """Bank limit of the guidance and envelope of the roll loop: the airframe's."""
        if self.guidance_max_bank_rad is not None:
            return float(self.guidance_max_bank_rad)
        return float(self.airframe.max_bank_rad)


#: JSBSim model of each airframe preset that has one (the models shipped in the jsbsim wheel);
#: a vehicle with another airframe flies the J3Cub with its own airframe's limits.
JSBSIM_MODELS: dict[str, str] = {"j3cub": "j3cub"}


def jsbsim_model_for(airframe: Airframe) -> str:
    """The JSBSim model name for ``airframe``: its preset's model, else ``j3cub``."""
    return JSBSIM_MODELS.get(airframe.name, "j3cub")


def aircraft_config(name: str = "j3cub", *, root_dir: str | None = None,
                    airframe: Airframe | None = None) -> AircraftConfig:
    """The configuration for ``name``: ``j3cub`` (shipped model) or a user's JSBSim model.

    A user's aircraft (``root_dir`` given, or any name other than ``j3cub``) is flown with the
    J3Cub's loops and the ``airframe`` given (default: the ``j3cub`` preset's limits).
    """
    if not isinstance(name, str) or not name:
        raise InputError(f"aircraft: must be a JSBSim model name, got {name!r}")
    if root_dir is not None:
        model = Path(root_dir) / "aircraft" / name / f"{name}.xml"
        if not model.is_file():
            raise InputError(f"aircraft: must name {model} under --jsbsim-root, got no such file")
    af = airframe or airframe_preset("j3cub")
    jsb_name = "J3Cub" if (name.lower() == "j3cub" and root_dir is None) else name
    return AircraftConfig(jsb_name, None if root_dir is None else str(root_dir), af)


def _flush_c_stdio() -> None:
    """fflush(NULL): push C/C++ buffered output out before file descriptor 1 is restored."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def _quiet_fd1():
    """Silence C/C++ writes to stdout (the JSBSim banner) for the duration."""
    try:
        sys.stdout.flush()
        fd = os.dup(1)
    except (OSError, ValueError, AttributeError):  # no usable stdout
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
            _flush_c_stdio()
    finally:
        os.dup2(fd, 1)
        os.close(fd)


def _install_quiet_logger(jsbsim) -> list[str] | None:
    """Route JSBSim's log (1.3.3+: a Python-side logger printing to sys.stdout) to a sink that
    keeps only errors; returns the list the errors go to (None where the API is absent)."""
    if not (hasattr(jsbsim, "set_logger") and hasattr(jsbsim, "FGLogger")):
        return None
    errors: list[str] = []

    class _Quiet(jsbsim.FGLogger):
        def __init__(self) -> None:
            super().__init__()
            self._level = 0
            self._buf: list[str] = []

        def set_level(self, level) -> None:
            self._level = int(level)
            self._buf = []

        def file_location(self, filename, line) -> None:
            pass

        def message(self, message) -> None:
            if self._level >= int(jsbsim.LogLevel.ERROR):
                self._buf.append(str(message))

        def format(self, format) -> None:
            pass

        def flush(self) -> None:
            if self._buf:
                errors.append("".join(self._buf).strip())
                self._buf = []

    logger = _Quiet()
    jsbsim.set_logger(logger)
    _install_quiet_logger.keep = logger  # the C++ side holds a borrowed reference
    return errors


class JSBSimAircraft:
    """One JSBSim executive flying one aircraft; SI in, SI out.

    Parameters
    ----------
    config : AircraftConfig
        Which model to load.
    dt_s : float
        JSBSim integration step, s (default 1/120).
    """

    def __init__(self, config: AircraftConfig, *, dt_s: float = 1.0 / 120.0) -> None:
        try:
            import jsbsim
        except ImportError:  # pragma: no cover - installed with the package
            raise InputError("jsbsim: must be installed (pip install 'jsbsim>=1.3,<1.4'), "
                             "got ImportError") from None
        if not (dt_s > 0 and dt_s <= 0.05):
            raise InputError(f"dt_s: must be in (0, 0.05], got {dt_s!r}")
        self.config = config
        self.dt_s = float(dt_s)
        self._tmp = tempfile.mkdtemp(prefix="aerospline-jsbsim-")
        root = config.root_dir or jsbsim.get_default_root_dir()
        self._log_errors = _install_quiet_logger(jsbsim)
        with _quiet_fd1():
            fdm = jsbsim.FGFDMExec(str(root))
            fdm.set_debug_level(0)
            fdm.set_output_path(self._tmp)
            ok = fdm.load_model(config.name)
        if not ok:
            self.close()
            why = "; ".join(self._log_errors or [])[:300]
            raise InputError(f"aircraft: must be a loadable JSBSim model, got {config.name!r} "
                             f"(root {root}){': ' + why if why else ''}")
        fdm.disable_output()
        fdm.set_dt(self.dt_s)
        self.fdm = fdm
        self._r_ne_m = (_R_NORTH_M, _R_EAST_M)

    def close(self) -> None:
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __del__(self):  # best effort: the temp folder holds nothing useful
        with contextlib.suppress(Exception):
            self.close()

    # -- set-up ---------------------------------------------------------------------------------
    def reset(self, *, pos_ne_m, altitude_m: float, heading_rad: float, airspeed_mps: float,
              pitch_rad: float, wind_ne_mps=(0.0, 0.0)) -> None:
        """Initial state: level wings, air velocity along ``heading_rad``, ground velocity =
        air velocity + wind; the wind is then written after ``run_ic()``."""
        f = self.fdm
        n0, e0 = float(pos_ne_m[0]), float(pos_ne_m[1])
        # local radii at the flight altitude: the map is then the tangent plane's (pymap3d NED)
        self._r_ne_m = (_R_NORTH_M + altitude_m, _R_EAST_M + altitude_m)
        f["ic/lat-geod-rad"] = n0 / self._r_ne_m[0]
        f["ic/long-gc-rad"] = e0 / self._r_ne_m[1]
        f["ic/h-sl-ft"] = altitude_m / FT_M
        f["ic/phi-rad"] = 0.0
        f["ic/theta-rad"] = pitch_rad
        f["ic/psi-true-rad"] = heading_rad
        w = np.asarray(wind_ne_mps, dtype=float)
        vg = airspeed_mps * np.array([math.cos(heading_rad), math.sin(heading_rad)]) + w
        f["ic/vn-fps"] = vg[0] / FT_M
        f["ic/ve-fps"] = vg[1] / FT_M
        f["ic/vd-fps"] = 0.0
        f["ic/p-rad_sec"] = 0.0
        f["ic/q-rad_sec"] = 0.0
        f["ic/r-rad_sec"] = 0.0
        with _quiet_fd1():
            ok = f.run_ic()
        if not ok:
            raise InfeasibleError(f"aircraft {self.config.name}: JSBSim rejected the initial "
                                  f"state (run_ic failed)")
        f.set_sim_time(0.0)  # run_ic() keeps the clock of an earlier flight
        f["propulsion/set-running"] = -1
        f["fcs/mixture-cmd-norm"] = 1.0
        self.set_wind(w)
        # one pass of the models with integration suspended (dt = 0): airspeed, alpha and beta
        # now see the wind, so the first sample is consistent
        f.suspend_integration()
        f.run()
        f.resume_integration()

    def set_wind(self, wind_ne_mps) -> None:
        """Constant wind (north, east) m/s, the direction it blows TO (units.wind_vector)."""
        self.fdm["atmosphere/wind-north-fps"] = float(wind_ne_mps[0]) / FT_M
        self.fdm["atmosphere/wind-east-fps"] = float(wind_ne_mps[1]) / FT_M
        self.fdm["atmosphere/wind-down-fps"] = 0.0

    def set_turbulence(self, severity: int, wind_at_20ft_mps: float) -> None:
        """MIL-F-8785C / MIL-HDBK-1797 turbulence (JSBSim turb-type 3): severity 0 (none) to 7.

        ``wind_at_20ft_mps`` sets the low-altitude intensity; above 2000 ft the severity table
        applies.
        """
        if not (isinstance(severity, (int, np.integer)) and 0 <= severity <= 7):
            raise InputError(f"gusts: must be an integer severity in [0, 7], got {severity!r}")
        f = self.fdm
        f["atmosphere/turb-type"] = 3 if severity > 0 else 0
        f["atmosphere/turbulence/milspec/severity"] = int(severity)
        f["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = wind_at_20ft_mps / FT_M

    # -- stepping -------------------------------------------------------------------------------
    def command(self, c: Controls) -> None:
        f = self.fdm
        f["fcs/throttle-cmd-norm"] = c.throttle
        f["fcs/elevator-cmd-norm"] = c.elevator
        f["fcs/aileron-cmd-norm"] = c.aileron
        f["fcs/rudder-cmd-norm"] = c.rudder

    def run(self, n_steps: int = 1) -> None:
        f = self.fdm
        for _ in range(n_steps):
            if not f.run():
                raise InfeasibleError(f"aircraft {self.config.name}: JSBSim stopped "
                                      f"at t = {f.get_sim_time():.2f} s")

    def state(self) -> AircraftState:
        f = self.fdm
        return AircraftState(
            time_s=f.get_sim_time(),
            pos_ne_m=np.array([f["position/lat-geod-rad"] * self._r_ne_m[0],
                               f["position/long-gc-rad"] * self._r_ne_m[1]]),
            vel_ne_mps=np.array([f["velocities/v-north-fps"], f["velocities/v-east-fps"]]) * FT_M,
            altitude_m=f["position/h-sl-ft"] * FT_M,
            climb_rate_mps=-f["velocities/v-down-fps"] * FT_M,
            airspeed_mps=f["velocities/vt-fps"] * FT_M,
            phi_rad=f["attitude/phi-rad"],
            theta_rad=f["attitude/theta-rad"],
            psi_rad=f["attitude/psi-rad"],
            p_radps=f["velocities/p-rad_sec"],
            q_radps=f["velocities/q-rad_sec"],
            r_radps=f["velocities/r-rad_sec"],
            beta_rad=f["aero/beta-rad"],
        )


class JSBSimFlight:
    """One aircraft in JSBSim flown by aerospline's loops: bank and airspeed in, state out.

    The single place where commands meet JSBSim: :func:`fly_trajectory` and the flying
    system's autopilot (``aerospline autopilot --aircraft jsbsim``) both step this.
    Each :meth:`step` holds the commands for one control period (``dt_s``, a whole number of
    JSBSim steps), advances the Gauss-Markov gusts of ``wind`` (written into JSBSim's wind
    every control step) and returns the new state. The roll loop keeps the bank inside the
    configuration's envelope (``config.bank_limit_rad``, the airframe's bank limit).

    Parameters
    ----------
    config : AircraftConfig
        Aircraft, loop gains and bank envelope.
    start_ne_m : (2,)
        Start position (north, east), m, local frame.
    heading_rad : float
        Initial heading of the air velocity, rad clockwise from north.
    airspeed_mps, altitude_m : float
        Initial true airspeed, m/s, and altitude (also the held altitude), m above the terrain.
    wind : WindModel
        Mean wind and gusts.
    turbulence_severity : int
        JSBSim's MIL-F-8785C turbulence severity 0-7 on top.
    seed : int
        Seed of the gusts.
    control_rate_hz : float
        Loop rate (a divisor of the JSBSim rate is used).
    aircraft : JSBSimAircraft or None
        An executive to reuse (None: a new one, closed by :meth:`close`).
    """

    def __init__(self, config: AircraftConfig, *, start_ne_m, heading_rad: float,
                 airspeed_mps: float, altitude_m: float, wind: WindModel,
                 turbulence_severity: int = 0, seed: int = 0, control_rate_hz: float = 40.0,
                 aircraft: JSBSimAircraft | None = None) -> None:
        self.config = config
        self._own = aircraft is None
        self.aircraft = ac = aircraft or JSBSimAircraft(config)
        self.altitude_m = float(altitude_m)
        self._w = np.asarray(wind.mean_ne_mps, dtype=float)
        ac.reset(pos_ne_m=start_ne_m, altitude_m=altitude_m, heading_rad=heading_rad,
                 airspeed_mps=airspeed_mps, pitch_rad=config.gains.pitch_trim_rad,
                 wind_ne_mps=self._w)
        if turbulence_severity:
            ac.set_turbulence(turbulence_severity, float(np.hypot(*self._w)))
        self._sub = max(1, round(1.0 / (control_rate_hz * ac.dt_s)))
        self.dt_s = self._sub * ac.dt_s
        self._rng = np.random.default_rng(seed)
        self._decay = math.exp(-self.dt_s / wind.gust_time_constant_s)
        self._kick = wind.gust_std_mps * math.sqrt(1.0 - self._decay * self._decay)
        self.gust_ne_mps = (self._rng.standard_normal(2) * wind.gust_std_mps
                            if wind.gust_std_mps > 0 else np.zeros(2))
        self.autopilot = Autopilot(config.gains, max_bank_rad=config.bank_limit_rad)
        self.state = ac.state()
        self.bank_cmd_rad = 0.0
        #: Largest |bank| at any JSBSim step of the last control step and of the whole flight.
        self.last_max_abs_bank_rad = self.max_abs_bank_rad = abs(self.state.phi_rad)

    @property
    def wind_now_ne_mps(self) -> np.ndarray:
        """Mean wind plus the current gust (north, east), m/s."""
        return self._w + self.gust_ne_mps

    def step(self, bank_cmd_rad: float, airspeed_cmd_mps: float) -> AircraftState:
        """Hold the bank (rad) and airspeed (m/s, at least ``config.min_airspeed_mps``)
        commands for one control period."""
        self.bank_cmd_rad = float(bank_cmd_rad)
        airspeed_cmd_mps = max(float(airspeed_cmd_mps), self.config.min_airspeed_mps)
        ctl = self.autopilot.step(self.state, airspeed_mps=airspeed_cmd_mps,
                                  altitude_m=self.altitude_m, bank_rad=bank_cmd_rad,
                                  dt_s=self.dt_s)
        ac = self.aircraft
        ac.command(ctl)
        if self._kick > 0:
            self.gust_ne_mps = (self._decay * self.gust_ne_mps
                                + self._kick * self._rng.standard_normal(2))
            ac.set_wind(self._w + self.gust_ne_mps)
        fdm = ac.fdm
        worst = 0.0
        for _ in range(self._sub):
            ac.run(1)
            worst = max(worst, abs(fdm["attitude/phi-rad"]))
        self.last_max_abs_bank_rad = worst
        self.max_abs_bank_rad = max(self.max_abs_bank_rad, worst)
        self.state = ac.state()
        return self.state

    def close(self) -> None:
        if self._own:
            self.aircraft.close()


# -- flights --------------------------------------------------------------------------------------

#: Columns of :attr:`FlightRecord.samples`.
SAMPLE_COLUMNS = ("time_s", "north_m", "east_m", "altitude_m", "airspeed_mps", "bank_rad",
                  "bank_cmd_rad", "heading_rad", "sideslip_rad", "path_length_m",
                  "cross_track_m", "airspeed_cmd_mps")


@dataclass(frozen=True)
class FlightRecord:
    """One flown trajectory: samples (n, len(SAMPLE_COLUMNS)) and its figures.

    ``cross_track_m`` is the signed distance (> 0 right of the path) to the closest point of the
    curve; statistics use samples after the capture window only, and cross-track statistics
    exclude the last 1 s (where the closest point is the curve's end). ``max_bank_rad`` is the
    largest bank magnitude at any JSBSim step after the capture window, ``max_bank_all_rad``
    over the whole flight; ``arrival_s`` the time the guidance reached the path's end (NaN when
    the flight stopped before), ``planned_s`` the trajectory's duration at its speed;
    ``airspeed_range_mps`` the (min, max) sampled true airspeed after the capture window;
    ``speed_error_max_mps`` the largest |airspeed - airspeed command| after it (the command is
    the trajectory's speed when flown alone, the consensus law's in :func:`fly_team`).
    """

    name: str
    follower: FollowerKind
    samples: np.ndarray
    capture_s: float
    cross_track_rms_m: float
    cross_track_max_m: float
    max_bank_rad: float
    altitude_error_max_m: float
    speed_error_max_mps: float
    flown_s: float
    wall_s: float
    cpu_s: float = math.nan
    max_bank_all_rad: float = math.nan
    arrival_s: float = math.nan
    planned_s: float = math.nan
    airspeed_range_mps: tuple[float, float] = (math.nan, math.nan)

    def column(self, name: str) -> np.ndarray:
        return self.samples[:, SAMPLE_COLUMNS.index(name)]

    @property
    def realtime_factor(self) -> float:
        return self.flown_s / self.wall_s if self.wall_s > 0 else math.inf

    def summary(self) -> dict:
        """JSON-ready figures (degrees at this edge)."""
        return {
            "follower": self.follower.value,
            "cross_track_rms_m": self.cross_track_rms_m,
            "cross_track_max_m": self.cross_track_max_m,
            "max_bank_deg": math.degrees(self.max_bank_rad),
            "max_bank_all_deg": math.degrees(self.max_bank_all_rad),
            "altitude_error_max_m": self.altitude_error_max_m,
            "speed_error_max_mps": self.speed_error_max_mps,
            "airspeed_min_mps": self.airspeed_range_mps[0],
            "airspeed_max_mps": self.airspeed_range_mps[1],
            "flown_s": self.flown_s,
            "arrival_s": None if math.isnan(self.arrival_s) else self.arrival_s,
            "planned_s": self.planned_s,
            "realtime_factor": self.realtime_factor,
            "realtime_factor_cpu": self.flown_s / self.cpu_s if self.cpu_s > 0 else None,
        }


def closest_on_curve(trajectory: Trajectory, pos_ne_m, s_guess_m) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """Arc length of the closest curve point and signed cross-track (m, > 0 right), each (n,).

    Newton iterations on the exact curve (path_frame) from ``s_guess_m``, vectorized.
    """
    pos = np.asarray(pos_ne_m, dtype=float)
    s = np.clip(np.asarray(s_guess_m, dtype=float), 0.0, trajectory.length_m)
    for _ in range(4):
        q, psi, kappa = path_frame(trajectory, s)
        d = pos - q
        along = d[:, 0] * np.cos(psi) + d[:, 1] * np.sin(psi)
        cross = -d[:, 0] * np.sin(psi) + d[:, 1] * np.cos(psi)
        denom = np.maximum(1.0 - kappa * cross, 0.2)  # Newton on the distance, curvature-aware
        s = np.clip(s + along / denom, 0.0, trajectory.length_m)
    q, psi, _ = path_frame(trajectory, s)
    d = pos - q
    return s, -d[:, 0] * np.sin(psi) + d[:, 1] * np.cos(psi)


def _wind_model(wind) -> WindModel:
    if not isinstance(wind, WindModel):
        w = np.asarray(wind, dtype=float).reshape(-1)
        if w.shape != (2,) or not np.all(np.isfinite(w)):
            raise InputError(f"wind: must be two finite numbers (north, east) m/s, got {wind!r}")
        wind = WindModel(mean_ne_mps=(float(w[0]), float(w[1])))
    w = np.asarray(wind.mean_ne_mps, dtype=float)
    if w.shape != (2,) or not np.all(np.isfinite(w)):
        raise InputError(f"wind.mean_ne_mps: must be two finite numbers, got {wind.mean_ne_mps!r}")
    return wind


class _Flyer:
    """One vehicle of a flight: its JSBSimFlight, guidance law and samples (shared by
    :func:`fly_trajectory` and :func:`fly_team`)."""

    def __init__(self, trajectory: Trajectory, cfg: AircraftConfig, *, name: str,
                 follower: FollowerKind, wind: WindModel, turbulence_severity: int, seed: int,
                 altitude_m: float, control_rate_hz: float, sample_rate_hz: float,
                 capture_s: float, aircraft: JSBSimAircraft | None) -> None:
        w = np.asarray(wind.mean_ne_mps, dtype=float)
        v_air = trajectory.speed_mps
        if np.hypot(*w) >= 0.8 * v_air:
            raise InfeasibleError(f"wind: {np.hypot(*w):.1f} m/s must stay below 80% of the "
                                  f"airspeed {v_air:.1f} m/s")
        self.trajectory, self.cfg, self.name, self.follower = trajectory, cfg, name, follower
        self.capture_s, self.altitude_m = float(capture_s), float(altitude_m)
        self.table = PathTable.from_trajectories([trajectory], spacing_m=1.0)
        start, psi0, _k = path_frame(trajectory, np.array([0.0]))
        # the aircraft starts on the path with its air velocity along the tangent corrected for
        # crab, so that its ground track starts along the tangent
        w_cross = -w[0] * math.sin(psi0[0]) + w[1] * math.cos(psi0[0])
        heading = float(psi0[0] - math.asin(max(-0.9, min(0.9, w_cross / v_air))))
        self._own = aircraft is None
        self.flight = JSBSimFlight(cfg, start_ne_m=start[0], heading_rad=heading,
                                   airspeed_mps=v_air, altitude_m=altitude_m, wind=wind,
                                   turbulence_severity=turbulence_severity, seed=seed,
                                   control_rate_hz=control_rate_hz, aircraft=aircraft)
        self.dt_s = self.flight.dt_s
        self.rec_every = max(1, round(1.0 / (sample_rate_hz * self.dt_s)))
        self.guidance: Guidance = make_guidance(follower, self.table, cfg.bank_limit_rad,
                                                vt_gains=cfg.vt_gains, l1_gains=cfg.l1_gains)
        self.rows: list[tuple] = []
        self.k = 0
        self.state = self.flight.state
        self.bank_max = abs(self.state.phi_rad)
        self.speed_cmd_mps = float(v_air)
        self.phi_c = 0.0
        self.cpu_s = 0.0
        self.wall_s = 0.0

    @property
    def done(self) -> bool:
        return self.guidance.finished

    def bank(self) -> float:
        """The guidance's bank command for the current state (advances its arc length)."""
        self.phi_c = self.guidance.bank(self.state, self.dt_s)
        return self.phi_c

    def step(self) -> AircraftState:
        """Record (every ``rec_every`` steps) and hold the current commands for one period."""
        t0, c0 = time.perf_counter(), time.process_time()
        st = self.state
        if self.k % self.rec_every == 0:
            self.rows.append((st.time_s, st.pos_ne_m[0], st.pos_ne_m[1], st.altitude_m,
                              st.airspeed_mps, st.phi_rad, self.phi_c, st.psi_rad, st.beta_rad,
                              self.guidance.s_m, self.speed_cmd_mps))
        st = self.state = self.flight.step(self.phi_c, self.speed_cmd_mps)
        if st.time_s >= self.capture_s:
            self.bank_max = max(self.bank_max, self.flight.last_max_abs_bank_rad)
        self.k += 1
        self.wall_s += time.perf_counter() - t0
        self.cpu_s += time.process_time() - c0
        if st.altitude_m < 10.0:
            raise InfeasibleError(f"{self.name}: the aircraft descended to the ground at "
                                  f"t = {st.time_s:.1f} s")
        return st

    def record(self, wall_s: float, cpu_s: float) -> FlightRecord:
        trajectory, capture_s = self.trajectory, self.capture_s
        bank_all = self.flight.max_abs_bank_rad
        if self._own:
            self.flight.close()
        st = self.state  # the final state closes the record
        self.rows.append((st.time_s, st.pos_ne_m[0], st.pos_ne_m[1], st.altitude_m,
                          st.airspeed_mps, st.phi_rad, self.phi_c, st.psi_rad, st.beta_rad,
                          self.guidance.s_m, self.speed_cmd_mps))
        samples = np.array(self.rows, dtype=float)
        s_close, cross = closest_on_curve(trajectory, samples[:, 1:3], samples[:, 9])
        samples = np.column_stack([samples[:, :9], s_close, cross, samples[:, 10]])
        t = samples[:, 0]
        after = t >= capture_s
        inner = after & (s_close < trajectory.length_m - 1e-3) & (t <= t[-1] - 1.0)
        if not np.any(after):
            after = inner = np.ones(t.size, bool)
        ct = cross[inner] if np.any(inner) else cross[after]
        return FlightRecord(
            name=self.name, follower=self.follower, samples=samples, capture_s=capture_s,
            cross_track_rms_m=float(np.sqrt(np.mean(ct**2))),
            cross_track_max_m=float(np.max(np.abs(ct))),
            max_bank_rad=float(self.bank_max) if t[-1] >= capture_s else float(bank_all),
            max_bank_all_rad=float(bank_all), arrival_s=float(t[-1]) if self.done
            else math.nan, planned_s=float(trajectory.duration_s),
            airspeed_range_mps=(float(np.min(samples[after, 4])),
                                float(np.max(samples[after, 4]))),
            altitude_error_max_m=float(np.max(np.abs(samples[after, 3] - self.altitude_m))),
            speed_error_max_mps=float(np.max(np.abs(samples[after, 4] - samples[after, 11]))),
            flown_s=float(t[-1]), wall_s=wall_s, cpu_s=cpu_s)


def _check_common(altitude_m, duration_s) -> None:
    if not (altitude_m >= 50.0 and math.isfinite(altitude_m)):
        raise InputError(f"altitude_m: must be >= 50 m above the terrain, got {altitude_m!r}")
    if duration_s is not None and not duration_s > 0:
        raise InputError(f"duration_s: must be > 0, got {duration_s!r}")


def fly_trajectory(trajectory: Trajectory, *, config: AircraftConfig | None = None,
                   follower: FollowerKind = FollowerKind.L1,
                   wind: WindModel | Sequence[float] = (0.0, 0.0), turbulence_severity: int = 0,
                   seed: int = 0, altitude_m: float = 300.0,
                   duration_s: float | None = None, control_rate_hz: float = 40.0,
                   sample_rate_hz: float = 10.0, capture_s: float = CAPTURE_S,
                   name: str = "uav", aircraft: JSBSimAircraft | None = None) -> FlightRecord:
    """Fly ``trajectory`` alone in JSBSim with aerospline's guidance and autopilot.

    Parameters
    ----------
    trajectory : Trajectory
        The planned curve, flown at ``trajectory.speed_mps`` airspeed from its start point and
        tangent, at constant ``altitude_m`` (m above sea level; the terrain is at 0).
    config : AircraftConfig
        Aircraft (default: ``aircraft_config("j3cub")``).
    follower : FollowerKind
        Guidance law feeding the bank command.
    wind : WindModel or (2,)
        Mean wind (north, east), m/s (blowing TO; see units.wind_vector), with the Gauss-Markov
        gusts of the planar simulator (sim.simulate.WindModel) written into JSBSim's wind at
        every control step; a plain (2,) is a constant wind.
    turbulence_severity : int
        JSBSim's own MIL-F-8785C turbulence severity 0-7 on top (0: none).
    seed : int
        Seed of the gusts.
    duration_s : float or None
        Stop after this simulated time, s (None: when the path's end is reached).
    control_rate_hz, sample_rate_hz : float
        Loop rate (a divisor of the JSBSim rate is used) and recording rate, Hz.

    Returns
    -------
    FlightRecord
    """
    cfg = config or aircraft_config("j3cub")
    wind = _wind_model(wind)
    _check_common(altitude_m, duration_s)
    t0, c0 = time.perf_counter(), time.process_time()
    fl = _Flyer(trajectory, cfg, name=name, follower=follower, wind=wind,
                turbulence_severity=turbulence_severity, seed=seed, altitude_m=altitude_m,
                control_rate_hz=control_rate_hz, sample_rate_hz=sample_rate_hz,
                capture_s=capture_s, aircraft=aircraft)
    t_end = duration_s if duration_s is not None else trajectory.duration_s * 3 + 60.0
    while True:
        fl.bank()
        st = fl.step()
        if fl.done or st.time_s >= t_end:
            break
    return fl.record(time.perf_counter() - t0, time.process_time() - c0)


@dataclass(frozen=True)
class FlightReport:
    """Figures of a set of flights (one per vehicle); worst case over vehicles."""

    records: dict[str, FlightRecord]
    #: Flown coordinated (:func:`fly_team`); then the segment-end arrival times (n, K) of the
    #: path-following states (NaN where not reached) and their spreads (K,), as
    #: ``aerospline simulate`` defines them (sim.simulate.arrival_spreads).
    coordinated: bool = False
    segment_arrival_s: np.ndarray | None = None
    arrival_spread_s: np.ndarray | None = None
    arrival_spread_max_s: float = math.nan

    def summary(self) -> dict:
        r = list(self.records.values())
        flown = sum(x.flown_s for x in r)
        wall = sum(x.wall_s for x in r)
        cpu = sum(x.cpu_s for x in r)
        late = [x.arrival_s - x.planned_s for x in r if not math.isnan(x.arrival_s)]
        return {
            "cross_track_rms_m": float(np.sqrt(np.average(
                [x.cross_track_rms_m**2 for x in r], weights=[x.flown_s for x in r]))),
            "cross_track_max_m": max(x.cross_track_max_m for x in r),
            "max_bank_deg": math.degrees(max(x.max_bank_rad for x in r)),
            "altitude_error_max_m": max(x.altitude_error_max_m for x in r),
            "speed_error_max_mps": max(x.speed_error_max_mps for x in r),
            # spread over vehicles of (arrival - planned duration): each flies alone, so this
            # is how far the flights drift from their plans' timing, not a coordinated spread
            "arrival_lateness_spread_s": (max(late) - min(late)) if len(late) == len(r)
            else None,
            "realtime_factor": flown / wall if wall > 0 else math.inf,
            "realtime_factor_cpu": flown / cpu if cpu > 0 else None,
            "coordinated": self.coordinated,
            # the coordinated spread: arrival times at each segment end reached by two or
            # more vehicles (the final point included), max - min, as aerospline simulate
            "arrival_spread_s": None if self.arrival_spread_s is None
            else [_finite(x) for x in self.arrival_spread_s],
            "arrival_spread_max_s": _finite(self.arrival_spread_max_s),
            "vehicles": {k: {**v.summary(), **self._segments(i)}
                         for i, (k, v) in enumerate(self.records.items())},
        }

    def _segments(self, i: int) -> dict:
        if self.segment_arrival_s is None:
            return {}
        return {"segment_arrival_s": [_finite(x) for x in self.segment_arrival_s[i]]}


def _finite(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def fly_trajectories(trajectories: dict[str, Trajectory] | Sequence[Trajectory], *,
                     config: AircraftConfig | dict[str, AircraftConfig]
                     | Sequence[AircraftConfig] | None = None, **kw) -> FlightReport:
    """Fly each vehicle's trajectory in its own JSBSim run (keywords as fly_trajectory).

    ``config`` is one AircraftConfig for every vehicle, or one per vehicle (a dict by vehicle
    name, or a sequence in vehicle order): each aircraft flies with its own airframe.
    """
    items = list(trajectories.items() if isinstance(trajectories, dict)
                 else ((f"uav{i}", t) for i, t in enumerate(trajectories)))
    if config is None or isinstance(config, AircraftConfig):
        configs = {name: config for name, _ in items}
    elif isinstance(config, dict):
        missing = [name for name, _ in items if name not in config]
        if missing:
            raise InputError(f"config: must name every vehicle, got none for {missing}")
        configs = dict(config)
    else:
        cl = list(config)
        if len(cl) != len(items):
            raise InputError(f"config: must hold one AircraftConfig per vehicle "
                             f"({len(items)}), got {len(cl)}")
        configs = {name: c for (name, _), c in zip(items, cl, strict=True)}
    recs = {}
    for name, tr in items:
        recs[name] = fly_trajectory(tr, name=name, config=configs[name], **kw)
    if not recs:
        raise InputError("trajectories: must hold at least one trajectory, got none")
    return FlightReport(recs)


def fly_team(trajectories: dict[str, Trajectory], maps: CoordinationMaps, *,
             config: dict[str, AircraftConfig], follower: FollowerKind = FollowerKind.L1,
             wind: WindModel | Sequence[float] = (0.0, 0.0), turbulence_severity: int = 0,
             seed: int = 0, altitude_m: float = 300.0, duration_s: float | None = None,
             control_rate_hz: float = 40.0, sample_rate_hz: float = 10.0,
             capture_s: float = CAPTURE_S, coordination_dt_s: float = 0.2,
             gains: ConsensusGains | None = None, leader: int = 0, coordinate: bool = True,
             turn_bank_fraction: float | None = 0.8, turn_look_ahead_s: float = 3.0
             ) -> FlightReport:
    """Fly the team coordinated in JSBSim: one executive per vehicle, stepped in lockstep.

    Every control period each vehicle's guidance law gives its bank command (its arc-length
    state l_i: the virtual target, or L1's closest point); every ``coordination_dt_s`` each
    vehicle's coordination state xi_i = eta_i(l_i) goes to the others over a perfect network
    and the PI consensus law (Sec. 5; coordination.consensus.consensus_step, the function
    ``aerospline simulate`` and the on-board companion use) sets its airspeed command from its
    desired speed v_d,i(xi_i), saturated to its own band: the airframe's [v_min, v_max] with
    v_min raised to the JSBSim model's least airspeed (``AircraftConfig.min_airspeed_mps``,
    the underspeed protection's). The ground-speed demand is capped for the turns ahead
    (sim.simulate.TurnSpeedCap). A vehicle that reaches its path's end stops; the others
    fly on. Segment-end arrivals are when l_i crosses each segment end of ``maps``.

    Parameters
    ----------
    trajectories : dict name -> Trajectory
        The team's trajectories, in the vehicle order of ``maps`` (e.g. the trajectories of a
        coordination.segments.segment_table; their lengths must match the maps').
    maps : CoordinationMaps
        The team's coordination maps (segment lengths and common segment durations).
    config : dict name -> AircraftConfig
        Each vehicle's aircraft, flown with its own airframe's limits.
    gains : ConsensusGains or None
        Consensus gains (None: :data:`JSBSIM_TEAM_GAINS`).
    leader : int
        Index of the leader (no integrator).
    coordinate : bool
        False: no consensus, every vehicle flies its desired speed profile (u = 1 in
        coordination.consensus.speed_command), as ``aerospline simulate --no-coordination``.
    turn_bank_fraction, turn_look_ahead_s
        The ground-speed cap of sim.simulate.SimConfig.
    follower, wind, turbulence_severity, seed, altitude_m, duration_s, control_rate_hz,
    sample_rate_hz, capture_s
        As :func:`fly_trajectory` (``duration_s`` None: until every vehicle is at its end, at
        most 3 times the longest nominal duration + 60 s).

    Returns
    -------
    FlightReport
        ``coordinated`` (= ``coordinate``), the segment-end arrivals and the arrival spreads.
    """
    from aerospline.coordination.consensus import consensus_step, speed_command
    from aerospline.coordination.maps import coordination_state, desired_speed_at
    from aerospline.coordination.network import PerfectNetwork
    from aerospline.sim.follower import path_errors
    from aerospline.sim.simulate import SimConfig, TurnSpeedCap, arrival_spreads

    gains = gains or JSBSIM_TEAM_GAINS
    wind = _wind_model(wind)
    _check_common(altitude_m, duration_s)
    names = list(trajectories)
    n = len(names)
    if n == 0:
        raise InputError("trajectories: must hold at least one trajectory, got none")
    if maps.n_vehicles != n:
        raise InputError(f"maps: must describe {n} vehicles, got {maps.n_vehicles}")
    missing = [k for k in names if k not in config]
    if missing:
        raise InputError(f"config: must name every vehicle, got none for {missing}")
    if not 0 <= leader < n:
        raise InputError(f"leader: must be in [0, {n - 1}], got {leader!r}")
    if not (math.isfinite(coordination_dt_s) and coordination_dt_s > 0):
        raise InputError(f"coordination_dt_s: must be > 0 s, got {coordination_dt_s!r}")
    trajs = [trajectories[k] for k in names]
    lengths = np.array([t.length_m for t in trajs])
    if np.any(np.abs(maps.total_length_m - lengths) > 1e-3 * lengths + 0.5):
        raise InputError(f"maps: segment lengths must add up to the trajectory lengths "
                         f"{np.round(lengths, 1).tolist()} m, got "
                         f"{np.round(maps.total_length_m, 1).tolist()} m")
    cfgs = [config[k] for k in names]
    v_min = np.array([max(c.airframe.min_speed_mps, c.min_airspeed_mps + TEAM_FLOOR_MARGIN_MPS)
                      for c in cfgs])
    v_max = np.array([c.airframe.max_speed_mps for c in cfgs])
    if np.any(v_min > v_max):
        bad = names[int(np.argmax(v_min > v_max))]
        raise InfeasibleError(f"{bad}: its JSBSim model's least airspeed must stay within the "
                              f"airframe's band, got {v_min[names.index(bad)]:.1f} m/s above "
                              f"{v_max[names.index(bad)]:.1f} m/s")
    max_bank = np.array([c.bank_limit_rad for c in cfgs])
    k_l = np.array([c.vt_gains.k_l_per_s if follower is FollowerKind.VIRTUAL_TARGET else 0.0
                    for c in cfgs])
    w_mean = np.asarray(wind.mean_ne_mps, dtype=float)

    t0, c0 = time.perf_counter(), time.process_time()
    flyers = [_Flyer(tr, c, name=k, follower=follower, wind=wind,
                     turbulence_severity=turbulence_severity, seed=seed + 7919 * i,
                     altitude_m=altitude_m, control_rate_hz=control_rate_hz,
                     sample_rate_hz=sample_rate_hz, capture_s=capture_s, aircraft=None)
              for i, (k, tr, c) in enumerate(zip(names, trajs, cfgs, strict=True))]
    dt = flyers[0].dt_s
    n_coord = max(1, round(coordination_dt_s / dt))
    dt_coord = n_coord * dt
    team_table = PathTable.from_trajectories(trajs, spacing_m=1.0)
    # the planar simulator's speed-loop acceleration limit as the braking assumption
    turn_cap = TurnSpeedCap(team_table, max_bank, v_max, fraction=turn_bank_fraction,
                            look_ahead_s=turn_look_ahead_s,
                            max_accel_mps2=SimConfig().max_accel_mps2,
                            wind_speed_mps=float(np.hypot(*w_mean)))
    net = PerfectNetwork(n)
    is_leader = np.arange(n) == leader
    chi = np.ones(n)
    xi_prev: np.ndarray | None = None
    cum, n_seg = maps.cumulative_length_m, maps.n_segments
    arrival = np.full((n, maps.segment_durations_s.size), np.nan)
    next_b = np.zeros(n, dtype=np.int64)
    t_end = duration_s if duration_s is not None else (
        3.0 * max(t.duration_s for t in trajs) + 60.0)
    k = 0
    while True:
        active = np.array([not f.done for f in flyers])
        if not active.any():
            break
        ell0 = np.array([f.guidance.s_m if f.guidance.s_m is not None else 0.0
                         for f in flyers])
        for f, a in zip(flyers, active, strict=True):
            if a:
                f.bank()
        ell = np.array([f.guidance.s_m for f in flyers])
        t_now = flyers[int(np.argmax(active))].state.time_s
        if k > 0:
            for i in np.nonzero(active)[0]:
                _crossings(i, cum, n_seg, next_b, arrival, ell0[i], ell[i], t_now - dt, dt)
        if k % n_coord == 0:
            xi = coordination_state(maps, ell)
            v_d = desired_speed_at(maps, xi)
            pos = np.array([f.state.pos_ne_m for f in flyers])
            vel = np.array([f.state.vel_ne_mps for f in flyers])
            course = np.arctan2(vel[:, 1], vel[:, 0])
            ref, psi_t, _kappa = team_table.evaluate(ell)
            x_f, _y_f, psi_e = path_errors(pos, course, ref, psi_t)
            net.broadcast(t_now, xi, pos, active)
            est = np.where(active[None, :] & active[:, None], net.estimates(t_now), np.nan)
            rate = np.ones(n) if xi_prev is None else (xi - xi_prev) / dt_coord
            xi_prev = xi.copy()
            g_max = turn_cap(ell)
            if coordinate:
                step = consensus_step(xi, est, chi, is_leader, v_d, x_f, psi_e, course,
                                      dt_coord, gains, min_speed_mps=v_min, max_speed_mps=v_max,
                                      k_l_per_s=k_l, wind_ne_mps=w_mean,
                                      ground_speed_max_mps=g_max, rate=rate)
                chi = np.where(active, step.chi, chi)
                v_c = step.speed_command_mps
            else:
                v_c, _sat = speed_command(np.ones(n), v_d, x_f, psi_e, course,
                                          min_speed_mps=v_min, max_speed_mps=v_max,
                                          k_l_per_s=k_l, gains=gains, wind_ne_mps=w_mean,
                                          ground_speed_max_mps=g_max)
            for i in np.nonzero(active)[0]:
                flyers[i].speed_cmd_mps = float(v_c[i])
        for f, a in zip(flyers, active, strict=True):
            if a:
                f.step()
        k += 1
        if k * dt >= t_end - 1e-9:
            break
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    share = [f.cpu_s for f in flyers]
    tot = sum(share) or 1.0
    recs = {f.name: f.record(wall * s_ / tot, cpu * s_ / tot)
            for f, s_ in zip(flyers, share, strict=True)}
    spread, spread_max = arrival_spreads(arrival, n_seg)
    return FlightReport(recs, coordinated=coordinate, segment_arrival_s=arrival,
                        arrival_spread_s=spread, arrival_spread_max_s=spread_max)
