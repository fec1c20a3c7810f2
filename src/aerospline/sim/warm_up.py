"""The flight kernels, called once on a tiny team (the ``flight`` group of
:mod:`aerospline.warmup`).

``aerospline warmup`` runs :func:`warm_up_kernels` in a process of its own so that numba compiles
(or loads from its disk cache) the path-following, roll-loop, integration and coordination
kernels a mission's flight uses before the first ``aerospline run`` needs them.
"""

from __future__ import annotations

import numpy as np

from aerospline.model.airframe import PRESETS
from aerospline.sim.simulate import SimConfig, WindModel, simulate_team
from aerospline.spline import SplinePiece, Trajectory, clamped_uniform_knots

__all__ = ["warm_up_kernels"]


def _line(start_ne_m, length_m: float, speed_mps: float) -> Trajectory:
    u = np.linspace(0.0, 1.0, 12)
    cp = np.asarray(start_ne_m, float) + np.outer(u * length_m, [1.0, 0.0])
    return Trajectory.of([SplinePiece(4, clamped_uniform_knots(4, 12), cp)], speed_mps)


def warm_up_kernels() -> None:
    """Fly two vehicles along two parallel 400 m lines for a few seconds, in gusty wind, with
    consensus on the coordination states (Sec. 5), so every flight kernel is called once."""
    airframe = next(iter(PRESETS.values()))
    v = airframe.speed_mps
    team = [_line((0.0, 0.0), 400.0, v), _line((0.0, 100.0), 400.0, v)]
    simulate_team(team, airframe, wind=WindModel(mean_ne_mps=(2.0, -1.0), gust_std_mps=1.0),
                  config=SimConfig(max_duration_s=5.0, seed=0), initial_length_m=[0.0, 10.0])
