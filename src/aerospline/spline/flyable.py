"""Fit a path until the airframe can fly it (Sec. 6.1, 6.2): the trajectory core's guarantee.

:func:`~aerospline.spline.fit.fit_path` meets a position tolerance; it does not bound the
curvature and its derivatives, so a fit of a flyable path can still ask for more bank, roll rate
or aileron than the airframe has (least squares wave between knots; a piece that reaches as far
as its tolerance allows ends where its derivatives are at their worst). :func:`fit_feasible`
closes the loop with :func:`~aerospline.spline.feasibility.check_feasibility`, leg by leg.

Legs
----
A path with break points (sub-goals) is fitted as independent legs: each leg runs from one
break to the next, its first piece starts and its last piece ends on the heading and curvature
of the whole path there (:func:`~aerospline.spline.fit.path_frame`), so consecutive legs join
with position, heading and curvature continuous (C2), exactly as one fit of the whole path
that breaks there would. Because a leg's fit depends on its own points alone, it is

* computed once per distinct leg: a bounded in-process cache keyed on the leg's points, end
  frames, speed, tolerance and airframe returns the fit of a leg seen before (re-plans of one
  mission fly many of the same legs again), and
* changed alone when it breaks a limit: the whole trajectory is checked once; only the legs
  holding a violation are re-fitted through the sequence of :data:`FIT_ATTEMPTS` (a looser fit
  smooths what is left of the planner's curvature steps, a tighter one moves the junctions),
  each leg checked on its own, and the assembled trajectory is checked again. A leg that no
  attempt makes flyable is fitted together with a neighbour, the sub-goal between them left a
  free C2 junction (:func:`_fit_merged`).

With ``require=True`` a trajectory that the independent check rejects is never returned: when
no attempt makes a leg flyable, :class:`~aerospline.errors.InfeasibleError` names the leg.
"""

from __future__ import annotations

import enum
import threading
import warnings
from collections import Counter, OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from aerospline.errors import FidelityWarning, InfeasibleError
from aerospline.spline.bounds import bound_limits, certify, span_bounds
from aerospline.spline.feasibility import FeasibilityReport, check_feasibility
from aerospline.spline.fit import (
    DEVIATION_SPACING_M,
    FitResult,
    _as_path,
    _distances_by_part,
    _mapped_breaks,
    _summary,
    fit_path,
    path_frame,
)
from aerospline.spline.fit_limits import fit_leg_within_limits
from aerospline.spline.trajectory import Trajectory

__all__ = ["FIT_ATTEMPTS", "FIT_TOLERANCE_ESCALATION", "FIT_TOLERANCE_M", "FitAttempt",
           "FitMethod", "fit_feasible", "fit_stats", "clear_fit_cache"]

#: Position tolerance of the fitted trajectories, m.
FIT_TOLERANCE_M = 2.0
#: Other tolerances tried, in order, when a fit breaks the airframe's limits: a looser fit
#: smooths what is left of the planner's curvature steps, a tighter one moves the junctions
#: (the 4th derivative of a quartic, and so the aileron, steps at every knot).
FIT_TOLERANCE_ESCALATION = (1.0, 3.0, 5.0, 0.5, 8.0, 12.0)
#: Fitted legs kept in the in-process cache (a leg is a few kilobytes of pieces).
FIT_CACHE_SIZE = 4096


@dataclass(frozen=True)
class FitAttempt:
    """One way of fitting a leg: the fast fit for smooth paths (every piece end on the path's
    own heading and curvature, farthest reach) or the careful one (free interior junctions,
    look-ahead over break points), at a tolerance that is ``tolerance_m`` (None: the caller's)."""

    smooth_path: bool
    tolerance_m: float | None
    smoothing_passes: int = 0

    @property
    def label(self) -> str:
        tol = "asked" if self.tolerance_m is None else f"{self.tolerance_m:g} m"
        kind = f"{'fast' if self.smooth_path else 'careful'} fit, {tol}"
        return kind if not self.smoothing_passes else \
            f"{kind}, path smoothed x{self.smoothing_passes}"


