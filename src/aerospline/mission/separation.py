"""Separation between aircraft: plan-time check and resolution, and the in-flight monitor.

Temporal deconfliction (Xargay et al. 2013, "Time-critical cooperative path following of
multiple UAVs over time-varying networks"): two aircraft that fly their paths on a known timing
are apart if, at every common time t, their positions p_i(t), p_j(t) are at least D apart
horizontally, or their altitudes differ by at least ``vertical_m``. Planned timing is nominal
(each trajectory flown at its speed from its start time); the flown timing differs from it by
the path-following error (at most rho across the path) and the coordination error (at most delta
seconds along it, i.e. v delta metres). So the plan is checked against

    D = E + 2 rho + v delta                                               (docs/separation.md)

with E the mission's ``separation.horizontal_m``; in flight the tracks are checked against E
itself (a ``separation_loss`` when two aircraft at less than ``vertical_m`` apart in altitude are
closer than E).

Everything here is a pure function of arrays and trajectories; nothing is logged or stored.

Plan time
    :func:`plan_separation` -> :class:`SeparationReport` (least distance per pair, when, and the
    conflict intervals); :func:`resolve_separation` -> :class:`Resolution` (speed-profile
    delays and altitude layers that clear every pair, each change with its cost in s and m);
    :func:`resolve_dispatch` adds routes (:func:`route_around`) and the segment table's timing,
    :func:`resolve_mission_dispatch` a mission's minima, altitudes and airspace: the one
    resolution of ``plan``, ``simulate`` and the mission manager.
In flight
    :func:`track_separation` over time-aligned tracks -> :class:`TrackSeparation` (least
    separation per pair and the :class:`SeparationLoss` events: pair, time, distance).
"""

from __future__ import annotations

import enum
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from aerospline.errors import InputError
from aerospline.spline import Trajectory

__all__ = [
    "DEFAULT_PATH_ERROR_M", "DEFAULT_TIMING_ERROR_S", "DispatchResolution", "PairSeparation",
    "Resolution",
    "ResolutionAction", "ResolutionKind", "SeparationLoss", "SeparationReport",
    "TrackSeparation", "delayed_timing", "plan_separation", "required_horizontal_m",
    "resolve_dispatch", "resolve_mission_dispatch", "resolve_separation", "route_around",
    "slow_factor", "track_separation",
]

#: rho: path-following error bound after capture the plan allows for, m (docs/separation.md).
DEFAULT_PATH_ERROR_M = 10.0
#: delta: coordination (timing) error bound the plan allows for, s (the arrival-spread bound).
DEFAULT_TIMING_ERROR_S = 0.5
#: Time step of the plan-time check, s. At 2 x 28 m/s closing speed 0.25 s is 14 m; the least
#: distance between samples is then refined on the segment between them (linear motion).
CHECK_STEP_S = 0.25
#: Step of the start-offset search, s.
OFFSET_STEP_S = 1.0


def required_horizontal_m(horizontal_m: float, *, path_error_m: float = DEFAULT_PATH_ERROR_M,
                          timing_error_s: float = DEFAULT_TIMING_ERROR_S,
                          speed_mps: float) -> float:
    """D = E + 2 rho + v delta, m: the planned distance that keeps E when flown.

    >>> required_horizontal_m(50.0, path_error_m=10.0, timing_error_s=0.5, speed_mps=22.0)
    81.0
    """
    for name, val in (("horizontal_m", horizontal_m), ("path_error_m", path_error_m),
                      ("timing_error_s", timing_error_s), ("speed_mps", speed_mps)):
        if not (isinstance(val, (int, float, np.floating)) and math.isfinite(val) and val >= 0):
            raise InputError(f"{name}: must be a finite number >= 0, got {val!r}")
    return float(horizontal_m + 2.0 * path_error_m + speed_mps * timing_error_s)


@dataclass(frozen=True)
class PairSeparation:
    """Least horizontal distance of one pair at equal times."""

    pair: tuple[str, str]
    least_m: float  #: least horizontal distance at equal times, m (inf: never airborne together)
    at_s: float  #: when, s (mission time; nan if never together)
    vertical_m: float  #: altitude difference, m
    required_m: float  #: the horizontal distance the pair must keep (D or E), m
    clear: bool  #: least_m >= required_m, or vertical separation >= vertical_m
    conflicts: tuple[tuple[float, float], ...]  #: time intervals closer than required_m, s


