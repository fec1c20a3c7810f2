"""State-lattice motion primitives generated from the airframe's own roll dynamics (Sec. 4, Fig. 2).

Lattice (docs/background.md §3.1): states (north, east, heading) on a square grid of step
``resolution_m`` with 16 headings whose straight moves end on grid points, i.e. the directions
(1, 0), (2, 1), (1, 1), (1, 2) per quadrant (0, 26.57, 45, 63.43 deg, ...).

Every primitive starts and ends at level roll (phi = 0, p = 0) on a lattice state. A turn is
straight(a) + roll-in + steady bank + roll-out + straight(b). Each roll is a C3 smoothstep in bank
(flatness, as in Sec. 6.1): p = phi' and the aileron that Eq. 1 needs for it,
delta_a = (p' - L_p p) / L_delta_a, follow in closed form, and the roll's duration is the shortest
that keeps |p| and |delta_a| within ``limit_fraction`` of p_max and of the aileron authority, roll
lag (``roll_time_constant_s``) included; heading and position (Eqs. 3-5) are integrated by RK4.
The time-optimal alternative, a step aileron, is discontinuous, and a quartic spline fitted to a
chain of such turns overshot it by up to 60 %. The straight lengths a, b >= 0 solve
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
from aerospline.model import Airframe
from aerospline.units import G_MPS2

#: Bump when the generator changes, so stale caches are not reused.
GENERATOR_VERSION = 6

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
        Grid step, m (> 0); about r_min / 4 to r_min / 2 (docs/background.md §3.1).
    straight_steps : tuple of int
        Straight primitives, in multiples of each heading's grid direction.
    turn_bins : tuple of int
        Heading changes of the turn primitives, in heading bins (each used left and right).
    sample_dt_s : float
        Integration and sampling step of the dynamics, s.
    limit_fraction : float
        Fraction in (0, 1] of the bank limit and of the aileron authority (hence of p_max) the
        turns use. Below 1 it leaves the margin that a spline fitted to a chain of primitives
        needs to stay feasible (docs/background.md §1.4 suggests planning at ~0.7-0.8 of the
        limits).
    """

    resolution_m: float = 50.0
    straight_steps: tuple[int, ...] = (1, 3)
    turn_bins: tuple[int, ...] = (1, 2, 4)
    sample_dt_s: float = 0.02
    limit_fraction: float = 0.8
    aileron_fraction: float = 0.5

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
        if not (0 < self.aileron_fraction <= 1):
            raise InputError(f"aileron_fraction: must be in (0, 1], got "
                             f"{self.aileron_fraction!r}")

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


def _smoothstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The C3 smoothstep S(x) = 35x^4 - 84x^5 + 70x^6 - 20x^7 on [0, 1] and S', S''."""
    x = np.clip(x, 0.0, 1.0)
    s = x**4 * (35.0 - 84.0 * x + 70.0 * x**2 - 20.0 * x**3)
    ds = 140.0 * x**3 * (1.0 - x) ** 3
    dds = 420.0 * x**2 * (1.0 - x) ** 2 * (1.0 - 2.0 * x)
    return s, ds, dds


#: Where the roll-time solver samples the smoothstep's shape (x in [0, 1]).
_X = np.linspace(0.0, 1.0, 4001)


def roll_time_s(delta_phi_rad: float, airframe: Airframe, fraction: float,
                aileron_fraction: float | None = None) -> float:
    """Shortest duration T of a smoothstep roll by ``delta_phi_rad`` within the limits.

    phi(t) = phi_0 + dphi S(t / T), so p = dphi S' / T and, from Eq. 1, the aileron
    delta_a = (p' - L_p p) / L_delta_a = dphi (S'' / T^2 - L_p S' / T) / L_delta_a. T is the
    smallest duration with |p| <= fraction p_max and |delta_a| <= ``aileron_fraction`` (default
    ``fraction``) of the aileron authority everywhere (both decrease with T; bisection).
    """
    d = abs(float(delta_phi_rad))
    if d <= 0.0:
        return 0.0
    _, ds, dds = _smoothstep(_X)
    lp, lda = airframe.roll_damping_per_s, airframe.roll_control_per_s
    p_lim = fraction * airframe.max_roll_rate_radps
    a_lim = (fraction if aileron_fraction is None else aileron_fraction) \
        * airframe.max_aileron_radps

    def ok(t: float) -> bool:
        p = d * ds / t
        aileron = d * (dds / t**2 - lp * ds / t) / lda
        return float(np.abs(p).max()) <= p_lim and float(np.abs(aileron).max()) <= a_lim

    lo, hi = 0.0, 1.0
    while not ok(hi):
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _fly_bank(airframe: Airframe, phases: list[tuple[float, float, float]],
              dt_s: float) -> np.ndarray:
    """Fly Eqs. 2-5 from the origin heading north through smoothstep bank phases.

    ``phases``: (duration_s, phi_from, phi_to); phi follows the smoothstep between them (a hold
    when they are equal), p = phi', and the aileron is the one of Eq. 1 (see
    :func:`roll_time_s`). Heading and position are integrated by RK4 with phi exact at every
    stage. Returns rows (t, north, east, psi, phi, p).
    """
    v = airframe.speed_mps
    rows = [np.zeros(6)]
    t, psi, x, y = 0.0, 0.0, 0.0, 0.0
    for dur, phi0, phi1 in phases:
        if dur <= 1e-9:
            continue
        n = max(1, math.ceil(dur / dt_s))
        h = dur / n

        def bank(tl: float, phi0=phi0, phi1=phi1, dur=dur) -> tuple[float, float]:
            s, ds, _ = _smoothstep(np.array([tl / dur]))
            return phi0 + (phi1 - phi0) * float(s[0]), (phi1 - phi0) * float(ds[0]) / dur

        def deriv(tl: float, psi_: float) -> tuple[float, float, float]:
            phi = bank(tl)[0]
            return G_MPS2 * math.tan(phi) / v, v * math.cos(psi_), v * math.sin(psi_)

        for k in range(n):
            tl = k * h
            k1 = deriv(tl, psi)
            k2 = deriv(tl + 0.5 * h, psi + 0.5 * h * k1[0])
            k3 = deriv(tl + 0.5 * h, psi + 0.5 * h * k2[0])
            k4 = deriv(tl + h, psi + h * k3[0])
            psi += h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            x += h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            y += h / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
            t += h
            phi, p = bank(tl + h)
            rows.append(np.array([t, x, y, psi, phi, p]))
    return np.array(rows)


def _turn_core(airframe: Airframe, dpsi: float, dt_s: float, fraction: float,
               aileron_fraction: float) -> np.ndarray:
    """Roll-in, steady bank, roll-out for a right turn of ``dpsi`` > 0 rad, from heading 0.

    Uses ``fraction`` of the bank limit, of p_max and of the aileron authority. The rolls are
    smoothsteps in bank, so the aileron Eq. 1 needs is continuous (C1): the time-optimal step
    aileron is not, and a spline fitted to a chain of such primitives overshot it by up to
    60 % (aileron 1.3x the limit at fraction 0.8).
    """
    tau = float(fraction)

    def manoeuvre(phi_h: float, t_hold: float) -> np.ndarray:
        t_roll = roll_time_s(phi_h, airframe, tau, aileron_fraction)
        return _fly_bank(airframe, [(t_roll, 0.0, phi_h), (t_hold, phi_h, phi_h),
                                    (t_roll, phi_h, 0.0)], dt_s)

    v = airframe.speed_mps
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
                    cores[key] = _turn_core(airframe, dpsi, dt, spec.limit_fraction,
                                            spec.aileron_fraction)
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
