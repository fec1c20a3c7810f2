"""Dynamic feasibility of a trajectory along its flat outputs (Sec. 6.1, Eqs. 9-13 and Eq. 1).

At constant speed V the flat outputs x(t), y(t) (Eq. 8) fix every state and the control of the
planar model (Eqs. 1-5): heading (Eq. 10), curvature (Eq. 11), bank (Eq. 12), roll rate (Eq. 13)
and, one derivative further, the aileron command that Eq. 1 needs. :func:`flight_quantities` is the
pure kernel (parametric derivatives in, states and control out); :func:`check_feasibility` samples
it densely along every knot span, refines each local maximum, brackets the arc-length intervals
where a limit is exceeded, and inspects the junctions between pieces.

Peak-finding error bound
------------------------
Each knot span is sampled at ``max(samples_per_span, ceil(span_length / max_spacing_m))`` equal
parameter steps h (defaults 64 and 1 m: h <= 1/64 of the span and <= 1 m of arc). Every grid
local maximum of |f| (f one of kappa, p, delta_a; |phi| is monotone in |kappa|) is refined by
golden-section search on its bracket [tau_{i-1}, tau_{i+1}] down to a bracket of
``REFINE_XTOL`` = 1e-10 in tau, and the larger of the refined and the grid value is kept. For a
peak the grid brackets, the refined value is exact to 1/2 |f''| (1e-10)^2, i.e. to rounding.
Measured on 50 curves (40 random 12-point pieces, 10 scipy fits of planner-like paths) against a
20 000-per-span grid polished by scipy's bounded Brent search: worst relative error 1.1e-14 for
|kappa|, |p| and |delta_a| alike, at 64 and even at 4 samples per span, where the grid alone is
low by up to 0.4 % (64 per span) and 29 % (4 per span). The residual
risk is a peak the grid does not bracket at all: that needs two extrema of f inside one
sub-interval of width 2h, i.e. a feature of |f| narrower than about 2 m of arc or 1/32 span, which
a quartic span reaches only near a cusp (vanishing parametric speed). The tests build such a
narrow peak and show the refinement recovering it from a 4-sample grid.

Junctions between pieces
------------------------
A bank jump at a junction is a step in bank, i.e. an infinite roll rate: a jump above
``BANK_JUMP_TOL_RAD`` (1e-3 rad, 0.057 deg, rolled through in 1.3 ms at 45 deg/s) makes the
trajectory infeasible; so do a heading jump above ``HEADING_JUMP_TOL_RAD`` (an infinite curvature)
and a position gap above ``POSITION_JUMP_TOL_M``. The fit makes junctions C2, so these are
continuous by construction. A C2 junction still lets the roll rate step (kappa' is not matched);
that step is reported (:attr:`JunctionJump.roll_rate_jump_radps`) but does not decide the verdict
unless ``strict_junctions=True``, because the roll loop absorbs a finite roll-rate step within its
time constant, whereas Eq. 1 read literally would call for an aileron impulse.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from aerospline.errors import InputError
from aerospline.model.airframe import Airframe
from aerospline.spline.basis import breakpoints
from aerospline.spline.trajectory import SplinePiece, Trajectory
from aerospline.units import G_MPS2, wrap_pi

#: Golden-section refinement stops when its bracket is this narrow (parameter units).
REFINE_XTOL = 1e-10
#: Bisection of a limit crossing stops when its bracket is this narrow (parameter units).
CROSSING_XTOL = 1e-10
#: A value counts as exceeding its limit only above limit * (1 + LIMIT_RTOL) (rounding slack).
LIMIT_RTOL = 1e-9
BANK_JUMP_TOL_RAD = 1e-3
HEADING_JUMP_TOL_RAD = 1e-3
POSITION_JUMP_TOL_M = 1e-3
#: Roll-rate steps tolerated at junctions when ``strict_junctions=True``, rad/s.
ROLL_RATE_JUMP_TOL_RADPS = 1e-3

_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0  # golden ratio conjugate, 0.618...


class FlightQuantities(NamedTuple):
    """States and control along a curve flown at constant speed (arrays of shape (n,))."""

    heading_rad: np.ndarray  #: psi, Eq. 10, clockwise from north
    curvature_per_m: np.ndarray  #: signed kappa, Eq. 11, > 0 turning right
    curvature_rate_per_m2: np.ndarray  #: d kappa / ds, 1/m^2
    bank_rad: np.ndarray  #: phi, Eq. 12, > 0 right wing down (turns right)
    roll_rate_radps: np.ndarray  #: p = phi_dot, Eq. 13
    roll_accel_radps2: np.ndarray  #: p_dot
    aileron_radps: np.ndarray  #: delta_a from Eq. 1, scaled as a roll-rate command


def flight_quantities(derivs, speed_mps: float, *, roll_damping_per_s: float,
                      roll_control_per_s: float) -> FlightQuantities:
    """Heading, curvature, bank, roll rate and aileron from parametric derivatives (Eqs. 9-13, 1).

    Parameters
    ----------
    derivs : array (n, >= 5, 2)
        r(tau) and its parametric derivatives r', r'', r''', r'''' (north, east), m per unit
        tau^k, as :meth:`SplinePiece.derivatives` returns them.
    speed_mps : float
        Constant ground speed V, m/s (> 0).
    roll_damping_per_s, roll_control_per_s : float
        L_p (1/s, negative) and L_delta_a of Eq. 1.

    Returns
    -------
    FlightQuantities
        Arrays of shape (n,). Where the parametric speed |r'| vanishes (a cusp) the values are
        not finite.

    Notes
    -----
    With a x b = a_n b_e - a_e b_n, q = r'.r' and c = r' x r'', and primes for d/dtau,

        kappa   = c q^(-3/2)                                    (Eq. 11; > 0 turns right)
        kappa'  = c' q^(-3/2) - 3/2 c q' q^(-5/2)
        kappa'' = c'' q^(-3/2) - 3 c' q' q^(-5/2) - 3/2 c q'' q^(-5/2) + 15/4 c q'^2 q^(-7/2)
        c' = r' x r''',  c'' = r'' x r''' + r' x r'''',  q' = 2 r'.r'',  q'' = 2 (r''.r'' + r'.r''')

    and along the arc (ds = sqrt(q) dtau): kappa_s = kappa' / sqrt(q),
    kappa_ss = kappa'' / q - kappa' q' / (2 q^2). At constant speed s = V t, so with
    a = V^2 kappa / g:

        phi     = atan(a)                                       (Eq. 12)
        p       = phi_dot = V^3 kappa_s cos^2(phi) / g          (Eq. 13)
        p_dot   = V^4 kappa_ss cos^2(phi) / g - 2 a cos^4(phi) (V^3 kappa_s / g)^2
        delta_a = (p_dot - L_p p) / L_delta_a                   (Eq. 1 solved for the control)

    These equal the paper's time-derivative forms (Eqs. 11-13 with x_dot = x' tau_dot,
    tau_dot = V / |r'|, ...); the arc-length route avoids differentiating tau(t) three times.
    The frame of :mod:`aerospline.units` makes psi_dot = V kappa = g tan(phi) / V (Eq. 3).

    >>> d = np.zeros((1, 5, 2)); d[0, 1] = (10.0, 0.0)   # flying north in a straight line
    >>> q = flight_quantities(d, 20.0, roll_damping_per_s=-1.0, roll_control_per_s=1.0)
    >>> float(q.bank_rad[0]), float(q.roll_rate_radps[0]), float(q.heading_rad[0])
    (0.0, 0.0, 0.0)
    """
    d = np.ascontiguousarray(derivs, dtype=float)
    if d.ndim != 3 or d.shape[1] < 5 or d.shape[2] != 2:
        raise InputError(f"derivs: must have shape (n, >= 5, 2), got {d.shape}")
    out = np.empty((7, d.shape[0]))
    _flight_kernel(d, float(speed_mps), float(roll_damping_per_s), float(roll_control_per_s),
                   G_MPS2, out)
    return FlightQuantities(*out)


@njit(cache=True)
def _flight_kernel(d, v, l_p, l_da, g, out):
    """Row-wise formulas of :func:`flight_quantities`; out rows in FlightQuantities order."""
    for i in range(d.shape[0]):
        x1, y1 = d[i, 1, 0], d[i, 1, 1]
        x2, y2 = d[i, 2, 0], d[i, 2, 1]
        x3, y3 = d[i, 3, 0], d[i, 3, 1]
        x4, y4 = d[i, 4, 0], d[i, 4, 1]
        q = x1 * x1 + y1 * y1
        q1 = 2.0 * (x1 * x2 + y1 * y2)
        q2 = 2.0 * (x2 * x2 + y2 * y2 + x1 * x3 + y1 * y3)
        c = x1 * y2 - y1 * x2
        c1 = x1 * y3 - y1 * x3
        c2 = (x2 * y3 - y2 * x3) + (x1 * y4 - y1 * x4)
        out[0, i] = np.arctan2(y1, x1)
        if q == 0.0:  # cusp: curvature and its rates undefined
            for k in range(1, 7):
                out[k, i] = np.nan
            continue
        w = np.sqrt(q)
        q32 = q * w
        q52 = q32 * q
        q72 = q52 * q
        kappa = c / q32
        k1 = c1 / q32 - 1.5 * c * q1 / q52
        k2 = c2 / q32 - 3.0 * c1 * q1 / q52 - 1.5 * c * q2 / q52 + 3.75 * c * q1 * q1 / q72
        k_s = k1 / w
        k_ss = k2 / q - k1 * q1 / (2.0 * q * q)
        a = v * v * kappa / g
        cos2 = 1.0 / (1.0 + a * a)
        a_dot = v * v * v * k_s / g  # d/dt of V^2 kappa / g
        p = cos2 * a_dot
        p_dot = cos2 * v * v * v * v * k_ss / g - 2.0 * a * cos2 * cos2 * a_dot * a_dot
        out[1, i] = kappa
        out[2, i] = k_s
        out[3, i] = np.arctan(a)
        out[4, i] = p
        out[5, i] = p_dot
        out[6, i] = (p_dot - l_p * p) / l_da


class LimitKind(enum.Enum):
    """What a :class:`Violation` exceeds; its ``peak`` and ``limit`` are in the unit given."""

    BANK = "bank"  #: |phi| > phi_max, rad
    ROLL_RATE = "roll_rate"  #: |p| > p_max, rad/s
    AILERON = "aileron"  #: |delta_a| > aileron authority, rad/s
    SPEED = "speed"  #: speed outside the airframe's band, m/s
    POSITION_JUMP = "position_jump"  #: gap between consecutive pieces, m
    HEADING_JUMP = "heading_jump"  #: heading step at a junction (infinite curvature), rad
    BANK_JUMP = "bank_jump"  #: bank step at a junction (infinite roll rate), rad
    ROLL_RATE_JUMP = "roll_rate_jump"  #: roll-rate step at a junction (strict mode), rad/s


@dataclass(frozen=True)
class Violation:
    """An arc-length interval [start_m, end_m] along the trajectory where a limit is exceeded.

    Junction kinds have start_m == end_m (the junction). ``peak`` is the largest magnitude in the
    interval and ``limit`` the bound, both in the unit of ``kind`` (rad, rad/s, m/s or m).
    """

    kind: LimitKind
    start_m: float
    end_m: float
    peak: float
    limit: float


@dataclass(frozen=True)
class JunctionJump:
    """Jumps across the junction of piece ``index`` and piece ``index + 1`` (next minus end)."""

    index: int
    at_m: float  #: arc length of the junction along the trajectory, m
    gap_m: float  #: distance between the end of one piece and the start of the next, m
    heading_jump_rad: float  #: wrapped to [-pi, pi)
    bank_jump_rad: float
    roll_rate_jump_radps: float


@dataclass(frozen=True)
class FeasibilityReport:
    """The feasibility of a trajectory for an airframe at constant speed (Sec. 6.1).

    Maxima are of magnitudes; ``*_at_m`` is where along the trajectory (m) each one occurs.
    ``min_turn_radius_m`` = 1 / max_curvature_per_m (inf for a straight line). A value that is
    not finite (a cusp) counts as exceeding every limit.
    """

    speed_mps: float
    length_m: float
    max_bank_rad: float
    max_bank_at_m: float
    max_roll_rate_radps: float
    max_roll_rate_at_m: float
    max_aileron_radps: float
    max_aileron_at_m: float
    max_curvature_per_m: float
    min_turn_radius_m: float
    bank_limit_rad: float
    roll_rate_limit_radps: float
    aileron_limit_radps: float
    violations: tuple[Violation, ...]
    junctions: tuple[JunctionJump, ...]
    feasible: bool
    n_samples: int  #: grid samples evaluated (before refinement)


# -- sampling and refinement ------------------------------------------------------------------

_N_Q = 3  # refined quantities: |kappa|, |p|, |delta_a| (|phi| follows from |kappa|)
_ABS_ROWS = [1, 4, 6]  # their rows in the kernel's output


def _abs_quantities(piece: SplinePiece, tau: np.ndarray, v: float, lp: float,
                    lda: float) -> np.ndarray:
    """|kappa|, |p|, |delta_a| at ``tau``, shape (n, 3); non-finite values become +inf."""
    d = piece.derivatives(tau, 4)
    rows = np.empty((7, d.shape[0]))
    _flight_kernel(d, v, lp, lda, G_MPS2, rows)
    out = np.abs(rows[_ABS_ROWS].T)
    out[~np.isfinite(out)] = np.inf
    return out


def _grid(piece: SplinePiece, samples_per_span: int, max_spacing_m: float) -> list[np.ndarray]:
    """Sample parameters per knot span; each span's last sample is the left limit at its end."""
    b = breakpoints(piece.knots, piece.degree)
    span_len = np.diff(piece.length_at(b))
    grids = []
    for k in range(b.size - 1):
        n = samples_per_span
        if np.isfinite(max_spacing_m):
            n = max(n, int(math.ceil(span_len[k] / max_spacing_m)))
        t = np.linspace(b[k], b[k + 1], n + 1)
        if k < b.size - 2:
            # quartic: r'''' jumps at the knot, so delta_a has distinct one-sided limits
            t[-1] = np.nextafter(b[k + 1], b[k])
        grids.append(t)
    return grids