@dataclass(frozen=True)
class SeparationReport:
    """Plan-time separation of a team."""

    pairs: tuple[PairSeparation, ...]
    horizontal_m: float  #: E
    vertical_m: float
    required_m: float  #: D = E + 2 rho + v delta

    @property
    def clear(self) -> bool:
        return all(p.clear for p in self.pairs)

    @property
    def conflicts(self) -> tuple[PairSeparation, ...]:
        return tuple(p for p in self.pairs if not p.clear)

    def to_dict(self) -> dict:
        """JSON-ready (plan.json / events): distances in m, times in s; inf/nan as None."""
        def num(x):
            return float(x) if math.isfinite(x) else None
        return {"horizontal_m": self.horizontal_m, "vertical_m": self.vertical_m,
                "required_m": self.required_m, "clear": self.clear,
                "pairs": [{"pair": list(p.pair), "least_m": num(p.least_m), "at_s": num(p.at_s),
                           "vertical_m": p.vertical_m, "clear": p.clear,
                           "conflicts": [list(c) for c in p.conflicts]} for p in self.pairs]}


def _positions(traj: Trajectory, t: np.ndarray, start_s: float, timing=None):
    """Positions at mission times ``t`` flying ``traj`` from ``start_s``; NaN when not flying.

    ``timing``: the vehicle's timing (s_m, t_s) arrays, time since its start at arc length
    (default s / V, constant speed)."""
    tau = t - start_s
    if timing is None:
        flying = (tau >= 0) & (tau <= traj.duration_s)
        s = np.clip(tau, 0.0, traj.duration_s) * traj.speed_mps
    else:
        s_grid, t_grid = (np.asarray(a, dtype=float) for a in timing)
        flying = (tau >= 0) & (tau <= t_grid[-1])
        s = np.interp(tau, t_grid, s_grid)
    out = traj.position_at_length(np.clip(s, 0.0, traj.length_m))
    out[~flying] = np.nan
    return out


def delayed_timing(timing, delay_s: float, *, slow_factor: float):
    """The timing of a vehicle that flies ``slow_factor`` times its nominal ground speed from
    its start until it is ``delay_s`` late, then at nominal speed again (a speed profile).

    t'(s) = t(s) + min(delay, (1 / k - 1) t(s)), k = ``slow_factor`` in (0, 1): the vehicle
    reaches every point after the slow stretch ``delay_s`` later than planned, and keeps its
    route. Returns (s_m, t_s) arrays with the end of the slow stretch as a grid point.
    """
    s_grid, t_grid = (np.asarray(a, dtype=float) for a in timing)
    if not (math.isfinite(slow_factor) and 0.0 < slow_factor < 1.0):
        raise InputError(f"slow_factor: must be in (0, 1), got {slow_factor!r}")
    if not (math.isfinite(delay_s) and delay_s >= 0):
        raise InputError(f"delay_s: must be a number >= 0, got {delay_s!r}")
    if delay_s == 0:
        return s_grid, t_grid
    r = 1.0 / slow_factor - 1.0
    t_k = delay_s / r  # nominal time at which the delay is complete
    if t_k < t_grid[-1]:
        s_k = float(np.interp(t_k, t_grid, s_grid))
        j = int(np.searchsorted(s_grid, s_k))
        s_grid = np.insert(s_grid, j, s_k)
        t_grid = np.insert(t_grid, j, t_k)
    return s_grid, t_grid + np.minimum(delay_s, r * t_grid)