#: Passes of the [1, 2, 1] / 4 filter of the last-resort attempts: the leg's points are
#: smoothed (its end points kept), which spreads what is left of the planner's curvature
#: steps over a longer arc (about 2 sqrt(passes / 2) points either side, 4 m apart), lowering
#: the roll rate and aileron peaks; the turn itself tightens by a fraction of a metre.
SMOOTHING_PASSES = (8, 32, 128)

#: The attempts, in order: the fast fit at the asked tolerance and each of
#: :data:`FIT_TOLERANCE_ESCALATION`, then the careful fit at the same tolerances, then the
#: fast fit of the smoothed leg (:data:`SMOOTHING_PASSES`).
FIT_ATTEMPTS = tuple(FitAttempt(smooth, tol) for smooth in (True, False)
                     for tol in (None,) + FIT_TOLERANCE_ESCALATION) + tuple(
    FitAttempt(True, None, k) for k in SMOOTHING_PASSES)


def _smoothed(q: np.ndarray, passes: int) -> np.ndarray:
    """``passes`` of the [1, 2, 1] / 4 filter over the interior points (ends kept)."""
    q = q.copy()
    for _ in range(passes):
        q[1:-1] = 0.25 * q[:-2] + 0.5 * q[1:-1] + 0.25 * q[2:]
    return q

_cache: OrderedDict = OrderedDict()
_lock = threading.Lock()
#: How often each attempt was the one a leg took (its label), and cache hits, this process.
_stats: Counter = Counter()


def fit_stats() -> dict:
    """Counts since the process started (or :func:`clear_fit_cache`): legs by the attempt that
    made them flyable (``FitAttempt.label``), ``"cache hits"``, ``"infeasible legs"``."""
    return dict(_stats)


def clear_fit_cache() -> None:
    """Forget every cached leg fit and the counts of :func:`fit_stats`."""
    with _lock:
        _cache.clear()
        _stats.clear()


def _tolerances(tolerance_m: float) -> list[float | None]:
    return [None] + [t for t in FIT_TOLERANCE_ESCALATION if t != tolerance_m]


@dataclass(frozen=True)
class _Leg:
    """Points of one leg, the frames at its ends (None: free) and what is fitted to them."""

    q: np.ndarray
    start: tuple | None
    end: tuple | None
    key: tuple


def _fit_leg(leg: _Leg, attempt: FitAttempt, tolerance_m: float, speed_mps: float) -> FitResult:
    tol = tolerance_m if attempt.tolerance_m is None else attempt.tolerance_m
    q = leg.q if not attempt.smoothing_passes or leg.q.shape[0] < 5 else \
        _smoothed(leg.q, attempt.smoothing_passes)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FidelityWarning)
        fit = fit_path(q, tol, speed_mps=speed_mps, lookahead=not attempt.smooth_path,
                       end_frames=attempt.smooth_path, start_frame=leg.start,
                       end_frame=leg.end)
    if q is leg.q:
        return fit
    # the deviation that counts is from the planner's path, not from the smoothed one
    dev_max, dev_rms = _summary(*_distances_by_part(fit.trajectory.pieces, leg.q,
                                                    fit.break_indices, DEVIATION_SPACING_M))
    return replace(fit, max_deviation_m=dev_max, rms_deviation_m=dev_rms,
                   tolerance_met=fit.tolerance_met and dev_max <= tol)


def _frame_key(frame) -> tuple | None:
    return None if frame is None else (float(frame[0][0]), float(frame[0][1]), float(frame[1]))


def _legs(q: np.ndarray, must: list[int], start_frame: bool) -> list[_Leg]:
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(q, axis=0).T))])
    ends = [0] + sorted(set(must)) + [q.shape[0] - 1]
    frames = {j: path_frame(q, j, cum=cum) for j in ends[1:-1]}
    if start_frame:
        frames[0] = path_frame(q, 0, cum=cum)
    legs = []
    for a, b in zip(ends[:-1], ends[1:], strict=True):
        sub = np.ascontiguousarray(q[a:b + 1])
        fa, fb = frames.get(a), frames.get(b)
        legs.append(_Leg(sub, fa, fb, (sub.tobytes(), _frame_key(fa), _frame_key(fb))))
    return legs