def _golden_max(fn, lo: np.ndarray, hi: np.ndarray, col: np.ndarray) -> tuple[np.ndarray,
                                                                            np.ndarray]:
    """Vectorized golden-section maximization of fn(tau)[:, col] on brackets [lo, hi]."""
    lo, hi = lo.copy(), hi.copy()
    rows = np.arange(lo.size)
    x1 = hi - _INV_PHI * (hi - lo)
    x2 = lo + _INV_PHI * (hi - lo)
    f1 = fn(x1)[rows, col]
    f2 = fn(x2)[rows, col]
    width = float(np.max(hi - lo)) if lo.size else 0.0
    n_iter = int(math.ceil(math.log(max(width, REFINE_XTOL) / REFINE_XTOL) / -math.log(_INV_PHI)))
    for _ in range(n_iter):
        left = f1 >= f2  # the maximum lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        nx = np.where(left, hi - _INV_PHI * (hi - lo), lo + _INV_PHI * (hi - lo))
        nf = fn(nx)[rows, col]
        x2, f2, x1, f1 = (np.where(left, x1, nx), np.where(left, f1, nf),
                          np.where(left, nx, x2), np.where(left, nf, f2))
    best = np.where(f1 >= f2, x1, x2)
    return best, np.maximum(f1, f2)


