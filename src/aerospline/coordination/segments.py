"""Equal-duration segment table of a team's trajectories (Sec. 2, 6.3, Fig. 1, footnotes b, e).

Each vehicle i flies its trajectory at its planned speed V_i, so it reaches its sub-goals at
mission times t = s / V_i. The team's plans are cut at every such time, for every vehicle that
is still flying: segment k spans [t_k, t_k+1] of mission time and each active vehicle flies the
part of its path between s_i,k = V_i t_k and s_i,k+1 = V_i t_k+1 in exactly T_k = t_k+1 - t_k
seconds. A piece that straddles a cut is split with :func:`aerospline.spline.subdivision.subdivide`
(the trajectory core's subdivision; no second one here), so every piece keeps the common knot
vector and 12 control points.

In wind (``wind_ne_mps``, beyond the paper) the nominal timing is wind-aware: each vehicle flies
its planned speed as airspeed and reaches arc length s at t_i(s) = int ds / v_g, v_g from the wind
triangle (:func:`nominal_timing`). A constant ground-speed schedule cannot be flown in strong wind:
at 22 m/s over the ground in 8 m/s wind a Rascal needs 30 m/s airspeed upwind and 14 m/s
downwind, outside its [17, 28] m/s band at both ends.

Rules (Sec. 2, 6.3):

* A cut that would leave a segment shorter than ``min_duration_s`` (10 s, footnote b) is deferred
  to the next sub-goal. A vehicle's end is a cut that cannot be deferred (it has no path after
  it), so a deferrable cut less than 10 s before one is dropped instead; only two vehicle ends
  closer than 10 s (or a route shorter than 10 s) can leave a short segment, and it is reported.
* A vehicle that finishes drops out of the table and is reported free (:class:`FreeVehicle`,
  time and position), available for the next target.
* Once a single vehicle remains it flies the rest of its path as one last segment ("until only
  one remains to complete the last path by itself", Sec. 6.3): there is nobody left to
  coordinate with.

One piece per vehicle per segment (Sec. 6.3, the issue): :func:`aerospline.spline.fit.fit_path`
fits a leg between two sub-goals with as many C2-joined pieces as its tolerance needs, so the part
of a path between two sub-goal cuts may hold several fitted pieces. Two steps make it one:

1. Merge (``merge=True``): the part is re-fitted as one piece with the subdivision core's SMOOTH
   operator (:func:`~aerospline.spline.subdivision.subdivision_operator`: position, heading and
   curvature of the original at both ends, interior control points by least squares on samples
   spread by arc length), kept only if it stays within ``merge_tolerance_m`` of the original
   path and its peak curvature does not exceed the original's by more than 5 % (or, given the
   airframe, the core's feasibility check passes it).
2. Split (``one_piece=True``): where a merge fails (a long or winding part that 12 control
   points cannot hold), the segment is split in time for the whole team, at a piece junction
   of the vehicle that holds several pieces (nearest the middle, both halves >= the 10 s
   minimum), and each half is tried again. The other vehicles are cut there with the core's
   subdivision. The added boundaries are coordination points like the sub-goal cuts
   (:attr:`SegmentTable.split_s` lists them).

Only a segment shorter than twice the minimum that still holds several pieces of a vehicle keeps
them (consecutive, durations adding up to the segment's; :attr:`SegmentTable.pieces_per_segment`
says where): forcing one piece there would trade the fit's tolerance for a format rule.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from aerospline.coordination.maps import CoordinationMaps, coordination_maps
from aerospline.errors import InputError
from aerospline.model.airframe import Airframe
from aerospline.spline.cut import EXTRACT_SAMPLES, extract_part, frame_at, part_pieces
from aerospline.spline.feasibility import check_feasibility
from aerospline.spline.fit import deviation
from aerospline.spline.subdivision import (
    SubdivisionMode,
    subdivide,
    subdivision_error,
)
from aerospline.spline.trajectory import SplinePiece, Trajectory
from aerospline.units import G_MPS2

#: Minimum segment duration of Sec. 2, footnote b, s.
MIN_SEGMENT_S = 10.0
#: A cut closer than this to a piece's end is moved onto it (no sliver pieces), m
#: (:data:`aerospline.spline.cut.SNAP_M`); the merge fit's interior samples (the SMOOTH
#: operator's least-squares part).
MERGE_SAMPLES = EXTRACT_SAMPLES
#: Times closer than this are one event, s.
_TIME_EPS_S = 1e-6
#: Shortest half a one-piece split may leave when ``min_duration_s`` is smaller, s.
MIN_SPLIT_S = 2.0


@dataclass(frozen=True)
class FreeVehicle:
    """A vehicle that has finished its route: free for the next target (Sec. 2, Fig. 1).

    vehicle : int (index into the team);  time_s : mission time of its arrival, s;
    pos_ne_m : (2,) where it ends, m;  heading_rad : its final heading, rad.
    """

    vehicle: int
    time_s: float
    pos_ne_m: np.ndarray
    heading_rad: float


@dataclass(frozen=True)
class SegmentTable:
    """The team's plans cut into segments of common duration (Sec. 6.3, Fig. 1).

    Attributes
    ----------
    boundaries_s : array (K+1,)
        Mission times t_0 = 0 < t_1 < ... < t_K of the segment ends, s.
    pieces : tuple over vehicles of tuple over that vehicle's segments of tuple of SplinePiece
        ``pieces[i][k]``: vehicle i's piece(s) in segment k, consecutive (one piece after a
        successful merge or when the part lies inside one fitted piece). Vehicle i flies
        segments 0..K_i-1.
    speeds_mps : array (n,)
        Planned speed V_i of every vehicle, m/s.
    free : tuple of FreeVehicle
        Every vehicle, in the order it finishes.
    deferred_s : tuple of float
        Sub-goal times at which no cut was made (10 s rule), s.
    subdivision_error_m : float
        Largest :func:`~aerospline.spline.subdivision.subdivision_error` of any cut, m (each
        new piece against the piece it was cut from); 0 if nothing was cut, NaN if not
        measured (``measure=False``).
    max_deviation_m : float
        Largest distance of any piece of the table from the original path, m: a merged
        piece's measured deviation, else the errors of the cuts that made it.
    n_cuts, n_merged : int
        Number of subdivisions made and of multi-piece parts merged into one piece.
    min_duration_s : float
        The minimum segment duration asked for, s.
    timing : tuple over vehicles of (s_m, t_s) arrays
        Each vehicle's nominal timing: mission time t_s at arc length s_m (linear, s / V_i,
        without wind; wind-aware with ``wind_ne_mps``).
    wind_ne_mps : (north, east) or None
        The mean wind the nominal timing allows for, m/s (None: constant ground speed V_i).
    split_s : tuple of float
        Boundaries added beyond the sub-goal cuts so that every vehicle holds one piece per
        segment (``one_piece``), s.
    """

    boundaries_s: np.ndarray
    pieces: tuple[tuple[tuple[SplinePiece, ...], ...], ...]
    speeds_mps: np.ndarray
    free: tuple[FreeVehicle, ...]
    deferred_s: tuple[float, ...]
    subdivision_error_m: float
    max_deviation_m: float
    n_cuts: int
    n_merged: int
    min_duration_s: float = MIN_SEGMENT_S
    timing: tuple = ()
    wind_ne_mps: tuple[float, float] | None = None
    split_s: tuple[float, ...] = ()
    timed: bool = False  #: the timing is not constant speed (wind or own): maps in <= 5 s steps

    @property
    def durations_s(self) -> np.ndarray:
        """T_k, shape (K,), s."""
        return np.diff(self.boundaries_s)

    @property
    def n_segments(self) -> int:
        """K, the number of segments of the team."""
        return self.durations_s.size

    @property
    def n_vehicles(self) -> int:
        return len(self.pieces)

    @property
    def vehicle_segments(self) -> np.ndarray:
        """K_i, the number of segments each vehicle flies, shape (n,) int."""
        return np.array([len(p) for p in self.pieces], dtype=np.int64)

    @property
    def shortest_s(self) -> float:
        """Duration of the shortest segment, s."""
        return float(self.durations_s.min())

    @property
    def short_segments(self) -> tuple[int, ...]:
        """Indices of segments shorter than ``min_duration_s`` (only forced ones), in order."""
        d = self.durations_s
        return tuple(int(k) for k in np.nonzero(d < self.min_duration_s - 1e-9)[0])

    @property
    def segment_lengths_m(self) -> list[np.ndarray]:
        """Each vehicle's segment lengths L_i,k (sum of its pieces), list of (K_i,) arrays, m."""
        return [np.array([sum(p.length_m for p in seg) for seg in veh]) for veh in self.pieces]

    @property
    def pieces_per_segment(self) -> np.ndarray:
        """How many pieces vehicle i holds in segment k, shape (n, K) int (0 when finished)."""
        out = np.zeros((self.n_vehicles, self.n_segments), dtype=np.int64)
        for i, veh in enumerate(self.pieces):
            for k, seg in enumerate(veh):
                out[i, k] = len(seg)
        return out

    def trajectories(self) -> list[Trajectory]:
        """Each vehicle's subdivided trajectory (its pieces in order) at its planned speed."""
        return [Trajectory(tuple(p for seg in veh for p in seg), float(v))
                for veh, v in zip(self.pieces, self.speeds_mps, strict=True)]

    def coordination_maps(self, *, min_speed_mps: float | None = None,
                          max_speed_mps: float | None = None,
                          resolution_s: float | None = None) -> CoordinationMaps:
        """The coordination maps eta_i of this table (Sec. 5; coordination.maps).

        Segment lengths are the pieces' own lengths, so the maps match :meth:`trajectories`
        exactly; without wind the desired speeds L_i,k / T_k differ from V_i only by the
        subdivision's length error (well under 0.1 %).

        ``resolution_s``: split every segment into equal intervals of at most this duration
        (default: none without wind, 5 s with ``wind_ne_mps``), each with the length the
        nominal timing gives it, so the desired ground speed follows the wind along the path
        (piecewise-constant v_d over a whole segment would ask for the segment's mean ground
        speed upwind and downwind alike). :meth:`map_segment_ends` gives the map intervals
        that end at segment ends.
        """
        sub = self._map_intervals(resolution_s)
        if sub is None:
            return coordination_maps(self.segment_lengths_m, self.durations_s,
                                     min_speed_mps=min_speed_mps, max_speed_mps=max_speed_mps,
                                     rtol=1e-3)
        times, counts = sub
        lengths = []
        for i, veh in enumerate(self.pieces):
            s_grid, t_grid = self.timing[i]
            row = []
            for k, seg in enumerate(veh):
                c0 = int(np.sum(counts[:k]))
                tk = times[c0: c0 + counts[k] + 1]
                sk = np.interp(tk, t_grid, s_grid)
                d = np.diff(sk)
                total = sum(p.length_m for p in seg)
                row.extend((d * (total / d.sum())).tolist())
            lengths.append(row)
        return coordination_maps(lengths, np.diff(times), min_speed_mps=min_speed_mps,
                                 max_speed_mps=max_speed_mps, rtol=1e-3)

    def _map_intervals(self, resolution_s):
        if resolution_s is None and self.wind_ne_mps is None and not self.timed:
            return None
        res = 5.0 if resolution_s is None else float(resolution_s)
        if not res > 0:
            raise InputError(f"resolution_s: must be > 0, got {resolution_s!r}")
        counts = np.maximum(1, np.ceil(self.durations_s / res - 1e-9)).astype(np.int64)
        times = [0.0]
        for k, c in enumerate(counts):
            t0, t1 = self.boundaries_s[k], self.boundaries_s[k + 1]
            times.extend((t0 + (t1 - t0) * np.arange(1, c + 1) / c).tolist())
        return np.array(times), counts

    def map_segment_ends(self, resolution_s: float | None = None) -> np.ndarray:
        """Index of the map interval of :meth:`coordination_maps` ending at each segment end."""
        sub = self._map_intervals(resolution_s)
        if sub is None:
            return np.arange(self.n_segments)
        return np.cumsum(sub[1]) - 1

    def summary(self) -> dict:
        """Plain-JSON figures: segments, shortest, errors, pieces per segment, free vehicles."""
        return {
            "n_segments": self.n_segments,
            "shortest_s": self.shortest_s,
            "durations_s": self.durations_s.tolist(),
            "short_segments": list(self.short_segments),
            "deferred_s": list(self.deferred_s),
            "subdivision_error_m": _or_none(self.subdivision_error_m),
            "max_deviation_m": _or_none(self.max_deviation_m),
            "n_cuts": self.n_cuts,
            "n_merged": self.n_merged,
            "split_s": list(self.split_s),
            "pieces_per_segment": self.pieces_per_segment.tolist(),
            "free": [{"vehicle": f.vehicle, "time_s": f.time_s,
                      "north_m": float(f.pos_ne_m[0]), "east_m": float(f.pos_ne_m[1])}
                     for f in self.free],
        }


