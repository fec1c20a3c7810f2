"""aerospline: trajectory management for coordinated fixed-wing UAV surveillance teams.

Implements Keller et al., "A Computationally Efficient Approach to Trajectory Management for
Coordinated Aerial Surveillance": airframe model (Eqs. 1-5), route planning, clamped uniform
quartic B-spline trajectories (Sec. 6, App. A-D), coordination and mission management.
"""

__version__ = "0.1.0"

from aerospline import warmup as _warmup  # noqa: E402 - after the version, before any kernel

_warmup.ensure_cache_location()  # a writable numba cache, also for read-only installs
_warmup.skip_blas_probe()  # numba's registry without SciPy's linear algebra (no kernel uses it)
