"""Airframe parameters of the paper's planar model (Sec. 3, Table 1)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from aerospline.errors import InputError
from aerospline.units import G_MPS2


@dataclass(frozen=True)
class Airframe:
    """A fixed-wing airframe flown at constant speed and altitude (Sec. 3).

    Parameters
    ----------
    name : str
        Label (preset name or user's).
    speed_mps : float
        Planning airspeed V, m/s (> 0).
    min_speed_mps, max_speed_mps : float
        Speed band [v_min, v_max] that coordination may use, m/s; must contain ``speed_mps``.
    max_bank_rad : float
        Bank limit phi_max, rad, in (0, 80 deg).
    max_roll_rate_radps : float
        Roll-rate limit p_max, rad/s (> 0).
    roll_time_constant_s : float
        Roll time constant, s (> 0); roll damping L_p = -1 / roll_time_constant_s (Eq. 1).
    roll_control_derivative : float or None
        L_delta_a, (rad/s^2)/(rad/s). With the aileron scaled as a roll-rate command (Table 1),
        the default is -L_p, so a steady aileron delta_a gives roll rate p = delta_a.
    """

    name: str
    speed_mps: float
    min_speed_mps: float
    max_speed_mps: float
    max_bank_rad: float
    max_roll_rate_radps: float
    roll_time_constant_s: float
    roll_control_derivative: float | None = field(default=None)

    def __post_init__(self) -> None:
        def check(ok: bool, fld: str, must: str, got: object) -> None:
            if not ok:
                raise InputError(f"airframe.{fld}: {must}, got {got!r}")

        for fld in ("speed_mps", "min_speed_mps", "max_speed_mps", "max_roll_rate_radps",
                    "roll_time_constant_s"):
            v = getattr(self, fld)
            check(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, fld,
                  "must be a finite number > 0", v)
        check(self.min_speed_mps <= self.max_speed_mps, "min_speed_mps",
              f"must be <= max_speed_mps ({self.max_speed_mps})", self.min_speed_mps)
        check(self.min_speed_mps <= self.speed_mps <= self.max_speed_mps, "speed_mps",
              f"must lie in [{self.min_speed_mps}, {self.max_speed_mps}]", self.speed_mps)
        b = self.max_bank_rad
        check(isinstance(b, (int, float)) and 0 < b < math.radians(80), "max_bank_rad",
              "must be in (0, 80 deg)", b)
        if self.roll_control_derivative is not None:
            c = self.roll_control_derivative
            check(isinstance(c, (int, float)) and math.isfinite(c) and c > 0,
                  "roll_control_derivative", "must be a finite number > 0", c)

    @property
    def roll_damping_per_s(self) -> float:
        """L_p of Eq. 1, 1/s (negative: damping)."""
        return -1.0 / self.roll_time_constant_s

    @property
    def roll_control_per_s(self) -> float:
        """L_delta_a of Eq. 1; defaults to -L_p (aileron scaled as a roll-rate command)."""
        if self.roll_control_derivative is not None:
            return float(self.roll_control_derivative)
        return -self.roll_damping_per_s

    @property
    def min_turn_radius_m(self) -> float:
        """r_min = V^2 / (g tan phi_max) at the planning speed (Sec. 3)."""
        return self.turn_radius_at(self.speed_mps)

    def turn_radius_at(self, speed_mps: float) -> float:
        """Minimum turn radius at ``speed_mps``, m."""
        return speed_mps**2 / (G_MPS2 * math.tan(self.max_bank_rad))

    @property
    def max_curvature_per_m(self) -> float:
        """kappa_max = g tan phi_max / V^2, 1/m (Eq. 11)."""
        return 1.0 / self.min_turn_radius_m

    @property
    def max_aileron_radps(self) -> float:
        """Aileron authority |delta_a| that holds p_max against damping: -L_p p_max / L_delta_a."""
        return -self.roll_damping_per_s * self.max_roll_rate_radps / self.roll_control_per_s

    def with_speed(self, speed_mps: float) -> Airframe:
        """The same airframe planned at another speed (band unchanged)."""
        from dataclasses import replace

        return replace(self, speed_mps=float(speed_mps))


def _rascal() -> Airframe:
    return Airframe(
        name="rascal",
        speed_mps=22.0,
        min_speed_mps=17.0,
        max_speed_mps=28.0,
        max_bank_rad=math.radians(30.0),
        max_roll_rate_radps=math.radians(45.0),
        roll_time_constant_s=1.0,
    )


def _j3cub() -> Airframe:
    """JSBSim's J3Cub (the model shipped in the jsbsim wheel), for missions flown in JSBSim.

    Identified from JSBSim 1.3.3 runs by ``tools/identify_j3cub.py``, flying the
    model with aerospline's own loops (sim/autopilot.py) at 30 m/s, 300 m:

    - speed band: the slowest and fastest true airspeeds (of 20, 22.5, 25, 30, ..., 50 m/s) at
      which the altitude and airspeed loops hold level flight after a 25 s settle (altitude
      within 2 m, airspeed within 1 m/s, throttle below 95%, angle of attack below 12 deg);
    - roll time constant: full-aileron steps from wings level; the roll rate is fitted to
      p(t) = p_ss (1 - exp(-t / T)) (Eq. 1 with a constant aileron);
    - roll-rate limit: p_max = 70% of the steady full-aileron rate p_ss, the authority left to the
      bank loop after turn coordination;
    - bank limit: the largest bank the loops hold in a level coordinated turn at the planning
      speed with altitude within 5 m and throttle below 95%, less a 10 deg margin for the
      guidance to correct errors and gusts (steps of 5 deg; at 45 deg the airspeed sagged 1.6 m/s).

    The J3Cub rolls quickly and is heavily damped: the roll time constant is far below the
    Rascal's, so in Eq. 1 it behaves almost as a first-order bank-rate command.
    """
    return Airframe(
        name="j3cub",
        speed_mps=30.0,
        min_speed_mps=22.5,  # measured band 22.5-45 m/s (20 m/s: throttle saturates)
        max_speed_mps=45.0,
        max_bank_rad=math.radians(30.0),  # 40 deg held at 30 m/s, less the 10 deg margin
        max_roll_rate_radps=math.radians(45.0),  # 70% of the full-aileron 64 deg/s
        roll_time_constant_s=0.09,  # fitted on +-1 aileron steps at 30 m/s (0.09 s both ways)
    )


#: Preset airframes by name. ``rascal``: a Rascal-class 110-inch fixed wing (Sec. 7).
#: ``j3cub``: JSBSim's J3Cub, for missions flown in JSBSim (``aerospline fly``).
PRESETS: dict[str, Airframe] = {"rascal": _rascal(), "j3cub": _j3cub()}


def airframe_preset(name: str) -> Airframe:
    """The preset airframe called ``name``; InputError listing the presets otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise InputError(
            f"airframe: must be one of {sorted(PRESETS)}, got {name!r}"
        ) from None
