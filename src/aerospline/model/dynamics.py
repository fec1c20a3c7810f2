"""The planar equations of motion, Eqs. 1-5, with wind, and their integration."""

from __future__ import annotations

import numpy as np

from aerospline.model.airframe import Airframe
from aerospline.units import G_MPS2

#: State vector of Eq. 6: roll rate p (rad/s), bank phi (rad), heading psi (rad),
#: north x (m), east y (m).
STATE_NAMES = ("p_radps", "phi_rad", "psi_rad", "north_m", "east_m")


def dynamics(state, aileron_radps, speed_mps, l_p, l_da, wind_ne_mps=(0.0, 0.0)):
    """State derivative of Eqs. 1-5 (Eq. 6 ordering), vectorized over leading axes.

    Parameters
    ----------
    state : array (..., 5)
        (p, phi, psi, x, y) in rad/s, rad, rad, m, m.
    aileron_radps : array (...)
        Aileron delta_a scaled as a roll-rate command, rad/s (Eq. 7).
    speed_mps : float or array
        Airspeed V, m/s.
    l_p, l_da : float
        Roll damping L_p (1/s, negative) and control derivative L_delta_a.
    wind_ne_mps : (2,)
        Wind velocity (north, east), m/s; added to the air-relative velocity of Eqs. 4-5.
    """
    s = np.asarray(state, dtype=float)
    p, phi, psi = s[..., 0], s[..., 1], s[..., 2]
    d = np.empty_like(s)
    d[..., 0] = l_p * p + l_da * np.asarray(aileron_radps)  # Eq. 1
    d[..., 1] = p  # Eq. 2
    d[..., 2] = G_MPS2 * np.tan(phi) / speed_mps  # Eq. 3
    d[..., 3] = speed_mps * np.cos(psi) + wind_ne_mps[0]  # Eq. 4
    d[..., 4] = speed_mps * np.sin(psi) + wind_ne_mps[1]  # Eq. 5
    return d


def rk4_step(state, aileron_radps, dt_s, airframe: Airframe, *, speed_mps=None,
             wind_ne_mps=(0.0, 0.0)):
    """One classical Runge-Kutta step of Eqs. 1-5 with the aileron held over ``dt_s``."""
    v = airframe.speed_mps if speed_mps is None else speed_mps
    lp, lda = airframe.roll_damping_per_s, airframe.roll_control_per_s
    k1 = dynamics(state, aileron_radps, v, lp, lda, wind_ne_mps)
    k2 = dynamics(state + 0.5 * dt_s * k1, aileron_radps, v, lp, lda, wind_ne_mps)
    k3 = dynamics(state + 0.5 * dt_s * k2, aileron_radps, v, lp, lda, wind_ne_mps)
    k4 = dynamics(state + dt_s * k3, aileron_radps, v, lp, lda, wind_ne_mps)
    return state + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def simulate(state0, aileron_of_t, duration_s: float, dt_s: float, airframe: Airframe, *,
             wind_ne_mps=(0.0, 0.0)):
    """Integrate Eqs. 1-5 from ``state0`` under ``aileron_of_t(t, state)``.

    Returns times (n,) in s and states (n, 5).
    """
    n = int(np.ceil(duration_s / dt_s))
    out = np.empty((n + 1, 5))
    out[0] = state0
    t = np.arange(n + 1) * dt_s
    for k in range(n):
        u = aileron_of_t(t[k], out[k])
        out[k + 1] = rk4_step(out[k], u, dt_s, airframe, wind_ne_mps=wind_ne_mps)
    return t, out