def _bisect_crossing(fn, a: np.ndarray, b: np.ndarray, col: np.ndarray,
                     limit: np.ndarray) -> np.ndarray:
    """tau in [a, b] where fn[:, col] crosses ``limit``; fn(a) and fn(b) lie on opposite sides."""
    if not a.size:
        return a
    rows = np.arange(a.size)
    a, b = a.copy(), b.copy()
    above_a = fn(a)[rows, col] > limit
    width = float(np.max(np.abs(b - a)))
    for _ in range(int(math.ceil(math.log2(max(width, CROSSING_XTOL) / CROSSING_XTOL)))):
        m = 0.5 * (a + b)
        same = (fn(m)[rows, col] > limit) == above_a
        a = np.where(same, m, a)
        b = np.where(same, b, m)
    return 0.5 * (a + b)


@dataclass
class _PieceScan:
    tau: np.ndarray  # sorted sample parameters (grid and refined peaks)
    vals: np.ndarray  # (n, 3) |kappa|, |p|, |delta_a|
    n_grid: int


def _scan_piece(piece: SplinePiece, v: float, lp: float, lda: float, samples_per_span: int,
                max_spacing_m: float) -> _PieceScan:
    """Grid values plus refined local maxima of each quantity, merged and sorted by tau."""
    def fn(t):
        return _abs_quantities(piece, t, v, lp, lda)

    grids = _grid(piece, samples_per_span, max_spacing_m)
    extra_tau, extra_vals = [], []
    lo_all, hi_all, col_all = [], [], []
    vals_by_span = []
    for t in grids:
        f = fn(t)
        vals_by_span.append(f)
        for j in range(_N_Q):
            g = f[:, j]
            left = np.concatenate([[-np.inf], g[:-1]])
            right = np.concatenate([g[1:], [-np.inf]])
            # strict on the left so a plateau yields one candidate per run, not one per sample
            idx = np.flatnonzero((g > left) & (g >= right) & np.isfinite(g))
            lo_all.append(t[np.maximum(idx - 1, 0)])
            hi_all.append(t[np.minimum(idx + 1, t.size - 1)])
            col_all.append(np.full(idx.size, j))
    lo, hi, col = np.concatenate(lo_all), np.concatenate(hi_all), np.concatenate(col_all)
    if lo.size:
        x, _ = _golden_max(fn, lo, hi, col)
        extra_tau.append(x)
        extra_vals.append(fn(x))
    tau = np.concatenate(grids + extra_tau)
    vals = np.concatenate(vals_by_span + extra_vals)
    order = np.argsort(tau, kind="stable")
    return _PieceScan(tau[order], vals[order], sum(t.size for t in grids))


