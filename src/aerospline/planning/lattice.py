"""Low-level planner G_L: A* over the motion-primitive lattice among no-fly zones (Sec. 4).

The search (docs/background.md §3.2) runs on (north, east, heading) lattice states whose edges
are the primitives of a :class:`~aerospline.planning.primitives.PrimitiveSet`; edge cost is flight
time and the heuristic is the Dubins length to the goal pose divided by the speed, which is
admissible and consistent because every primitive is a curve of curvature <= 1 / r_min. The goal is
reached by an analytic Dubins expansion (Hybrid-A* style, Dolgov et al. 2010) from any expanded
state within ``goal_connect_m`` of it, which is itself an edge of the graph, so A* stays optimal on
lattice + final-connection graph.

The planner sees the world only through an :class:`~aerospline.planning.airspace.AirspaceLike`
(validity of points). For speed the search checks edges against a conservative raster: a cell is
free only if its centre is free with a margin of half its diagonal plus half the sample spacing,
so any primitive that the raster accepts is truly collision free.

After the search, the path is shortened (``smooth=True``): greedy shortcutting of the lattice
vertices by Dubins paths, then a pattern search that moves the remaining via poses (position and
heading) while every Dubins piece stays free of the zones with a ``clearance_m`` margin (checked
every ``2 * clearance_m`` m or closer, hence collision free everywhere). Every piece of the result
is either a primitive (flown by the airframe's dynamics) or a Dubins path of radius
``turning_radius_m``, so no turn is tighter than that radius.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numba import njit

from aerospline.errors import InfeasibleError, InputError
from aerospline.model import Airframe
from aerospline.planning.airspace import AirspaceLike
from aerospline.planning.dubins import (
    dubins_best,
    dubins_length_scalar,
    dubins_path,
    sample_dubins,
)
from aerospline.planning.primitives import HEADINGS_16, LatticeSpec, PrimitiveSet, primitive_set
from aerospline.units import G_MPS2

#: Raster cells per lattice step.
RASTER_PER_CELL = 2


class PieceKind(Enum):
    """How a piece of a route is flown."""

    PRIMITIVE = "primitive"
    DUBINS = "dubins"


@dataclass(frozen=True)
class RoutePiece:
    """One piece of a route between two via poses (north_m, east_m, psi_rad)."""

    kind: PieceKind
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    length_m: float
    samples: np.ndarray  # (n, 3) poses, ends included, spacing as sampled
    rho_m: float  # turn radius of a Dubins piece (minimum radius of a primitive's airframe)


#: Wall-clock safety limit of a route's smoothing stage, s (normally not reached; the
#: deterministic budget is ``smooth_checks``).
SMOOTH_TIME_LIMIT_S = 2.0


@dataclass(frozen=True)
class SearchStats:
    """Search statistics of one :func:`plan_route` call."""

    expansions: int
    generated: int
    search_s: float
    smooth_s: float
    total_s: float
    lattice_length_m: float
    collision_checks: int
    #: The smoothing stage ran into its wall-clock limit (:data:`SMOOTH_TIME_LIMIT_S`): the
    #: route is the lattice path shortened as far as it got.
    smooth_stopped_at_limit: bool = False


@dataclass(frozen=True)
class Route:
    """A planned route: dense points, duration and how it was found.

    Attributes
    ----------
    points_ne_m : array (n, 2)
        Dense path (north_m, east_m), consecutive points at most ``step_m`` apart along the arc.
    psi_rad : array (n,)
        Heading at each point, rad.
    length_m, duration_s : float
        Path length and flight time at the planning speed.
    pieces : tuple of RoutePiece
    stats : SearchStats
    """

    points_ne_m: np.ndarray
    psi_rad: np.ndarray
    length_m: float
    duration_s: float
    pieces: tuple[RoutePiece, ...]
    stats: SearchStats

    def resample(self, step_m: float) -> np.ndarray:
        """Points (n, 2) of the route at most ``step_m`` apart (re-sampled piece by piece)."""
        return _dense_pieces(self.pieces, step_m)[0]


# ----------------------------------------------------------------------------------------------
# numba kernels
# ----------------------------------------------------------------------------------------------

@njit(cache=True)
def _heap_push(hk, hv, n, key, val):
    if n >= hk.shape[0]:
        nk = np.empty(hk.shape[0] * 2)
        nv = np.empty(hv.shape[0] * 2, dtype=np.int64)
        nk[:n] = hk[:n]
        nv[:n] = hv[:n]
        hk, hv = nk, nv
    i = n
    hk[i] = key
    hv[i] = val
    while i > 0:
        parent = (i - 1) // 2
        if hk[parent] <= hk[i]:
            break
        hk[parent], hk[i] = hk[i], hk[parent]
        hv[parent], hv[i] = hv[i], hv[parent]
        i = parent
    return hk, hv, n + 1


@njit(cache=True)
def _heap_pop(hk, hv, n):
    key, val = hk[0], hv[0]
    n -= 1
    hk[0], hv[0] = hk[n], hv[n]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= n:
            break
        c = left
        if left + 1 < n and hk[left + 1] < hk[left]:
            c = left + 1
        if hk[i] <= hk[c]:
            break
        hk[i], hk[c] = hk[c], hk[i]
        hv[i], hv[c] = hv[c], hv[i]
        i = c
    return key, val, n


@njit(cache=True)
def _dubins_free(free, x0, y0, p0, x1, y1, p1, rho, cell, ri0, rj0, step):
    """Conservative raster check of the Dubins path between two poses (lattice-origin metres)."""
    pts = sample_dubins(x0, y0, p0, x1, y1, p1, rho, step)
    nr, nc = free.shape
    for k in range(pts.shape[0]):
        ri = int(np.floor(pts[k, 0] / cell + 0.5)) + ri0
        rj = int(np.floor(pts[k, 1] / cell + 0.5)) + rj0
        if ri < 0 or rj < 0 or ri >= nr or rj >= nc or not free[ri, rj]:
            return False
    return True


@njit(cache=True)
def _astar(free, ni, nj, res, kr, ri0, rj0, headings, ph_start, ph_idx, end_di, end_dj, end_h,
           cost_s, fp_start, fp_di, fp_dj, seeds, seed_g, goal_x, goal_y, goal_psi, rho, speed,
           connect_m, weight, max_expansions):
    nh = headings.shape[0]
    n_states = ni * nj * nh
    goal = n_states
    g = np.full(n_states + 1, np.inf)
    parent = np.full(n_states + 1, -1, dtype=np.int64)
    via = np.full(n_states + 1, -1, dtype=np.int64)
    closed = np.zeros(n_states + 1, dtype=np.uint8)
    hk = np.empty(1 << 16)
    hv = np.empty(1 << 16, dtype=np.int64)
    n = np.int64(0)  # not the literal 0: _heap_push/_heap_pop compile once
    cell = res / kr
    nr, nc = free.shape
    for s in range(seeds.shape[0]):
        st = seeds[s]
        if seed_g[s] < g[st]:
            g[st] = seed_g[s]
            h_ = st % nh
            ij = st // nh
            i, j = ij // nj, ij % nj
            hval = dubins_length_scalar(i * res, j * res, headings[h_], goal_x, goal_y, goal_psi,
                                        rho) / speed
            hk, hv, n = _heap_push(hk, hv, n, g[st] + weight * hval, st)
    expansions = 0
    generated = 0
    connect2 = connect_m * connect_m
    while n > 0:
        f, st, n = _heap_pop(hk, hv, n)
        if closed[st]:
            continue
        closed[st] = 1
        if st == goal:
            return 0, g, parent, via, expansions, generated
        expansions += 1
        if expansions > max_expansions:
            return 2, g, parent, via, expansions, generated
        h0 = st % nh
        ij = st // nh
        i, j = ij // nj, ij % nj
        x, y = i * res, j * res
        ri_base, rj_base = kr * i + ri0, kr * j + rj0
        if (x - goal_x) ** 2 + (y - goal_y) ** 2 <= connect2 and not closed[goal]:
            w, a, b, c = dubins_best(x, y, headings[h0], goal_x, goal_y, goal_psi, rho)
            cand = g[st] + (a + b + c) / speed
            if cand < g[goal] and _dubins_free(free, x, y, headings[h0], goal_x, goal_y,
                                               goal_psi, rho, cell, ri0, rj0, 1.0):
                g[goal] = cand
                parent[goal] = st
                via[goal] = -1
                hk, hv, n = _heap_push(hk, hv, n, cand, goal)
        for q in range(ph_start[h0], ph_start[h0 + 1]):
            p = ph_idx[q]
            i1, j1 = i + end_di[p], j + end_dj[p]
            if i1 < 0 or j1 < 0 or i1 >= ni or j1 >= nj:
                continue
            st1 = (i1 * nj + j1) * nh + end_h[p]
            if closed[st1]:
                continue
            cand = g[st] + cost_s[p]
            if cand >= g[st1]:
                continue
            ok = True
            for r in range(fp_start[p], fp_start[p + 1]):
                ri, rj = ri_base + fp_di[r], rj_base + fp_dj[r]
                if ri < 0 or rj < 0 or ri >= nr or rj >= nc or not free[ri, rj]:
                    ok = False
                    break
            if not ok:
                continue
            g[st1] = cand
            parent[st1] = st
            via[st1] = p
            generated += 1
            hval = dubins_length_scalar(i1 * res, j1 * res, headings[end_h[p]], goal_x, goal_y,
                                        goal_psi, rho) / speed
            hk, hv, n = _heap_push(hk, hv, n, cand + weight * hval, st1)
    return 1, g, parent, via, expansions, generated


# ----------------------------------------------------------------------------------------------
# orchestration
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Tables:
    ph_start: np.ndarray
    ph_idx: np.ndarray
    fp_start: np.ndarray
    fp_di: np.ndarray
    fp_dj: np.ndarray
    sample_step_m: float


_TABLES: dict[int, _Tables] = {}


def _tables(prims: PrimitiveSet) -> _Tables:
    """Primitive index by heading and raster footprints (cached per primitive set object)."""
    key = id(prims)
    t = _TABLES.get(key)
    if t is not None:
        return t
    nh = prims.spec.n_headings
    order = np.argsort(prims.start_heading, kind="stable")
    ph_start = np.searchsorted(prims.start_heading[order], np.arange(nh + 1))
    cell = prims.spec.resolution_m / RASTER_PER_CELL
    fps, starts = [], [0]
    step = 0.0
    for k in range(len(prims)):
        s = prims.samples_of(k)
        step = max(step, float(np.hypot(*np.diff(s[:, 1:3], axis=0).T).max()))
        idx = np.unique(np.floor(s[:, 1:3] / cell + 0.5).astype(np.int64), axis=0)
        fps.append(idx)
        starts.append(starts[-1] + len(idx))
    fp = np.vstack(fps)
    t = _Tables(ph_start.astype(np.int64), order.astype(np.int64), np.array(starts, np.int64),
                np.ascontiguousarray(fp[:, 0]), np.ascontiguousarray(fp[:, 1]), step)
    _TABLES[key] = t
    return t


def _check_pose(q, name: str) -> tuple[float, float, float]:
    a = np.asarray(q, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name}: must be a finite pose (north_m, east_m, psi_rad), got {q!r}")
    return float(a[0]), float(a[1]), float(a[2])


class _Checker:
    """Exact validity of Dubins pieces through the airspace, with a clearance margin."""

    def __init__(self, airspace: AirspaceLike, rho: float, clearance_m: float):
        self.airspace = airspace
        self.rho = rho
        self.margin = clearance_m
        self.step = 2.0 * clearance_m * 0.95  # margin >= step / 2 with arc-approximation slack
        self.calls = 0

    def dubins_free(self, q0, q1) -> bool:
        self.calls += 1
        pts = sample_dubins(q0[0], q0[1], q0[2], q1[0], q1[1], q1[2], self.rho, self.step)
        return bool(np.all(self.airspace.is_free(pts[:, :2], margin_m=self.margin)))


def _dlen(q0, q1, rho: float) -> float:
    return dubins_length_scalar(q0[0], q0[1], q0[2], q1[0], q1[1], q1[2], rho)


def _shortcut(vias: list, pieces: list, checker: _Checker, deadline: float):
    """Greedy: from each via pose jump to the farthest later one reachable by a free Dubins path."""
    rho = checker.rho
    out_v, out_p = [vias[0]], []
    i, last = 0, len(vias) - 1
    while i < last:
        best = None
        if time.perf_counter() < deadline:
            lo, hi = i + 1, last  # binary search on the (nearly monotone) reachability
            if checker.dubins_free(vias[i], vias[last]):
                best = last
            else:
                while lo <= hi:
                    mid = (lo + hi) // 2
                    if mid > i + 1 and checker.dubins_free(vias[i], vias[mid]):
                        best, lo = mid, mid + 1
                    else:
                        hi = mid - 1
        if best is None:
            out_p.append(pieces[i])
            i += 1
        else:
            d = _dlen(vias[i], vias[best], rho)
            if best == i + 1 and pieces[i] is not None and pieces[i][1] <= d:
                out_p.append(pieces[i])
            else:
                out_p.append(None)  # a Dubins piece
            i = best
        out_v.append(vias[i])
    return out_v, out_p


def _optimise(vias: list, pieces: list, checker: _Checker, deadline: float, max_checks: int):
    """Pattern search on interior via poses joined by Dubins pieces (free with clearance)."""
    rho = checker.rho
    vias = [np.array(v, float) for v in vias]
    scales = [64.0, 32.0, 16.0, 8.0, 4.0, 2.0, 1.0, 0.5, 0.25]
    for s in scales:
        improved = True
        while improved:
            improved = False
            if time.perf_counter() > deadline or checker.calls >= max_checks:
                return vias, pieces
            k = 1
            while k < len(vias) - 1:
                if pieces[k - 1] is not None or pieces[k] is not None:
                    k += 1
                    continue
                a, v, b = vias[k - 1], vias[k], vias[k + 1]
                base = _dlen(a, v, rho) + _dlen(v, b, rho)
                # dropping the via pose altogether
                if _dlen(a, b, rho) < base - 1e-9 and checker.dubins_free(a, b):
                    del vias[k]
                    del pieces[k]
                    improved = True
                    continue
                c, sn = math.cos(v[2]), math.sin(v[2])
                dpsi = s / (2.0 * rho)
                moves = [(-sn * s, c * s, 0.0), (sn * s, -c * s, 0.0), (0.0, 0.0, dpsi),
                         (0.0, 0.0, -dpsi), (c * s, sn * s, 0.0), (-c * s, -sn * s, 0.0),
                         (-sn * s, c * s, dpsi), (-sn * s, c * s, -dpsi),
                         (sn * s, -c * s, dpsi), (sn * s, -c * s, -dpsi)]
                best, best_cost = None, base - 1e-6
                for mv in moves:
                    cand = v + np.array(mv)
                    cost = _dlen(a, cand, rho) + _dlen(cand, b, rho)
                    if cost < best_cost:
                        best, best_cost = cand, cost
                if best is not None:
                    if checker.dubins_free(a, best) and checker.dubins_free(best, b):
                        vias[k] = best
                        improved = True
                    else:  # the greedy best collides; try the others in order of gain
                        for mv in moves:
                            cand = v + np.array(mv)
                            cost = _dlen(a, cand, rho) + _dlen(cand, b, rho)
                            if cost < base - 1e-6 and checker.dubins_free(a, cand) \
                                    and checker.dubins_free(cand, b):
                                vias[k] = cand
                                improved = True
                                break
                k += 1
    return vias, pieces


def _dense_pieces(pieces, step_m: float):
    pts, psi = [], []
    for i, pc in enumerate(pieces):
        if pc.kind is PieceKind.DUBINS:
            s = dubins_path(pc.start, pc.end, pc.rho_m).sample(step_m)
        else:
            s = _resample_polyline(pc.samples, step_m)
        if i:
            s = s[1:]
        pts.append(s[:, :2])
        psi.append(s[:, 2])
    return np.vstack(pts), np.concatenate(psi)


def _resample_polyline(samples: np.ndarray, step_m: float) -> np.ndarray:
    seg = np.hypot(*np.diff(samples[:, :2], axis=0).T)
    s = np.r_[0.0, np.cumsum(seg)]
    n = max(2, int(math.ceil(s[-1] / step_m)) + 1)
    u = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(u, s, samples[:, 0]), np.interp(u, s, samples[:, 1]),
                            np.interp(u, s, samples[:, 2])])


def _name_invalid(airspace: AirspaceLike, q, field: str) -> None:
    if not airspace.is_free(np.array(q[:2])):
        where = airspace.zone_containing(np.array(q[:2]))
        raise InputError(f"{field}: must lie outside every buffered no-fly zone and inside the "
                         f"area, got ({q[0]:.1f}, {q[1]:.1f}) in {where!r}")


def plan_route(airspace: AirspaceLike, start, goal, primitives: PrimitiveSet, *,
               turning_radius_m: float | None = None, smooth: bool = True,
               clearance_m: float = 1.2, heuristic_weight: float = 1.0,
               goal_connect_m: float | None = None, max_expansions: int = 2_000_000,
               smooth_checks: int = 100, smooth_time_s: float | None = None,
               step_m: float = 1.0) -> Route:
    """Plan a curvature-bounded route from pose ``start`` to pose ``goal`` (Sec. 4, G_L).

    Parameters
    ----------
    airspace : AirspaceLike
        Validity of points (the planner never sees polygons).
    start, goal : (3,)
        Poses (north_m, east_m, psi_rad).
    primitives : PrimitiveSet
        Lattice control set of the airframe (its speed is the planning speed).
    turning_radius_m : float, optional
        Radius of the Dubins heuristic and of the shortcut pieces; defaults to the airframe's
        r_min. Must not be smaller than r_min of the primitives' airframe.
    smooth : bool
        Shorten the lattice path by Dubins shortcutting and via-pose optimisation.
    clearance_m : float
        Margin (m) kept from the zones by the smoothing pieces, so that their sampled check is
        exact (samples every ``2 * 0.95 * clearance_m`` m).
    heuristic_weight : float
        A* weight (1 = admissible: optimal on the lattice).
    goal_connect_m : float, optional
        Radius around the goal within which expanded states try a Dubins connection
        (default 12 turning radii).
    smooth_checks : int
        Budget of exact piece checks of the via-pose optimisation (keeps results deterministic).
    smooth_time_s : float, optional
        Wall-clock safety limit of the smoothing stage, s (default
        :data:`SMOOTH_TIME_LIMIT_S`; normally not reached). When it is, the route's
        ``stats.smooth_stopped_at_limit`` is True.
    step_m : float
        Spacing of the returned dense points, m.

    Returns
    -------
    Route

    Raises
    ------
    InputError
        Start or goal inside a zone (named) or outside the area; bad parameters.
    InfeasibleError
        No lattice path exists (with the reason).
    """
    t_start = time.perf_counter()
    q0 = _check_pose(start, "start")
    q1 = _check_pose(goal, "goal")
    af = primitives.airframe
    v = af.speed_mps
    rho = af.min_turn_radius_m if turning_radius_m is None else float(turning_radius_m)
    if not rho >= af.min_turn_radius_m * (1 - 1e-9):
        raise InputError(f"turning_radius_m: must be >= the airframe's r_min "
                         f"({af.min_turn_radius_m:.3f} m), got {turning_radius_m!r}")
    if not (clearance_m > 0 and heuristic_weight >= 1 and step_m > 0):
        raise InputError(f"clearance_m, heuristic_weight, step_m: must be > 0, >= 1, > 0, got "
                         f"{clearance_m!r}, {heuristic_weight!r}, {step_m!r}")
    _name_invalid(airspace, q0, "start")
    _name_invalid(airspace, q1, "goal")
    res = primitives.spec.resolution_m
    tab = _tables(primitives)
    n0, n1, e0, e1 = airspace.bounds_m
    i_s = int(math.floor((q0[0] - n0) / res + 1e-9))
    j_s = int(math.floor((q0[1] - e0) / res + 1e-9))
    ni = i_s + int(math.floor((n1 - q0[0]) / res + 1e-9)) + 1
    nj = j_s + int(math.floor((e1 - q0[1]) / res + 1e-9)) + 1
    origin = (q0[0] - i_s * res, q0[1] - j_s * res)  # metric position of lattice node (0, 0)
    kr = RASTER_PER_CELL
    cell = res / kr
    ri0 = rj0 = kr
    nr, nc = kr * (ni - 1) + 2 * kr + 1, kr * (nj - 1) + 2 * kr + 1
    gi, gj = np.meshgrid(np.arange(nr), np.arange(nc), indexing="ij")
    centres = np.column_stack([origin[0] + (gi.ravel() - ri0) * cell,
                               origin[1] + (gj.ravel() - rj0) * cell])
    margin = cell / math.sqrt(2.0) + 0.5 * max(tab.sample_step_m, 1.0) + 1e-6
    free = airspace.is_free(centres, margin_m=margin).reshape(nr, nc).astype(np.uint8)

    headings = HEADINGS_16
    nh = len(headings)
    # start: exactly on lattice node (i_s, j_s); its heading snapped if it is a lattice heading
    dh = np.abs((headings - q0[2] + np.pi) % (2 * np.pi) - np.pi)
    rel = lambda q: (q[0] - origin[0], q[1] - origin[1], q[2])  # noqa: E731
    checker = _Checker(airspace, rho, clearance_m)
    seed_pieces: dict[int, float] = {}
    if dh.min() < 1e-9:
        seeds = np.array([(i_s * nj + j_s) * nh + int(dh.argmin())], np.int64)
        seed_g = np.zeros(1)
    else:
        cands, gs = [], []
        for h in np.argsort(dh)[:4]:
            for di in range(-3, 4):
                for dj in range(-3, 4):
                    i, j = i_s + di, j_s + dj
                    if not (0 <= i < ni and 0 <= j < nj):
                        continue
                    qn = (origin[0] + i * res, origin[1] + j * res, float(headings[h]))
                    if checker.dubins_free(q0, qn):
                        st = (i * nj + j) * nh + int(h)
                        cands.append(st)
                        gs.append(_dlen(q0, qn, rho) / v)
                        seed_pieces[st] = gs[-1] * v
        if not cands:
            raise InfeasibleError("start: no lattice state is reachable from the start pose "
                                  "without entering a zone")
        seeds, seed_g = np.array(cands, np.int64), np.array(gs)
    gq = rel(q1)
    connect = 12.0 * rho if goal_connect_m is None else float(goal_connect_m)
    t0 = time.perf_counter()
    status, g, parent, via, expansions, generated = _astar(
        free, ni, nj, res, kr, ri0, rj0, headings, tab.ph_start, tab.ph_idx,
        primitives.end_cell[:, 0].copy(), primitives.end_cell[:, 1].copy(),
        primitives.end_heading, primitives.duration_s, tab.fp_start, tab.fp_di, tab.fp_dj,
        seeds, seed_g, gq[0], gq[1], gq[2], rho, v, connect, float(heuristic_weight),
        int(max_expansions))
    search_s = time.perf_counter() - t0
    if status == 1:
        raise InfeasibleError(f"goal: no path on the lattice (resolution {res:g} m) from the start "
                              f"reaches the goal without entering a buffered zone or leaving the "
                              f"area ({expansions} states expanded)")
    if status == 2:
        raise InfeasibleError(f"max_expansions: the search stopped after {expansions} expansions "
                              f"without reaching the goal")
    # reconstruct: lattice states from the first seed to the goal's parent
    goal_state = ni * nj * nh
    chain = []
    st = int(parent[goal_state])
    while st >= 0:
        chain.append(st)
        st = int(parent[st])
    chain.reverse()

    def pose_of(s: int):
        h = s % nh
        ij = s // nh
        return (origin[0] + (ij // nj) * res, origin[1] + (ij % nj) * res, float(headings[h]))

    vias = [q0] + [pose_of(s) for s in chain] + [q1]
    if dh.min() < 1e-9:
        vias = vias[1:]
        vias[0] = q0
    pieces: list = []  # (primitive index, length) or None for Dubins
    for k in range(1, len(chain)):
        p = int(via[chain[k]])
        pieces.append((p, float(primitives.length_m[p])))
    if dh.min() >= 1e-9:
        pieces.insert(0, None)
    pieces.append(None)
    lattice_length = float(g[goal_state]) * v
    t1 = time.perf_counter()
    smooth_stopped = False
    if smooth:
        limit_s = SMOOTH_TIME_LIMIT_S if smooth_time_s is None else float(smooth_time_s)
        deadline = t1 + limit_s
        vias, pieces = _shortcut(vias, pieces, checker, deadline)
        vias, pieces = _optimise(vias, pieces, checker, deadline,
                                 checker.calls + int(smooth_checks))
        smooth_stopped = time.perf_counter() > deadline
    smooth_s = time.perf_counter() - t1
    route_pieces = []
    for k, pc in enumerate(pieces):
        a, b = tuple(map(float, vias[k])), tuple(map(float, vias[k + 1]))
        if pc is None:
            dp = dubins_path(a, b, rho)
            piece = RoutePiece(PieceKind.DUBINS, a, b, dp.length_m, dp.sample(step_m), rho)
        else:
            s = primitives.samples_of(pc[0])
            samp = np.column_stack([s[:, 1] + a[0], s[:, 2] + a[1], s[:, 3]])
            piece = RoutePiece(PieceKind.PRIMITIVE, a, b, pc[1], samp, af.min_turn_radius_m)
        route_pieces.append(piece)
    pts, psi = _dense_pieces(route_pieces, step_m)
    length = float(sum(p.length_m for p in route_pieces))
    total_s = time.perf_counter() - t_start
    stats = SearchStats(int(expansions), int(generated), search_s, smooth_s, total_s,
                        lattice_length, checker.calls, smooth_stopped)
    return Route(pts, psi, length, length / v, tuple(route_pieces), stats)


def airframe_for_radius(speed_mps: float, turning_radius_m: float, *,
                        max_roll_rate_radps: float = math.radians(45.0),
                        roll_time_constant_s: float = 1.0, name: str = "route") -> Airframe:
    """An airframe whose bank limit gives ``turning_radius_m`` at ``speed_mps``.

    phi_max = atan(V^2 / (g r)) (Sec. 3); roll rate and time constant default to the Rascal
    preset's (45 deg/s, 1 s), since route scenarios give only the radius.
    """
    if not (math.isfinite(turning_radius_m) and turning_radius_m > 0):
        raise InputError(f"turning_radius_m: must be a finite number > 0, got {turning_radius_m!r}")
    bank = math.atan(speed_mps**2 / (G_MPS2 * turning_radius_m))
    return Airframe(name, speed_mps, speed_mps, speed_mps, bank, max_roll_rate_radps,
                    roll_time_constant_s)


#: Largest turning radius in lattice cells for :func:`solve_route`'s default lattice (the
#: lattice is built for a resolution of r_min / 4 to r_min / 2); a wider radius coarsens it.
MAX_RADIUS_CELLS = 4.0

#: Relative radius margin of planned turns over the requested limit, so that samples of an arc
#: flown exactly at the limit never read as tighter in floating point.
RADIUS_MARGIN = 1e-6


def solve_route(airspace: AirspaceLike, start, goal, *, speed_mps: float, turning_radius_m: float,
                spec: LatticeSpec | None = None, **kwargs) -> Route:
    """Plan with the cached primitive set of the airframe that turns at ``turning_radius_m``.

    Keyword arguments go to :func:`plan_route`.
    """
    rho = float(turning_radius_m) * (1.0 + RADIUS_MARGIN)
    if spec is None and rho > MAX_RADIUS_CELLS * LatticeSpec.resolution_m:
        # bounded work: a turn spans rho / resolution cells, and the primitive generation and
        # every expansion grow with it; wide turns get a lattice as coarse as the turn
        scale = rho / (MAX_RADIUS_CELLS * LatticeSpec.resolution_m)
        spec = LatticeSpec(resolution_m=rho / MAX_RADIUS_CELLS,
                           sample_dt_s=min(0.5, LatticeSpec.sample_dt_s * scale))
    prims = primitive_set(airframe_for_radius(speed_mps, rho), spec)
    return plan_route(airspace, start, goal, prims, turning_radius_m=rho, **kwargs)


def warm_up_kernels() -> None:
    """Plan one short route around a square zone (the ``route`` group of
    :mod:`aerospline.warmup`), so numba compiles or loads the lattice A*, raster and Dubins
    kernels now."""
    from aerospline.planning.airspace import Airspace, NoFlyZone  # noqa: PLC0415 - on use

    zone = NoFlyZone("warm-up", np.array([[2500.0, 2500.0], [3500.0, 2500.0], [3500.0, 3500.0],
                                          [2500.0, 3500.0]]))
    airspace = Airspace((0.0, 6000.0, 0.0, 6000.0), [zone], 50.0)
    # a wide turn: its primitive set is generated in about a second when not cached
    solve_route(airspace, (500.0, 3000.0, 0.0), (5500.0, 3000.0, 0.0), speed_mps=20.0,
                turning_radius_m=300.0)