def _least_on_segments(d0: np.ndarray, d1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least |d| on each segment d0 -> d1 (relative motion linear between samples) and where
    (fraction in [0, 1])."""
    dd = d1 - d0
    den = np.einsum("ij,ij->i", dd, dd)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(den > 0, -np.einsum("ij,ij->i", d0, dd) / den, 0.0)
    f = np.clip(np.nan_to_num(f), 0.0, 1.0)
    return np.hypot(*(d0 + f[:, None] * dd).T), f


def _pair_distance(t, pa, pb, required_m):
    """Least distance, its time and the conflict intervals of two sampled tracks."""
    d = pb - pa
    ok = np.all(np.isfinite(d), axis=1)
    if not ok.any():
        return math.inf, math.nan, ()
    both = ok[:-1] & ok[1:]
    dist = np.hypot(*d.T)
    least, at = math.inf, math.nan
    i_ok = np.flatnonzero(ok)
    k = i_ok[np.argmin(dist[i_ok])]
    least, at = float(dist[k]), float(t[k])
    if both.any():
        seg, f = _least_on_segments(d[:-1][both], d[1:][both])
        j = int(np.argmin(seg))
        if seg[j] < least:
            i = np.flatnonzero(both)[j]
            least, at = float(seg[j]), float(t[i] + f[j] * (t[i + 1] - t[i]))
    close = ok & (dist < required_m)
    intervals = []
    if close.any():
        edges = np.flatnonzero(np.diff(np.concatenate([[0], close.astype(np.int8), [0]])))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            intervals.append((float(t[a]), float(t[b - 1])))
    elif least < required_m:  # closer only between two samples
        intervals.append((at, at))
    return least, at, tuple(intervals)


def _check_inputs(trajectories, altitudes_m, start_s):
    if not isinstance(trajectories, Mapping) or not trajectories:
        raise InputError(f"trajectories: must be a non-empty mapping id -> Trajectory, "
                         f"got {type(trajectories).__name__}")
    for vid, tr in trajectories.items():
        if not isinstance(tr, Trajectory):
            raise InputError(f"trajectories[{vid!r}]: must be a Trajectory, "
                             f"got {type(tr).__name__}")
    for name, m in (("altitudes_m", altitudes_m), ("start_s", start_s)):
        missing = sorted(set(trajectories) - set(m))
        if missing:
            raise InputError(f"{name}: must give every vehicle, missing {missing}")
        for vid in trajectories:
            if not math.isfinite(float(m[vid])):
                raise InputError(f"{name}[{vid!r}]: must be finite, got {m[vid]!r}")


def plan_separation(trajectories: Mapping[str, Trajectory], altitudes_m: Mapping[str, float], *,
                    horizontal_m: float, vertical_m: float,
                    start_s: Mapping[str, float] | None = None,
                    timing: Mapping[str, tuple] | None = None,
                    path_error_m: float = DEFAULT_PATH_ERROR_M,
                    timing_error_s: float = DEFAULT_TIMING_ERROR_S,
                    step_s: float = CHECK_STEP_S) -> SeparationReport:
    """Least distance between each pair at equal times on the nominal timing (plan time).

    Parameters
    ----------
    trajectories : mapping id -> Trajectory
        Each flown at its speed from its start time, absent before and after.
    altitudes_m : mapping id -> float
        Flight altitude of each vehicle, m. A pair at least ``vertical_m`` apart is clear.
    horizontal_m, vertical_m : float
        The mission's separation minima E and the vertical one, m.
    start_s : mapping id -> float, optional
        Start time of each trajectory, s (default 0 for all).
    timing : mapping id -> (s_m, t_s), optional
        Timing of a vehicle along its trajectory: time since its start at arc length, s (the
        segment table's nominal timing, wind-aware in wind:
        :func:`aerospline.coordination.segments.nominal_timing`; or :func:`delayed_timing`).
        Vehicles not given fly at constant speed (t = s / V).
    path_error_m, timing_error_s : float
        rho and delta of D = E + 2 rho + v delta (v the faster of the team's speeds).
    step_s : float
        Sampling step, s; between samples the relative motion is taken as linear.
    """
    return _Checker(trajectories, altitudes_m, horizontal_m=horizontal_m,
                    vertical_m=vertical_m, start_s=start_s, timing=timing,
                    path_error_m=path_error_m, timing_error_s=timing_error_s,
                    step_s=step_s).report()


class _Checker:
    """plan_separation over one time grid, with each vehicle's positions cached so that a
    trial that changes one vehicle's start or timing re-samples only that vehicle."""

    def __init__(self, trajectories, altitudes_m, *, horizontal_m, vertical_m, start_s,
                 timing, path_error_m, timing_error_s, step_s, horizon_s=0.0):
        start_s = {v: 0.0 for v in trajectories} if start_s is None else start_s
        _check_inputs(trajectories, altitudes_m, start_s)
        if not (math.isfinite(step_s) and step_s > 0):
            raise InputError(f"step_s: must be > 0, got {step_s!r}")
        self.trajs = trajectories
        self.ids = list(trajectories)
        self.timing = dict(timing or {})
        self.start = {v: float(start_s[v]) for v in self.ids}
        self.alt = {v: float(altitudes_m[v]) for v in self.ids}
        self.horizontal_m, self.vertical_m = float(horizontal_m), float(vertical_m)
        t0 = min(self.start.values())
        t1 = max(self.start[v] + self._duration(v, self.timing.get(v)) for v in self.ids)
        self.t = np.arange(t0, t1 + horizon_s + step_s, step_s)
        v_max = max(tr.speed_mps for tr in trajectories.values())
        self.d_req = required_horizontal_m(horizontal_m, path_error_m=path_error_m,
                                           timing_error_s=timing_error_s, speed_mps=v_max)
        self.pos = {v: self.positions(v, self.start[v], self.timing.get(v)) for v in self.ids}

    def _duration(self, vid, timing):
        return self.trajs[vid].duration_s if timing is None else float(timing[1][-1])

    def positions(self, vid, start_s, timing):
        return _positions(self.trajs[vid], self.t, start_s, timing)

    def report(self, pos=None, alt=None) -> SeparationReport:
        pos = self.pos if pos is None else pos
        alt = self.alt if alt is None else alt
        pairs = []
        for a, b in itertools.combinations(self.ids, 2):
            dz = abs(alt[a] - alt[b])
            least, at, conf = _pair_distance(self.t, pos[a], pos[b], self.d_req)
            clear = dz >= self.vertical_m or least >= self.d_req
            pairs.append(PairSeparation((a, b), least, at, dz, self.d_req, bool(clear),
                                        () if dz >= self.vertical_m else conf))
        return SeparationReport(tuple(pairs), self.horizontal_m, self.vertical_m, self.d_req)


class ResolutionKind(enum.Enum):
    """How a conflict was resolved."""

    SPEED = "speed"  #: one vehicle flies slower until it is late enough (route unchanged)
    ALTITUDE = "altitude"  #: one vehicle moved to another altitude layer
    ROUTE = "route"  #: one vehicle re-planned around the other's path near the conflict
    UNRESOLVED = "unresolved"  #: no delay within the limit, layer nor detour clears it


@dataclass(frozen=True)
class ResolutionAction:
    """One change made to clear a pair, with its cost."""

    kind: ResolutionKind
    vehicle: str
    pair: tuple[str, str]
    delay_s: float  #: delay of the speed profile (SPEED), s; 0 for the other kinds
    altitude_change_m: float  #: climb (+) or descent (-), m
    cost_s: float  #: added mission time of the vehicle, s
    cost_m: float  #: added flight distance (detour) or altitude change, m

    def to_dict(self) -> dict:
        return {"kind": self.kind.value, "vehicle": self.vehicle, "pair": list(self.pair),
                "delay_s": self.delay_s,
                "altitude_change_m": self.altitude_change_m, "cost_s": self.cost_s,
                "cost_m": self.cost_m}


class _Outcome:
    """What a resolution's ``actions`` and ``after`` report add up to."""

    @property
    def resolved(self) -> bool:
        return self.after.clear

    @property
    def cost_s(self) -> float:
        """Added mission time over the team's actions, s."""
        return float(sum(a.cost_s for a in self.actions))

    @property
    def cost_m(self) -> float:
        """Added distance and altitude change over the team's actions, m."""
        return float(sum(a.cost_m for a in self.actions))


@dataclass(frozen=True)
class Resolution(_Outcome):
    """Start times, delays and altitudes that clear the team, what changed, and the checks.

    ``delays_s``: the delay of each vehicle's speed profile (0 when unchanged); ``timing``: the
    timing each vehicle flies, (s_m, t_s) arrays (given, or :func:`delayed_timing` of it; only
    the vehicles that had a timing or got a delay)."""

    start_s: dict[str, float]
    altitudes_m: dict[str, float]
    actions: tuple[ResolutionAction, ...]
    before: SeparationReport
    after: SeparationReport
    delays_s: dict[str, float] = field(default_factory=dict)
    timing: dict[str, tuple] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"resolved": self.resolved, "start_s": dict(self.start_s),
                "delays_s": dict(self.delays_s), "altitudes_m": dict(self.altitudes_m),
                "actions": [a.to_dict() for a in self.actions],
                "cost_s": self.cost_s, "cost_m": self.cost_m,
                "before": self.before.to_dict(), "after": self.after.to_dict()}


def resolve_separation(trajectories: Mapping[str, Trajectory], altitudes_m: Mapping[str, float],
                       *, horizontal_m: float, vertical_m: float,
                       start_s: Mapping[str, float] | None = None,
                       timing: Mapping[str, tuple] | None = None,
                       slow_factor: float | Mapping[str, float],
                       fixed=(), allow_layers: bool = False, max_offset_s: float = 120.0,
                       path_error_m: float = DEFAULT_PATH_ERROR_M,
                       timing_error_s: float = DEFAULT_TIMING_ERROR_S,
                       step_s: float = CHECK_STEP_S) -> Resolution:
    """Clear every conflicting pair by a speed profile, else by altitude layer (if allowed).

    Pairs are taken in order of their first conflict. For a pair, each of its vehicles (not in
    ``fixed``) is tried with delays of 1, 2, ... s up to ``max_offset_s``; the smallest delay
    that clears this pair without making any other pair conflict is kept. The routes are
    unchanged, so every sub-goal is still covered, later by the delay. A delay is a speed
    profile: with ``slow_factor`` k (one for all, or per vehicle; vehicles without one are not
    delayed) the vehicle flies k times its nominal ground speed from its start until it is
    ``delay`` late (:func:`delayed_timing`; SPEED; cost_s = delay, cost_m = 0). A delay that
    the vehicle cannot build up before the conflict does not clear it and is not kept.

    When no delay works and ``allow_layers``, the second vehicle of the pair (the first if the
    second is fixed) climbs by ``vertical_m`` above the highest altitude in use (cost_m = the
    climb). Otherwise the action is UNRESOLVED: the pair needs another route.

    Parameters are those of :func:`plan_separation`, plus ``slow_factor``, ``fixed`` (vehicle
    ids whose timing must not change, e.g. one flying a confirmation orbit), ``allow_layers``
    (the mission lets vehicles fly at other altitudes) and ``max_offset_s`` (largest delay, s).
    """
    ids = list(trajectories)
    start = {v: 0.0 for v in ids} if start_s is None else {v: float(start_s[v]) for v in ids}
    base = dict(timing or {})
    if isinstance(slow_factor, Mapping):
        slow = dict(slow_factor)
    else:
        slow = {v: float(slow_factor) for v in ids}
    fixed = set(fixed)
    ck = _Checker(trajectories, altitudes_m, horizontal_m=horizontal_m, vertical_m=vertical_m,
                  start_s=start, timing=base, path_error_m=path_error_m,
                  timing_error_s=timing_error_s, step_s=step_s, horizon_s=max_offset_s)
    alt = dict(ck.alt)
    delays = {v: 0.0 for v in ids}
    tim = dict(base)
    pos = dict(ck.pos)
    before = ck.report()
    rep = before
    actions: list[ResolutionAction] = []
    tried: set[tuple[str, str]] = set()

    def nominal(vid):
        if vid in base:
            return base[vid]
        tr = trajectories[vid]
        return np.array([0.0, tr.length_m]), np.array([0.0, tr.duration_s])

    def trial(vid, delay):
        """(start, timing) of vid delayed by ``delay`` more."""
        return start[vid], delayed_timing(nominal(vid), delays[vid] + delay,
                                          slow_factor=slow[vid])

    while True:
        todo = sorted((p for p in rep.conflicts if p.pair not in tried),
                      key=lambda p: p.conflicts[0][0] if p.conflicts else p.at_s)
        if not todo:
            break
        pr = todo[0]
        tried.add(pr.pair)
        n_bad = len(rep.conflicts)
        movable = [v for v in pr.pair if v not in fixed and v in slow]
        best = None  # (delay, vehicle, start, timing, positions, report)
        for delay in np.arange(OFFSET_STEP_S, max_offset_s + 1e-9, OFFSET_STEP_S):
            for vid in movable:
                st, tm = trial(vid, float(delay))
                p_try = dict(pos, **{vid: ck.positions(vid, st, tm)})
                r = ck.report(p_try, alt)
                ok = next(p for p in r.pairs if p.pair == pr.pair).clear
                if ok and len(r.conflicts) < n_bad:
                    best = (float(delay), vid, st, tm, p_try, r)
                    break
            if best:
                break
        if best:
            delay, vid, st, tm, pos, rep = best
            start[vid] = st
            delays[vid] += delay
            tim[vid] = tm
            actions.append(ResolutionAction(ResolutionKind.SPEED, vid, pr.pair, delay, 0.0,
                                            delay, 0.0))
            continue
        if allow_layers:
            vid = pr.pair[1] if pr.pair[1] not in fixed or pr.pair[0] in fixed else pr.pair[0]
            new_alt = max(alt.values()) + float(vertical_m)
            climb = new_alt - alt[vid]
            alt[vid] = new_alt
            rep = ck.report(pos, alt)
            actions.append(ResolutionAction(ResolutionKind.ALTITUDE, vid, pr.pair, 0.0, climb,
                                            0.0, abs(climb)))
            continue
        actions.append(ResolutionAction(ResolutionKind.UNRESOLVED, pr.pair[1], pr.pair, 0.0, 0.0,
                                        0.0, 0.0))
    return Resolution(start, alt, tuple(actions), before, rep,
                      {v: d for v, d in delays.items()}, tim)


# -- by route ---------------------------------------------------------------------------------

#: Spacing of the points a detour is re-fitted from, m (the planner's fit spacing).
DETOUR_SPACING_M = 4.0


def route_around(traj: Trajectory, airframe, other_ne_m, *, at_length_m: float,
                 radius_m: float, turn_radius_m: float, airspace=None) -> Trajectory | None:
    """The trajectory moved sideways around a disc: the other aircraft's position at the
    conflict as a temporary no-fly disc (a resolution by route).

    Near arc length ``at_length_m`` the path is displaced along its normal, away from
    ``other_ne_m``, until it passes ``radius_m`` from it: full displacement A for ``radius_m``
    on either side of the conflict, joined to the path by quintic smoothstep ramps (zero
    slope and curvature change at both ends) of length w = sqrt(5.77 A r) that add at most
    1 / r of curvature (r = ``turn_radius_m``). The displaced points are re-fitted
    (:func:`~aerospline.spline.flyable.fit_feasible`) with breaks at the path's marks, which
    keep their positions. Returns None when the detour would move a mark (a sub-goal inside it),
    start before the path does or end after it, leave the airspace (``airspace.is_free``), or
    not pass the feasibility check.
    """
    from aerospline.spline.flyable import fit_feasible

    c = np.asarray(other_ne_m, dtype=float).reshape(2)
    s_c = float(at_length_m)
    p_c = traj.position_at_length([s_c])[0]
    d1 = traj.derivatives_at_length([s_c], order=1)[0, 1]
    tan = d1 / np.hypot(*d1)
    nrm = np.array([-tan[1], tan[0]])  # to the right of the direction of flight (x N, y E)
    lateral = float(np.dot(c - p_c, nrm))  # the other's side: + right
    side = -1.0 if lateral > 0 else 1.0  # away from it (right when it is on the path)
    amp = float(radius_m) - abs(lateral)
    if amp <= 0:
        return None
    w = math.sqrt(5.77 * amp * float(turn_radius_m))
    s0, s1 = s_c - radius_m - w, s_c + radius_m + w
    mark_s = sorted(traj.mark_length_m(m) for m in traj.marks)
    if s0 <= 0.0 or s1 >= traj.length_m or any(s0 - 1.0 <= x <= s1 + 1.0 for x in mark_s):
        return None
    n = max(2, int(math.ceil(traj.length_m / DETOUR_SPACING_M)) + 1)
    grid = np.unique(np.concatenate([np.linspace(0.0, traj.length_m, n), mark_s]))
    pts = traj.position_at_length(grid)
    der = traj.derivatives_at_length(grid, order=1)[:, 1]
    normals = np.c_[-der[:, 1], der[:, 0]] / np.hypot(der[:, 0], der[:, 1])[:, None]
    x = np.clip(np.minimum(grid - s0, s1 - grid) / w, 0.0, 1.0)
    disp = side * amp * (10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5)
    pts = pts + disp[:, None] * normals
    moved = np.abs(disp) > 1e-9
    if airspace is not None and not np.all(airspace.is_free(pts[moved])):
        return None
    breaks = [int(np.searchsorted(grid, x_m)) for x_m in mark_s]
    fit, rep = fit_feasible(pts, airframe, breaks)
    if not rep.feasible:
        return None
    ends = list(fit.break_indices[1:])
    if any(b not in ends for b in breaks):
        return None
    from aerospline.spline.trajectory import Mark

    labels = [m.label for m in sorted(traj.marks, key=traj.mark_length_m)]
    marks = [Mark(ends.index(b), lab) for b, lab in zip(breaks, labels, strict=True)]
    return Trajectory(fit.trajectory.pieces, traj.speed_mps, tuple(marks))


# -- before a dispatch ---------------------------------------------------------------------

#: Share of the speed band below the planned speed that a separation delay may use: a vehicle
#: slowed to V - 0.5 (V - v_min) leaves the coordination the other half (docs/separation.md).
SLOW_BAND_SHARE = 0.5
#: Largest separation delay tried for one conflict before a dispatch, s.
MAX_DELAY_S = 30.0
#: Detours (resolutions by route) tried per dispatch.
MAX_DETOURS = 2
#: A detour passes the other aircraft's position at the conflict D plus this, m (the fit's
#: tolerance and the sampled check's step).
DETOUR_MARGIN_M = 5.0


@dataclass(frozen=True)
class DispatchResolution(_Outcome):
    """What :func:`resolve_dispatch` changed: the paths (a re-routed vehicle's new one), the
    timing each vehicle flies (None: its nominal one), the altitudes, the actions (routes
    first) and the checks before and after."""

    paths: dict[str, Trajectory]
    timing: dict[str, tuple | None]
    altitudes_m: dict[str, float]
    actions: tuple[ResolutionAction, ...]
    before: SeparationReport
    after: SeparationReport

    def event_data(self) -> dict:
        """The ``separation_resolved`` event's data (docs/separation.md)."""
        def least(rep):
            d = min((p.least_m for p in rep.pairs if p.vertical_m < rep.vertical_m),
                    default=math.inf)
            return float(d) if math.isfinite(d) else None

        return {"actions": [a.to_dict() for a in self.actions], "cost_s": self.cost_s,
                "cost_m": self.cost_m, "required_m": self.after.required_m,
                "least_before_m": least(self.before), "least_after_m": least(self.after),
                "resolved": self.resolved}

    @property
    def delays_s(self) -> dict[str, float]:
        """Each vehicle's speed-profile delay, s (0 when its timing is unchanged)."""
        out = {vid: 0.0 for vid in self.paths}
        for a in self.actions:
            if a.kind is ResolutionKind.SPEED:
                out[a.vehicle] += a.delay_s
        return out

    def to_dict(self) -> dict:
        """JSON-ready: the event's data, then the altitudes, delays and re-routed vehicles, and
        the checks before and after (least distance per pair); without the timing arrays."""
        return {**self.event_data(), "altitudes_m": dict(self.altitudes_m),
                "delays_s": self.delays_s,
                "routed": [a.vehicle for a in self.actions if a.kind is ResolutionKind.ROUTE],
                "before": self.before.to_dict(), "after": self.after.to_dict()}


def slow_factor(airframe) -> float:
    """k = 1 - 0.5 (1 - v_min / V): the lower half of the airframe's speed band."""
    return 1.0 - SLOW_BAND_SHARE * (1.0 - airframe.min_speed_mps / airframe.speed_mps)


def resolve_dispatch(paths: Mapping[str, Trajectory], airframes: Mapping, altitudes_m:
                     Mapping[str, float], *, horizontal_m: float, vertical_m: float,
                     allow_layers: bool = False, wind_ne_mps=None, fixed=(),
                     turn_radius_m: Mapping[str, float] | None = None, airspace=None,
                     max_delay_s: float | None = None,
                     max_detours: int | None = None) -> DispatchResolution:
    """Check paths about to be flown together and resolve their conflicts (docs/separation.md).

    The check is :func:`plan_separation` on the timing the segment table will give them
    (:func:`aerospline.coordination.segments.nominal_timing` in ``wind_ne_mps``); conflicts are
    resolved by :func:`resolve_separation` with speed-profile delays (:func:`slow_factor`,
    vehicles in ``fixed`` keep their timing; delays up to ``max_delay_s``, default
    :data:`MAX_DELAY_S`), by altitude layer when ``allow_layers``, and a pair still in conflict
    by route (:func:`route_around`: one vehicle of the pair around the other's position at the
    time of least distance, radius D + :data:`DETOUR_MARGIN_M`, ramps sized by
    ``turn_radius_m[vid]``, only vehicles listed there; up to ``max_detours``, default
    :data:`MAX_DETOURS`, each followed by a new check). The mission manager calls it before
    every dispatch; ``aerospline simulate`` before it flies a plan.
    """
    from aerospline.coordination.segments import nominal_timing

    ids = list(paths)
    cur = dict(paths)
    fixed = set(fixed)
    max_delay_s = MAX_DELAY_S if max_delay_s is None else float(max_delay_s)
    max_detours = MAX_DETOURS if max_detours is None else int(max_detours)
    slow = {vid: slow_factor(airframes[vid]) for vid in ids}
    alt0 = {vid: float(altitudes_m[vid]) for vid in ids}

    def resolve():
        return resolve_separation(
            cur, alt0, horizontal_m=horizontal_m, vertical_m=vertical_m,
            timing={vid: nominal_timing(tr, wind_ne_mps,
                                        max_bank_rad=airframes[vid].max_bank_rad)
                    for vid, tr in cur.items()},
            slow_factor=slow, fixed=fixed, allow_layers=allow_layers, max_offset_s=max_delay_s)

    res = first = resolve()
    routed = []
    for _ in range(max_detours):
        bad = next((a for a in res.actions if a.kind is ResolutionKind.UNRESOLVED), None)
        if bad is None or turn_radius_m is None:
            break
        act = _detour(cur, bad.pair, res, fixed, airframes, turn_radius_m, airspace)
        if act is None:
            break
        routed.append(act)
        res = resolve()
    timing = {vid: (res.timing[vid] if res.delays_s[vid] > 0 else None) for vid in ids}
    return DispatchResolution(cur, timing, dict(res.altitudes_m), tuple(routed) + res.actions,
                              first.before, res.after)


def resolve_mission_dispatch(mission, paths: Mapping[str, Trajectory], airframes: Mapping, *,
                             wind_ne_mps=None, route_ids=None) -> DispatchResolution:
    """:func:`resolve_dispatch` of a mission's first dispatch: its separation minima and layer
    rule, each vehicle's altitude (:meth:`~aerospline.mission.spec.Mission.altitude_of`), its
    airspace, detour ramps sized by twice the planning turn radius, nobody fixed. The arguments
    the mission manager gives it before its first dispatch, so that ``aerospline plan`` (which
    records the result in the plan folder) and ``aerospline run`` resolve a plan alike.

    Parameters
    ----------
    mission : Mission
    paths, airframes : mapping id -> Trajectory, Airframe
        The vehicles about to fly together (ids the mission does not name fly at its
        altitude and are never re-routed).
    wind_ne_mps : array (2,), optional
        Mean wind of the timing (the segment table's), m/s; default calm.
    route_ids : iterable of str, optional
        Vehicles that may be re-routed (default all the mission names); a vehicle whose
        trajectory does not mark every sub-goal should not be.
    """
    from aerospline.mission.planner import mission_airspace, planning_radius_m

    known = {v.id for v in mission.vehicles}
    may = known if route_ids is None else known & set(route_ids)
    sp = mission.separation
    turn = {vid: 2.0 * planning_radius_m(mission.vehicle(vid), mission)
            for vid in paths if vid in may}
    return resolve_dispatch(
        dict(paths), dict(airframes),
        {vid: mission.altitude_of(vid) if vid in known else mission.altitude_m for vid in paths},
        horizontal_m=sp.horizontal_m, vertical_m=sp.vertical_m, allow_layers=sp.altitude_layers,
        wind_ne_mps=wind_ne_mps, turn_radius_m=turn, airspace=mission_airspace(mission))


def _detour(cur, pair, res, fixed, airframes, turn_radius_m, airspace):
    """Re-route one vehicle of ``pair`` (in ``cur``) around the other; the ROUTE action."""
    rep = next(p for p in res.after.pairs if p.pair == tuple(pair))
    if not math.isfinite(rep.at_s):
        return None

    def arc(x, t):
        s_g, t_g = res.timing[x]
        return float(np.interp(t, t_g, s_g))

    for vid in (pair[1], pair[0]):
        if vid in fixed or vid not in turn_radius_m:
            continue
        other = pair[0] if vid == pair[1] else pair[1]
        p_o = cur[other].position_at_length([arc(other, rep.at_s)])[0]
        new = route_around(cur[vid], airframes[vid], p_o, at_length_m=arc(vid, rep.at_s),
                           radius_m=res.after.required_m + DETOUR_MARGIN_M,
                           turn_radius_m=float(turn_radius_m[vid]), airspace=airspace)
        if new is None:
            continue
        extra_m = new.length_m - cur[vid].length_m
        cur[vid] = new
        return ResolutionAction(ResolutionKind.ROUTE, vid, tuple(pair), 0.0, 0.0,
                                extra_m / new.speed_mps, extra_m)
    return None


# -- in flight ------------------------------------------------------------------------------

@dataclass(frozen=True)
class SeparationLoss:
    """A time interval in which a pair was closer than E at less than ``vertical_m`` apart."""

    pair: tuple[str, str]
    start_s: float
    end_s: float
    time_s: float  #: when the distance was least, s
    distance_m: float  #: that least horizontal distance, m

    def to_dict(self) -> dict:
        """The ``separation_loss`` event's data."""
        return {"pair": list(self.pair), "start_s": self.start_s, "end_s": self.end_s,
                "time_s": self.time_s, "distance_m": self.distance_m}


@dataclass(frozen=True)
class TrackSeparation:
    """Least separation per pair over flown tracks, and the losses."""

    least_m: dict[tuple[str, str], float]  #: least horizontal distance per pair, m
    least_at_s: dict[tuple[str, str], float]
    losses: tuple[SeparationLoss, ...]

    def summary(self) -> dict:
        """For summaries: ``min_separation_<a>_<b>_m`` per pair, the least, and the count."""
        out = {f"min_separation_{a}_{b}_m": (float(d) if math.isfinite(d) else None)
               for (a, b), d in self.least_m.items()}
        finite = [d for d in self.least_m.values() if math.isfinite(d)]
        out["min_separation_m"] = min(finite) if finite else None
        out["separation_losses"] = len(self.losses)
        return out


def track_separation(time_s, positions_ne_m: Mapping[str, np.ndarray], *, horizontal_m: float,
                     vertical_m: float,
                     altitudes_m: Mapping[str, float] | None = None) -> TrackSeparation:
    """Least horizontal separation per pair over time-aligned tracks, and the losses of E.

    Parameters
    ----------
    time_s : array (n,)
        Common sample times, s, increasing.
    positions_ne_m : mapping id -> array (n, 2)
        Each vehicle's (north, east) at those times; NaN rows where it is not flying (before
        launch, after landing or loss).
    horizontal_m, vertical_m : float
        Separation minima E and the vertical one, m.
    altitudes_m : mapping id -> float or array (n,), optional
        Altitude of each vehicle, or at each sample (a vehicle moved to another layer; default
        all equal). Samples at least ``vertical_m`` apart still count for the least distance
        but never for a loss.

    Returns
    -------
    TrackSeparation
        Least distance per pair (sampled; inf if never flying together) and the losses: one
        :class:`SeparationLoss` per run of samples closer than E.
    """
    t = np.asarray(time_s, dtype=float).reshape(-1)
    if t.size < 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError(f"time_s: must be finite and increasing, got {t.size} samples")
    if not isinstance(positions_ne_m, Mapping) or len(positions_ne_m) < 1:
        raise InputError("positions_ne_m: must be a mapping id -> (n, 2) array, got "
                         f"{type(positions_ne_m).__name__}")
    pos = {}
    for vid, p in positions_ne_m.items():
        a = np.asarray(p, dtype=float)
        if a.shape != (t.size, 2):
            raise InputError(f"positions_ne_m[{vid!r}]: must have shape ({t.size}, 2), "
                             f"got {a.shape}")
        pos[vid] = a
    alt = {v: 0.0 for v in pos} if altitudes_m is None else altitudes_m
    least, least_at, losses = {}, {}, []
    for a, b in itertools.combinations(pos, 2):
        d = np.hypot(*(pos[b] - pos[a]).T)
        ok = np.isfinite(d)
        if not ok.any():
            least[(a, b)], least_at[(a, b)] = math.inf, math.nan
            continue
        k = int(np.flatnonzero(ok)[np.argmin(d[ok])])
        least[(a, b)], least_at[(a, b)] = float(d[k]), float(t[k])
        dz = np.abs(np.broadcast_to(np.asarray(alt[a], dtype=float), t.shape)
                    - np.broadcast_to(np.asarray(alt[b], dtype=float), t.shape))
        close = ok & (d < horizontal_m) & (dz < vertical_m)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], close.astype(np.int8), [0]])))
        for i0, i1 in zip(edges[::2], edges[1::2], strict=True):
            j = i0 + int(np.argmin(d[i0:i1]))
            losses.append(SeparationLoss((a, b), float(t[i0]), float(t[i1 - 1]), float(t[j]),
                                         float(d[j])))
    losses.sort(key=lambda x: (x.start_s, x.pair))
    return TrackSeparation(least, least_at, tuple(losses))