def _intervals(piece: SplinePiece, scan: _PieceScan, thresholds: np.ndarray, v: float,
               lp: float, lda: float) -> list[tuple[int, float, float, float]]:
    """Runs (quantity, start_tau, end_tau, peak) above ``thresholds``, crossings bisected."""
    thr = thresholds * (1.0 + LIMIT_RTOL)
    above = ~(scan.vals <= thr)  # NaN-safe; inf (a cusp) counts as above
    runs = []  # (j, i0, i1) sample index ranges
    brackets = []  # (lo_tau, hi_tau, j) of each crossing, in the order the runs need them
    n = scan.tau.size
    for j in range(_N_Q):
        ab = above[:, j]
        if not ab.any():
            continue
        edges = np.flatnonzero(np.diff(ab.astype(np.int8)))  # transition between e and e+1
        starts = ([0] if ab[0] else []) + [int(e) + 1 for e in edges if not ab[e]]
        ends = [int(e) for e in edges if ab[e]] + ([n - 1] if ab[-1] else [])
        for i0, i1 in zip(starts, ends, strict=True):
            runs.append((j, i0, i1))
            if i0 > 0:
                brackets.append((scan.tau[i0 - 1], scan.tau[i0], j))
            if i1 < n - 1:
                brackets.append((scan.tau[i1], scan.tau[i1 + 1], j))
    if not runs:
        return []

    def fn(t):
        return _abs_quantities(piece, t, v, lp, lda)

    br = np.array(brackets, dtype=float).reshape(-1, 3)
    col = br[:, 2].astype(int)
    cross = iter(_bisect_crossing(fn, br[:, 0], br[:, 1], col, thr[col]).tolist())
    out = []
    for j, i0, i1 in runs:
        t0 = next(cross) if i0 > 0 else float(scan.tau[i0])
        t1 = next(cross) if i1 < n - 1 else float(scan.tau[i1])
        out.append((j, t0, t1, float(np.max(scan.vals[i0:i1 + 1, j]))))
    return out


