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
                      roll_control_per_s: float, wind_ne_mps=None) -> FlightQuantities:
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
    wind_ne_mps : (2,), optional
        Steady wind (north, east), m/s, the direction it blows TO. Then ``speed_mps`` is the
        airspeed, the curve is the ground path, ``heading_rad`` is the air heading and bank,
        roll rate and aileron follow from the wind triangle (:func:`wind_flight_quantities`).
        None or (0, 0): still air, exactly the formulas below.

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
    w = _wind(wind_ne_mps)
    if w is not None:
        return wind_flight_quantities(derivs, speed_mps, w, roll_damping_per_s=roll_damping_per_s,
                                      roll_control_per_s=roll_control_per_s).still
    d = np.ascontiguousarray(derivs, dtype=float)
    if d.ndim != 3 or d.shape[1] < 5 or d.shape[2] != 2:
        raise InputError(f"derivs: must have shape (n, >= 5, 2), got {d.shape}")
    out = np.empty((7, d.shape[0]))
    _flight_kernel(d, float(speed_mps), float(roll_damping_per_s), float(roll_control_per_s),
                   G_MPS2, out)
    return FlightQuantities(*out)


def _wind(wind_ne_mps) -> np.ndarray | None:
    """The wind as a (2,) array, or None for still air (None or exactly zero)."""
    if wind_ne_mps is None:
        return None
    w = _wind_array(wind_ne_mps)
    return None if not w.any() else w