def team_airframes(airframes, n: int, *, field: str = "airframes") -> tuple[Airframe, ...]:
    """One Airframe per vehicle: a sequence of n, or one Airframe shared by a homogeneous team.

    Raises InputError naming ``field`` for anything else.
    """
    if isinstance(airframes, Airframe):
        return (airframes,) * n
    try:
        afs = tuple(airframes)
    except TypeError:
        raise InputError(f"{field}: must be an Airframe or one Airframe per vehicle ({n}), "
                         f"got {type(airframes).__name__}") from None
    if len(afs) != n or not all(isinstance(a, Airframe) for a in afs):
        raise InputError(f"{field}: must be an Airframe or one Airframe per vehicle ({n}), "
                         f"got {len(afs)} items of types "
                         f"{sorted({type(a).__name__ for a in afs})}")
    return afs


def _or_none(x: float) -> float | None:
    return None if math.isnan(x) else float(x)


# -- cut times ---------------------------------------------------------------------------------
def cut_times(sub_goal_times_s: Sequence[Sequence[float]], end_times_s: Sequence[float], *,
              min_duration_s: float = MIN_SEGMENT_S) -> tuple[np.ndarray, tuple[float, ...]]:
    """Segment boundaries from every vehicle's sub-goal and end times (Sec. 2, footnote b).

    Parameters
    ----------
    sub_goal_times_s : sequence of n sequences
        Mission times at which each vehicle reaches its sub-goals, s (deferrable cuts).
    end_times_s : sequence of n floats
        Mission time at which each vehicle ends its route, s (> 0; cuts that cannot move).
    min_duration_s : float
        Shortest segment allowed where a cut can be deferred, s (>= 0).

    Returns
    -------
    boundaries : (K+1,) array from 0 to max(end_times_s), s;  deferred : the times not cut at.

    >>> b, d = cut_times([[30.0, 35.0, 70.0], [50.0]], [100.0, 55.0])
    >>> b.tolist(), d
    ([0.0, 30.0, 55.0, 100.0], (35.0, 50.0))
    """
    ends = np.asarray(end_times_s, dtype=float)
    t_final = float(ends.max())
    # The last vehicle flies alone after the others finish: no cuts beyond the second last end.
    t_alone = float(np.sort(ends)[-2]) if ends.size >= 2 else 0.0
    events: dict[float, bool] = {}
    for times in sub_goal_times_s:
        for t in times:
            if _TIME_EPS_S < t < t_alone + _TIME_EPS_S:
                events.setdefault(float(t), False)
    for t in ends:
        if t < t_final - _TIME_EPS_S:
            events[float(t)] = True
    merged: list[tuple[float, bool]] = []
    for t in sorted(events):
        if merged and t - merged[-1][0] < _TIME_EPS_S:
            merged[-1] = (merged[-1][0], merged[-1][1] or events[t])
        else:
            merged.append((t, events[t]))
    merged.append((t_final, True))
    cuts: list[tuple[float, bool]] = [(0.0, True)]
    deferred: list[float] = []
    for t, forced in merged:
        if t - cuts[-1][0] >= min_duration_s - 1e-9:
            cuts.append((t, forced))
        elif forced:
            # Defer the cuts before it: a vehicle's end cannot move.
            while not cuts[-1][1] and t - cuts[-1][0] < min_duration_s - 1e-9:
                deferred.append(cuts.pop()[0])
            if t - cuts[-1][0] > _TIME_EPS_S:
                cuts.append((t, forced))
        else:
            deferred.append(t)
    return np.array([c[0] for c in cuts]), tuple(sorted(deferred))