def _legs_with_violations(report: FeasibilityReport, leg_ends_m: np.ndarray) -> set[int]:
    """Legs (indices) whose arc-length range overlaps a violation (a junction: both sides)."""
    bad = set()
    n = leg_ends_m.size - 1
    for v in report.violations:
        lo = int(np.searchsorted(leg_ends_m, v.start_m, side="right")) - 1
        hi = int(np.searchsorted(leg_ends_m, v.end_m, side="left")) - 1
        for k in range(max(lo, 0), min(max(hi, lo), n - 1) + 1):
            bad.add(k)
        if v.start_m == v.end_m:  # a junction: the legs on both sides
            k = int(np.searchsorted(leg_ends_m, v.start_m, side="left"))
            bad.update(x for x in (k - 1, k) if 0 <= x < n)
    return bad


class FitMethod(enum.Enum):
    """How :func:`fit_feasible` makes a leg flyable."""

    #: Feasible by construction: every leg's fast fit is proven within the limits by the hull
    #: bounds of :func:`~aerospline.spline.bounds.span_bounds`; a leg they do not prove is
    #: re-fitted with the limits as a constraint (:func:`~aerospline.spline.fit_limits.
    #: fit_leg_within_limits`); only a leg that neither proves goes to the exact check and the
    #: attempts of :data:`FIT_ATTEMPTS`. The result carries a certificate when every leg has one.
    WITHIN_LIMITS = "within_limits"
    #: Fit, then check: the exact check (:func:`~aerospline.spline.feasibility.
    #: check_feasibility`) of the whole trajectory, and :data:`FIT_ATTEMPTS` on the legs it
    #: rejects (the method before the bounds; kept for comparison, ``bench/fit_bench.py``).
    CHECKED = "checked"


#: Largest deviation from the planner's path a leg fitted within the limits may take, m (the
#: loosest tolerance the attempts of :data:`FIT_ATTEMPTS` accept).
MAX_WITHIN_LIMITS_DEVIATION_M = max(FIT_TOLERANCE_ESCALATION)


def _verdict(traj: Trajectory, airframe) -> FeasibilityReport:
    """The certificate when the bounds prove the trajectory, else the exact check."""
    return certify(traj, airframe) or check_feasibility(traj, airframe)


def _uncertified_legs(fits: list[FitResult], airframe, speed_mps: float) -> set[int]:
    """Legs holding a span whose proven bounds exceed a limit (all legs' spans in one batch)."""
    pieces = [p for f in fits for p in f.trajectory.pieces]
    leg_of = np.repeat(np.arange(len(fits)), [len(f.trajectory.pieces) for f in fits])
    b = span_bounds(pieces, airframe, speed_mps)
    lim = bound_limits(airframe, speed_mps)
    bad = (b.curvature_per_m > lim[0]) | (b.roll_rate_radps > lim[1]) | \
        (b.aileron_radps > lim[2])
    return {int(leg_of[int(b.breaks[i, 0])]) for i in np.flatnonzero(bad)}


