"""Path following: the virtual-target law, the L1 baseline and the roll inner loop (Sec. 5).

Errors live in the path's parallel-transport frame at the virtual target P(l) (in 2D simply the
tangent T and the normal N = T turned +90 deg, i.e. to the right of the path):

    x_F = T . (p - P)  along-track, m        y_F = N . (p - P)  cross-track, m (> 0: right)
    psi_e = wrap(chi - psi_T(l))              course error, rad

In wind, guidance runs on the ground velocity: speed V_g and course chi replace V and psi
(docs/background.md §1.4). Because l is a state driven by the law below and not a closest-point
projection, the error kinematics have no singularity at the centre of curvature (Soetanto,
Lapierre & Pascoal 2003; Lapierre et al. 2006; docs/background.md §1.2-1.3):

    l_dot = V_g cos psi_e + K_l x_F
    r_c   = kappa l_dot + delta_dot - k_psi e - gamma V_g y_F (sin psi_e - sin delta) / e,
            e = psi_e - delta(y_F)

so that W = (x_F^2 + y_F^2)/2 + e^2/(2 gamma) has W_dot = -K_l x_F^2 + V_g y_F sin delta
- (k_psi/gamma) e^2 <= 0. The course-rate command becomes a bank command
phi_c = atan(V_g r_c / (g cos(chi - psi))) (Beard & McLain 2012), clipped to +-phi_max, and the
roll loop of Eqs. 1-2 tracks it.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from aerospline.errors import InputError
from aerospline.model.airframe import Airframe
from aerospline.sim import _kernels as laws
from aerospline.units import wrap_pi


class FollowerKind(enum.Enum):
    """Which guidance law flies the path."""

    VIRTUAL_TARGET = "virtual-target"
    L1 = "l1"


class ApproachKind(enum.Enum):
    """Shape of the approach angle delta(y_F) (docs/background.md §1.4)."""

    TANH = "tanh"  # delta = -theta_a tanh(k_delta y_F)
    LOOK_AHEAD = "look-ahead"  # delta = -asin(y_F / sqrt(y_F^2 + d^2)) = -atan(y_F / d)


@dataclass(frozen=True)
class VirtualTargetGains:
    """Gains of the virtual-target law; defaults of docs/background.md §1.5.

    Parameters
    ----------
    k_l_per_s : float
        Virtual-target gain K_l, 1/s (> 0).
    theta_a_rad : float
        Largest approach angle theta_a, rad, in (0, pi/2) (TANH).
    k_delta_per_m : float
        Approach steepness k_delta, 1/m (> 0) (TANH).
    k_psi_per_s : float
        Course-error gain k_psi, 1/s (> 0).
    gamma_per_m2 : float
        Cross-coupling gain gamma, 1/m^2 (> 0).
    approach : ApproachKind
        TANH (default) or LOOK_AHEAD.
    look_ahead_m : float
        Look-ahead distance d for LOOK_AHEAD, m (> 0).
    """

    k_l_per_s: float = 0.5
    theta_a_rad: float = 0.8
    k_delta_per_m: float = 0.02
    k_psi_per_s: float = 0.8
    gamma_per_m2: float = 5e-5
    approach: ApproachKind = ApproachKind.TANH
    look_ahead_m: float = 60.0

    def __post_init__(self) -> None:
        for name in ("k_l_per_s", "k_delta_per_m", "k_psi_per_s", "gamma_per_m2",
                     "look_ahead_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0 and math.isfinite(v)):
                raise InputError(f"follower.{name}: must be a finite number > 0, got {v!r}")
        if not 0 < self.theta_a_rad < math.pi / 2:
            raise InputError(f"follower.theta_a_rad: must be in (0, pi/2), "
                             f"got {self.theta_a_rad!r}")


@dataclass(frozen=True)
class L1Gains:
    """ArduPlane's L1 controller parameters (AP_L1_Control: NAVL1_PERIOD, NAVL1_DAMPING).

    L1 = zeta T V_g / pi and a = 4 zeta^2 V_g^2 / L1 sin(eta); linearised on a straight line the
    loop has omega_n = 2 pi / T and damping zeta.
    """

    period_s: float = 17.0
    damping: float = 0.75

    def __post_init__(self) -> None:
        if not self.period_s > 0:
            raise InputError(f"l1.period_s: must be > 0, got {self.period_s!r}")
        if not 0 < self.damping <= 2:
            raise InputError(f"l1.damping: must be in (0, 2], got {self.damping!r}")


@dataclass(frozen=True)
class RollLoopGains:
    """Second-order roll loop phi'' + 2 zeta w phi' + w^2 phi = w^2 phi_c (docs/background.md
    §1.4)."""

    omega_radps: float = 4.0
    zeta: float = 0.8

    def __post_init__(self) -> None:
        if not self.omega_radps > 0:
            raise InputError(f"roll.omega_radps: must be > 0, got {self.omega_radps!r}")
        if not self.zeta > 0:
            raise InputError(f"roll.zeta: must be > 0, got {self.zeta!r}")


# -- kernels -------------------------------------------------------------------------------------

def path_errors(pos_ne_m, course_rad, ref_ne_m, psi_t_rad):
    """x_F, y_F (m) and psi_e (rad) of positions relative to path frames, each (n,).

    >>> x, y, e = path_errors(np.array([[3.0, 4.0]]), np.array([0.1]), np.zeros((1, 2)),
    ...                       np.zeros(1))
    >>> x.tolist(), y.tolist(), e.round(12).tolist()
    ([3.0], [4.0], [0.1])
    """
    d = np.asarray(pos_ne_m, dtype=float) - ref_ne_m
    c, s = np.cos(psi_t_rad), np.sin(psi_t_rad)
    x_f = c * d[:, 0] + s * d[:, 1]
    y_f = -s * d[:, 0] + c * d[:, 1]
    return x_f, y_f, wrap_pi(np.asarray(course_rad) - psi_t_rad)


def vt_gains_args(gains: VirtualTargetGains) -> tuple[float, ...]:
    """The virtual-target gains in the order :func:`aerospline.sim._kernels.vt_law` takes them."""
    return (gains.k_l_per_s, gains.theta_a_rad, gains.k_delta_per_m, gains.k_psi_per_s,
            gains.gamma_per_m2,
            laws.APPROACH_TANH if gains.approach is ApproachKind.TANH
            else laws.APPROACH_LOOK_AHEAD, gains.look_ahead_m)


def _each(fn, *arrays):
    """Apply a scalar law to broadcast arrays element by element; a tuple of float arrays."""
    b = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in arrays))
    out = [fn(*(float(x) for x in row)) for row in zip(*(a.ravel() for a in b), strict=True)]
    shape = b[0].shape
    if out and isinstance(out[0], tuple):
        return tuple(np.array(col, dtype=float).reshape(shape) for col in zip(*out, strict=True))
    return np.array(out, dtype=float).reshape(shape)


def approach_angle(y_f_m, gains: VirtualTargetGains):
    """delta(y_F) (rad) and its slope d delta / d y_F (rad/m), each shaped like y_F."""
    g = vt_gains_args(gains)
    if np.ndim(y_f_m) == 0:
        return laws.approach(float(y_f_m), g[1], g[2], g[5], g[6])
    return _each(lambda y: laws.approach(y, g[1], g[2], g[5], g[6]), y_f_m)


def virtual_target_law(x_f_m, y_f_m, psi_e_rad, kappa_per_m, ground_speed_mps,
                       gains: VirtualTargetGains):
    """Virtual-target rate l_dot (m/s) and course-rate command r_c (rad/s), each (n,).

    :func:`aerospline.sim._kernels.vt_law` element by element (docs/background.md §1.3-1.4;
    module notes).
    """
    g = vt_gains_args(gains)
    return _each(lambda x, y, e, k, v: laws.vt_law(x, y, e, k, v, *g), x_f_m, y_f_m, psi_e_rad,
                 kappa_per_m, ground_speed_mps)


def lyapunov(x_f_m, y_f_m, psi_e_rad, gains: VirtualTargetGains):
    """W = (x_F^2 + y_F^2)/2 + (psi_e - delta)^2 / (2 gamma), m^2 (docs/background.md §1.4)."""
    delta, _ = approach_angle(y_f_m, gains)
    e = np.asarray(psi_e_rad) - delta
    return 0.5 * (np.square(x_f_m) + np.square(y_f_m)) + e * e / (2 * gains.gamma_per_m2)


def bank_command(course_rate_radps, ground_speed_mps, course_rad, heading_rad, max_bank_rad):
    """phi_c = atan(V_g chi_dot / (g cos(chi - psi))), clipped to +-phi_max, rad (n,).

    ``max_bank_rad`` is one limit or one per element.
    """
    return _each(laws.bank_from_course_rate, course_rate_radps, ground_speed_mps, course_rad,
                 heading_rad, max_bank_rad)


def l1_lateral_accel(pos_ne_m, ground_vel_ne_mps, ref_ne_m, y_f_m, psi_e_rad, psi_t_rad,
                     gains: L1Gains):
    """ArduPlane L1 lateral acceleration a (m/s^2, > 0 to the right), each (n,).

    ``ref_ne_m`` is the point on the path L1 ahead of the vehicle (forward intersection of the
    radius-L1 circle with the path) where it exists; where |y_F| > L1 / sqrt(2) the capture
    limit of AP_L1_Control applies instead (:func:`aerospline.sim._kernels.l1_accel`).
    ``psi_t_rad`` is not needed by the law (kept for the callers' symmetry).
    """
    vel = np.asarray(ground_vel_ne_mps, dtype=float)
    pos, ref = np.asarray(pos_ne_m, dtype=float), np.asarray(ref_ne_m, dtype=float)
    vg = np.hypot(vel[:, 0], vel[:, 1])
    chi = np.arctan2(vel[:, 1], vel[:, 0])
    los = np.arctan2(ref[:, 1] - pos[:, 1], ref[:, 0] - pos[:, 0])
    l1 = l1_distance(vg, gains)
    return _each(lambda v, c, y, e, s, d: laws.l1_accel(v, c, y, e, s, d, gains.damping),
                 vg, chi, y_f_m, psi_e_rad, los, l1)


def l1_distance(ground_speed_mps, gains: L1Gains):
    """L1 = zeta T V_g / pi, m (AP_L1_Control)."""
    return _each(lambda v: laws.l1_length(v, gains.period_s, gains.damping), ground_speed_mps)


def roll_loop(phi_c_rad, phi_rad, p_radps, airframe, gains: RollLoopGains):
    """Aileron delta_a (Eq. 1 units) that makes the bank track phi_c within +-phi_max.

    :func:`aerospline.sim._kernels.roll_aileron`: the second-order loop
    delta_a = [w^2 (phi_c - phi) - (2 zeta w + L_p) p] / L_delta_a with the bank envelope that
    keeps |phi| <= phi_max, clipped to +-(-L_p p_max / L_delta_a) so the roll rate stays within
    p_max (docs/background.md §1.4). ``airframe`` is one Airframe or one per element.
    """
    one = isinstance(airframe, Airframe)
    afs = [airframe] if one else list(airframe)
    cols = np.array([[a.roll_damping_per_s, a.roll_control_per_s, a.max_aileron_radps,
                      a.max_bank_rad,
                      *laws.envelope_rates(a.roll_time_constant_s, a.max_roll_rate_radps,
                                           gains.omega_radps)] for a in afs])
    w, z = gains.omega_radps, gains.zeta
    # one airframe: its parameters as scalars, so scalar inputs give a scalar aileron
    params = cols[0] if one else cols.T
    return _each(lambda c, f, p, lp, lda, lim, b, brake, mu:
                 laws.roll_aileron(c, f, p, w, z, lp, lda, lim, b, brake, mu),
                 phi_c_rad, phi_rad, p_radps, *params)