# -- slicing a trajectory ----------------------------------------------------------------------
class _Slicer:
    """Cuts parts [s_a, s_b] out of one trajectory with the core's subdivision."""

    def __init__(self, traj: Trajectory, mode: SubdivisionMode, speed_mps: float,
                 measure: bool = True) -> None:
        self.traj, self.mode, self.speed, self.measure = traj, mode, speed_mps, measure
        self.starts = traj.piece_start_m
        self.cut_errors: list[float] = []
        self.n_cuts = 0

    def _cut(self, piece: SplinePiece, at_m: float) -> tuple[SplinePiece, SplinePiece]:
        parts = subdivide(piece, at_m, mode=self.mode)
        if self.measure:
            err = subdivision_error(piece, at_m, parts, speed_mps=self.speed,
                                    samples_per_span=8)
            self.cut_errors.append(err.max_m)
        self.n_cuts += 1
        return parts

    def _extract(self, s0: float, s1: float, piece: SplinePiece) -> SplinePiece:
        # both ends inside one piece: one extraction from the original, not two chained cuts
        # (the second would cut an approximation, and its end would miss the point where the
        # next part, cut from the original, starts)
        cur = extract_part(self.traj, s0, s1, piece)
        if self.measure:
            self.cut_errors.append(_part_deviation([cur], self.traj, s0, s1))
        self.n_cuts += 2
        return cur

    def part_span(self, s_a: float, s_b: float) -> tuple[list[SplinePiece], float, float]:
        """The pieces of [s_a, s_b] and the arc lengths where they really start and end
        (:func:`aerospline.spline.cut.part_pieces`, with this slicer's measured cuts).

        A boundary within SNAP_M of a piece junction snaps to the junction (no sliver piece),
        so the pieces may start or end up to SNAP_M away from s_a, s_b.
        """
        out, eff_a, eff_b, _ = part_pieces(self.traj, s_a, s_b, cut=self._cut,
                                           extract=self._extract)
        return out, eff_a, eff_b