def fit_feasible(points_ne_m, airframe, breaks=(), tolerance_m: float = FIT_TOLERANCE_M, *,
                 require: bool = False, break_names=None, name: str = "path",
                 method: FitMethod = FitMethod.WITHIN_LIMITS
                 ) -> tuple[FitResult, FeasibilityReport]:
    """Fit a path leg by leg until ``airframe`` can fly it (Sec. 6.1); breaks are point indices
    where pieces must end (sub-goals), and where the legs meet.

    Every leg is first fitted by the fast fit at ``tolerance_m``. With
    ``method=FitMethod.WITHIN_LIMITS`` (the default) each leg's pieces are bounded
    (:func:`~aerospline.spline.bounds.span_bounds`); a leg whose bounds exceed a limit is
    re-fitted with the limits as a constraint (:func:`~aerospline.spline.fit_limits.
    fit_leg_within_limits`), and only when that fails is it checked exactly and sent through
    :data:`FIT_ATTEMPTS`. With ``FitMethod.CHECKED`` the assembled trajectory is checked
    (:func:`~aerospline.spline.feasibility.check_feasibility`) and each leg holding a violation
    goes through :data:`FIT_ATTEMPTS` until its own check passes. Sub-goal points stay exact:
    the pieces break there.

    Parameters
    ----------
    points_ne_m : (n, 2)
        Dense path, m.
    airframe : Airframe
        Limits and speed.
    breaks : sequence of int
        Indices of points where pieces must end.
    tolerance_m : float
        Position tolerance of the first fit of every leg, m.
    require : bool
        Raise :class:`~aerospline.errors.InfeasibleError` (naming the leg) instead of returning
        an infeasible fit.
    break_names : sequence of str, optional
        A name for each break point (sub-goal ids), used to name a leg in that error.
    name : str
        What the path is (a vehicle id), the start of that error's message.
    method : FitMethod
        Constraint in the fit with a certificate (default), or fit then check.

    Returns
    -------
    (FitResult, FeasibilityReport)
        The feasible fit, or (``require=False``) the best tried and a report that says why
        it is not. The report is the certificate (``certified=True``: maxima are proven upper
        bounds) when every span's bounds hold, else the exact check's.
        ``FitResult.piece_max_deviation_m`` holds each piece's deviation from its own
        part of the path; ``max_deviation_m`` and ``rms_deviation_m`` are over the legs (each
        leg measured against its own part of the path, an upper bound of the two-way deviation
        of the whole).
    """
    q = _as_path(points_ne_m)
    raw_n = np.shape(points_ne_m)[0]
    must = _mapped_breaks(points_ne_m, breaks, raw_n, q.shape[0])
    legs = _legs(q, must, start_frame=True)
    speed = float(airframe.speed_mps)
    tol = float(tolerance_m)
    first = FIT_ATTEMPTS[0]
    fits: list[FitResult] = []
    for leg in legs:
        key = (leg.key, speed, tol, airframe)
        with _lock:
            hit = _cache.get(key)
            if hit is not None:
                _cache.move_to_end(key)
                _stats["cache hits"] += 1
        fits.append(hit if hit is not None else _fit_leg(leg, first, tol, speed))
        if hit is None:
            _remember(key, fits[-1])
    fit = _assemble(fits, speed, tol)
    failed: list[int] = []
    if method is FitMethod.WITHIN_LIMITS:
        report = certify(fit.trajectory, airframe)
        if report is not None:
            _stats["certified fast fit"] += len(legs)
            return fit, report
        bad = _uncertified_legs(fits, airframe, speed)
        rest = set()
        for k in sorted(bad):
            cand, weight = fit_leg_within_limits(
                legs[k].q, fits[k].break_indices, legs[k].start, legs[k].end, airframe, speed,
                tol, MAX_WITHIN_LIMITS_DEVIATION_M)
            if cand is not None:
                fits[k] = cand
                _remember((legs[k].key, speed, tol, airframe), cand)
                _stats["fit within limits" if weight > 0 else "certified fast fit"] += 1
            else:
                rest.add(k)
        _stats["certified fast fit"] += len(legs) - len(bad)
        fit = _assemble(fits, speed, tol)
        report = certify(fit.trajectory, airframe)
        if report is not None:
            return fit, report
        report = check_feasibility(fit.trajectory, airframe)
        ends = np.concatenate([[0.0], np.cumsum([f.trajectory.length_m for f in fits])])
        bad = _legs_with_violations(report, ends) if not report.feasible else set()
        _stats["checked"] += len(rest - bad)
        verdict = _verdict
    else:
        report = check_feasibility(fit.trajectory, airframe)
        leg_ends = np.concatenate([[0.0], np.cumsum([f.trajectory.length_m for f in fits])])
        bad = _legs_with_violations(report, leg_ends) if not report.feasible else set()
        _stats[first.label] += len(legs) - len(bad)
        verdict = check_feasibility
    for k in sorted(bad):
        key = (legs[k].key, speed, tol, airframe)
        for attempt in FIT_ATTEMPTS[1:]:
            if attempt.tolerance_m == tol:
                continue
            cand = _fit_leg(legs[k], attempt, tol, speed)
            if verdict(cand.trajectory, airframe).feasible:
                fits[k] = cand
                _remember(key, cand)
                _stats[attempt.label] += 1
                break
        else:
            failed.append(k)
            _stats["infeasible legs"] += 1
    for k in list(failed):
        for a in (k, k - 1):  # merge with the next leg, else with the previous one
            if 0 <= a < len(legs) - 1 and fits[a] is not None and fits[a + 1] is not None:
                cand = _fit_merged(legs[a], legs[a + 1], tol, speed, airframe, verdict)
                if cand is not None:
                    fits[a], fits[a + 1] = cand, None
                    failed.remove(k)
                    _stats["infeasible legs"] -= 1
                    _stats["merged with a neighbour, careful fit"] += 1
                    break
    if bad:
        fit = _assemble(fits, speed, tol)
        report = verdict(fit.trajectory, airframe)
    if require and not report.feasible:
        ends = np.concatenate([[0.0], np.cumsum([0.0 if f is None else f.trajectory.length_m
                                                 for f in fits])])
        k = failed[0] if failed else min(_legs_with_violations(report, ends) or {0})
        stops = ["start"] + _kept_names(points_ne_m, breaks, break_names, q.shape[0]) + ["end"]
        worst = next((v for v in report.violations if ends[k] <= v.start_m <= ends[k + 1]),
                     report.violations[0])
        raise InfeasibleError(
            f"{name} leg {k} ({stops[k]} -> {stops[k + 1]}): must be flyable by airframe "
            f"{getattr(airframe, 'name', '')!r} within {worst.kind.value} limit "
            f"{worst.limit:.4g}, got {worst.peak:.4g} at every one of {len(FIT_ATTEMPTS)} fits")
    return fit, report