# -- orchestration ----------------------------------------------------------------------------

def _junctions(traj: Trajectory, v: float, lp: float, lda: float) -> list[JunctionJump]:
    out = []
    for k in range(len(traj.pieces) - 1):
        a, b = traj.pieces[k], traj.pieces[k + 1]
        da = a.derivatives([a.tau_max], 4)
        db = b.derivatives([b.tau_min], 4)
        qa = flight_quantities(da, v, roll_damping_per_s=lp, roll_control_per_s=lda)
        qb = flight_quantities(db, v, roll_damping_per_s=lp, roll_control_per_s=lda)
        out.append(JunctionJump(
            index=k,
            at_m=float(traj.piece_start_m[k + 1]),
            gap_m=float(np.hypot(*(db[0, 0] - da[0, 0]))),
            heading_jump_rad=float(wrap_pi(qb.heading_rad[0] - qa.heading_rad[0])),
            bank_jump_rad=float(qb.bank_rad[0] - qa.bank_rad[0]),
            roll_rate_jump_radps=float(qb.roll_rate_radps[0] - qa.roll_rate_radps[0]),
        ))
    return out


def _merge(vs: list[Violation], tol_m: float = 1e-6) -> list[Violation]:
    """Join intervals of one kind that touch (e.g. across a C2 junction)."""
    out: list[Violation] = []
    for x in sorted(vs, key=lambda z: (z.kind.value, z.start_m)):
        if out and out[-1].kind is x.kind and x.start_m <= out[-1].end_m + tol_m:
            y = out[-1]
            out[-1] = Violation(x.kind, y.start_m, max(y.end_m, x.end_m), max(y.peak, x.peak),
                                x.limit)
        else:
            out.append(x)
    return out


