"""Physical constants, the frame convention and angle helpers.

Frame (written once, used everywhere): local tangent plane, x north and y east in metres,
heading psi clockwise from north in radians, so psi = pi/2 flies east:

    x_dot = V cos(psi),   y_dot = V sin(psi)        (Eqs. 4-5)
    psi_dot = g tan(phi) / V                          (Eq. 3)

Positive bank phi turns right (clockwise). Positions are arrays of shape (n, 2) with columns
(north_m, east_m). Inside the package everything is SI and radians; degrees appear only at the
input/output edge (``io``, ``cli``), through :func:`deg_to_rad` and :func:`rad_to_deg`.
"""

from __future__ import annotations

import numpy as np

#: Standard gravity, m/s^2 (Table 1 of the paper).
G_MPS2 = 9.80665

TWO_PI = 2.0 * np.pi


def wrap_pi(angle_rad):
    """Wrap angles to [-pi, pi).

    >>> float(wrap_pi(3 * np.pi / 2))
    -1.5707963267948966
    """
    return (np.asarray(angle_rad) + np.pi) % TWO_PI - np.pi


def wrap_2pi(angle_rad):
    """Wrap angles to [0, 2 pi)."""
    return np.asarray(angle_rad) % TWO_PI


def deg_to_rad(angle_deg):
    """Degrees to radians (edge helper)."""
    return np.deg2rad(angle_deg)


def rad_to_deg(angle_rad):
    """Radians to degrees (edge helper)."""
    return np.rad2deg(angle_rad)


def heading_vector(psi_rad):
    """Unit vector(s) (north, east) of heading psi, shape (..., 2)."""
    psi = np.asarray(psi_rad, dtype=float)
    return np.stack([np.cos(psi), np.sin(psi)], axis=-1)


def heading_of(vec_ne):
    """Heading psi in [-pi, pi] of vector(s) (north, east) (Eq. 10)."""
    v = np.asarray(vec_ne, dtype=float)
    return np.arctan2(v[..., 1], v[..., 0])


def wind_vector(speed_mps: float, from_rad: float) -> np.ndarray:
    """Wind velocity (north, east) m/s for a wind of ``speed_mps`` blowing FROM ``from_rad``."""
    return -speed_mps * np.array([np.cos(from_rad), np.sin(from_rad)])