def _wind_array(wind_ne_mps) -> np.ndarray:
    try:
        w = np.asarray(wind_ne_mps, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        w = np.array([np.nan])
    if w.shape != (2,) or not np.all(np.isfinite(w)):
        raise InputError(f"wind_ne_mps: must be two finite numbers (north, east) m/s, "
                         f"got {wind_ne_mps!r}")
    return w


class WindFlightQuantities(NamedTuple):
    """:class:`FlightQuantities` of a ground path flown in steady wind, with the wind triangle."""

    still: FlightQuantities  #: heading_rad is the air heading; curvature is the ground path's
    tan_bank: np.ndarray  #: tan(phi) = |a| / g, signed (> 0 right turn)
    ground_speed_mps: np.ndarray  #: V_g along the path from the wind triangle


def wind_flight_quantities(derivs, airspeed_mps: float, wind_ne_mps, *,
                           roll_damping_per_s: float,
                           roll_control_per_s: float) -> WindFlightQuantities:
    """States and control along a ground path flown at constant airspeed in a steady wind.

    Parameters
    ----------
    derivs : array (n, >= 5, 2)
        The ground path r(tau) and its parametric derivatives (north, east), as for
        :func:`flight_quantities`.
    airspeed_mps : float
        Constant airspeed V_a, m/s (> |W|).
    wind_ne_mps : (2,)
        Steady wind W (north, east), m/s, the direction it blows TO.
    roll_damping_per_s, roll_control_per_s : float
        L_p and L_delta_a of Eq. 1.

    Returns
    -------
    WindFlightQuantities
        Rows as in :func:`flight_quantities` (heading = air heading), tan(phi) and V_g. Where
        the crosswind reaches the airspeed the path cannot be held: the values are not finite.

    Notes
    -----
    Let theta be the track angle (Eq. 10 applied to the ground path), kappa = d theta / ds its
    curvature (Eq. 11), w_a = W . T the along-track and w_c = W x T the cross-track wind. The
    wind triangle gives the ground speed V_g = w_a + r, r = sqrt(V_a^2 - w_c^2). Since W is
    constant the air-relative acceleration is the ground acceleration
    a = V_g V_g' T + V_g^2 kappa N; it is perpendicular to the air velocity v_a = V_g T - W
    (|v_a| = V_a is constant), and (v_a x a) / V_a^2 = V_g^2 kappa / r is the turn rate of the
    air heading. A coordinated turn (Eq. 3, psi_dot = g tan(phi) / V_a) then needs

        tan(phi) = A = V_a V_g^2 kappa / (g r) = (V_a / g) kappa G(theta),  G = V_g^2 / r.

    With dw_a/dtheta = -w_c, dw_c/dtheta = w_a, d theta/ds = kappa and d/dt = V_g d/ds:

        A_s  = (V_a / g) (kappa_s G + kappa^2 G_theta)
        A_ss = (V_a / g) (kappa_ss G + 3 kappa kappa_s G_theta + kappa^3 G_theta_theta)
        A_dot = V_g A_s,  A_ddot = V_g (kappa V_g,theta A_s + V_g A_ss)
        phi = atan(A),  p = cos^2(phi) A_dot  (Eq. 13),
        p_dot = cos^2(phi) A_ddot - 2 A cos^4(phi) A_dot^2,  delta_a = (p_dot - L_p p) / L_delta_a

    At W = 0, G = V_a and G_theta = 0: these are the still-air formulas of
    :func:`flight_quantities`.
    """
    d = np.ascontiguousarray(derivs, dtype=float)
    if d.ndim != 3 or d.shape[1] < 5 or d.shape[2] != 2:
        raise InputError(f"derivs: must have shape (n, >= 5, 2), got {d.shape}")
    w = _wind_array(wind_ne_mps)
    out = np.empty((9, d.shape[0]))
    _wind_kernel(d, float(airspeed_mps), float(w[0]), float(w[1]), float(roll_damping_per_s),
                 float(roll_control_per_s), G_MPS2, out)
    return WindFlightQuantities(FlightQuantities(*out[:7]), out[7], out[8])


@njit(cache=True, inline="always")
def _curvature_rates(d, i):
    """Curvature of the path at row ``i`` of ``d`` (r and its parametric derivatives) and its
    first two arc-length derivatives (Eq. 11 and its rates), as (q, kappa, kappa_s,
    kappa_ss) with q = |r'|^2; at a cusp (q = 0) the three rates are NaN."""
    x1, y1 = d[i, 1, 0], d[i, 1, 1]
    x2, y2 = d[i, 2, 0], d[i, 2, 1]
    x3, y3 = d[i, 3, 0], d[i, 3, 1]
    x4, y4 = d[i, 4, 0], d[i, 4, 1]
    q = x1 * x1 + y1 * y1
    if q == 0.0:
        return q, np.nan, np.nan, np.nan
    q1 = 2.0 * (x1 * x2 + y1 * y2)
    q2 = 2.0 * (x2 * x2 + y2 * y2 + x1 * x3 + y1 * y3)
    c = x1 * y2 - y1 * x2
    c1 = x1 * y3 - y1 * x3
    c2 = (x2 * y3 - y2 * x3) + (x1 * y4 - y1 * x4)
    w = np.sqrt(q)
    q32 = q * w
    q52 = q32 * q
    q72 = q52 * q
    kappa = c / q32
    k1 = c1 / q32 - 1.5 * c * q1 / q52
    k2 = c2 / q32 - 3.0 * c1 * q1 / q52 - 1.5 * c * q2 / q52 + 3.75 * c * q1 * q1 / q72
    k_s = k1 / w
    k_ss = k2 / q - k1 * q1 / (2.0 * q * q)
    return q, kappa, k_s, k_ss


@njit(cache=True, inline="always")
def _store_bank_rows(out, i, kappa, k_s, tan_bank, p, p_dot, l_p, l_da):
    """Rows 1-6 of column ``i`` in FlightQuantities order: kappa, kappa_s, phi = atan(tan_bank)
    (Eq. 12), p (Eq. 13), p_dot and the aileron control delta_a = (p_dot - L_p p) / L_da
    (Eq. 1)."""
    out[1, i] = kappa
    out[2, i] = k_s
    out[3, i] = np.arctan(tan_bank)
    out[4, i] = p
    out[5, i] = p_dot
    out[6, i] = (p_dot - l_p * p) / l_da


@njit(cache=True)
def _wind_kernel(d, va, wn, we, l_p, l_da, g, out):
    """Row-wise formulas of :func:`wind_flight_quantities`; rows: FlightQuantities, tan, V_g."""
    for i in range(d.shape[0]):
        x1, y1 = d[i, 1, 0], d[i, 1, 1]
        q, kappa, k_s, k_ss = _curvature_rates(d, i)
        theta = np.arctan2(y1, x1)
        ct, st = np.cos(theta), np.sin(theta)
        wa = wn * ct + we * st
        wc = wn * st - we * ct
        r2 = va * va - wc * wc
        if q == 0.0 or r2 <= 0.0:  # cusp, or a crosswind the airspeed cannot hold
            for k in range(9):
                out[k, i] = np.nan
            continue
        r = np.sqrt(r2)
        vg = wa + r
        if vg <= 0.0:
            for k in range(9):
                out[k, i] = np.nan
            continue
        # derivatives in theta of r, V_g and G = V_g^2 / r
        r_t = -wc * wa / r
        r_tt = -((wa * wa - wc * wc) / r + wc * wc * wa * wa / (r * r * r))
        vg_t = -wc - wc * wa / r  # = -w_c V_g / r
        vg_tt = -wa - (wa * wa - wc * wc) / r + wc * wa * r_t / (r * r)
        gg = vg * vg / r
        gg_t = 2.0 * vg * vg_t / r - vg * vg * r_t / (r * r)
        gg_tt = (2.0 * (vg_t * vg_t + vg * vg_tt) / r - 4.0 * vg * vg_t * r_t / (r * r)
                 - vg * vg * r_tt / (r * r) + 2.0 * vg * vg * r_t * r_t / (r * r * r))
        s = va / g
        a = s * kappa * gg
        a_s = s * (k_s * gg + kappa * kappa * gg_t)
        a_ss = s * (k_ss * gg + 3.0 * kappa * k_s * gg_t + kappa * kappa * kappa * gg_tt)
        a_dot = vg * a_s
        a_ddot = vg * (kappa * vg_t * a_s + vg * a_ss)
        cos2 = 1.0 / (1.0 + a * a)
        p = cos2 * a_dot
        p_dot = cos2 * a_ddot - 2.0 * a * cos2 * cos2 * a_dot * a_dot
        out[0, i] = np.arctan2(vg * st - we, vg * ct - wn)  # air heading
        _store_bank_rows(out, i, kappa, k_s, a, p, p_dot, l_p, l_da)
        out[7, i] = a
        out[8, i] = vg


@njit(cache=True)
def _flight_kernel(d, v, l_p, l_da, g, out):
    """Row-wise formulas of :func:`flight_quantities`; out rows in FlightQuantities order."""
    for i in range(d.shape[0]):
        out[0, i] = np.arctan2(d[i, 1, 1], d[i, 1, 0])
        q, kappa, k_s, k_ss = _curvature_rates(d, i)
        if q == 0.0:  # cusp: curvature and its rates undefined
            for k in range(1, 7):
                out[k, i] = np.nan
            continue
        a = v * v * kappa / g
        cos2 = 1.0 / (1.0 + a * a)
        a_dot = v * v * v * k_s / g  # d/dt of V^2 kappa / g
        p = cos2 * a_dot
        p_dot = cos2 * v * v * v * v * k_ss / g - 2.0 * a * cos2 * cos2 * a_dot * a_dot
        _store_bank_rows(out, i, kappa, k_s, a, p, p_dot, l_p, l_da)


class LimitKind(enum.Enum):
    """What a :class:`Violation` exceeds; its ``peak`` and ``limit`` are in the unit given."""

    BANK = "bank"  #: |phi| > phi_max, rad
    ROLL_RATE = "roll_rate"  #: |p| > p_max, rad/s
    AILERON = "aileron"  #: |delta_a| > aileron authority, rad/s
    SPEED = "speed"  #: speed outside the airframe's band, m/s
    WIND = "wind"  #: wind at or above the airspeed: the ground path cannot be held, m/s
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
    wind_ne_mps: tuple[float, float] = (0.0, 0.0)  #: steady wind checked in (north, east), m/s
    gust_mps: float = 0.0  #: gust margin applied (worst case over the gust circle), m/s
    min_ground_speed_mps: float = math.nan  #: least ground speed on the grid (V in still air)
    max_ground_speed_mps: float = math.nan  #: largest ground speed (V in still air)
    #: True when the report is a certificate (:func:`aerospline.spline.bounds.certify`): the
    #: maxima are then proven upper bounds over every span, not sampled peaks.
    certified: bool = False
    #: Pieces proven by bounds (:func:`aerospline.spline.bounds.check_in_wind`): their maxima
    #: are proven upper bounds, the other pieces' are sampled peaks. 0 for the exact check.
    n_certified_pieces: int = 0


# -- sampling and refinement ------------------------------------------------------------------

_N_Q = 3  # refined quantities in still air: |kappa|, |p|, |delta_a| (|phi| follows from |kappa|)
_ABS_ROWS = [1, 4, 6]  # their rows in the kernel's output
#: In wind: |tan phi|, |p|, |delta_a|, |kappa|, V_g (bank is no longer monotone in |kappa|).
_WIND_ROWS = [7, 4, 6, 1, 8]


class _Model(NamedTuple):
    speed_mps: float  # V (airspeed in wind)
    lp: float
    lda: float
    wind: np.ndarray | None  # None: still air


def _abs_quantities(piece: SplinePiece, tau: np.ndarray, m: _Model) -> np.ndarray:
    """|kappa|, |p|, |delta_a| at ``tau``, shape (n, 3) (in wind the five ``_WIND_ROWS``);
    non-finite values become +inf."""
    d = piece.derivatives(tau, 4)
    if m.wind is None:
        rows = np.empty((7, d.shape[0]))
        _flight_kernel(d, m.speed_mps, m.lp, m.lda, G_MPS2, rows)
        out = np.abs(rows[_ABS_ROWS].T)
    else:
        rows = np.empty((9, d.shape[0]))
        _wind_kernel(d, m.speed_mps, float(m.wind[0]), float(m.wind[1]), m.lp, m.lda, G_MPS2,
                     rows)
        out = np.abs(rows[_WIND_ROWS].T)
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


#: Heading change between neighbouring grid samples above which a sample pair is examined as a
#: possible cusp, rad. A feasible curve turns at most ~1 m / r_min between samples 1 m apart.
CUSP_HEADING_RAD = math.pi / 4


def _mark_cusps(piece: SplinePiece, tau: np.ndarray, vals: np.ndarray) -> None:
    """Set |kappa|, |p|, |delta_a| to inf on both sides of a cusp the grid steps over.

    Along a planar curve the heading change between two points is the integral of kappa ds, so
    max |kappa| >= |d psi| / d s on every sub-interval. Where the parametric speed |r'| passes
    through zero (a reversal in place: the curve stops and flies back along itself) the formula
    of Eq. 11 is 0/0 only at one parameter that the grid misses, and the samples beside it read
    kappa = 0 while the heading flips by pi. Such a pair (heading change above
    ``CUSP_HEADING_RAD`` and |d psi| / d s above both sampled curvatures) is a turn in place:
    infinite bank and roll rate.
    """
    if tau.size < 2:
        return
    d = piece.derivatives(tau, 1)
    psi = np.arctan2(d[:, 1, 1], d[:, 1, 0])
    dpsi = np.abs(wrap_pi(np.diff(psi)))
    ds = np.diff(piece.length_at(tau))
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(ds > 0, dpsi / ds, np.inf)
    cusp = (dpsi > CUSP_HEADING_RAD) & (bound > vals[:-1, 0]) & (bound > vals[1:, 0])
    if cusp.any():
        idx = np.flatnonzero(cusp)
        vals[idx] = np.inf
        vals[idx + 1] = np.inf


@dataclass
class _PieceScan:
    tau: np.ndarray  # sorted sample parameters (grid and refined peaks)
    vals: np.ndarray  # (n, 3) |kappa|, |p|, |delta_a|
    n_grid: int


def _scan_piece(piece: SplinePiece, m: _Model, samples_per_span: int,
                max_spacing_m: float) -> _PieceScan:
    """Grid values plus refined local maxima of each quantity, merged and sorted by tau."""
    def fn(t):
        return _abs_quantities(piece, t, m)

    grids = _grid(piece, samples_per_span, max_spacing_m)
    extra_tau, extra_vals = [], []
    lo_all, hi_all, col_all = [], [], []
    vals_by_span = []
    for t in grids:
        f = fn(t)
        _mark_cusps(piece, t, f)
        vals_by_span.append(f)
        for j in range(f.shape[1]):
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


def _intervals(piece: SplinePiece, scan: _PieceScan, thresholds: np.ndarray,
               m: _Model) -> list[tuple[int, float, float, float]]:
    """Runs (quantity, start_tau, end_tau, peak) above ``thresholds``, crossings bisected."""
    thr = thresholds * (1.0 + LIMIT_RTOL)
    above = ~(scan.vals <= thr)  # NaN-safe; inf (a cusp) counts as above
    runs = []  # (j, i0, i1) sample index ranges
    brackets = []  # (lo_tau, hi_tau, j) of each crossing, in the order the runs need them
    n = scan.tau.size
    for j in range(scan.vals.shape[1]):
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
        return _abs_quantities(piece, t, m)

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

def _junctions(traj: Trajectory, m: _Model) -> list[JunctionJump]:
    v, lp, lda = m.speed_mps, m.lp, m.lda
    out = []
    for k in range(len(traj.pieces) - 1):
        a, b = traj.pieces[k], traj.pieces[k + 1]
        da = a.derivatives([a.tau_max], 4)
        db = b.derivatives([b.tau_min], 4)
        qa = flight_quantities(da, v, roll_damping_per_s=lp, roll_control_per_s=lda,
                               wind_ne_mps=m.wind)
        qb = flight_quantities(db, v, roll_damping_per_s=lp, roll_control_per_s=lda,
                               wind_ne_mps=m.wind)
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


#: Gust directions on the gust circle checked besides the mean wind (the first along the wind).
N_GUST_DIRECTIONS = 8


def check_feasibility(traj_or_piece: Trajectory | SplinePiece, airframe: Airframe, *,
                      speed_mps: float | None = None, samples_per_span: int = 64,
                      max_spacing_m: float = 1.0, strict_junctions: bool = False,
                      wind_ne_mps=None, gust_mps: float = 0.0) -> FeasibilityReport:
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
        In wind it is the airspeed.
    samples_per_span : int
        Minimum grid samples per knot span (>= 2).
    max_spacing_m : float
        Largest arc length between grid samples, m (> 0; inf for ``samples_per_span`` alone).
    strict_junctions : bool
        Also count roll-rate steps at junctions above ``ROLL_RATE_JUMP_TOL_RADPS`` as violations.
    wind_ne_mps : (2,), optional
        Steady wind (north, east), m/s, the direction it blows TO
        (:func:`aerospline.units.wind_vector`). The trajectory is then the ground path, flown
        at constant airspeed V; bank, roll rate and aileron come from the wind triangle
        (:func:`wind_flight_quantities`). None or (0, 0) is exactly the still-air check.
    gust_mps : float
        Gust margin, m/s (>= 0): the worst case over the mean wind and the steady winds
        W + gust_mps u_k for ``N_GUST_DIRECTIONS`` unit vectors u_k evenly spaced from the wind's
        direction (docs/wind.md). Maxima are the largest over these winds, violations their
        union, and the report's ground speeds span all of them.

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
    w = _wind(wind_ne_mps)
    if not (isinstance(gust_mps, (int, float, np.floating)) and math.isfinite(gust_mps)
            and gust_mps >= 0):
        raise InputError(f"gust_mps: must be a finite number >= 0, got {gust_mps!r}")
    if gust_mps == 0:
        return _check(traj, airframe, w, samples_per_span, max_spacing_m, strict_junctions)
    w0 = np.zeros(2) if w is None else w
    base = math.atan2(w0[1], w0[0]) if w is not None else 0.0
    winds = [w] + [w0 + gust_mps * np.array([math.cos(a), math.sin(a)])
                   for a in base + 2 * math.pi * np.arange(N_GUST_DIRECTIONS)
                   / N_GUST_DIRECTIONS]
    reps = [_check(traj, airframe, wk, samples_per_span, max_spacing_m, strict_junctions)
            for wk in winds]
    return _worst(reps, w0, float(gust_mps))


def _worst(reps: list[FeasibilityReport], wind: np.ndarray, gust_mps: float) -> FeasibilityReport:
    """The element-wise worst of reports of one trajectory in several winds."""
    def pick(attr):
        vals = [getattr(r, attr) for r in reps]
        k = max(range(len(vals)), key=lambda i: (not math.isfinite(vals[i]), vals[i]))
        return reps[k]

    rb, rp, ra, rk = (pick(a) for a in ("max_bank_rad", "max_roll_rate_radps",
                                         "max_aileron_radps", "max_curvature_per_m"))
    violations = sorted(_merge([x for r in reps for x in r.violations]),
                        key=lambda z: (z.start_m, z.kind.value))
    r0 = reps[0]
    return FeasibilityReport(
        speed_mps=r0.speed_mps, length_m=r0.length_m,
        max_bank_rad=rb.max_bank_rad, max_bank_at_m=rb.max_bank_at_m,
        max_roll_rate_radps=rp.max_roll_rate_radps, max_roll_rate_at_m=rp.max_roll_rate_at_m,
        max_aileron_radps=ra.max_aileron_radps, max_aileron_at_m=ra.max_aileron_at_m,
        max_curvature_per_m=rk.max_curvature_per_m, min_turn_radius_m=rk.min_turn_radius_m,
        bank_limit_rad=r0.bank_limit_rad, roll_rate_limit_radps=r0.roll_rate_limit_radps,
        aileron_limit_radps=r0.aileron_limit_radps, violations=tuple(violations),
        junctions=r0.junctions, feasible=not violations,
        n_samples=sum(r.n_samples for r in reps),
        wind_ne_mps=(float(wind[0]), float(wind[1])), gust_mps=gust_mps,
        min_ground_speed_mps=min(r.min_ground_speed_mps for r in reps),
        max_ground_speed_mps=max(r.max_ground_speed_mps for r in reps))


def _check(traj: Trajectory, airframe: Airframe, w: np.ndarray | None, samples_per_span: int,
           max_spacing_m: float, strict_junctions: bool) -> FeasibilityReport:
    """:func:`check_feasibility` in one steady wind (None: still air)."""
    v = traj.speed_mps
    lp, lda = airframe.roll_damping_per_s, airframe.roll_control_per_s
    m = _Model(v, lp, lda, w)
    limits = (airframe.max_bank_rad, airframe.max_roll_rate_radps, airframe.max_aileron_radps)
    kinds = (LimitKind.BANK, LimitKind.ROLL_RATE, LimitKind.AILERON)
    if w is None:
        # bank is monotone in |kappa|: compare |kappa| with the curvature at the bank limit
        kappa_lim = G_MPS2 * math.tan(airframe.max_bank_rad) / v**2
        thresholds = np.array([kappa_lim, limits[1], limits[2]])
        nq = _N_Q
    else:
        # |tan phi|, |p|, |delta_a|; |kappa| and V_g are tracked, not limited
        thresholds = np.array([math.tan(airframe.max_bank_rad), limits[1], limits[2],
                               math.inf, math.inf])
        nq = len(_WIND_ROWS)

    best = np.full(nq, -1.0)
    best_at = np.zeros(nq)
    vg_min = math.inf
    violations: list[Violation] = []
    n_samples = 0
    for k, piece in enumerate(traj.pieces):
        scan = _scan_piece(piece, m, samples_per_span, max_spacing_m)
        n_samples += scan.n_grid
        s0 = float(traj.piece_start_m[k])
        i_max = np.argmax(scan.vals, axis=0)
        for j in range(nq):
            if scan.vals[i_max[j], j] > best[j]:
                best[j] = scan.vals[i_max[j], j]
                best_at[j] = s0 + float(piece.length_at([scan.tau[i_max[j]]])[0])
        if w is not None:
            vg_min = min(vg_min, float(np.min(scan.vals[:, 4])))
        for j, t0, t1, peak in _intervals(piece, scan, thresholds, m):
            s = piece.length_at([t0, t1])
            if kinds[j] is LimitKind.BANK:
                peak = math.atan(v * v * peak / G_MPS2) if w is None else math.atan(peak)
            violations.append(Violation(kinds[j], s0 + float(s[0]), s0 + float(s[1]), peak,
                                        limits[j]))
    violations = sorted(_merge(violations), key=lambda z: (z.start_m, z.kind.value))

    junctions = _junctions(traj, m)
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

    if w is None:
        max_kappa = float(best[0])
        max_bank = math.atan(v * v * max_kappa / G_MPS2)
        bank_at = float(best_at[0])
        wind, vg_lo, vg_hi = (0.0, 0.0), v, v
    else:
        max_kappa = float(best[3])
        max_bank = math.atan(float(best[0]))
        bank_at = float(best_at[0])
        wind, vg_lo, vg_hi = (float(w[0]), float(w[1])), vg_min, float(best[4])
        if not float(np.hypot(*w)) < v:
            violations.append(Violation(LimitKind.WIND, 0.0, traj.length_m,
                                        float(np.hypot(*w)), v))
    return FeasibilityReport(
        speed_mps=v,
        length_m=traj.length_m,
        max_bank_rad=max_bank,
        max_bank_at_m=bank_at,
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
        wind_ne_mps=wind,
        min_ground_speed_mps=vg_lo,
        max_ground_speed_mps=vg_hi,
    )
