"""State-lattice motion primitives generated from the airframe's own roll dynamics (Sec. 4, Fig. 2).

Lattice (algorithms.md Sec. 3.1): states (north, east, heading) on a square grid of step
``resolution_m`` with 16 headings whose straight moves end on grid points, i.e. the directions
(1, 0), (2, 1), (1, 1), (1, 2) per quadrant (0, 26.57, 45, 63.43 deg, ...).

Every primitive starts and ends at level roll (phi = 0, p = 0) on a lattice state. A turn is
straight(a) + roll-in + steady bank + roll-out + straight(b); the roll transients are flown by the
airframe's Eqs. 1-2 (:func:`aerospline.model.rk4_step`) with the aileron saturated at the value that
holds ``max_roll_rate_radps`` against damping, so |p| < p_max and |phi| <= phi_max along the whole
primitive, including the roll lag of ``roll_time_constant_s``. The straight lengths a, b >= 0 solve
the 2x2 linear system that puts the end exactly on a grid point (as SBPL's generator does for
line + arc). Cost = flight time.

Primitive sets are generated per airframe and lattice and cached on disk under
``$AEROSPLINE_CACHE`` (default ``~/.cache/aerospline``), keyed by a hash of both.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from aerospline.errors import InputError
from aerospline.model import Airframe, rk4_step
from aerospline.units import G_MPS2

#: Bump when the generator changes, so stale caches are not reused.
GENERATOR_VERSION = 5

#: Integer grid directions (north, east) of the 16 lattice headings, psi increasing from north.
DIRECTIONS_16 = np.array(
    [[1, 0], [2, 1], [1, 1], [1, 2], [0, 1], [-1, 2], [-1, 1], [-2, 1],
     [-1, 0], [-2, -1], [-1, -1], [-1, -2], [0, -1], [1, -2], [1, -1], [2, -1]],
    dtype=np.int64,
)

#: Lattice headings, rad, in [0, 2 pi).
HEADINGS_16 = np.mod(np.arctan2(DIRECTIONS_16[:, 1], DIRECTIONS_16[:, 0]), 2 * np.pi)


@dataclass(frozen=True)
class LatticeSpec:
    """Lattice and control-set settings.

    Parameters
    ----------
    resolution_m : float
        Grid step, m (> 0); about r_min / 4 to r_min / 2 (algorithms.md Sec. 3.1).
    straight_steps : tuple of int
        Straight primitives, in multiples of each heading's grid direction.
    turn_bins : tuple of int
        Heading changes of the turn primitives, in heading bins (each used left and right).
    sample_dt_s : float
        Integration and sampling step of the dynamics, s.
    limit_fraction : float
        Fraction in (0, 1] of the bank limit and of the aileron authority (hence of p_max) the
        turns use. Below 1 it leaves the margin that a spline fitted to a chain of primitives
        needs to stay feasible (algorithms.md Sec. 1.4 suggests planning at ~0.7-0.8 of the
        limits).
    """

    resolution_m: float = 50.0
    straight_steps: tuple[int, ...] = (1, 3)
    turn_bins: tuple[int, ...] = (1, 2, 4)
    sample_dt_s: float = 0.02
    limit_fraction: float = 0.8

    def __post_init__(self) -> None:
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise InputError(
                f"resolution_m: must be a finite number > 0, got {self.resolution_m!r}")
        if not self.straight_steps or not all(isinstance(k, int) and k >= 1
                                              for k in self.straight_steps):
            raise InputError(f"straight_steps: must be integers >= 1, got {self.straight_steps!r}")
        if not all(isinstance(k, int) and 1 <= k <= 7 for k in self.turn_bins):
            raise InputError(f"turn_bins: must be integers in [1, 7], got {self.turn_bins!r}")
        if not (0 < self.sample_dt_s <= 0.5):
            raise InputError(f"sample_dt_s: must be in (0, 0.5] s, got {self.sample_dt_s!r}")
        if not (0 < self.limit_fraction <= 1):
            raise InputError(f"limit_fraction: must be in (0, 1], got {self.limit_fraction!r}")

    @property
    def n_headings(self) -> int:
        """Number of lattice headings (16)."""
        return len(HEADINGS_16)


@dataclass(frozen=True)
class PrimitiveSet:
    """Motion primitives of one airframe on one lattice (plain arrays, translated to any node).

    Attributes
    ----------
    spec : LatticeSpec
    airframe : Airframe
    start_heading, end_heading : int arrays (k,)
        Lattice heading indices at both ends.
    end_cell : int array (k, 2)
        End offset in grid cells (north, east) from the start node.
    duration_s, length_m : float arrays (k,)
        Flight time (the cost) and arc length.
    sample_start : int array (k + 1,)
        Row ranges of each primitive in ``samples``.
    samples : float array (N, 6)
        (t_s, north_m, east_m, psi_rad, phi_rad, p_radps) relative to a start node at the origin,
        psi unwrapped; first and last rows are the end states.
    """

    spec: LatticeSpec
    airframe: Airframe
    start_heading: np.ndarray
    end_heading: np.ndarray
    end_cell: np.ndarray
    duration_s: np.ndarray
    length_m: np.ndarray
    sample_start: np.ndarray
    samples: np.ndarray

    def __len__(self) -> int:
        return int(self.start_heading.shape[0])

    def samples_of(self, k: int) -> np.ndarray:
        """Sample rows (m, 6) of primitive ``k``."""
        return self.samples[self.sample_start[k]:self.sample_start[k + 1]]

    def from_heading(self, h: int) -> np.ndarray:
        """Indices of the primitives that start at heading index ``h``."""
        return np.flatnonzero(self.start_heading == h)

    @property
    def headings_rad(self) -> np.ndarray:
        """Lattice headings, rad."""
        return HEADINGS_16


def _roll_in_time(phi_target: float, p_ss: float, tau: float) -> tuple[float, float]:
    """Durations (t1, t2) of full and reversed aileron that reach ``phi_target`` with p = 0.

    First-order roll (Eq. 1) with steady roll rate +/-p_ss: phase 1 from p = 0 for t1, then
    reversed until p = 0 again after t2 = tau ln(2 - exp(-t1/tau)); the bank gained is
    p_ss (t1 - tau (1 - e1)) + tau p1 - p_ss t2 with e1 = exp(-t1/tau), p1 = p_ss (1 - e1).
    """

    def bank(t1: float) -> tuple[float, float]:
        e1 = math.exp(-t1 / tau)
        p1 = p_ss * (1.0 - e1)
        t2 = tau * math.log(2.0 - e1)
        return p_ss * (t1 - tau * (1.0 - e1)) + tau * p1 - p_ss * t2, t2

    lo, hi = 0.0, 1.0
    while bank(hi)[0] < phi_target:
        hi *= 2.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if bank(mid)[0] < phi_target:
            lo = mid
        else:
            hi = mid
    t1 = 0.5 * (lo + hi)
    return t1, bank(t1)[1]


def _fly(airframe: Airframe, phases: list[tuple[float, float]], dt_s: float) -> np.ndarray:
    """Integrate Eqs. 1-5 from the origin heading north through (duration, aileron) phases.

    Returns rows (t, north, east, psi, phi, p).
    """
    state = np.zeros(5)
    rows = [np.r_[0.0, state[3], state[4], state[2], state[1], state[0]]]
    t = 0.0
    for dur, aileron in phases:
        if dur <= 1e-9:  # a vanishing phase would only duplicate a row
            continue
        n = max(1, math.ceil(dur / dt_s))
        h = dur / n
        for _ in range(n):
            state = rk4_step(state, aileron, h, airframe)
            t += h
            rows.append(np.r_[t, state[3], state[4], state[2], state[1], state[0]])
    return np.array(rows)


def _turn_core(airframe: Airframe, dpsi: float, dt_s: float, fraction: float) -> np.ndarray:
    """Roll-in, steady bank, roll-out for a right turn of ``dpsi`` > 0 rad, from heading 0.

    Uses ``fraction`` of the bank limit and of the aileron that holds p_max.
    """
    v = airframe.speed_mps
    tau = airframe.roll_time_constant_s
    p_ss = airframe.max_roll_rate_radps * fraction
    aileron = airframe.max_aileron_radps * fraction

    def manoeuvre(phi_h: float, t_hold: float) -> np.ndarray:
        t1, t2 = _roll_in_time(phi_h, p_ss, tau)
        # roll-out is not the time reverse of roll-in (t1 != t2), so it is flown, not mirrored
        return _fly(airframe, [(t1, aileron), (t2, -aileron), (t_hold, 0.0), (t1, -aileron),
                               (t2, aileron)], dt_s)

    phi_h = airframe.max_bank_rad * min(fraction, 1.0 - 1e-9)  # strictly inside the limit
    dpsi_rolls = float(manoeuvre(phi_h, 0.0)[-1, 3])
    if dpsi_rolls > dpsi:  # the heading change is too small for a full roll: bank less
        lo, hi = 0.0, phi_h
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            if float(manoeuvre(mid, 0.0)[-1, 3]) > dpsi:
                hi = mid
            else:
                lo = mid
        phi_h = lo
        dpsi_rolls = float(manoeuvre(phi_h, 0.0)[-1, 3])
    rate = G_MPS2 * math.tan(phi_h) / v
    rows = manoeuvre(phi_h, max(0.0, (dpsi - dpsi_rolls) / rate))
    if abs(rows[-1, 3] - dpsi) > 1e-6:  # cannot happen unless the bisection failed
        raise RuntimeError(f"turn core misses its heading change by {rows[-1, 3] - dpsi:.2e} rad")
    return rows


def _rotate(rows: np.ndarray, psi0: float, mirror: bool) -> np.ndarray:
    """Rows of a primitive flown from heading 0 re-expressed for heading psi0 (and mirrored)."""
    out = rows.copy()
    if mirror:  # a left turn is the right turn reflected about the initial track
        out[:, 2] *= -1.0
        out[:, 3] *= -1.0
        out[:, 4] *= -1.0
        out[:, 5] *= -1.0
    c, s = math.cos(psi0), math.sin(psi0)
    n, e = out[:, 1].copy(), out[:, 2].copy()
    out[:, 1] = c * n - s * e
    out[:, 2] = s * n + c * e
    out[:, 3] += psi0
    return out


def _straight_rows(length_m: float, psi: float, v: float, dt_s: float, t0: float = 0.0,
                   origin=(0.0, 0.0)) -> np.ndarray:
    n = math.ceil(length_m / (v * dt_s)) if length_m > 1e-9 else 0  # no duplicate rows
    s = np.linspace(0.0, length_m, n + 1)
    rows = np.zeros((n + 1, 6))
    rows[:, 0] = t0 + s / v
    rows[:, 1] = origin[0] + s * math.cos(psi)
    rows[:, 2] = origin[1] + s * math.sin(psi)
    rows[:, 3] = psi
    return rows


def _best_landing(d_core: np.ndarray, u0: np.ndarray, u1: np.ndarray, res: float
                  ) -> tuple[np.ndarray, float, float]:
    """Grid point P and straights a, b >= 0 with a u0 + d_core + b u1 = P res, min a + b."""
    mat = np.column_stack([u0, u1])
    reach = int(np.ceil(np.abs(d_core).max() / res)) + 4
    best = (None, np.inf, 0.0, 0.0)
    for i in range(-reach, reach + 1):
        for j in range(-reach, reach + 1):
            rhs = np.array([i, j], float) * res - d_core
            a, b = np.linalg.solve(mat, rhs)
            if a >= -1e-9 and b >= -1e-9 and a + b < best[1]:
                best = (np.array([i, j]), a + b, max(a, 0.0), max(b, 0.0))
    return best[0], best[2], best[3]


def generate_primitives(airframe: Airframe, spec: LatticeSpec | None = None) -> PrimitiveSet:
    """Generate the primitive set of ``airframe`` on lattice ``spec`` (no cache)."""
    spec = spec or LatticeSpec()
    res, v, dt = spec.resolution_m, airframe.speed_mps, spec.sample_dt_s
    nh = spec.n_headings
    rec: list[tuple[int, int, np.ndarray, np.ndarray]] = []
    for h in range(nh):
        psi0 = float(HEADINGS_16[h])
        d = DIRECTIONS_16[h]
        for k in spec.straight_steps:
            cell = d * k
            rows = _straight_rows(float(np.hypot(*cell)) * res, psi0, v, dt)
            rec.append((h, h, cell, rows))
    cores: dict[float, np.ndarray] = {}
    for h in range(nh):
        psi0 = float(HEADINGS_16[h])
        for bins in spec.turn_bins:
            for sign in (1, -1):
                h1 = (h + sign * bins) % nh
                dpsi = float(np.mod(sign * (HEADINGS_16[h1] - psi0), 2 * np.pi))
                key = round(dpsi, 12)
                if key not in cores:
                    cores[key] = _turn_core(airframe, dpsi, dt, spec.limit_fraction)
                core = _rotate(cores[key], psi0, mirror=sign < 0)
                psi1 = psi0 + sign * dpsi
                u0 = np.array([math.cos(psi0), math.sin(psi0)])
                u1 = np.array([math.cos(psi1), math.sin(psi1)])
                cell, a, b = _best_landing(core[-1, 1:3], u0, u1, res)
                pre = _straight_rows(a, psi0, v, dt)
                mid = core.copy()
                mid[:, 0] += pre[-1, 0]
                mid[:, 1:3] += pre[-1, 1:3]
                post = _straight_rows(b, psi1, v, dt, t0=mid[-1, 0], origin=mid[-1, 1:3])
                rows = np.vstack([pre, mid[1:], post[1:]])
                miss = max(float(np.abs(rows[-1, 1:3] - cell * res).max()),
                           abs(rows[-1, 3] - psi1), abs(rows[-1, 4]), abs(rows[-1, 5]))
                if miss > 1e-6:  # the roll manoeuvre did not close: a generator bug
                    raise RuntimeError(f"primitive {h}->{h1} misses its lattice end by {miss:.2e}")
                rows[-1, 1:3] = cell * res  # remove the round-off so the end is exact
                rows[-1, 3:6] = (psi1, 0.0, 0.0)
                rec.append((h, h1, cell, rows))
    counts = np.array([len(r[3]) for r in rec])
    return PrimitiveSet(
        spec=spec,
        airframe=airframe,
        start_heading=np.array([r[0] for r in rec], dtype=np.int64),
        end_heading=np.array([r[1] for r in rec], dtype=np.int64),
        end_cell=np.array([r[2] for r in rec], dtype=np.int64),
        duration_s=np.array([r[3][-1, 0] for r in rec]),
        length_m=np.array([r[3][-1, 0] * v for r in rec]),
        sample_start=np.r_[0, np.cumsum(counts)].astype(np.int64),
        samples=np.vstack([r[3] for r in rec]),
    )


def cache_dir() -> Path:
    """Directory of the on-disk caches: ``$AEROSPLINE_CACHE`` or ``~/.cache/aerospline``."""
    env = os.environ.get("AEROSPLINE_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "aerospline"


def cache_key(airframe: Airframe, spec: LatticeSpec) -> str:
    """Hash of the airframe parameters, lattice settings and generator version."""
    doc = {"airframe": asdict(airframe), "spec": asdict(spec), "version": GENERATOR_VERSION}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=repr).encode()).hexdigest()[:20]


_ARRAYS = ("start_heading", "end_heading", "end_cell", "duration_s", "length_m", "sample_start",
           "samples")
_MEMORY: dict[str, PrimitiveSet] = {}


def primitive_set(airframe: Airframe, spec: LatticeSpec | None = None, *,
                  use_cache: bool = True) -> PrimitiveSet:
    """The primitive set of ``airframe`` on ``spec``, from memory, the disk cache, or generated.

    A cache that cannot be read or written is ignored (the set is then just regenerated).
    """
    spec = spec or LatticeSpec()
    key = cache_key(airframe, spec)
    if use_cache and key in _MEMORY:
        return _MEMORY[key]
    path = cache_dir() / "primitives" / f"{key}.npz"
    if use_cache and path.is_file():
        try:
            with np.load(path) as z:
                ps = PrimitiveSet(spec=spec, airframe=airframe, **{k: z[k] for k in _ARRAYS})
            _MEMORY[key] = ps
            return ps
        except (OSError, ValueError, KeyError):
            pass
    ps = generate_primitives(airframe, spec)
    if use_cache:
        _MEMORY[key] = ps
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz")
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **{k: getattr(ps, k) for k in _ARRAYS})
            os.replace(tmp, path)
        except OSError:
            pass
    return ps