def _fit_merged(leg_a: _Leg, leg_b: _Leg, tolerance_m: float, speed_mps: float, airframe,
                verdict=check_feasibility):
    """The last resort for a leg no attempt makes flyable: fit it together with a neighbour,
    the sub-goal between them still a break but its heading and curvature left to the fit (C2
    from the piece before, look-ahead over the break), at the asked tolerance, then at each of
    :data:`FIT_TOLERANCE_ESCALATION`; the first fit of both legs that passes its check, else
    None. This frees the junction's curvature, which the planner's path may give a value that
    a short leg cannot reach within the aileron limit (an S-turn between close sub-goals)."""
    q = np.vstack([leg_a.q, leg_b.q[1:]])
    brk = [leg_a.q.shape[0] - 1]
    for tol in [tolerance_m] + [t for t in FIT_TOLERANCE_ESCALATION if t != tolerance_m]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FidelityWarning)
            fit = fit_path(q, tol, speed_mps=speed_mps, breaks=brk, lookahead=True,
                           end_frames=False, start_frame=leg_a.start, end_frame=leg_b.end)
        if verdict(fit.trajectory, airframe).feasible:
            return fit
    return None


def _kept_names(points_ne_m, breaks, break_names, n: int) -> list[str]:
    """Names of the breaks that split legs (in order), default "break k"."""
    names = list(break_names) if break_names is not None else [f"break {k}" for k in
                                                                range(len(breaks))]
    q = np.asarray(points_ne_m, dtype=float)
    keep = np.concatenate([[True], np.any(np.diff(q, axis=0) != 0.0, axis=1)])
    new_index = np.cumsum(keep) - 1
    pairs = sorted({int(new_index[b]): names[k] for k, b in enumerate(breaks)
                    if 0 < new_index[b] < n - 1}.items())
    return [nm for _, nm in pairs]


def _remember(key, fit: FitResult) -> None:
    with _lock:
        _cache[key] = fit
        _cache.move_to_end(key)
        while len(_cache) > FIT_CACHE_SIZE:
            _cache.popitem(last=False)


def _assemble(fits: list[FitResult], speed_mps: float, tolerance_m: float) -> FitResult:
    """One FitResult of consecutive leg fits (break indices into the whole path)."""
    pieces, devs, starts = [], [], [0]
    n_vertices, sq = 0, 0.0
    fits = [f for f in fits if f is not None]  # a leg merged into the one before it
    for f in fits:
        pieces.extend(f.trajectory.pieces)
        devs.extend(f.piece_max_deviation_m)
        off = starts[-1]
        starts.extend(off + s for s in f.break_indices[1:])
        n = f.break_indices[-1] + 1
        n_vertices += n
        sq += n * f.rms_deviation_m ** 2
    return FitResult(Trajectory(tuple(pieces), speed_mps),
                     max(f.max_deviation_m for f in fits),
                     float(np.sqrt(sq / max(n_vertices, 1))), tuple(devs), tuple(starts),
                     max([tolerance_m] + [f.tolerance_m for f in fits]),
                     all(f.tolerance_met for f in fits), sum(f.seconds for f in fits))
