"""A mission's spline and feasibility kernels, called once on a planner-like leg.

``aerospline run`` and ``plan`` run :func:`mission_kernels` on their first use on a machine while
a second process compiles the team-search kernels (:func:`aerospline.warmup.compile_ahead`), so
that numba compiles (or loads from its disk cache) the kernels of the fit, the check, the cuts
and the subdivision before the mission needs them.
"""

from __future__ import annotations

import numpy as np

from aerospline.model.airframe import PRESETS
from aerospline.spline.feasibility import check_feasibility
from aerospline.spline.flyable import fit_feasible
from aerospline.spline.subdivision import subdivide
from aerospline.spline.trajectory import Trajectory

__all__ = ["mission_kernels"]


def mission_kernels() -> None:
    """Fit a planner-like leg as the planner does (Sec. 6.1: fit, check, refit), check it in
    wind, cut it, join it and subdivide a piece (Sec. 6.3), so that numba compiles or loads
    the spline and feasibility kernels a mission uses."""
    airframe = next(iter(PRESETS.values()))
    # 400 m straight, a 150 m-radius quarter turn, 400 m straight; a sub-goal mid-turn
    s = np.arange(0.0, 400.0, 2.0)
    a = np.linspace(0.0, np.pi / 2, 118)
    pts = np.concatenate([np.c_[s, np.zeros_like(s)],
                          np.c_[400.0 + 150.0 * np.sin(a), 150.0 - 150.0 * np.cos(a)],
                          np.c_[np.full_like(s, 550.0), 150.0 + 2.0 + s]])
    fit, _ = fit_feasible(pts, airframe, [len(s) + 59])
    traj = fit.trajectory
    check_feasibility(traj, airframe, wind_ne_mps=np.array([3.0, -2.0]), gust_mps=1.0)
    length = traj.length_m
    part = traj.between(0.3 * length, 0.8 * length)
    joined = Trajectory.join([traj.between(0.0, 0.3 * length), part])
    joined.sample(5.0)
    joined.position_at_time(np.linspace(0.0, joined.duration_s, 50))
    joined.derivatives_at_length(np.linspace(0.0, joined.length_m, 50))
    piece = part.pieces[0]
    subdivide(piece, 0.5 * piece.length_m)
