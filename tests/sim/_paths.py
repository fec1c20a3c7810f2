"""Test trajectories built from SplinePiece directly (no dependence on spline.fit)."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_lsq_spline

from aerospline.spline import SplinePiece, Trajectory, clamped_uniform_knots


def line_piece(start_ne_m, psi_rad: float, length_m: float) -> SplinePiece:
    """A straight piece: 12 equally spaced collinear control points."""
    u = np.linspace(0.0, 1.0, 12)
    cp = np.asarray(start_ne_m, float) + np.outer(u * length_m, [np.cos(psi_rad),
                                                                  np.sin(psi_rad)])
    return SplinePiece(4, clamped_uniform_knots(4, 12), cp)


def arc_piece(center_ne_m, radius_m: float, bearing0_rad: float, bearing1_rad: float
              ) -> SplinePiece:
    """An arc (bearing from the centre, clockwise from north) by scipy's make_lsq_spline."""
    t = clamped_uniform_knots(4, 12)
    u = np.linspace(0.0, t[-1], 400)
    ang = bearing0_rad + (bearing1_rad - bearing0_rad) * u / t[-1]
    pts = np.c_[center_ne_m[0] + radius_m * np.cos(ang), center_ne_m[1] + radius_m * np.sin(ang)]
    w = np.ones(u.size)
    w[0] = w[-1] = 1e6  # pin the ends
    spl = make_lsq_spline(u, pts, t, k=4, w=w)
    return SplinePiece(4, t, spl.c)


def circle(radius_m: float, laps: int, speed_mps: float, *, right: bool = True) -> Trajectory:
    """Laps of a circle around the origin, starting at (0, -R) heading north, 4 pieces a lap."""
    s = 1.0 if right else -1.0
    pieces = []
    for k in range(4 * laps):
        b0 = -s * np.pi / 2 + s * np.pi / 2 * k
        pieces.append(arc_piece((0.0, 0.0), radius_m, b0, b0 + s * np.pi / 2))
    return Trajectory.of(pieces, speed_mps)


def hairpin(speed_mps: float, *, leg_m: float = 600.0, radius_m: float = 200.0) -> Trajectory:
    """A straight north, a 180 deg left arc, a straight back south (a follower test path)."""
    return Trajectory.of([
        line_piece((0.0, 0.0), 0.0, leg_m),
        arc_piece((leg_m, -radius_m), radius_m, np.pi / 2, -np.pi / 2),
        line_piece((leg_m, -2 * radius_m), np.pi, leg_m),
    ], speed_mps)