def _max_curvature(pieces: Sequence[SplinePiece], n: int = 200) -> float:
    k = 0.0
    for p in pieces:
        tau = np.linspace(p.tau_min, p.tau_max, n)
        d = p.derivatives(tau, 2)
        d1, d2 = d[:, 1], d[:, 2]
        sp = np.hypot(d1[:, 0], d1[:, 1])
        k = max(k, float(np.max(np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / sp ** 3)))
    return k


def _flyable(one: SplinePiece, parts: Sequence[SplinePiece], airframe: Airframe | None,
             speed_mps: float) -> bool:
    """Whether a merged piece may replace ``parts``: peak curvature within 5 % of theirs, or
    (with an airframe) feasible at ``speed_mps`` by the core's check."""
    if _max_curvature([one]) <= 1.05 * _max_curvature(parts) + 1e-5:
        return True
    return airframe is not None and check_feasibility(one, airframe,
                                                      speed_mps=float(speed_mps)).feasible


def merge_part(traj: Trajectory, s_a: float, s_b: float, template: SplinePiece) -> SplinePiece:
    """One piece on ``template``'s knots for ``traj`` between arc lengths s_a and s_b
    (:func:`aerospline.spline.cut.extract_part`, :data:`MERGE_SAMPLES` interior samples)."""
    return extract_part(traj, s_a, s_b, template)


