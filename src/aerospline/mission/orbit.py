"""Confirmation orbit (Sec. 2): fly from a pose onto a circle around a detection, as spline pieces.

On detection the vehicle is "directed to an orbiting flight plan to confirm the identity of the
target". The orbit is a circle of radius R about the detected position, entered after a lead-in
(the curvature flown at the pose held, rolled out, then a straight:
:func:`~aerospline.planning.team.lead_in_path`) along a Dubins path (radius
``entry_radius_m``) from the vehicle's pose,
flown for ``orbit_s``, then for a further ``hold_s`` (the vehicle keeps circling while the
planner works out where it goes next). The dense path's curvature steps are ramped at half the
roll-rate limit (:func:`aerospline.planning.smoothing.smooth_curvature`, as for routes; 401
random poses around a 135 m Rascal orbit: all feasible; before, 1 of 61 was not), then it
is fitted with
:func:`aerospline.spline.flyable.fit_feasible` (a piece ends at the end of the confirmation)
and checked with :func:`aerospline.spline.feasibility.check_feasibility`.

Radius: R = max(r_min / BANK_MARGIN, min(r_plan, 0.95 footprint)). r_min / 0.7 leaves the path
follower 30 % of the bank authority in calm air; r_plan also allows for the mean wind plus gusts
(:func:`~aerospline.mission.planner.planning_radius_m`) and is used when the sensor footprint is
wide enough to keep the target in view from it; otherwise the orbit shrinks to 95 % of the
footprint radius, never below r_min / 0.7 (the vehicle may then reach its bank limit briefly at
the downwind side of the circle in strong wind). R >= r_min always.

Wind: given the mission's wind, the plan is checked in that wind with the gust margin
(:func:`~aerospline.spline.feasibility.check_feasibility`). ``shape=OrbitShape.ELLIPSE`` flies
the wind-aligned ellipse of :func:`orbit_axes_m` instead of the circle (semi-axis R along the
wind, so it stays within R of the target; the crosswind semi-axis that needs the least bank in
the mean wind plus the gust). At 22 m/s in 6 + 1.5 m/s it needs 29.4 deg where the 142.5 m
circle needs 31.9 deg, but flown in the simulator its orbits and the legs after them were worse
(docs/wind.md), so the circle stays the default.

Direction: the circle is flown clockwise (right turns) when the detected point lies to the right
of the vehicle's heading, counter-clockwise otherwise; the entry point on the circle is the one
with the shortest Dubins entry among 72 candidates whose samples are all free in the airspace.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from aerospline.errors import InputError
from aerospline.mission.planner import BANK_MARGIN
from aerospline.model import Airframe
from aerospline.planning.dubins import dubins_path
from aerospline.planning.smoothing import max_curvature_rate, smooth_curvature
from aerospline.planning.team import ROLL_RATE_SHARE, lead_in_path
from aerospline.spline.feasibility import FeasibilityReport, check_feasibility
from aerospline.spline.flyable import fit_feasible
from aerospline.spline.trajectory import Trajectory
from aerospline.units import G_MPS2

__all__ = ["OrbitPlan", "OrbitShape", "orbit_axes_m", "orbit_radius_m", "orbit_tan_bank",
           "plan_orbit"]

#: Sample spacing of the dense entry and circle before the fit, m.
SAMPLE_SPACING_M = 2.0
#: Candidate entry angles on the circle.
N_ENTRY_CANDIDATES = 72


@dataclass(frozen=True, eq=False)
class OrbitPlan:
    """An orbit flight plan: entry + circle, fitted.

    ``trajectory`` pieces up to ``confirm_piece`` (the piece that ends where the confirmation
    ends) are the entry and the confirmation orbit, the rest the holding lap. ``entry_length_m``
    and ``confirm_length_m`` are the arc lengths along ``trajectory`` where the circle starts
    (from the dense path's share; no piece ends there, see the code) and where the confirmation
    ends (a piece end). ``entry_piece`` is the piece holding the entry (-1: already on it).
    """

    trajectory: Trajectory
    center_ne_m: np.ndarray
    radius_m: float
    clockwise: bool
    entry_piece: int
    confirm_piece: int
    entry_length_m: float
    confirm_length_m: float
    feasibility: FeasibilityReport
    fit_tolerance_m: float
    airspace_clear: bool

    @property
    def feasible(self) -> bool:
        return bool(self.feasibility.feasible)


def orbit_radius_m(airframe: Airframe, *, planning_radius_m: float,
                   footprint_radius_m: float) -> float:
    """R = max(r_min / 0.7, min(r_plan, 0.95 footprint)), m (module notes).

    >>> from aerospline.model import airframe_preset
    >>> round(orbit_radius_m(airframe_preset("rascal"), planning_radius_m=170.8,
    ...                      footprint_radius_m=150.0), 1)
    142.5
    """
    r_floor = airframe.min_turn_radius_m / BANK_MARGIN
    return max(r_floor, min(float(planning_radius_m), 0.95 * float(footprint_radius_m)))


def _circle(center, radius, theta0, length, clockwise, spacing):
    n = max(2, int(math.ceil(length / spacing)) + 1)
    sgn = 1.0 if clockwise else -1.0
    th = theta0 + sgn * np.linspace(0.0, length / radius, n)
    return np.column_stack([center[0] + radius * np.cos(th), center[1] + radius * np.sin(th)])


class OrbitShape(enum.Enum):
    """Shape of the confirmation orbit in wind (docs/wind.md)."""

    CIRCLE = "circle"  #: radius R about the target
    ELLIPSE = "ellipse"  #: semi-axis R along the wind, the least-bank crosswind semi-axis


#: Crosswind semi-axis ratios b / a tried for the orbit in wind (1 = the circle).
_AXIS_RATIOS = np.linspace(0.6, 1.0, 81)


def orbit_tan_bank(a_m: float, b_m: float, airspeed_mps: float, wind_mps: float,
                   n: int = 1440) -> float:
    """Largest tan(phi) around an ellipse with semi-axis ``a_m`` along the wind, ``b_m`` across.

    Closed form of the wind triangle (:func:`aerospline.spline.feasibility.
    wind_flight_quantities`): tan(phi) = V_a V_g^2 kappa / (g sqrt(V_a^2 - w_c^2)), sampled at
    ``n`` parameter values; the ellipse is symmetric, so the direction of travel does not
    matter.

    >>> round(orbit_tan_bank(142.5, 142.5, 22.0, 6.0), 4)   # circle: (V + W)^2 / (g R)
    0.561
    """
    t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    dx, dy = -a_m * np.sin(t), b_m * np.cos(t)  # x along the wind (downwind), y across
    sp = np.hypot(dx, dy)
    kappa = a_m * b_m / sp**3
    wa, wc = wind_mps * dx / sp, wind_mps * dy / sp
    r = np.sqrt(np.maximum(airspeed_mps**2 - wc**2, 1e-12))
    vg = wa + r
    return float(np.max(airspeed_mps * vg**2 * kappa / (G_MPS2 * r)))


def orbit_axes_m(radius_m: float, airspeed_mps: float, wind_mps: float) -> tuple[float, float]:
    """Semi-axes (along the wind, across it) of the orbit of size ``radius_m`` in a wind, m.

    The along-wind semi-axis is ``radius_m`` (the orbit stays within it of the target); the
    crosswind one is the b in [0.6, 1] ``radius_m`` whose ellipse needs the least bank in the
    wind (docs/wind.md): 130 m for 142.5 m at 22 m/s in 6 m/s, 27.3 deg against the circle's
    29.3 deg. In calm air it is the circle.

    >>> orbit_axes_m(142.5, 22.0, 0.0)
    (142.5, 142.5)
    """
    if not wind_mps > 0:
        return float(radius_m), float(radius_m)
    tans = [orbit_tan_bank(radius_m, q * radius_m, airspeed_mps, wind_mps) for q in _AXIS_RATIOS]
    return float(radius_m), float(_AXIS_RATIOS[int(np.argmin(tans))] * radius_m)


class _Ellipse:
    """Arc-length sampling of the ellipse c + a cos(t) u + b sin(t) n (u downwind, n = u + 90)."""

    def __init__(self, center, a, b, u):
        self.c, self.a, self.b = np.asarray(center, float), float(a), float(b)
        self.u = np.asarray(u, float) / np.hypot(*u)
        self.n = np.array([-self.u[1], self.u[0]])
        t = np.linspace(0.0, 2 * math.pi, 4097)
        sp = np.hypot(self.a * np.sin(t), self.b * np.cos(t))
        self.t = t
        self.s = np.concatenate([[0.0], np.cumsum(0.5 * (sp[1:] + sp[:-1]) * np.diff(t))])
        self.perimeter = float(self.s[-1])

    def point(self, t):
        t = np.asarray(t, float)
        return (self.c + np.multiply.outer(self.a * np.cos(t), self.u)
                + np.multiply.outer(self.b * np.sin(t), self.n))

    def heading(self, t, clockwise):
        d = -self.a * math.sin(t) * self.u + self.b * math.cos(t) * self.n
        # +t runs from u towards n: clockwise in the north-east frame when u x n > 0
        ccw_sign = 1.0 if (self.u[0] * self.n[1] - self.u[1] * self.n[0]) > 0 else -1.0
        if (ccw_sign > 0) != clockwise:
            d = -d
        return math.atan2(d[1], d[0])

    def arc(self, t0, length, clockwise, spacing):
        """Points from parameter t0 along ``length`` m; returns (points, t_end)."""
        sgn = 1.0 if (self.u[0] * self.n[1] - self.u[1] * self.n[0]) > 0 else -1.0
        direction = sgn if clockwise else -sgn
        s0 = float(np.interp(t0 % (2 * math.pi), self.t, self.s))
        n = max(2, int(math.ceil(length / spacing)) + 1)
        ss = s0 + direction * np.linspace(0.0, length, n)
        turns = np.floor(ss / self.perimeter)
        tt = np.interp(ss - turns * self.perimeter, self.s, self.t) + 2 * math.pi * turns
        return self.point(tt), float(tt[-1])


def plan_orbit(pose, center_ne_m, *, airframe: Airframe, radius_m: float, orbit_s: float,
               entry_radius_m: float, hold_s: float = 30.0, airspace=None,
               wind_ne_mps=None, gust_mps: float = 0.0,
               shape: OrbitShape = OrbitShape.CIRCLE) -> OrbitPlan:
    """Plan the confirmation orbit from ``pose`` (north_m, east_m, psi_rad) about a point.

    Parameters
    ----------
    pose : (3,) or (4,)
        Where the orbit plan starts (a future point on the vehicle's current plan): north_m,
        east_m, psi_rad and optionally the curvature flown there, 1/m (default 0), which the
        lead-in continues and rolls out of (:func:`~aerospline.planning.team.lead_in_path`).
    center_ne_m : (2,)
        The detected target position, m.
    airframe : Airframe
        Its speed V sets the lengths (V * orbit_s of circle).
    radius_m : float
        Orbit radius R, m (>= the airframe's r_min).
    orbit_s : float
        Confirmation time on the circle, s (>= 0).
    entry_radius_m : float
        Turn radius of the Dubins entry, m (>= r_min; the planner's r_plan).
    hold_s : float
        Further circling after the confirmation, s (> 0).
    airspace : object with ``is_free(points)``, optional
        Entry candidates whose samples are not all free are skipped (all blocked: the shortest
        is kept and ``airspace_clear`` is False).
    wind_ne_mps : (2,), optional
        The mission's mean wind (north, east), m/s, blowing TO. In wind the orbit is the
        ellipse of :func:`orbit_axes_m` (semi-axis ``radius_m`` along the wind) sized for the
        wind plus ``gust_mps``, and the plan is checked in that wind with that gust margin.
    gust_mps : float
        Gust margin, m/s (>= 0).
    shape : OrbitShape
        CIRCLE (default; radius ``radius_m``) or ELLIPSE (in wind the least-bank ellipse of
        :func:`orbit_axes_m`; the circle in calm air). The ellipse needs less bank on paper but
        was flown worse (docs/wind.md).
    """
    if not isinstance(shape, OrbitShape):
        raise InputError(f"shape: must be an OrbitShape, got {shape!r}")
    r_min = airframe.min_turn_radius_m
    if not radius_m >= r_min * (1 - 1e-9):
        raise InputError(f"radius_m: must be >= the airframe's r_min {r_min:.1f} m, "
                         f"got {radius_m!r}")
    if not entry_radius_m >= r_min * (1 - 1e-9):
        raise InputError(f"entry_radius_m: must be >= r_min {r_min:.1f} m, got {entry_radius_m!r}")
    if not (orbit_s >= 0 and hold_s > 0):
        raise InputError(f"orbit_s, hold_s: must be >= 0 and > 0 s, got {orbit_s!r}, {hold_s!r}")
    x, y, psi = (float(v) for v in tuple(pose)[:3])
    kappa0 = float(pose[3]) if len(pose) > 3 else 0.0
    c = np.asarray(center_ne_m, dtype=float).reshape(2)
    w = (np.zeros(2) if wind_ne_mps is None
         else np.asarray(wind_ne_mps, dtype=float).reshape(2))
    w_mps = float(np.hypot(*w))
    a_m, b_m = orbit_axes_m(radius_m, airframe.speed_mps,
                            w_mps + float(gust_mps)
                            if w_mps > 0 and shape is OrbitShape.ELLIPSE else 0.0)
    ell = _Ellipse(c, a_m, b_m, w if w_mps > 0 else np.array([1.0, 0.0]))
    v = airframe.speed_mps
    r_turn = min(float(b_m * b_m / a_m), float(entry_radius_m))  # b^2/a: the ellipse's tightest
    bank = math.atan(v * v / (G_MPS2 * r_turn))
    rate = max_curvature_rate(v, ROLL_RATE_SHARE * airframe.max_roll_rate_radps, bank)
    # the lead-in continues the curvature flown at the pose, rolls out and flies straight, so
    # that the roll loop banks into the entry from the state the aircraft is in
    lead, psi = lead_in_path((x, y, psi), kappa0, r_turn, rate, step_m=SAMPLE_SPACING_M)
    n_lead = lead.shape[0]
    x, y = float(lead[-1, 0]), float(lead[-1, 1])
    rel = c - np.array([x, y])
    # right of heading: the cross product of heading and the line of sight is positive
    clockwise = bool(math.cos(psi) * rel[1] - math.sin(psi) * rel[0] >= 0.0)
    sgn = 1.0 if clockwise else -1.0
    best = None  # (rank, length, theta, path, clear); rank 0 is best
    for th in np.linspace(0.0, 2 * math.pi, N_ENTRY_CANDIDATES, endpoint=False):
        if b_m < a_m:
            p = ell.point(th)
            heading = ell.heading(th, clockwise)
        else:
            p = c + radius_m * np.array([math.cos(th), math.sin(th)])
            heading = th + sgn * math.pi / 2
        dp = dubins_path((x, y, psi), (p[0], p[1], heading), entry_radius_m)
        clear = True
        if airspace is not None:
            clear = bool(np.all(airspace.is_free(dp.sample(10.0)[:, :2])))
        # an entry whose last arc turns against the orbit would reverse the bank on the circle
        turns = [int(sg) for sg, ln in zip(dp.signs, dp.segment_lengths_m, strict=True)
                 if ln > 1.0]
        against = bool(turns) and turns[-1] == -int(sgn)
        cand = ((0 if clear else 2) + (1 if against else 0), dp.length_m, th, dp, clear)
        if best is None or cand[:2] < best[:2]:
            best = cand
    _, length, th, dp, clear = best
    entry = dp.sample(SAMPLE_SPACING_M)[:, :2] if length > 0.5 else np.array([[x, y]])
    entry = np.vstack([lead[:-1], entry])
    if b_m < a_m:
        circ_conf, t_end = ell.arc(th, max(orbit_s * v, SAMPLE_SPACING_M), clockwise,
                                   SAMPLE_SPACING_M)
        hold, _ = ell.arc(t_end, hold_s * v, clockwise, SAMPLE_SPACING_M)
    else:
        circ_conf = _circle(c, radius_m, th, max(orbit_s * v, SAMPLE_SPACING_M), clockwise,
                            SAMPLE_SPACING_M)
        last = circ_conf[-1] - c
        th_end = math.atan2(last[1], last[0])
        hold = _circle(c, radius_m, th_end, hold_s * v, clockwise, SAMPLE_SPACING_M)
    pts = np.vstack([entry, circ_conf[1:], hold[1:]])
    i_entry = entry.shape[0] - 1
    i_conf = i_entry + circ_conf.shape[0] - 1
    # The Dubins entry steps in curvature where its arcs begin and end, and so does the circle
    # after it: ramp every step at half the roll-rate limit before the fit, as the route
    # planner does (a tight fit of a step overshoots in roll rate and aileron). Only the end of
    # the confirmation is a forced break: one at the circle entry would pin the fit to the
    # curvature there. Without the smoothing (it would cross a zone) the lead-in is its own
    # piece, so the fit's C2 junction ramps the curvature up from zero into the entry.
    smooth, rows = smooth_curvature(pts, rate, anchors=[i_entry, i_conf],
                                    step_m=SAMPLE_SPACING_M,
                                    start_heading_rad=float(tuple(pose)[2]),
                                    max_curvature_per_m=1.0 / r_turn)
    breaks = [n_lead - 1, i_conf]
    if airspace is None or bool(np.all(airspace.is_free(smooth))):
        pts, i_entry, i_conf = smooth, rows[i_entry], rows[i_conf]
        breaks = [i_conf]  # the ramp from level flight is in the path: no lead-in piece
    fit, rep = fit_feasible(pts, airframe, breaks)
    traj = fit.trajectory
    if w_mps > 0 or gust_mps > 0:
        rep = check_feasibility(traj, airframe, wind_ne_mps=w, gust_mps=float(gust_mps))
    c_piece = list(fit.break_indices[1:]).index(i_conf)
    s = traj.piece_start_m
    poly = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    s_entry = float(poly[i_entry] / poly[i_conf] * s[c_piece + 1])
    e_piece = int(np.searchsorted(s, s_entry, side="right")) - 2 if i_entry > 0 else -1
    return OrbitPlan(traj, c.copy(), float(radius_m), clockwise, e_piece, c_piece, s_entry,
                     float(s[c_piece + 1]), rep, float(fit.tolerance_m), clear)
