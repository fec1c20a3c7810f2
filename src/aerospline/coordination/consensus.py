"""Proportional-integral consensus on coordination states, discrete time (Sec. 5).

docs/background.md §2, after Xargay et al., JGCD 36(2), 2013 (the paper's Ref. 6/10):

    E_i   = sum_{j in N_i} (xi_i - xi_hat_j)                      disagreement, s
    leader:     u_1 = 1 - a E_1                                   (no integrator: pins the clock)
    followers:  u_i = chi_i - a E_i,   chi_i <- chi_i - b dt E_i   (integrator, chi_i(0) = 1)
    v_c,i = sat_[v_min, v_max]( (u_i v_d,i(xi_i) - K_l x_F,i) / cos psi_e,i )

u is dimensionless (the commanded rate of xi), a in 1/s, b in 1/s^2. The speed term cancels the
virtual-target law l_dot = V cos psi_e + K_l x_F (sim.follower), so that xi_dot = u when the
vehicle flies v_c. While |psi_e| exceeds the acquisition angle (60 deg) the division by
cos psi_e is skipped (v_c = u v_d). In wind the ground-speed demand is turned into an airspeed
with the known mean wind along the current course.

Anti-windup: chi is frozen while v_c sits on a limit in the direction the integrator pushes, and
is clamped to [v_min / v_d, v_max / v_d].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aerospline.errors import InputError


@dataclass(frozen=True)
class ConsensusGains:
    """Gains of the PI consensus law (docs/background.md §2.2).

    Parameters
    ----------
    a_per_s : float
        Proportional gain a, 1/s (> 0).
    b_per_s2 : float
        Integral gain b, 1/s^2 (>= 0; 0 disables the followers' integrators).
    acquisition_angle_rad : float
        Above this |psi_e| the 1/cos(psi_e) compensation is skipped, rad, in (0, pi/2).
    rate_damping : float
        Damping c (dimensionless, >= 0) on the vehicle's own measured xi rate r_i:
        u_i -= c (r_i - 1). The speed loop lags the command (first order, time constant tau),
        so two vehicles' disagreement obeys tau e'' + (1 + c) e' + 2 a e = 0: without c a fast
        a rings (zeta = 1 / (2 sqrt(2 a tau)), 0.28 at a = 0.8 /s, tau = 2 s); c also
        opposes the rate changes gusts cause. 0 (default) leaves the law as above.

    For two vehicles on one link e = xi_1 - xi_2 obeys e'' + 2a e' + b e = 0 (unsaturated), so
    omega_n = sqrt(b) and zeta = a / sqrt(b); the defaults give zeta = 2, omega_n = 0.1 rad/s.
    """

    a_per_s: float = 0.2
    b_per_s2: float = 0.01
    acquisition_angle_rad: float = math.radians(60.0)
    rate_damping: float = 0.0

    def __post_init__(self) -> None:
        if not self.a_per_s > 0:
            raise InputError(f"consensus.a_per_s: must be > 0, got {self.a_per_s!r}")
        if not self.b_per_s2 >= 0:
            raise InputError(f"consensus.b_per_s2: must be >= 0, got {self.b_per_s2!r}")
        if not (self.rate_damping >= 0 and math.isfinite(self.rate_damping)):
            raise InputError(f"consensus.rate_damping: must be a finite number >= 0, "
                             f"got {self.rate_damping!r}")
        if not 0 < self.acquisition_angle_rad < math.pi / 2:
            raise InputError("consensus.acquisition_angle_rad: must be in (0, pi/2), "
                             f"got {self.acquisition_angle_rad!r}")


def disagreement(xi_s, estimates_s) -> tuple[np.ndarray, np.ndarray]:
    """E_i = sum over heard neighbours j of (xi_i - xi_hat_j), and the count |N_i|.

    Parameters
    ----------
    xi_s : array (n,)
        Own coordination states, s.
    estimates_s : array (n, n)
        ``estimates_s[i, j]`` is receiver i's estimate of xi_j, s; NaN where j is not heard
        (and on the diagonal).

    Returns
    -------
    E : array (n,), s;  count : array (n,) int

    >>> e, c = disagreement(np.array([1.0, 3.0]), np.array([[np.nan, 3.0], [np.nan, np.nan]]))
    >>> e.tolist(), c.tolist()
    ([-2.0, 0.0], [1, 0])
    """
    xi = np.asarray(xi_s, dtype=float)
    est = np.asarray(estimates_s, dtype=float)
    heard = np.isfinite(est)
    diff = np.where(heard, xi[:, None] - np.where(heard, est, 0.0), 0.0)
    return diff.sum(axis=1), heard.sum(axis=1)


def rate_command(chi, e_s, is_leader, gains: ConsensusGains, rate=None) -> np.ndarray:
    """u_i: 1 - a E for the leader, chi - a E for followers, less c (r_i - 1) given the own
    measured xi rates r_i (``rate``, ConsensusGains.rate_damping), shape (n,)."""
    base = np.where(is_leader, 1.0, chi)
    u = base - gains.a_per_s * np.asarray(e_s, dtype=float)
    if rate is not None:
        u = u - gains.rate_damping * (np.asarray(rate, dtype=float) - 1.0)
    return u


def speed_command(u, desired_speed_mps, along_error_m, psi_e_rad, course_rad, *,
                  min_speed_mps, max_speed_mps, k_l_per_s: float,
                  gains: ConsensusGains, wind_ne_mps=(0.0, 0.0), ground_speed_max_mps=None):
    """Airspeed command v_c from the rate command u (docs/background.md §2.2), saturated.

    Parameters
    ----------
    u : array (n,)
        Commanded xi rate (dimensionless).
    desired_speed_mps : array (n,)
        v_d,i(xi_i), m/s.
    along_error_m, psi_e_rad, course_rad : array (n,)
        Path-following along-track error x_F (m), course error psi_e (rad) and ground course (rad).
    k_l_per_s : float
        Virtual-target gain K_l of the follower (0 for a projection-based follower).
    min_speed_mps, max_speed_mps : float or array (n,)
        Each vehicle's speed band, m/s.
    wind_ne_mps : (2,) or arrays
        Known mean wind (north, east), m/s, used to turn the ground-speed demand into airspeed.
    ground_speed_max_mps : array (n,), optional
        Largest ground speed the path ahead can be flown at (its turns within the bank
        limit), m/s: the ground-speed demand is capped there before it becomes an airspeed, so
        that catching up never widens a turn beyond what the bank can hold.

    Returns
    -------
    v_c : array (n,), m/s;  saturated : array (n,) int in {-1, 0, +1} (at v_min / free / at v_max)
    """
    cos_e = np.cos(psi_e_rad)
    acquiring = np.abs(psi_e_rad) > gains.acquisition_angle_rad
    ground = np.where(acquiring, u * desired_speed_mps,
                      (u * desired_speed_mps - k_l_per_s * along_error_m)
                      / np.where(acquiring, 1.0, cos_e))
    ground = np.maximum(ground, 0.0)
    if ground_speed_max_mps is not None:
        ground = np.minimum(ground, ground_speed_max_mps)
    # Airspeed vector = ground velocity along the course minus the wind.
    an = ground * np.cos(course_rad) - wind_ne_mps[0]
    ae = ground * np.sin(course_rad) - wind_ne_mps[1]
    air = np.hypot(an, ae)
    sat = np.where(air > max_speed_mps, 1, np.where(air < min_speed_mps, -1, 0))
    return np.clip(air, min_speed_mps, max_speed_mps), sat


def integrate(chi, e_s, is_leader, saturated, desired_speed_mps, dt_s: float,
              gains: ConsensusGains, *, min_speed_mps: float, max_speed_mps: float) -> np.ndarray:
    """One integrator step chi <- chi - b dt E with anti-windup; leaders keep chi = 1."""
    d = -gains.b_per_s2 * dt_s * np.asarray(e_s, dtype=float)
    # Freeze while the speed sits on the limit the integrator pushes towards.
    frozen = ((saturated > 0) & (d > 0)) | ((saturated < 0) & (d < 0))
    new = np.where(frozen, chi, chi + d)
    new = np.clip(new, min_speed_mps / desired_speed_mps, max_speed_mps / desired_speed_mps)
    return np.where(is_leader, 1.0, new)


@dataclass
class ConsensusStep:
    """What one tick of :func:`consensus_step` returns (all arrays (n,))."""

    speed_command_mps: np.ndarray
    chi: np.ndarray
    u: np.ndarray
    disagreement_s: np.ndarray
    neighbours: np.ndarray
    saturated: np.ndarray


def consensus_step(xi_s, estimates_s, chi, is_leader, desired_speed_mps, along_error_m,
                   psi_e_rad, course_rad, dt_s: float, gains: ConsensusGains, *,
                   min_speed_mps, max_speed_mps, k_l_per_s: float,
                   wind_ne_mps=(0.0, 0.0), ground_speed_max_mps=None,
                   rate=None) -> ConsensusStep:
    """One coordination tick of docs/background.md §2.4, steps 3-5 (rate limit left to caller).

    ``estimates_s`` (n, n) holds the latest neighbour estimates (NaN where unheard), e.g. from
    :meth:`aerospline.coordination.network.NeighbourEstimates.estimates`. A vehicle that hears
    nobody flies u = chi (leader: u = 1).
    """
    e, count = disagreement(xi_s, estimates_s)
    u = rate_command(chi, e, is_leader, gains, rate)
    v_c, sat = speed_command(u, desired_speed_mps, along_error_m, psi_e_rad, course_rad,
                             min_speed_mps=min_speed_mps, max_speed_mps=max_speed_mps,
                             k_l_per_s=k_l_per_s, gains=gains, wind_ne_mps=wind_ne_mps,
                             ground_speed_max_mps=ground_speed_max_mps)
    chi_new = integrate(chi, e, is_leader, sat, desired_speed_mps, dt_s, gains,
                        min_speed_mps=min_speed_mps, max_speed_mps=max_speed_mps)
    return ConsensusStep(v_c, chi_new, u, e, count, sat)


#: Gains that bench/coordination_bench.py validated for team missions: a = 0.8 /s, b = 0.0625 /s^2,
#: rate damping c = 1.5 (with the simulator's 2 s speed loop: zeta about 0.7 instead of 0.28).
#: In 8 m/s wind with 1.5 m/s gusts and 30 % packet loss the arrival spread stayed within 0.5 s on
#: each of 40 seeds (virtual target: median 0.18 / 0.21 s, worst 0.36 / 0.31 s on seeds 0-19 /
#: 20-39; L1 seeds 0-19: 0.18 / 0.37 s), and the worst cross-track fell from 11.5 to 5.1 m. Before:
#: a = 0.5 without damping left 0.50 s (virtual target) and 0.55 s (L1) worst over 20 seeds;
#: a = 0.8 without damping rang (speed swinging across the band) and one seed left the path by
#: 36 m in a downwind turn; the class defaults gave 0.53 / 0.78 s median / worst over 10 seeds.
#: ``aerospline simulate`` and ``aerospline run`` fly with these.
TEAM_GAINS = ConsensusGains(a_per_s=0.8, b_per_s2=0.0625, rate_damping=1.5)