def _part_deviation(pieces: Sequence[SplinePiece], traj: Trajectory, s_a: float,
                    s_b: float, reject_above_m: float | None = None) -> float:
    """Two-way distance of ``pieces`` from ``traj`` between arc lengths s_a and s_b, m (the
    reference sampled every 2 m: its chords stray 3 mm from a 150 m turn)."""
    n = max(3, int(math.ceil((s_b - s_a) / 2.0)) + 1)
    ref = traj.position_at_length(np.linspace(s_a, s_b, n))
    return deviation(Trajectory(tuple(pieces), traj.speed_mps), ref, spacing_m=1.0,
                     reject_above_m=reject_above_m)[0]


#: Share of phi_max a turn may take at the nominal ground speed; the rest is the path
#: follower's. The simulator caps its speed commands the same way (``sim.simulate.SimConfig.
#: turn_bank_fraction``).
TURN_BANK_FRACTION = 0.8


def nominal_timing(traj: Trajectory, wind_ne_mps=None, *, spacing_m: float = 2.0,
                   max_bank_rad: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mission time at arc length along ``traj``: arrays (s_m, t_s) on a grid.

    Without wind t = s / V (V = ``traj.speed_mps``). With a mean wind w the vehicle flies
    airspeed V and its ground speed along the tangent T is v_g = w.T + sqrt(V^2 - (w x T)^2)
    (the wind triangle); t(s) integrates 1 / v_g by the trapezoidal rule. Given the
    airframe's ``max_bank_rad`` (in wind), v_g is also held to what the curvature kappa allows
    at TURN_BANK_FRACTION of it, sqrt(g tan(f phi_max) / kappa): where a tailwind turn (the
    downwind side of an orbit) asks for more, the aircraft slows down there, and a schedule
    that did not expect it left the coordination behind (arrival spread 0.52 s, bound 0.5 s).
    """
    length, v = traj.length_m, traj.speed_mps
    if wind_ne_mps is None:
        return np.array([0.0, length]), np.array([0.0, length / v])
    w = np.asarray(wind_ne_mps, dtype=float)
    if not np.hypot(*w) < v:
        raise InputError(f"wind_ne_mps: must be slower than the airspeed {v} m/s, "
                         f"got {np.hypot(*w):.2f} m/s")
    n = max(2, int(math.ceil(length / spacing_m)) + 1)
    s = np.linspace(0.0, length, n)
    d1 = traj.derivatives_at_length(s, order=1)[:, 1]
    t = d1 / np.hypot(d1[:, 0], d1[:, 1])[:, None]
    along = t @ w
    cross = t[:, 0] * w[1] - t[:, 1] * w[0]
    vg = along + np.sqrt(v * v - cross * cross)
    if max_bank_rad is not None:
        d = traj.derivatives_at_length(s, order=2)
        v1, v2 = d[:, 1], d[:, 2]
        kappa = np.abs(v1[:, 0] * v2[:, 1] - v1[:, 1] * v2[:, 0]) / np.maximum(
            np.hypot(v1[:, 0], v1[:, 1]) ** 3, 1e-12)
        limit = math.sqrt(G_MPS2 * math.tan(TURN_BANK_FRACTION * max_bank_rad))
        vg = np.minimum(vg, limit / np.sqrt(np.maximum(kappa, 1e-12)))
    inv = 1.0 / vg
    times = np.concatenate([[0.0], np.cumsum(0.5 * (inv[1:] + inv[:-1]) * np.diff(s))])
    return s, times


# -- the table ---------------------------------------------------------------------------------
def segment_table(trajectories: Sequence[Trajectory], sub_goal_pieces: Sequence[Sequence[int]],
                  *, min_duration_s: float = MIN_SEGMENT_S, merge: bool = True,
                  merge_tolerance_m: float = 1.0, one_piece: bool = True,
                  airframes: Airframe | Sequence[Airframe] | None = None,
                  measure: bool = True,
                  mode: SubdivisionMode = SubdivisionMode.SMOOTH,
                  wind_ne_mps=None, timing=None) -> SegmentTable:
    """Cut the team's trajectories into segments of equal duration (Sec. 6.3, Fig. 1).

    Parameters
    ----------
    trajectories : sequence of n Trajectory
        Each vehicle's planned trajectory, flown at its ``speed_mps``; pieces never straddle a
        sub-goal.
    sub_goal_pieces : sequence of n sequences of int
        For each vehicle, the index of the piece that ENDS at each sub-goal it reaches, in
        visiting order (the plan-format's ``sub_goal_pieces``). The trajectory's end is always
        a cut and need not be listed.
    min_duration_s : float, keyword-only
        Minimum segment duration, s (footnote b: 10 s).
    merge : bool, keyword-only
        Re-fit a vehicle's several pieces within a segment as one piece where it stays within
        ``merge_tolerance_m`` (m; default 1 m, half of fit_path's default tolerance: a merged
        piece that strays 2 m from a straight already shows a visible wave) of the original
        fitted path (module notes).
    one_piece : bool, keyword-only
        Where a vehicle's part of a segment still holds several pieces after the merge, split
        the segment in time (at one of that vehicle's piece junctions near the middle, both
        halves >= ``min_duration_s``) until every vehicle holds one piece per segment or the
        segment cannot be split further (module notes).
    airframes : sequence of n Airframe, or one Airframe, optional, keyword-only
        Each vehicle's airframe (one Airframe: shared by the team). Given, a merged piece whose
        peak curvature exceeds the original's by more than 5 % is still kept when the
        trajectory core's feasibility check passes it at the vehicle's speed for that
        vehicle's airframe (bank, roll rate, aileron). Segment durations do not depend on it:
        they come from each vehicle's own speed (``Trajectory.speed_mps``) and the wind
        triangle, so vehicles of different speeds share equal-duration segments with lengths
        in the ratio of their ground speeds (Sec. 6.3: S2(tau_cut) = S1 V2 / V1).
    measure : bool, keyword-only
        Measure every cut's error (``subdivision_error_m``, ``max_deviation_m``; about 7 ms a
        cut). False leaves both NaN, for callers that only fly the table.
    mode : SubdivisionMode, keyword-only
        Subdivision mode of the cuts (SMOOTH: C2 at the cuts; PAPER: App. D exactly).
    wind_ne_mps : (north, east), optional, keyword-only
        Known mean wind, m/s. Given, each vehicle's nominal timing is wind-aware
        (:func:`nominal_timing`: airspeed V_i, ground speed from the wind triangle) instead of
        constant ground speed V_i; sub-goal times, cuts and durations follow from it.
    timing : sequence of n (s_m, t_s) array pairs or None, optional, keyword-only
        A vehicle's own timing (time since the start at arc length, increasing, ending at its
        trajectory's length) in place of :func:`nominal_timing`, e.g. a speed profile that
        makes it later somewhere (a separation resolution); None entries keep the nominal one.
        The coordination maps follow it (their intervals are at most 5 s long whenever a
        timing is given).

    Returns
    -------
    SegmentTable

    Raises
    ------
    InputError
        Mismatched lengths, a piece index out of range or not increasing.
    """
    trajs = list(trajectories)
    n = len(trajs)
    if n == 0:
        raise InputError("trajectories: must hold at least one trajectory, got none")
    if not all(isinstance(t, Trajectory) for t in trajs):
        raise InputError("trajectories: must be Trajectory objects, got "
                         f"{[type(t).__name__ for t in trajs]}")
    if len(sub_goal_pieces) != n:
        raise InputError(f"sub_goal_pieces: must hold one list per vehicle ({n}), "
                         f"got {len(sub_goal_pieces)}")
    if not (isinstance(min_duration_s, (int, float)) and min_duration_s >= 0):
        raise InputError(f"min_duration_s: must be a number >= 0, got {min_duration_s!r}")
    if not merge_tolerance_m > 0:
        raise InputError(f"merge_tolerance_m: must be > 0, got {merge_tolerance_m!r}")
    afs = (None,) * n if airframes is None else team_airframes(airframes, n)
    speeds = np.array([t.speed_mps for t in trajs])
    wind = None if wind_ne_mps is None else (float(wind_ne_mps[0]), float(wind_ne_mps[1]))
    own = [None] * n if timing is None else list(timing)
    if len(own) != n:
        raise InputError(f"timing: must hold one entry per vehicle ({n}), got {len(own)}")
    timing = tuple(nominal_timing(t, wind, max_bank_rad=None if afs[i] is None
                                  else afs[i].max_bank_rad)
                   if own[i] is None else _own_timing(own[i], t, i)
                   for i, t in enumerate(trajs))
    resolution = wind is not None or any(x is not None for x in own)
    sub_times = []
    for i, (tr, idx) in enumerate(zip(trajs, sub_goal_pieces, strict=True)):
        ix = [int(j) for j in idx]
        m = len(tr.pieces)
        if any(not 0 <= j < m for j in ix) or any(b <= a for a, b in zip(ix, ix[1:], strict=False)):
            raise InputError(f"sub_goal_pieces[{i}]: must be increasing piece indices in "
                             f"[0, {m - 1}], got {ix}")
        sub_times.append(np.interp(tr.piece_start_m[[j + 1 for j in ix]], *timing[i]).tolist())
    ends = np.array([tm[1][-1] for tm in timing])
    bounds, deferred = cut_times(sub_times, ends, min_duration_s=float(min_duration_s))

    slicers = [_Slicer(tr, mode, float(v), measure)
               for tr, v in zip(trajs, speeds, strict=True)]
    junction_t = [np.interp(tr.piece_start_m[1:-1], *timing[i]) for i, tr in enumerate(trajs)]
    split_floor_s = max(float(min_duration_s), MIN_SPLIT_S)

    def arc_at(i: int, t: float) -> float:
        if t >= ends[i] - _TIME_EPS_S:
            return trajs[i].length_m
        return min(float(np.interp(t, timing[i][1], timing[i][0])), trajs[i].length_m)

    def build(t0: float, t1: float) -> list[tuple[float, float, dict]]:
        """Segment [t0, t1] with one piece per vehicle, split in time where one is not enough."""
        active = [i for i in range(n) if ends[i] >= t1 - _TIME_EPS_S]
        marks = {i: (len(slicers[i].cut_errors), slicers[i].n_cuts) for i in active}
        per, several = {}, []
        can_split = one_piece and t1 - t0 >= 2 * split_floor_s - 1e-9
        for i in active:
            tr = trajs[i]
            parts, s_a, s_b = slicers[i].part_span(arc_at(i, t0), arc_at(i, t1))
            # a part's deviation from the path: its cuts' errors (0 for whole fitted pieces)
            dev = max([0.0, *slicers[i].cut_errors[marks[i][0]:]])
            merged = False
            if merge and len(parts) > 1:
                # merge over the span the parts really cover, so the merged piece meets its
                # neighbours where their (snapped) pieces end
                one = merge_part(tr, s_a, s_b, parts[0])
                dev_one = _part_deviation([one], tr, s_a, s_b, reject_above_m=merge_tolerance_m)
                if dev_one <= merge_tolerance_m and _flyable(one, parts, afs[i], speeds[i]):
                    parts, merged, dev = [one], True, dev_one
            if len(parts) > 1:
                several.append(i)
            per[i] = (tuple(parts), merged, dev)
        if not (can_split and several):
            return [(t0, t1, per)]
        for i in active:  # this try is discarded: forget its cuts
            slicers[i].cut_errors[marks[i][0]:] = []
            slicers[i].n_cuts = marks[i][1]
        return build(t0, tm := _split_time(t0, t1, [junction_t[i] for i in several],
                                           split_floor_s)) + build(tm, t1)

    built = []
    for k in range(bounds.size - 1):
        built.extend(build(float(bounds[k]), float(bounds[k + 1])))
    split = tuple(b[0] for b in built if not np.any(np.abs(bounds - b[0]) < _TIME_EPS_S))
    bounds = np.array([built[0][0]] + [b[1] for b in built])
    all_pieces = []
    free = []
    dev_max, n_cuts, n_merged, cut_err = 0.0, 0, 0, 0.0
    for i, tr in enumerate(trajs):
        segs = []
        for _t0, _t1, per in built:
            if i not in per:
                break
            parts, merged, dev = per[i]
            n_merged += int(merged)
            dev_max = max(dev_max, dev)
            segs.append(parts)
        n_cuts += slicers[i].n_cuts
        cut_err = max([cut_err, *slicers[i].cut_errors])
        all_pieces.append(tuple(segs))
        pos, t_end, _ = frame_at(tr, tr.length_m, end=True)
        free.append(FreeVehicle(i, float(ends[i]), pos.copy(), math.atan2(t_end[1], t_end[0])))
    free.sort(key=lambda f: (f.time_s, f.vehicle))
    if not measure:
        cut_err = dev_max = math.nan
    return SegmentTable(bounds, tuple(all_pieces), speeds, tuple(free), deferred, cut_err,
                        dev_max, n_cuts, n_merged, float(min_duration_s), timing, wind, split,
                        resolution)


def _own_timing(tm, traj: Trajectory, i: int) -> tuple[np.ndarray, np.ndarray]:
    s_m, t_s = (np.asarray(a, dtype=float).reshape(-1) for a in tm)
    if s_m.size < 2 or s_m.shape != t_s.shape or not (
            np.all(np.isfinite(s_m)) and np.all(np.isfinite(t_s))
            and np.all(np.diff(s_m) >= 0) and np.all(np.diff(t_s) > 0)
            and s_m[0] == 0.0 and t_s[0] == 0.0
            and abs(s_m[-1] - traj.length_m) <= 1e-6 * max(1.0, traj.length_m)):
        raise InputError(f"timing[{i}]: must be (s_m, t_s) arrays from (0, 0), increasing, "
                         f"ending at the trajectory's length {traj.length_m:.3f} m, "
                         f"got {s_m.size} points")
    return s_m, t_s


def _split_time(t0: float, t1: float, junction_times: Sequence[np.ndarray],
                floor_s: float) -> float:
    """Where to split [t0, t1] so each half keeps >= ``floor_s``: the piece junction (of a
    vehicle that holds several pieces there) nearest the middle, else the middle itself."""
    mid = 0.5 * (t0 + t1)
    cand = np.concatenate([np.asarray(j, dtype=float) for j in junction_times] or [np.empty(0)])
    cand = cand[(cand >= t0 + floor_s - 1e-9) & (cand <= t1 - floor_s + 1e-9)]
    if cand.size == 0:
        return mid
    return float(cand[np.argmin(np.abs(cand - mid))])