def check_feasibility(traj_or_piece: Trajectory | SplinePiece, airframe: Airframe, *,
                      speed_mps: float | None = None, samples_per_span: int = 64,
                      max_spacing_m: float = 1.0,
                      strict_junctions: bool = False) -> FeasibilityReport:
    """Check a trajectory against the airframe's bank, roll-rate and aileron limits (Sec. 6.1).

    Parameters
    ----------
    traj_or_piece : Trajectory or SplinePiece
        What to check. A bare piece is flown at ``speed_mps`` or the airframe's speed.
    airframe : Airframe
        Limits phi_max, p_max, aileron authority (:attr:`Airframe.max_aileron_radps`), L_p and
        L_delta_a, and the speed band.
    speed_mps : float, optional
        Constant speed V, m/s; defaults to the trajectory's speed (the airframe's for a piece).
    samples_per_span : int
        Minimum grid samples per knot span (>= 2).
    max_spacing_m : float
        Largest arc length between grid samples, m (> 0; inf for ``samples_per_span`` alone).
    strict_junctions : bool
        Also count roll-rate steps at junctions above ``ROLL_RATE_JUMP_TOL_RADPS`` as violations.

    Returns
    -------
    FeasibilityReport
        Maxima (rad, rad/s, 1/m) with their places, violation intervals along the trajectory in
        m, junction jumps and the verdict. See the module docstring for the error bound.
    """
    if isinstance(traj_or_piece, SplinePiece):
        v0 = airframe.speed_mps if speed_mps is None else speed_mps
        traj = Trajectory((traj_or_piece,), v0)  # checks the speed
    elif isinstance(traj_or_piece, Trajectory):
        traj = traj_or_piece
        if speed_mps is not None:
            traj = Trajectory(traj.pieces, speed_mps)
    else:
        raise InputError(f"trajectory: must be a Trajectory or SplinePiece, "
                         f"got {type(traj_or_piece).__name__}")
    if not (isinstance(samples_per_span, (int, np.integer)) and samples_per_span >= 2):
        raise InputError(f"samples_per_span: must be an integer >= 2, got {samples_per_span!r}")
    if not max_spacing_m > 0:
        raise InputError(f"max_spacing_m: must be > 0, got {max_spacing_m!r}")
    v = traj.speed_mps
    lp, lda = airframe.roll_damping_per_s, airframe.roll_control_per_s
    limits = (airframe.max_bank_rad, airframe.max_roll_rate_radps, airframe.max_aileron_radps)
    # bank is monotone in |kappa|: compare |kappa| with the curvature at the bank limit
    kappa_lim = G_MPS2 * math.tan(airframe.max_bank_rad) / v**2
    kinds = (LimitKind.BANK, LimitKind.ROLL_RATE, LimitKind.AILERON)

    best = np.full(_N_Q, -1.0)
    best_at = np.zeros(_N_Q)
    violations: list[Violation] = []
    n_samples = 0
    for k, piece in enumerate(traj.pieces):
        scan = _scan_piece(piece, v, lp, lda, samples_per_span, max_spacing_m)
        n_samples += scan.n_grid
        s0 = float(traj.piece_start_m[k])
        i_max = np.argmax(scan.vals, axis=0)
        for j in range(_N_Q):
            if scan.vals[i_max[j], j] > best[j]:
                best[j] = scan.vals[i_max[j], j]
                best_at[j] = s0 + float(piece.length_at([scan.tau[i_max[j]]])[0])
        thresholds = np.array([kappa_lim, limits[1], limits[2]])
        for j, t0, t1, peak in _intervals(piece, scan, thresholds, v, lp, lda):
            s = piece.length_at([t0, t1])
            if kinds[j] is LimitKind.BANK:
                peak = math.atan(v * v * peak / G_MPS2)
            violations.append(Violation(kinds[j], s0 + float(s[0]), s0 + float(s[1]), peak,
                                        limits[j]))
    violations = sorted(_merge(violations), key=lambda z: (z.start_m, z.kind.value))

    junctions = _junctions(traj, v, lp, lda)
    for jj in junctions:
        checks = [(LimitKind.POSITION_JUMP, jj.gap_m, POSITION_JUMP_TOL_M),
                  (LimitKind.HEADING_JUMP, abs(jj.heading_jump_rad), HEADING_JUMP_TOL_RAD),
                  (LimitKind.BANK_JUMP, abs(jj.bank_jump_rad), BANK_JUMP_TOL_RAD)]
        if strict_junctions:
            checks.append((LimitKind.ROLL_RATE_JUMP, abs(jj.roll_rate_jump_radps),
                           ROLL_RATE_JUMP_TOL_RADPS))
        for kind, val, tol in checks:
            if not val <= tol:
                violations.append(Violation(kind, jj.at_m, jj.at_m, val, tol))
    if not airframe.min_speed_mps <= v <= airframe.max_speed_mps:
        bound = airframe.min_speed_mps if v < airframe.min_speed_mps else airframe.max_speed_mps
        violations.append(Violation(LimitKind.SPEED, 0.0, traj.length_m, v, bound))

    max_kappa = float(best[0])
    return FeasibilityReport(
        speed_mps=v,
        length_m=traj.length_m,
        max_bank_rad=math.atan(v * v * max_kappa / G_MPS2),
        max_bank_at_m=float(best_at[0]),
        max_roll_rate_radps=float(best[1]),
        max_roll_rate_at_m=float(best_at[1]),
        max_aileron_radps=float(best[2]),
        max_aileron_at_m=float(best_at[2]),
        max_curvature_per_m=max_kappa,
        min_turn_radius_m=1.0 / max_kappa if max_kappa > 0 else math.inf,
        bank_limit_rad=limits[0],
        roll_rate_limit_radps=limits[1],
        aileron_limit_radps=limits[2],
        violations=tuple(violations),
        junctions=tuple(junctions),
        feasible=not violations,
        n_samples=n_samples,
    )
