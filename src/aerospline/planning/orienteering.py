"""Team orienteering (algorithms.md §4): the paper's greedy multi-agent search and an ILS.

The solver is independent of geometry. It takes a travel-cost matrix over nodes (seconds or
metres, possibly asymmetric), a score per node, and per vehicle a start node, an end node and
a budget (vehicles may differ in all three: start S_i, goal G_i, T_MAX_i of Sec. 4). It returns
one route per vehicle, from its start to its end, whose cost never exceeds its budget (checked
in floating point by summing the arcs in visiting order, with no slack), visiting each waypoint
at most once, so as to maximise the total score.

Nodes that are a start or an end of some vehicle are depots: they are never visited as
waypoints and their scores are ignored. Every other node is a waypoint.

Two methods:

* :attr:`Method.GREEDY` -- the paper's baseline ("a greedy search which runs a series of graph
  searches for each agent", Sec. 4): agent after agent, extend the agent's path with the
  unvisited waypoint of best score / added cost that still lets it reach its goal in budget.
* :attr:`Method.ILS` -- iterated local search (algorithms.md §4.3): best-ratio insertion,
  cost-reducing local search (2-opt, or-opt, relocate and swap between vehicles), replace,
  and a perturbation (shake, ruin-and-recreate, or an exchange of two routes' tails) with
  annealing-style acceptance and restarts from the best. Its hot loops are numba kernels,
  which release the GIL: independent searches (``workers``, by default min(2, CPU count))
  run in parallel threads, each with its own random stream, and the best is kept. The
  searches pool the routes of their good solutions; every few thousand iterations and at the
  end a set packing puts together the best team of pooled routes (a route-pool
  recombination, as in the matheuristics that hold most best-known TOP results), and the
  worker with the lower best adopts it if it beats both. It is deterministic for a given
  seed and number of workers as long as the iteration budget or the stall count, not the
  wall-clock limit, ends the search.
"""

from __future__ import annotations

import enum
import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numba import njit

from aerospline import warmup
from aerospline.errors import InfeasibleError, InputError

__all__ = [
    "Method",
    "TeamOrienteeringSolution",
    "greedy_team_orienteering",
    "route_cost",
    "solve_team_orienteering",
]

#: Search tunables (module level so the benchmark can study them; not part of the API).
#: ``moves`` 0: none of the inter-route segment moves below. Measured on all 387 Chao instances
#: at 5 s: with ejection insert (4) 12 below Chao's reference and 25/27 best-knowns against 11
#: and 26/27 without (8 seeds of the 5 search misses: 11 against 9 of 40 reach Chao): within the
#: seed-to-seed noise, so the cheaper search stays the default (``bench/top_bench.py --moves``).
#: Route pool (see :func:`_recombine`): routes of solutions scoring at least ``pool_frac`` of
#: the worker's best are pooled (at most ``pool_size`` distinct ones per worker); every
#: ``pool_every`` iterations of each worker and at the end, the best team of pooled routes is
#: sought, with ``pack_share`` of the time limit for the final set packing (rounds: a third
#: of that each). ``moves_odd``: the move bits of the odd workers. Measured on the six search
#: misses below Chao (p4.2.o, p4.3.o, p4.3.r, p4.4.n, p4.4.s, p7.2.q), 7 seeds at 5 s, runs
#: reaching Chao: 23/42 with the pool packed at the end only, 25/42 with rounds adopted by every
#: worker, 27/42 adopted by the worse one, 28/42 with the ejection insert (4) on worker 1 (p7.2.q
#: 3/7 against 1/7); p4.4.n stays at 976 (977). The perturbation's tail exchange (see
#: :func:`_perturb`), one of its five variants: p7.2.q reaches 1044 in 12 of 16 seeds at 5 s
#: against 5 of 16 without it (its 1043 team is a deep local optimum: the 1044 one splits the
#: area between the two routes differently); all 387 at seed 0: 6 below Chao against 7, 27/27
#: best-knowns either way.
_TUNING = {"temperature": 2.0, "restart_factor": 10.0, "removal_frac": 0.35, "moves": 0,
           "pool_frac": 0.97, "pool_size": 20000, "pool_every": 2000, "pack_share": 0.1,
           "moves_odd": 4}

#: Compatibility checks of the route packing per second of budget (one takes about 5.3 ns
#: here): the check budget follows from the time limit, never from the clock, so the packing
#: stays deterministic.
_PACK_CHECKS_PER_S = 1.6e8
#: Time kept back from the final packing for the polish after it, s.
_PACK_MARGIN_S = 0.03

#: The solver's clock, s (a module attribute, so tests can drive it).
_clock = time.perf_counter

# numba compiles the ILS kernels on their first call (about 30 s on a cold disk cache) or
# loads its cache (about 1 s); the ``team`` group of aerospline.warmup does that (once per
# process, :func:`warm_up_kernels`) before a time limit's clock starts.

#: Bits of ``_TUNING["moves"]``: the inter-route segment moves the local search may use.
_MOVES = {"two_opt_star": 1, "cross_exchange": 2, "eject_insert": 4}

#: Smallest cost decrease a local-search move must achieve to count as an improvement.
_IMPROVE_EPS = 1e-9


class Method(enum.Enum):
    """Which team orienteering method produced a solution."""

    GREEDY = "greedy"
    ILS = "ils"


@dataclass(frozen=True)
class TeamOrienteeringSolution:
    """Routes of a team orienteering solution.

    Attributes
    ----------
    routes
        One list of node indices per vehicle, in visiting order, start and end included.
        An empty list marks a vehicle whose start cannot reach its end within its budget
        (only with ``skip_unreachable=True``).
    score
        Sum of the scores of the visited waypoints.
    route_costs
        Cost of each route, summed over its arcs in visiting order (0.0 for an empty route).
    method
        The method that produced the routes.
    iterations
        ILS iterations run, summed over the parallel workers (0 for the greedy).
    seconds
        Wall-clock time of the solve, s (with the first call's kernel load, see
        :func:`solve_team_orienteering`).
    """

    routes: list[list[int]]
    score: float
    route_costs: list[float]
    method: Method
    iterations: int = 0
    seconds: float = 0.0


def route_cost(cost: np.ndarray, route: list[int] | np.ndarray) -> float:
    """Cost of a route: its arcs' costs summed left to right in visiting order.

    >>> route_cost(np.array([[0.0, 1.0], [2.0, 0.0]]), [0, 1, 0])
    3.0
    >>> route_cost(np.zeros((2, 2)), [])
    0.0
    """
    total = 0.0
    for a, b in zip(route[:-1], route[1:], strict=True):
        total += float(cost[a, b])
    return total


# --------------------------------------------------------------------------------------------
# Input checking (once, at the public entry points)
# --------------------------------------------------------------------------------------------


def _check_problem(cost, scores, starts, ends, budgets):
    cost = np.asarray(cost, dtype=np.float64)
    if cost.ndim != 2 or cost.shape[0] != cost.shape[1] or cost.shape[0] < 1:
        raise InputError(f"cost: must be a square (n, n) matrix, got shape {cost.shape}")
    n = cost.shape[0]
    if not np.all(np.isfinite(cost)) or np.any(cost < 0.0):
        bad = np.argwhere(~(np.isfinite(cost) & (cost >= 0.0)))[0]
        raise InputError(
            f"cost[{bad[0]}, {bad[1]}]: must be finite and >= 0, got {cost[bad[0], bad[1]]}"
        )
    scores = np.asarray(scores, dtype=np.float64)
    if scores.shape != (n,):
        raise InputError(f"scores: must have shape ({n},), got {scores.shape}")
    for i, s in enumerate(scores):
        if not (math.isfinite(s) and s >= 0.0):
            raise InputError(f"scores[{i}]: must be finite and >= 0, got {s}")
    starts_a = np.asarray(starts)
    ends_a = np.asarray(ends)
    budgets = np.asarray(budgets, dtype=np.float64)
    if starts_a.ndim != 1 or starts_a.size < 1:
        raise InputError(f"starts: must be a non-empty 1-D sequence, got shape {starts_a.shape}")
    m = starts_a.size
    if ends_a.shape != (m,):
        raise InputError(f"ends: must have one entry per vehicle ({m}), got shape {ends_a.shape}")
    if budgets.shape != (m,):
        raise InputError(
            f"budgets: must have one entry per vehicle ({m}), got shape {budgets.shape}"
        )
    for name, arr in (("starts", starts_a), ("ends", ends_a)):
        for k, v in enumerate(arr):
            if not (float(v) == int(v) and 0 <= int(v) < n):
                raise InputError(f"{name}[{k}]: must be a node index in [0, {n - 1}], got {v}")
    for k, b in enumerate(budgets):
        if not (math.isfinite(b) and b >= 0.0):
            raise InputError(f"budgets[{k}]: must be finite and >= 0, got {b}")
    return (
        cost,
        scores,
        starts_a.astype(np.int64),
        ends_a.astype(np.int64),
        budgets,
    )


def _reachable(cost, starts, ends, budgets, skip_unreachable):
    """Vehicles whose start reaches their end in budget; raise for the others unless skipped."""
    ok = np.array([cost[s, e] <= b for s, e, b in zip(starts, ends, budgets, strict=True)])
    if not skip_unreachable:
        for k in np.flatnonzero(~ok):
            raise InfeasibleError(
                f"budgets[{k}]: {budgets[k]} cannot reach end node {ends[k]} from start node "
                f"{starts[k]}, which needs at least {cost[starts[k], ends[k]]}"
            )
    return ok


def _waypoints(n, starts, ends, scores):
    is_depot = np.zeros(n, dtype=np.bool_)
    is_depot[starts] = True
    is_depot[ends] = True
    # Zero-score waypoints never raise the score, so they are never worth the budget.
    return np.flatnonzero(~is_depot & (scores > 0.0)).astype(np.int64)


def _solution(cost, scores, routes, method, iterations, seconds):
    routes = [[int(v) for v in r] for r in routes]
    visited = [v for r in routes for v in r[1:-1]]
    return TeamOrienteeringSolution(
        routes=routes,
        score=float(sum(scores[v] for v in visited)),
        route_costs=[route_cost(cost, r) for r in routes],
        method=method,
        iterations=iterations,
        seconds=seconds,
    )


# --------------------------------------------------------------------------------------------
# The greedy baseline (Sec. 4 of the paper)
# --------------------------------------------------------------------------------------------


def greedy_team_orienteering(
    cost,
    scores,
    starts,
    ends,
    budgets,
    *,
    skip_unreachable: bool = False,
) -> TeamOrienteeringSolution:
    """The paper's greedy multi-agent search: one greedy path search per agent, in turn.

    Agent k starts at ``starts[k]`` and repeatedly moves to the unvisited waypoint ``u`` of
    largest ``scores[u] / cost[here, u]`` among those from which it can still reach
    ``ends[k]`` within ``budgets[k]``; it then flies to its end. The next agent plans over
    the waypoints left.

    Parameters
    ----------
    cost
        (n, n) travel costs, finite and >= 0 (s or m); ``cost[i, j]`` is the cost of i -> j.
    scores
        (n,) score of each node, >= 0.
    starts, ends
        (m,) start and end node of each vehicle.
    budgets
        (m,) largest route cost of each vehicle, same unit as ``cost``.
    skip_unreachable
        If True, a vehicle whose end is out of reach gets an empty route instead of an error.

    Returns
    -------
    TeamOrienteeringSolution

    Raises
    ------
    InputError
        Malformed arrays.
    InfeasibleError
        A vehicle cannot reach its end within its budget (unless ``skip_unreachable``).
    """
    t0 = _clock()
    cost, scores, starts, ends, budgets = _check_problem(cost, scores, starts, ends, budgets)
    ok = _reachable(cost, starts, ends, budgets, skip_unreachable)
    wps = _waypoints(cost.shape[0], starts, ends, scores)
    visited = np.zeros(cost.shape[0], dtype=np.bool_)
    routes = []
    for k in range(starts.size):
        if not ok[k]:
            routes.append([])
            continue
        route = _greedy_path(cost, scores, wps, visited, starts[k], ends[k], budgets[k])
        routes.append(list(route))
    return _solution(cost, scores, routes, Method.GREEDY, 0, _clock() - t0)


@njit(cache=True, nogil=True)
def _greedy_path(cost, scores, wps, visited, start, end, budget):
    """One agent's greedy path search; marks the waypoints it takes in ``visited``."""
    path = [start]
    here = start
    used = 0.0
    while True:
        best_u = -1
        best_r = -1.0
        for u in wps:
            if visited[u]:
                continue
            step = cost[here, u]
            # Feasible if the agent can still reach its end from u, summed in route order.
            if used + step + cost[u, end] <= budget:
                r = scores[u] / (step + 1e-12)
                if r > best_r:
                    best_r = r
                    best_u = u
        if best_u < 0:
            break
        visited[best_u] = True
        used += cost[here, best_u]
        path.append(best_u)
        here = best_u
    path.append(end)
    return np.array(path, dtype=np.int64)


# --------------------------------------------------------------------------------------------
# ILS kernels. State: R (m, cap) node indices per route (start ... end), L (m,) route lengths in
# nodes (0 for an idle vehicle), rc (m,) exact route costs, wh (n,) route holding each node or -1.
# --------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def _rand(rng):
    """xorshift64* in [0, 1); ``rng`` is a one-element uint64 array holding the state."""
    x = rng[0]
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    rng[0] = x
    y = (x * np.uint64(2685821657736338717)) >> np.uint64(11)
    return float(y) / 9007199254740992.0


@njit(cache=True, nogil=True)
def _randint(rng, n):
    """Uniform integer in [0, n)."""
    i = int(_rand(rng) * n)
    return i if i < n else n - 1


@njit(cache=True, nogil=True)
def _exact_cost(cost, R, L, k):
    s = 0.0
    for i in range(L[k] - 1):
        s += cost[R[k, i], R[k, i + 1]]
    return s


@njit(cache=True, nogil=True)
def _insert_at(R, L, k, pos, u):
    for i in range(L[k], pos, -1):
        R[k, i] = R[k, i - 1]
    R[k, pos] = u
    L[k] += 1


@njit(cache=True, nogil=True)
def _remove_at(R, L, k, pos):
    for i in range(pos, L[k] - 1):
        R[k, i] = R[k, i + 1]
    L[k] -= 1


@njit(cache=True, nogil=True)
def _score(scores, R, L):
    s = 0.0
    for k in range(R.shape[0]):
        for i in range(1, L[k] - 1):
            s += scores[R[k, i]]
    return s


@njit(cache=True, nogil=True)
def _total(rc, L):
    s = 0.0
    for k in range(rc.shape[0]):
        if L[k] > 0:
            s += rc[k]
    return s


@njit(cache=True, nogil=True)
def _commit(cost, budgets, R, L, rc, k, saved, saved_len):
    """Recompute route k exactly; undo the change (restore ``saved``) if it breaks the budget."""
    c = _exact_cost(cost, R, L, k)
    if c <= budgets[k]:
        rc[k] = c
        return True
    for i in range(saved_len):
        R[k, i] = saved[i]
    L[k] = saved_len
    return False


@njit(cache=True, nogil=True)
def _commit_improving(cost, budgets, R, L, rc, k, saved, saved_len):
    """As :func:`_commit`, but also undo unless the exact cost really drops.

    Cost-reducing moves estimate their gain from prefix sums; with large arc costs those carry
    rounding errors above ``_IMPROVE_EPS``, and a move of zero true gain accepted on such an
    estimate can cycle with its inverse forever.
    """
    c = _exact_cost(cost, R, L, k)
    if c <= budgets[k] and c < rc[k] - _IMPROVE_EPS:
        rc[k] = c
        return True
    for i in range(saved_len):
        R[k, i] = saved[i]
    L[k] = saved_len
    return False


@njit(cache=True, nogil=True)
def _insert_greedy(cost, scores, budgets, wps, allowed, R, L, rc, wh, noise, power, rng):
    """Best-ratio insertion until nothing fits (algorithms.md §4.3, move 1).

    Ratio ``scores[u]**power / delta``, multiplied by ``1 + noise * U(0, 1)`` per candidate.
    Only waypoints with ``allowed`` set are considered. Returns the number inserted.
    """
    m = R.shape[0]
    count = 0
    saved = np.empty(R.shape[1], dtype=np.int64)
    blocked = np.zeros(cost.shape[0], dtype=np.bool_)
    while True:
        best_r = -1.0
        bu = -1
        bk = -1
        bp = -1
        for u in wps:
            if wh[u] >= 0 or not allowed[u] or blocked[u]:
                continue
            su = scores[u] ** power
            for k in range(m):
                if L[k] == 0:
                    continue
                slack = budgets[k] - rc[k]
                for p in range(1, L[k]):
                    a = R[k, p - 1]
                    b = R[k, p]
                    d = cost[a, u] + cost[u, b] - cost[a, b]
                    if d <= slack:
                        r = su / (d + 1e-9)
                        if noise > 0.0:
                            r *= 1.0 + noise * _rand(rng)
                        if r > best_r:
                            best_r = r
                            bu = u
                            bk = k
                            bp = p
        if bu < 0:
            return count
        n_saved = L[bk]
        saved[:n_saved] = R[bk, :n_saved]
        _insert_at(R, L, bk, bp, bu)
        if _commit(cost, budgets, R, L, rc, bk, saved, n_saved):
            wh[bu] = bk
            count += 1
        else:
            blocked[bu] = True


@njit(cache=True, nogil=True)
def _two_opt(cost, budgets, R, L, rc, k, fw, bw, saved):
    """Intra-route 2-opt with segment reversal costed in both directions (asymmetric-safe)."""
    improved = False
    again = True
    while again:
        again = False
        n = L[k]
        if n < 4:
            return improved
        fw[0] = 0.0
        bw[0] = 0.0
        for i in range(n - 1):
            fw[i + 1] = fw[i] + cost[R[k, i], R[k, i + 1]]
            bw[i + 1] = bw[i] + cost[R[k, i + 1], R[k, i]]
        for i in range(1, n - 2):
            a = R[k, i - 1]
            ri = R[k, i]
            for j in range(i + 1, n - 1):
                rj = R[k, j]
                b = R[k, j + 1]
                old = cost[a, ri] + (fw[j] - fw[i]) + cost[rj, b]
                new = cost[a, rj] + (bw[j] - bw[i]) + cost[ri, b]
                if new < old - _IMPROVE_EPS:
                    saved[:n] = R[k, :n]
                    lo = i
                    hi = j
                    while lo < hi:
                        t = R[k, lo]
                        R[k, lo] = R[k, hi]
                        R[k, hi] = t
                        lo += 1
                        hi -= 1
                    if _commit_improving(cost, budgets, R, L, rc, k, saved, n):
                        improved = True
                        again = True
                        break
            if again:
                break
    return improved


@njit(cache=True, nogil=True)
def _or_opt(cost, budgets, R, L, rc, k, saved):
    """Intra-route relocation of chains of 1-3 consecutive waypoints (or-opt)."""
    improved = False
    again = True
    while again:
        again = False
        n = L[k]
        for s in range(1, 4):
            if again:
                break
            for i in range(1, n - s):
                # chain R[i .. i+s-1], between prev = R[i-1] and nxt = R[i+s]
                first = R[k, i]
                last = R[k, i + s - 1]
                prev = R[k, i - 1]
                nxt = R[k, i + s]
                gain = cost[prev, first] + cost[last, nxt] - cost[prev, nxt]
                for p in range(1, n):
                    # insert between R[p-1] and R[p], outside the chain and its boundary edges
                    if p >= i and p <= i + s:
                        continue
                    a = R[k, p - 1]
                    b = R[k, p]
                    add = cost[a, first] + cost[last, b] - cost[a, b]
                    if add < gain - _IMPROVE_EPS:
                        saved[:n] = R[k, :n]
                        w = 0
                        for q in range(n):
                            if q == p:
                                for c in range(s):
                                    R[k, w] = saved[i + c]
                                    w += 1
                            if q >= i and q < i + s:
                                continue
                            R[k, w] = saved[q]
                            w += 1
                        if _commit_improving(cost, budgets, R, L, rc, k, saved, n):
                            improved = True
                            again = True
                            break
                if again:
                    break
    return improved


@njit(cache=True, nogil=True)
def _inter_route(cost, budgets, R, L, rc, wh, saved1, saved2):
    """Relocate and swap waypoints between vehicles when the total cost drops."""
    m = R.shape[0]
    improved = False
    for k1 in range(m):
        if L[k1] < 3:
            continue
        for k2 in range(m):
            if k2 == k1 or L[k2] == 0:
                continue
            i = 1
            while i < L[k1] - 1:
                u = R[k1, i]
                p1 = R[k1, i - 1]
                n1 = R[k1, i + 1]
                gain = cost[p1, u] + cost[u, n1] - cost[p1, n1]
                done = False
                # relocate u from k1 to k2
                slack2 = budgets[k2] - rc[k2]
                for p in range(1, L[k2]):
                    a = R[k2, p - 1]
                    b = R[k2, p]
                    add = cost[a, u] + cost[u, b] - cost[a, b]
                    if add <= slack2 and add < gain - _IMPROVE_EPS:
                        l1 = L[k1]
                        l2 = L[k2]
                        saved1[:l1] = R[k1, :l1]
                        saved2[:l2] = R[k2, :l2]
                        _remove_at(R, L, k1, i)
                        _insert_at(R, L, k2, p, u)
                        # without the triangle inequality a removal can lengthen k1
                        if _commit(cost, budgets, R, L, rc, k1, saved1, l1):
                            if _commit(cost, budgets, R, L, rc, k2, saved2, l2):
                                wh[u] = k2
                                done = True
                            else:
                                R[k1, :l1] = saved1[:l1]
                                L[k1] = l1
                                rc[k1] = _exact_cost(cost, R, L, k1)
                        else:
                            R[k2, :l2] = saved2[:l2]
                            L[k2] = l2
                        break
                if done:
                    improved = True
                    continue  # position i now holds the next waypoint
                # swap u (k1, i) with v (k2, j), in place
                for j in range(1, L[k2] - 1):
                    v = R[k2, j]
                    p2 = R[k2, j - 1]
                    n2 = R[k2, j + 1]
                    d1 = cost[p1, v] + cost[v, n1] - cost[p1, u] - cost[u, n1]
                    d2 = cost[p2, u] + cost[u, n2] - cost[p2, v] - cost[v, n2]
                    if (
                        d1 + d2 < -_IMPROVE_EPS
                        and rc[k1] + d1 <= budgets[k1]
                        and rc[k2] + d2 <= budgets[k2]
                    ):
                        l1 = L[k1]
                        l2 = L[k2]
                        saved1[:l1] = R[k1, :l1]
                        saved2[:l2] = R[k2, :l2]
                        R[k1, i] = v
                        R[k2, j] = u
                        if _commit(cost, budgets, R, L, rc, k1, saved1, l1):
                            if _commit(cost, budgets, R, L, rc, k2, saved2, l2):
                                wh[u] = k2
                                wh[v] = k1
                                done = True
                            else:
                                R[k1, :l1] = saved1[:l1]
                                rc[k1] = _exact_cost(cost, R, L, k1)
                        else:
                            R[k2, :l2] = saved2[:l2]
                        break
                if done:
                    improved = True
                i += 1
    return improved


@njit(cache=True, nogil=True)
def _prefix(cost, R, L, k, f):
    """Prefix arc sums of route k: ``f[i]`` is the cost from R[k, 0] to R[k, i]."""
    f[0] = 0.0
    for i in range(L[k] - 1):
        f[i + 1] = f[i] + cost[R[k, i], R[k, i + 1]]


@njit(cache=True, nogil=True)
def _commit_pair(cost, budgets, R, L, rc, wh, k1, k2, s1, l1, s2, l2, improving):
    """Recompute routes k1 and k2 exactly; keep them only if both fit their budgets (and, if
    ``improving``, their summed cost really drops), else restore ``s1``/``s2`` (and ``wh`` of
    their visits)."""
    c1 = _exact_cost(cost, R, L, k1)
    c2 = _exact_cost(cost, R, L, k2)
    ok = c1 <= budgets[k1] and c2 <= budgets[k2]
    if ok and improving:
        ok = c1 + c2 < rc[k1] + rc[k2] - _IMPROVE_EPS
    if ok:
        rc[k1] = c1
        rc[k2] = c2
        for i in range(1, L[k1] - 1):
            wh[R[k1, i]] = k1
        for i in range(1, L[k2] - 1):
            wh[R[k2, i]] = k2
        return True
    R[k1, :l1] = s1[:l1]
    L[k1] = l1
    R[k2, :l2] = s2[:l2]
    L[k2] = l2
    for i in range(1, l1 - 1):
        wh[s1[i]] = k1
    for i in range(1, l2 - 1):
        wh[s2[i]] = k2
    return False


@njit(cache=True, nogil=True, inline="always")
def _splice(R, k, w, src, lo, hi):
    """Write src[lo:hi] into route k from position w on; returns the position after it."""
    for q in range(lo, hi):
        R[k, w] = src[q]
        w += 1
    return w


@njit(cache=True, nogil=True)
def _two_opt_star(cost, budgets, R, L, rc, wh, f1, f2, s1, s2):
    """2-opt* between vehicles: exchange the waypoint tails of two routes (each keeps its own
    start and end) when both fit their budgets and the summed cost drops. Tails are not
    reversed, so asymmetric costs are safe. Best exchange per pair of routes; returns True if
    any was applied."""
    m = R.shape[0]
    improved = False
    for k1 in range(m):
        for k2 in range(k1 + 1, m):
            if L[k1] < 2 or L[k2] < 2 or L[k1] + L[k2] < 5:
                continue
            n1 = L[k1]
            n2 = L[k2]
            _prefix(cost, R, L, k1, f1)
            _prefix(cost, R, L, k2, f2)
            e1 = R[k1, n1 - 1]
            e2 = R[k2, n2 - 1]
            t1 = R[k1, n1 - 2]  # last waypoint of k1 (its start if it has none)
            t2 = R[k2, n2 - 2]
            old = rc[k1] + rc[k2]
            best = old - _IMPROVE_EPS
            bi = -1
            bj = -1
            for i in range(n1 - 1):
                a = R[k1, i]
                # k1 keeps R1[0..i]; its tail R1[i+1..n1-2] (maybe empty) goes to k2
                tail1 = i + 1 <= n1 - 2
                for j in range(n2 - 1):
                    if i == n1 - 2 and j == n2 - 2:
                        continue  # both tails empty: no change
                    b = R[k2, j]
                    if j + 1 <= n2 - 2:
                        c1 = f1[i] + cost[a, R[k2, j + 1]] + (f2[n2 - 2] - f2[j + 1]) + cost[t2, e1]
                    else:
                        c1 = f1[i] + cost[a, e1]
                    if c1 > budgets[k1]:
                        continue
                    if tail1:
                        c2 = f2[j] + cost[b, R[k1, i + 1]] + (f1[n1 - 2] - f1[i + 1]) + cost[t1, e2]
                    else:
                        c2 = f2[j] + cost[b, e2]
                    if c2 > budgets[k2] or c1 + c2 >= best:
                        continue
                    best = c1 + c2
                    bi = i
                    bj = j
            if bi < 0:
                continue
            s1[:n1] = R[k1, :n1]
            s2[:n2] = R[k2, :n2]
            _exchange_tails(R, L, wh, k1, k2, bi + 1, bj + 1)
            if _commit_pair(cost, budgets, R, L, rc, wh, k1, k2, s1, n1, s2, n2, True):
                improved = True
    return improved


@njit(cache=True, nogil=True)
def _cross_exchange(cost, budgets, R, L, rc, wh, f1, f2, s1, s2, max_seg):
    """Cross-exchange between vehicles: swap a chain of 0..max_seg consecutive waypoints of
    one route with a chain of 0..max_seg of another (in visiting order, not reversed) when
    both fit and the summed cost drops. Single moves and swaps (chains of at most one) are
    left to :func:`_inter_route`. Best exchange per pair; returns True if any was applied."""
    m = R.shape[0]
    improved = False
    for k1 in range(m):
        for k2 in range(k1 + 1, m):
            n1 = L[k1]
            n2 = L[k2]
            if n1 < 2 or n2 < 2 or n1 + n2 < 6:
                continue
            _prefix(cost, R, L, k1, f1)
            _prefix(cost, R, L, k2, f2)
            slack1 = budgets[k1] - rc[k1]
            slack2 = budgets[k2] - rc[k2]
            best = -_IMPROVE_EPS
            ba = -1
            bb = -1
            bi = -1
            bj = -1
            for a in range(max_seg + 1):
                for b in range(max_seg + 1):
                    if a <= 1 and b <= 1:
                        continue
                    # chain A = R1[i .. i+a-1] between p1 = R1[i-1] and q1 = R1[i+a]
                    for i in range(1, n1 - a):
                        p1 = R[k1, i - 1]
                        q1 = R[k1, i + a]
                        if a > 0:
                            ca = f1[i + a - 1] - f1[i]
                            out1 = cost[p1, R[k1, i]] + ca + cost[R[k1, i + a - 1], q1]
                        else:
                            out1 = cost[p1, q1]
                            ca = 0.0
                        for j in range(1, n2 - b):
                            p2 = R[k2, j - 1]
                            q2 = R[k2, j + b]
                            if b > 0:
                                cb = f2[j + b - 1] - f2[j]
                                out2 = cost[p2, R[k2, j]] + cb + cost[R[k2, j + b - 1], q2]
                                in1 = cost[p1, R[k2, j]] + cb + cost[R[k2, j + b - 1], q1]
                            else:
                                out2 = cost[p2, q2]
                                in1 = cost[p1, q1]
                            if a > 0:
                                in2 = cost[p2, R[k1, i]] + ca + cost[R[k1, i + a - 1], q2]
                            else:
                                in2 = cost[p2, q2]
                            d1 = in1 - out1
                            d2 = in2 - out2
                            if d1 + d2 < best and d1 <= slack1 and d2 <= slack2:
                                best = d1 + d2
                                ba = a
                                bb = b
                                bi = i
                                bj = j
            if ba < 0:
                continue
            s1[:n1] = R[k1, :n1]
            s2[:n2] = R[k2, :n2]
            L[k1] = _splice(R, k1, _splice(R, k1, bi, s2, bj, bj + bb), s1, bi + ba, n1)
            L[k2] = _splice(R, k2, _splice(R, k2, bj, s1, bi, bi + ba), s2, bj + bb, n2)
            if _commit_pair(cost, budgets, R, L, rc, wh, k1, k2, s1, n1, s2, n2, True):
                improved = True
    return improved


@njit(cache=True, nogil=True)
def _cheapest_edges(cost, R, k, n, u):
    """The three cheapest insertion edges of u in route k (edge e = (R[e-1], R[e])), as
    (c1, e1, c2, e2, c3, e3), cheapest first; e = -1 where the route has fewer edges."""
    c1 = np.inf
    c2 = np.inf
    c3 = np.inf
    e1 = -1
    e2 = -1
    e3 = -1
    for e in range(1, n):
        a = R[k, e - 1]
        b = R[k, e]
        d = cost[a, u] + cost[u, b] - cost[a, b]
        if d < c1:
            c3, e3 = c2, e2
            c2, e2 = c1, e1
            c1, e1 = d, e
        elif d < c2:
            c3, e3 = c2, e2
            c2, e2 = d, e
        elif d < c3:
            c3, e3 = d, e
    return c1, e1, c2, e2, c3, e3


@njit(cache=True, nogil=True)
def _insert_instead(cost, p, nx, u, j, edges):
    """Cost and index of u's insertion into route k once its visit j (between p and nx) is
    removed: into that gap, or into the cheapest of ``edges`` not touching it (edges j and
    j + 1 do); returns (added cost, insertion index after the removal)."""
    c1, e1, c2, e2, c3, e3 = edges
    add = cost[p, u] + cost[u, nx] - cost[p, nx]
    pos = j
    for c, e in ((c1, e1), (c2, e2), (c3, e3)):
        if e < 0 or e == j or e == j + 1:
            continue
        if c < add:
            add = c
            pos = e if e < j else e - 1
        break
    return add, pos


@njit(cache=True, nogil=True)
def _eject_insert(cost, scores, budgets, wps, R, L, rc, wh, s1, s2):
    """Insert an unvisited waypoint u into route k1 after moving a visit v of k1 to another
    route k2 (a one-step ejection chain): raises the score by ``scores[u]`` where no plain
    insertion fits. u goes into the gap left by v or into one of its three cheapest edges of
    k1; v goes to its cheapest feasible edge of another route. Applies the move of largest
    ``scores[u]`` (then least added cost); returns True if one was applied."""
    m = R.shape[0]
    n = cost.shape[0]
    if m < 2:
        return False
    # cheapest feasible insertion of every visit v into a route other than its own
    vk = np.full(n, -1, dtype=np.int64)
    vp = np.zeros(n, dtype=np.int64)
    vc = np.full(n, np.inf)
    any_v = False
    for k in range(m):
        for j in range(1, L[k] - 1):
            v = R[k, j]
            for k2 in range(m):
                if k2 == k or L[k2] == 0:
                    continue
                slack = budgets[k2] - rc[k2]
                for p in range(1, L[k2]):
                    a = R[k2, p - 1]
                    b = R[k2, p]
                    d = cost[a, v] + cost[v, b] - cost[a, b]
                    if d <= slack and d < vc[v]:
                        vc[v] = d
                        vk[v] = k2
                        vp[v] = p
                        any_v = True
    if not any_v:
        return False
    best_s = 0.0
    best_c = np.inf
    bu = -1
    bk = -1
    bj = -1
    bp = -1
    for u in wps:
        if wh[u] >= 0 or scores[u] < best_s:
            continue
        for k in range(m):
            nk = L[k]
            if nk < 3:
                continue
            edges = _cheapest_edges(cost, R, k, nk, u)
            for j in range(1, nk - 1):
                v = R[k, j]
                if vk[v] < 0:
                    continue
                p = R[k, j - 1]
                nx = R[k, j + 1]
                base = rc[k] - (cost[p, v] + cost[v, nx] - cost[p, nx])
                add, pos = _insert_instead(cost, p, nx, u, j, edges)
                if base + add > budgets[k]:
                    continue
                tot = add + vc[v] - (rc[k] - base)
                if scores[u] > best_s or tot < best_c:
                    best_s = scores[u]
                    best_c = tot
                    bu = u
                    bk = k
                    bj = j
                    bp = pos
    if bu < 0:
        return False
    v = R[bk, bj]
    k2 = vk[v]
    l1 = L[bk]
    l2 = L[k2]
    s1[:l1] = R[bk, :l1]
    s2[:l2] = R[k2, :l2]
    _remove_at(R, L, bk, bj)
    _insert_at(R, L, bk, bp, bu)
    _insert_at(R, L, k2, vp[v], v)
    if _commit_pair(cost, budgets, R, L, rc, wh, bk, k2, s1, l1, s2, l2, False):
        return True
    return False


@njit(cache=True, nogil=True)
def _replace(cost, scores, budgets, wps, R, L, rc, wh, saved):
    """Swap one visited waypoint for an unvisited one of higher score (§4.3 move 3).

    The newcomer goes to its cheapest position in the route left after the removal. The move
    with the largest score gain is applied; returns True if one was.
    """
    m = R.shape[0]
    best_gain = 0.0
    best_cost = np.inf
    bu = -1
    bk = -1
    bj = -1
    bp = -1
    for u in wps:
        if wh[u] >= 0:
            continue
        su = scores[u]
        for k in range(m):
            n = L[k]
            if n < 3:
                continue
            edges = _cheapest_edges(cost, R, k, n, u)
            for j in range(1, n - 1):
                v = R[k, j]
                gain = su - scores[v]
                if gain < best_gain:
                    continue
                p = R[k, j - 1]
                nx = R[k, j + 1]
                base = rc[k] - (cost[p, v] + cost[v, nx] - cost[p, nx])
                add, pos = _insert_instead(cost, p, nx, u, j, edges)
                newc = base + add
                if newc <= budgets[k] and (
                    gain > best_gain or (gain == best_gain and gain > 0.0 and newc < best_cost)
                ):
                    if gain > 0.0:
                        best_gain = gain
                        best_cost = newc
                        bu = u
                        bk = k
                        bj = j
                        bp = pos
    if bu < 0:
        return False
    n = L[bk]
    saved[:n] = R[bk, :n]
    v = R[bk, bj]
    _remove_at(R, L, bk, bj)
    _insert_at(R, L, bk, bp, bu)
    if _commit(cost, budgets, R, L, rc, bk, saved, n):
        wh[v] = -1
        wh[bu] = bk
        return True
    return False


@njit(cache=True, nogil=True)
def _local_opt(cost, scores, budgets, wps, allowed_all, R, L, rc, wh, fw, bw, s1, s2, moves):
    """Cost-reducing local search, insertion and replace until none of them applies.

    ``moves`` switches on the inter-route segment moves (bits of :data:`_MOVES`).
    """
    m = R.shape[0]
    dummy = np.zeros(1, dtype=np.uint64)
    # (length, cost) of each route when 2-opt and or-opt last found nothing in it, and of all
    # routes when the inter-route moves last found nothing: an unchanged route (or set of
    # routes) is skipped, since those moves would find nothing again.
    intra_len = np.full(m, -1, dtype=np.int64)
    intra_cost = np.full(m, np.nan)
    inter_len = np.full(m, -1, dtype=np.int64)
    inter_cost = np.full(m, np.nan)
    while True:
        again = True
        while again:
            again = False
            for k in range(m):
                if L[k] == 0 or (L[k] == intra_len[k] and rc[k] == intra_cost[k]):
                    continue
                a = _two_opt(cost, budgets, R, L, rc, k, fw, bw, s1)
                b = _or_opt(cost, budgets, R, L, rc, k, s1)
                if a or b:
                    again = True
                else:
                    intra_len[k] = L[k]
                    intra_cost[k] = rc[k]
            unchanged = True
            for k in range(m):
                if L[k] != inter_len[k] or not rc[k] == inter_cost[k]:
                    unchanged = False
            if not unchanged:
                if _inter_route(cost, budgets, R, L, rc, wh, s1, s2):
                    again = True
                elif moves & 1 and _two_opt_star(cost, budgets, R, L, rc, wh, fw, bw, s1, s2):
                    again = True
                elif moves & 2 and _cross_exchange(
                    cost, budgets, R, L, rc, wh, fw, bw, s1, s2, 2 if moves & 8 else 3
                ):
                    again = True
                else:
                    inter_len[:] = L
                    inter_cost[:] = rc
        if _insert_greedy(cost, scores, budgets, wps, allowed_all, R, L, rc, wh, 0.0, 1.0, dummy):
            continue
        if moves & 4 and _eject_insert(cost, scores, budgets, wps, R, L, rc, wh, s1, s2):
            continue
        if not _replace(cost, scores, budgets, wps, R, L, rc, wh, s1):
            return


@njit(cache=True, nogil=True)
def _remove_node(cost, R, L, rc, wh, u):
    k = wh[u]
    for i in range(1, L[k] - 1):
        if R[k, i] == u:
            _remove_at(R, L, k, i)
            break
    wh[u] = -1


@njit(cache=True, nogil=True)
def _exchange_tails(R, L, wh, k1, k2, i, j):
    """Swap the visits from position ``i`` of route k1 and from ``j`` of route k2 onwards, each
    route keeping its start and end (``1 <= i < L[k1]``, ``1 <= j < L[k2]``); costs are not
    updated. Returns False, changing nothing, where a route would outgrow its row."""
    t1 = R[k1, i:L[k1] - 1].copy()
    t2 = R[k2, j:L[k2] - 1].copy()
    n1 = i + t2.size + 1
    n2 = j + t1.size + 1
    if n1 > R.shape[1] or n2 > R.shape[1]:
        return False
    e1 = R[k1, L[k1] - 1]
    e2 = R[k2, L[k2] - 1]
    R[k1, i:i + t2.size] = t2
    R[k1, n1 - 1] = e1
    L[k1] = n1
    R[k2, j:j + t1.size] = t1
    R[k2, n2 - 1] = e2
    L[k2] = n2
    for u in t2:
        wh[u] = k1
    for u in t1:
        wh[u] = k2
    return True


@njit(cache=True, nogil=True)
def _perturb(cost, scores, wps, R, L, rc, wh, removed, rng, shake_pos, shake_len, frac):
    """Ruin part of the solution (algorithms.md §4.3 move 4, with random, related and worst
    removal variants), or exchange the tails of two routes (a random 2-opt*: a team that
    differs in how the routes split the area, which no single removal reaches).

    Returns the number of waypoints removed; marks them in ``removed``.
    """
    m = R.shape[0]
    nvis = 0
    for k in range(m):
        if L[k] > 2:
            nvis += L[k] - 2
    if nvis == 0:
        return 0
    removed[:] = False
    op = _randint(rng, 5)
    if op == 4 and m < 2:
        op = 1
    count = 0
    qmax = max(2, int(frac * nvis))
    q = 1 + _randint(rng, qmax)
    if op == 0:
        # shake: in every route remove shake_len consecutive visits from shake_pos
        for k in range(m):
            n = L[k] - 2
            if n <= 0:
                continue
            start = 1 + (shake_pos % n)
            s = min(shake_len, n - start + 1)
            for _ in range(s):
                u = R[k, start]
                removed[u] = True
                wh[u] = -1
                _remove_at(R, L, k, start)
                count += 1
    elif op == 1:
        # random removal of q visits
        for _ in range(q):
            tot = 0
            for k in range(m):
                if L[k] > 2:
                    tot += L[k] - 2
            if tot == 0:
                break
            t = _randint(rng, tot)
            for k in range(m):
                n = L[k] - 2 if L[k] > 2 else 0
                if t < n:
                    u = R[k, 1 + t]
                    removed[u] = True
                    wh[u] = -1
                    _remove_at(R, L, k, 1 + t)
                    count += 1
                    break
                t -= n
    elif op == 2:
        # related removal: a random visit and its q-1 nearest visited neighbours
        t = _randint(rng, nvis)
        seed = -1
        for k in range(m):
            n = L[k] - 2 if L[k] > 2 else 0
            if t < n:
                seed = R[k, 1 + t]
                break
            t -= n
        vis = np.empty(nvis, dtype=np.int64)
        dist = np.empty(nvis, dtype=np.float64)
        w = 0
        for k in range(m):
            for i in range(1, L[k] - 1):
                vis[w] = R[k, i]
                dist[w] = cost[seed, R[k, i]] + cost[R[k, i], seed]
                w += 1
        order = np.argsort(dist)
        for i in range(min(q, nvis)):
            u = vis[order[i]]
            removed[u] = True
            _remove_node(cost, R, L, rc, wh, u)
            count += 1
    elif op == 4:
        # cross: exchange the tails of two routes, their ends staying (a random 2-opt*); the
        # budget repair and the reinsertion that follow rebuild both
        k1 = _randint(rng, m)
        k2 = _randint(rng, m - 1)
        if k2 >= k1:
            k2 += 1
        if L[k1] < 2 or L[k2] < 2:
            return 0
        _exchange_tails(R, L, wh, k1, k2, 1 + _randint(rng, L[k1] - 1),
                        1 + _randint(rng, L[k2] - 1))
    else:
        # worst removal: visits of lowest score per saved cost, with noise
        vis = np.empty(nvis, dtype=np.int64)
        val = np.empty(nvis, dtype=np.float64)
        w = 0
        for k in range(m):
            for i in range(1, L[k] - 1):
                u = R[k, i]
                sv = cost[R[k, i - 1], u] + cost[u, R[k, i + 1]] - cost[R[k, i - 1], R[k, i + 1]]
                vis[w] = u
                val[w] = scores[u] / (sv + 1e-9) * (0.5 + _rand(rng))
                w += 1
        order = np.argsort(val)
        for i in range(min(q, nvis)):
            u = vis[order[i]]
            removed[u] = True
            _remove_node(cost, R, L, rc, wh, u)
            count += 1
    return count


@njit(cache=True, nogil=True)
def _refresh_costs(cost, budgets, R, L, rc, wh):
    """Exact route costs after removals; restore the budget of routes they lengthened.

    Removals lengthen a route only where costs break the triangle inequality; then the
    visit whose removal saves most goes next, until the route fits (start -> end always does).
    """
    for k in range(R.shape[0]):
        if L[k] == 0:
            continue
        rc[k] = _exact_cost(cost, R, L, k)
        while rc[k] > budgets[k] and L[k] > 2:
            best = -np.inf
            bi = 1
            for i in range(1, L[k] - 1):
                a = R[k, i - 1]
                u = R[k, i]
                b = R[k, i + 1]
                sv = cost[a, u] + cost[u, b] - cost[a, b]
                if sv > best:
                    best = sv
                    bi = i
            wh[R[k, bi]] = -1
            _remove_at(R, L, k, bi)
            rc[k] = _exact_cost(cost, R, L, k)


@njit(cache=True, nogil=True)
def _pool_add(pool, pool_cost, hashes, keys, vclass, R, L, rc, k):
    """Record route k of (R, L, rc) in the route pool unless its node set is there, for the
    same vehicle class, at no higher cost.

    ``pool`` (P, cap + 2) int64 rows: vehicle class, length, then the route; ``pool_cost``
    (P,) its cost; ``hashes`` (H + P + 1,) uint64: an open-addressing table of H slots (pool
    row + 1), each row's hash, then the fill count. A node set is hashed by the wrapping sum
    of its nodes' random 64-bit ``keys``; a collision (about 2**-64) only loses a route.
    """
    P = pool.shape[0]
    H = hashes.size - P - 1
    c = vclass[k]
    h = np.uint64(c + 1) * np.uint64(0x9E3779B97F4A7C15)
    for i in range(1, L[k] - 1):
        h += keys[R[k, i]]
    mask = H - 1
    slot = int(h >> np.uint64(40)) & mask
    while hashes[slot] != 0:
        j = int(hashes[slot]) - 1
        if hashes[H + j] == h:
            if rc[k] < pool_cost[j] - _IMPROVE_EPS:
                pool[j, 1] = L[k]
                pool[j, 2 : 2 + L[k]] = R[k, : L[k]]
                pool_cost[j] = rc[k]
            return
        slot = (slot + 1) & mask
    j = int(hashes[H + P])
    if j >= P or 2 * j >= H:
        return
    hashes[H + P] = j + 1
    hashes[slot] = j + 1
    hashes[H + j] = h
    pool[j, 0] = c
    pool[j, 1] = L[k]
    pool[j, 2 : 2 + L[k]] = R[k, : L[k]]
    pool_cost[j] = rc[k]


@njit(cache=True, nogil=True)
def _ils_run(
    cost,
    scores,
    budgets,
    wps,
    R,
    L,
    rc,
    wh,
    Rb,
    Lb,
    rcb,
    whb,
    ctl,
    rng,
    n_iter,
    stall,
    pool,
    pool_cost,
    hashes,
    keys,
    vclass,
    pool_frac,
):
    """Run up to ``n_iter`` ILS iterations on the current state (R, ...) and best (Rb, ...).

    Stops early, before an iteration, once the best score has not risen for ``stall``
    iterations; returns the number of iterations run. The result does not depend on how a
    search is split into calls. ``ctl`` holds the loop state across calls: [iteration,
    no-improvement count, shake position, shake length, current score, best score,
    temperature scale, restart factor, removal fraction, annealing cycle length, iteration
    of the last best-score rise, move bits].
    """
    n = cost.shape[0]
    cap = R.shape[1]
    fw = np.empty(cap + 1)
    bw = np.empty(cap + 1)
    s1 = np.empty(cap, dtype=np.int64)
    s2 = np.empty(cap, dtype=np.int64)
    allowed_all = np.ones(n, dtype=np.bool_)
    removed = np.zeros(n, dtype=np.bool_)
    notremoved = np.ones(n, dtype=np.bool_)
    Rc = R.copy()
    Lc = L.copy()
    rcc = rc.copy()
    whc = wh.copy()
    n_wps = wps.shape[0]
    restart_after = max(200, int(ctl[7] * n_wps))
    cycle = max(1.0, ctl[9])
    done = 0
    for _ in range(n_iter):
        if ctl[0] - ctl[10] >= stall:
            break
        it = int(ctl[0])
        if it > 0 and it % int(cycle) == 0:
            # a new annealing cycle starts from the best solution
            R[:, :] = Rb
            L[:] = Lb
            rc[:] = rcb
            wh[:] = whb
            ctl[4] = ctl[5]
            ctl[1] = 0
        Rc[:, :] = R
        Lc[:] = L
        rcc[:] = rc
        whc[:] = wh
        _perturb(
            cost, scores, wps, Rc, Lc, rcc, whc, removed, rng, int(ctl[2]), int(ctl[3]), ctl[8]
        )
        _refresh_costs(cost, budgets, Rc, Lc, rcc, whc)
        for i in range(n):
            notremoved[i] = not removed[i]
        noise = 0.5 * _rand(rng)
        power = 1.0 if _rand(rng) < 0.5 else 2.0
        _insert_greedy(cost, scores, budgets, wps, notremoved, Rc, Lc, rcc, whc, noise, power, rng)
        _local_opt(
            cost, scores, budgets, wps, allowed_all, Rc, Lc, rcc, whc, fw, bw, s1, s2, int(ctl[11])
        )
        sc = _score(scores, Rc, Lc)
        if sc >= pool_frac * ctl[5]:
            for k in range(Rc.shape[0]):
                if Lc[k] > 2:
                    _pool_add(pool, pool_cost, hashes, keys, vclass, Rc, Lc, rcc, k)
        cur = ctl[4]
        # annealing cycles of ctl[9] iterations (one cycle spans the whole default budget)
        frac = (it % cycle) / cycle
        temp = ctl[6] * max(0.0, 1.0 - frac)
        accept = sc >= cur
        if not accept and temp > 0.0:
            accept = _rand(rng) < np.exp((sc - cur) / temp)
        if accept:
            R[:, :] = Rc
            L[:] = Lc
            rc[:] = rcc
            wh[:] = whc
            ctl[4] = sc
        # shake schedule (§4.3): R <- R + S, S <- S + 1, reset S when large
        ctl[2] += ctl[3]
        ctl[3] += 1
        if ctl[3] > max(2.0, n_wps / (3.0 * R.shape[0])):
            ctl[3] = 1
        better = sc > ctl[5] or (sc == ctl[5] and _total(rcc, Lc) < _total(rcb, Lb) - 1e-9)
        if better:
            if sc > ctl[5]:
                ctl[1] = 0
                ctl[10] = it
            Rb[:, :] = Rc
            Lb[:] = Lc
            rcb[:] = rcc
            whb[:] = whc
            ctl[5] = sc
        else:
            ctl[1] += 1
        if ctl[1] >= restart_after:
            R[:, :] = Rb
            L[:] = Lb
            rc[:] = rcb
            wh[:] = whb
            ctl[4] = ctl[5]
            ctl[1] = 0
        ctl[0] += 1
        done += 1
    return done


@njit(cache=True, nogil=True)
def _ils_init(cost, scores, budgets, wps, R, L, rc, wh, insert, moves):
    """Starting solution: best-ratio insertion (if ``insert``) then the local optimisation."""
    n = cost.shape[0]
    cap = R.shape[1]
    fw = np.empty(cap + 1)
    bw = np.empty(cap + 1)
    s1 = np.empty(cap, dtype=np.int64)
    s2 = np.empty(cap, dtype=np.int64)
    allowed = np.ones(n, dtype=np.bool_)
    rng = np.zeros(1, dtype=np.uint64)
    if insert:
        _insert_greedy(cost, scores, budgets, wps, allowed, R, L, rc, wh, 0.0, 2.0, rng)
    _local_opt(cost, scores, budgets, wps, allowed, R, L, rc, wh, fw, bw, s1, s2, moves)


#: Default ILS iteration budget of each worker; about 3 s on the largest Chao instances.
DEFAULT_ITERATIONS = 5000

#: Worker j draws from the random stream of ``seed + j * _WORKER_SEED_STEP``: worker 0 keeps
#: the stream of ``seed``, and as the step is odd the workers' seeds differ modulo 2**64.
_WORKER_SEED_STEP = 0x632BE59BD9B4E019

#: Wall-clock time one compiled ILS call aims at, s. The Python loop between calls holds the
#: GIL; at this length it costs the other workers nothing, and the time limit is overrun by
#: at most about one call.
_CHUNK_TARGET_S = 0.01

# Parallel workers, measured on the five search misses below Chao (p4.2.o, p4.3.o, p4.4.n,
# p4.4.s, p7.2.q) with per-worker iteration budgets of a 5 s one-worker run, 8 seeds: one
# worker reaches Chao in 9/40 runs, two independent workers in 16/40. Tried and dropped:
# the worse worker restarting from the better one's best every 1000-5000 iterations (16-20/40;
# 36 against 32/80 over 16 seeds, within the noise), worker 1 with the ejection insert
# (17/40; kept once the route pool came, see ``moves_odd`` in _TUNING) and both workers from
# the better start (13/40).

#: Stall count that never ends a search (``stall_iterations=None``).
_NO_STALL = 2**62


@dataclass
class _Search:
    """One ILS worker: current state (R, L, rc, wh), best state (Rb, ...), loop state ``ctl``
    (see :func:`_ils_run`), random state ``rng`` and the iterations it has run."""

    R: np.ndarray
    L: np.ndarray
    rc: np.ndarray
    wh: np.ndarray
    Rb: np.ndarray
    Lb: np.ndarray
    rcb: np.ndarray
    whb: np.ndarray
    ctl: np.ndarray
    rng: np.ndarray
    pool: np.ndarray
    pool_cost: np.ndarray
    hashes: np.ndarray
    iterations: int = 0

    def pooled(self):
        """The filled part of the route pool (layout: :func:`_pool_add`): rows, their costs
        and their node-set hashes."""
        P = self.pool.shape[0]
        H = self.hashes.size - P - 1
        k = int(self.hashes[H + P])
        return self.pool[:k], self.pool_cost[:k], self.hashes[H:H + k]


def _rng_state(seed: int) -> np.ndarray:
    """xorshift64* state of a seed (any int; never the all-zero state)."""
    x = np.uint64(seed & 0xFFFFFFFFFFFFFFFF) ^ np.uint64(0x9E3779B97F4A7C15)
    return np.array([x if x != 0 else np.uint64(1)], dtype=np.uint64)


def _new_search(scores, wps, state, seed: int, cycle: float, moves: int,
                pool_size: int) -> _Search:
    R, L, rc, wh = (a.copy() for a in state)
    H = 1 << max(4, int(2 * pool_size).bit_length())
    pool = np.zeros((pool_size, R.shape[1] + 2), dtype=np.int64)
    pool_cost = np.zeros(pool_size)
    hashes = np.zeros(H + pool_size + 1, dtype=np.uint64)
    sc0 = float(_score(scores, R, L))
    mean_score = float(scores[wps].mean()) if wps.size else 0.0
    ctl = np.array([0.0, 0.0, 0.0, 1.0, sc0, sc0, _TUNING["temperature"] * mean_score,
                    _TUNING["restart_factor"], _TUNING["removal_frac"], cycle, 0.0,
                    float(moves)])
    return _Search(R, L, rc, wh, R.copy(), L.copy(), rc.copy(), wh.copy(), ctl,
                   _rng_state(seed), pool, pool_cost, hashes)


def _run_search(cost, scores, budgets, wps, keys, vclass, s: _Search, until: int, total: int,
                stall: int, deadline: float) -> bool:
    """Advance one worker to ``until`` iterations unless it stalls (``stall`` iterations
    without a better score) or the wall-clock ``deadline`` passes; compiled calls of about
    :data:`_CHUNK_TARGET_S`. Returns True once the worker is finished: ``total`` iterations,
    stalled or out of time."""
    chunk = 10
    while s.iterations < until:
        step = min(chunk, until - s.iterations)
        t = _clock()
        got = _ils_run(cost, scores, budgets, wps, s.R, s.L, s.rc, s.wh, s.Rb, s.Lb, s.rcb,
                       s.whb, s.ctl, s.rng, step, stall, s.pool, s.pool_cost, s.hashes, keys,
                       vclass, _TUNING["pool_frac"])
        now = _clock()
        s.iterations += got
        if got < step or now >= deadline:
            return True
        per_iter = max((now - t) / got, 1e-7)
        fit = min(_CHUNK_TARGET_S, deadline - now) / per_iter
        chunk = max(1, min(2 * chunk, int(fit)))
    return s.iterations >= total


def _adopt(s: _Search, state, score: float) -> None:
    """Make ``state`` (R, L, rc, wh) the worker's current and best solution."""
    for dst, src in zip((s.R, s.L, s.rc, s.wh), state, strict=True):
        dst[...] = src
    for dst, src in zip((s.Rb, s.Lb, s.rcb, s.whb), state, strict=True):
        dst[...] = src
    s.ctl[4] = s.ctl[5] = score
    s.ctl[1] = 0.0
    s.ctl[10] = s.ctl[0]


def _check_workers(workers) -> int:
    if workers is None:
        return min(2, os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InputError(f"workers: must be an integer >= 1 or None, got {workers!r}")
    return int(workers)


def solve_team_orienteering(
    cost,
    scores,
    starts,
    ends,
    budgets,
    *,
    method: Method = Method.ILS,
    time_limit_s: float = 5.0,
    max_iterations: int | None = None,
    stall_iterations: int | None = None,
    seed: int = 0,
    skip_unreachable: bool = False,
    workers: int | None = None,
) -> TeamOrienteeringSolution:
    """Solve a team orienteering problem (algorithms.md §4) with the greedy or the ILS.

    Parameters
    ----------
    cost
        (n, n) travel costs, finite and >= 0 (s or m), ``cost[i, j]`` for i -> j; may be
        asymmetric (segments are re-costed in both directions, never assumed reversible).
    scores
        (n,) node scores, >= 0; those of start and end nodes are ignored.
    starts, ends
        (m,) start and end node of each vehicle (may coincide: return to base).
    budgets
        (m,) largest route cost per vehicle, same unit as ``cost``.
    method
        :attr:`Method.ILS` (default) or :attr:`Method.GREEDY`.
    time_limit_s
        Wall-clock limit of the search, s (> 0); the ILS workers check it about every
        10 ms. The first call in a process first loads numba's compiled kernels (about 1 s;
        about 30 s once per machine, when it compiles them), before this clock starts.
    max_iterations
        ILS iterations of each worker (perturbation + repair + local search); None picks a
        default. The result is deterministic for a seed when this budget, not the time limit,
        ends the search. Annealing cycles of at most :data:`DEFAULT_ITERATIONS` iterations
        repeat, each from the best solution, so a large budget with a time limit searches
        until the limit.
    stall_iterations
        If given (>= 1), a worker also stops once its best score has not risen for this many
        iterations (deterministic, like the iteration budget).
    seed
        Seed of the ILS's random generators (any int); worker j uses its own stream derived
        from it.
    skip_unreachable
        If True, a vehicle whose end is out of reach gets an empty route instead of an error.
    workers
        Independent ILS searches run in parallel threads (>= 1); None: ``min(2, cpu count)``.
        Worker 0 starts from the better of the two starting solutions (best-ratio insertion,
        greedy), worker 1 from the other, and so on alternately, each with its own random
        stream; the best final score wins (ties: the lowest worker index). The workers meet
        every ``_TUNING["pool_every"]`` iterations for the route-pool recombination. For a
        given seed and ``workers`` the result is deterministic under the same conditions as
        above.

    Returns
    -------
    TeamOrienteeringSolution
        Routes whose cost, summed in visiting order, is <= the vehicle's budget;
        ``iterations`` is summed over the workers.

    Raises
    ------
    InputError
        Malformed arrays or parameters.
    InfeasibleError
        A vehicle cannot reach its end within its budget (unless ``skip_unreachable``).
    """
    if method is Method.GREEDY:
        return greedy_team_orienteering(
            cost, scores, starts, ends, budgets, skip_unreachable=skip_unreachable
        )
    if not isinstance(method, Method):
        raise InputError(f"method: must be a Method, got {method!r}")
    if not (time_limit_s > 0.0 and math.isfinite(time_limit_s)):
        raise InputError(f"time_limit_s: must be finite and > 0, got {time_limit_s}")
    if max_iterations is not None and not (int(max_iterations) == max_iterations >= 0):
        raise InputError(f"max_iterations: must be an integer >= 0, got {max_iterations}")
    if stall_iterations is not None and not (int(stall_iterations) == stall_iterations >= 1):
        raise InputError(f"stall_iterations: must be an integer >= 1, got {stall_iterations}")
    n_workers = _check_workers(workers)
    t_call = _clock()
    cost, scores, starts, ends, budgets = _check_problem(cost, scores, starts, ends, budgets)
    ok = _reachable(cost, starts, ends, budgets, skip_unreachable)
    warmup.warm("team")  # once per process: compile or load the kernels before the clock
    t0 = _clock()  # the time limit's clock
    n = cost.shape[0]
    m = starts.size
    wps = _waypoints(n, starts, ends, scores)
    cap = wps.size + 2
    # Two starts, each polished by the local optimisation: best-ratio insertion from empty
    # routes, and the paper's greedy; the better one seeds worker 0 (so the ILS never
    # returns less than the greedy), the other worker 1.
    greedy = greedy_team_orienteering(
        cost, scores, starts, ends, budgets, skip_unreachable=skip_unreachable
    )
    states = []
    for from_greedy in (False, True):
        R = np.zeros((m, cap), dtype=np.int64)
        L = np.zeros(m, dtype=np.int64)
        rc = np.zeros(m)
        wh = np.full(n, -1, dtype=np.int64)
        for k in range(m):
            route = greedy.routes[k] if from_greedy else (
                [starts[k], ends[k]] if ok[k] else []
            )
            L[k] = len(route)
            R[k, : L[k]] = route
            rc[k] = route_cost(cost, route)
            wh[route[1:-1]] = k
        _ils_init(cost, scores, budgets, wps, R, L, rc, wh, not from_greedy, _TUNING["moves"])
        states.append((float(_score(scores, R, L)), -float(_total(rc, L)), from_greedy,
                       (R, L, rc, wh)))
    states.sort(key=lambda s: s[:3], reverse=True)
    total_iter = DEFAULT_ITERATIONS if max_iterations is None else int(max_iterations)
    cycle = float(max(1, min(total_iter, DEFAULT_ITERATIONS)))
    pool_size = int(_TUNING["pool_size"])
    searches = [
        _new_search(scores, wps, states[j % 2][3], seed + j * _WORKER_SEED_STEP, cycle,
                    _TUNING["moves"] if j % 2 == 0 else _TUNING["moves_odd"],
                    pool_size)
        for j in range(n_workers)
    ]
    vclass = _vehicle_classes(starts, ends, budgets)
    keys = np.random.default_rng(seed).integers(0, 2**63, n, dtype=np.int64).astype(np.uint64)
    keys = keys * np.uint64(2) + np.uint64(1)
    stall = _NO_STALL if stall_iterations is None else int(stall_iterations)
    pack_checks = int(_TUNING["pack_share"] * time_limit_s * _PACK_CHECKS_PER_S)
    deadline = t0 + time_limit_s * (1.0 - (_TUNING["pack_share"] if pool_size > 0 else 0.0))
    every = int(_TUNING["pool_every"]) if pool_size > 0 else 0
    if wps.size > 0 and total_iter > 0:
        args = (cost, scores, budgets, wps, keys, vclass)
        executor = ThreadPoolExecutor(max_workers=n_workers) if n_workers > 1 else None
        finished = [False] * n_workers
        try:
            while not all(finished):
                jobs = []
                for j, s in enumerate(searches):
                    if finished[j]:
                        continue
                    until = total_iter if every <= 0 else min(total_iter, s.iterations + every)
                    job = (*args, s, until, total_iter, stall, deadline)
                    jobs.append((j, executor.submit(_run_search, *job) if executor else job))
                for j, job in jobs:
                    finished[j] = job.result() if executor else _run_search(*job)
                if all(finished) or _clock() >= deadline:
                    break
                rec = _recombine(cost, scores, starts, ends, budgets, wps, vclass, searches,
                                 pack_checks // 3)
                if rec is not None:  # the worker with the lowest best (ties: the last) adopts it
                    worst = min(range(n_workers), key=lambda j: (
                        float(_score(scores, searches[j].Rb, searches[j].Lb)), -j))
                    _adopt(searches[worst], rec[1], rec[0])
        finally:
            if executor:
                executor.shutdown()
    # best final score; max() keeps the first (lowest worker index) of equal scores
    best = max(searches, key=lambda s: float(_score(scores, s.Rb, s.Lb)))
    routes = [list(best.Rb[k, : best.Lb[k]]) for k in range(m)]
    if pool_size > 0 and wps.size > 0:
        # what is left of the time limit caps the final packing (only when the limit, not
        # the iteration budget or the stall count, ended the search)
        left_s = t0 + time_limit_s - _clock() - _PACK_MARGIN_S
        final_checks = int(min(pack_checks, max(0.0, left_s) * _PACK_CHECKS_PER_S))
        rec = _recombine(cost, scores, starts, ends, budgets, wps, vclass, searches,
                         final_checks)
        if rec is not None:  # only a team above every worker's best comes back
            R, L = rec[1][:2]
            routes = [list(R[k, : L[k]]) for k in range(m)]
    iterations = sum(s.iterations for s in searches)
    sol = _solution(cost, scores, routes, Method.ILS, iterations, _clock() - t_call)
    _assert_feasible(sol, budgets)
    return sol


def warm_up_kernels() -> None:
    """Run the ILS once on a four-node, two-vehicle problem (the ``team`` group of
    :mod:`aerospline.warmup`, which runs it once per process before a time limit's clock
    starts), so that numba's compile or cache load of every kernel falls outside the limit."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    cost = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    solve_team_orienteering(cost, np.ones(4), [0, 0], [3, 3], [3.0, 3.0], max_iterations=20,
                            workers=1)


@njit(cache=True, nogil=True)
def _pack_routes(bits, col_score, col_cls, cls_count, lower, max_checks):
    """Most valuable set of node-disjoint pooled routes, at most ``cls_count[c]`` of class c
    (a maximum-weight clique of the compatibility graph).

    Branch and bound over columns sorted by descending score: each level keeps the columns
    still compatible with every route chosen above it, and a level is cut once its score
    plus the best scores still compatible cannot beat the best team. Only teams scoring above
    ``lower`` count. Returns (chosen columns, -1 padded; score); the search stops after
    ``max_checks`` compatibility checks, with the best team found so far.
    """
    n_col, W = bits.shape
    depth_max = min(int(cls_count.sum()), n_col)
    best = lower
    best_cols = np.full(max(depth_max, 1), -1, dtype=np.int64)
    if depth_max == 0:
        return best_cols, best
    cand = np.empty((depth_max, n_col), dtype=np.int64)
    n_cand = np.zeros(depth_max, dtype=np.int64)
    pos = np.zeros(depth_max, dtype=np.int64)
    chosen = np.full(depth_max, -1, dtype=np.int64)
    acc = np.zeros(depth_max + 1)
    used = np.zeros(cls_count.size, dtype=np.int64)
    for i in range(n_col):
        cand[0, i] = i
    n_cand[0] = n_col
    checks = 0
    d = 0
    while d >= 0:
        if chosen[d] >= 0:  # leave the column chosen at this level
            used[col_cls[chosen[d]]] -= 1
            chosen[d] = -1
        r = depth_max - d
        p = pos[d]
        bound = acc[d]
        for q in range(p, min(p + r, n_cand[d])):
            bound += col_score[cand[d, q]]
        if p >= n_cand[d] or bound <= best + 1e-9 or checks >= max_checks:
            d -= 1
            continue
        i = cand[d, p]
        pos[d] = p + 1
        c = col_cls[i]
        if used[c] >= cls_count[c]:
            continue
        used[c] += 1
        chosen[d] = i
        acc[d + 1] = acc[d] + col_score[i]
        if acc[d + 1] > best + 1e-9:
            best = acc[d + 1]
            best_cols[:] = -1
            best_cols[: d + 1] = chosen[: d + 1]
        if d + 1 < depth_max:
            k = 0
            for q in range(p + 1, n_cand[d]):
                j = cand[d, q]
                if used[col_cls[j]] >= cls_count[col_cls[j]]:
                    continue
                checks += 1
                ok = True
                for w in range(W):
                    if bits[i, w] & bits[j, w]:
                        ok = False
                        break
                if ok:
                    cand[d + 1, k] = j
                    k += 1
            d += 1
            n_cand[d] = k
            pos[d] = 0
            chosen[d] = -1
    return best_cols, best


@njit(cache=True, nogil=True)
def _route_bits(inner, n_inner, widx, rows, W):
    """Waypoint bitsets (len(rows), W) uint64 of pooled routes ``rows`` (their first
    ``n_inner`` entries of ``inner`` are the waypoints; ``widx`` numbers the waypoints)."""
    bits = np.zeros((rows.size, W), dtype=np.uint64)
    for i in range(rows.size):
        j = rows[i]
        for p in range(n_inner[j]):
            u = widx[inner[j, p]]
            bits[i, u >> 6] |= np.uint64(1) << np.uint64(u & 63)
    return bits


def _vehicle_classes(starts, ends, budgets) -> np.ndarray:
    """Class of each vehicle: vehicles with the same start, end and budget share one."""
    seen: dict[tuple, int] = {}
    return np.array([seen.setdefault((int(a), int(b), float(c)), len(seen))
                     for a, b, c in zip(starts, ends, budgets, strict=True)], dtype=np.int64)


def _recombine(cost, scores, starts, ends, budgets, wps, vclass, searches, max_checks):
    """Recombine the workers' route pools: the best team of pooled routes (a set packing:
    each waypoint at most once, each vehicle class at most its count; :func:`_pack_routes`
    with ``max_checks``), then best-ratio insertion and the local optimisation on it.

    Good solutions of the search share many routes with each other and with better
    solutions it has not put together yet; the packing puts them together. Returns
    (score, state (R, L, rc, wh)) if a team beats the workers' best, else None.
    """
    rows = [s.pooled() for s in searches]
    pool = np.concatenate([r[0] for r in rows])
    pcost = np.concatenate([r[1] for r in rows])
    phash = np.concatenate([r[2] for r in rows])
    if pool.shape[0] == 0:
        return None
    # the cheapest copy of each node set
    order = np.lexsort((pcost, phash))
    first = np.ones(order.size, dtype=bool)
    first[1:] = phash[order[1:]] != phash[order[:-1]]
    uniq = order[first]
    pool, pcost = pool[uniq], pcost[uniq]
    m = starts.size
    n_cls = int(vclass.max()) + 1
    cls_of = np.array([int(np.flatnonzero(vclass == c)[0]) for c in range(n_cls)])
    cls_count = np.bincount(vclass, minlength=n_cls).astype(np.int64)
    widx = np.full(cost.shape[0], -1, dtype=np.int64)
    widx[wps] = np.arange(wps.size)
    lengths = pool[:, 1]
    first_node = pool[:, 2]
    last_node = pool[np.arange(pool.shape[0]), 1 + lengths]
    inner = pool[:, 3:]
    inside = np.arange(inner.shape[1]) < (lengths - 2)[:, None]
    route_score = np.where(inside, scores[inner], 0.0).sum(axis=1)
    # a column per (route, class) where the route fits the class's start, end and budget
    fits = ((first_node[:, None] == starts[cls_of][None, :])
            & (last_node[:, None] == ends[cls_of][None, :])
            & (pcost[:, None] <= budgets[cls_of][None, :]))
    col_route, col_cls = np.nonzero(fits)
    if col_route.size == 0:
        return None
    col_score = route_score[col_route]
    order = np.argsort(-col_score, kind="stable")
    col_route, col_cls, col_score = col_route[order], col_cls[order], col_score[order]
    bits = _route_bits(inner, lengths - 2, widx, col_route, (wps.size + 63) // 64)
    best_score = max(float(_score(scores, s.Rb, s.Lb)) for s in searches)
    cols, val = _pack_routes(bits, col_score, col_cls, cls_count, best_score, max_checks)
    if val <= best_score + 1e-9:
        return None
    chosen = cols[cols >= 0]
    n = cost.shape[0]
    cap = wps.size + 2
    R = np.zeros((m, cap), dtype=np.int64)
    L = np.zeros(m, dtype=np.int64)
    rc = np.zeros(m)
    wh = np.full(n, -1, dtype=np.int64)
    free = {c: [int(v) for v in np.flatnonzero(vclass == c)] for c in range(n_cls)}
    for k in range(m):
        L[k] = 2
        R[k, 0], R[k, 1] = starts[k], ends[k]
        rc[k] = cost[starts[k], ends[k]]
    for col in chosen:
        j, c = col_route[col], col_cls[col]
        k = free[c].pop()
        Lj = int(pool[j, 1])
        R[k, :Lj] = pool[j, 2:2 + Lj]
        L[k] = Lj
        rc[k] = pcost[j]
        wh[R[k, 1:Lj - 1]] = k
    for k in range(m):
        if not rc[k] <= budgets[k]:  # a vehicle out of reach (skip_unreachable): no route
            L[k] = 0
            rc[k] = 0.0
    _ils_init(cost, scores, budgets, wps, R, L, rc, wh, True, _TUNING["moves"])
    sc = float(_score(scores, R, L))
    return sc, (R, L, rc, wh)


def _assert_feasible(sol: TeamOrienteeringSolution, budgets) -> None:
    """Guard: every route within budget and no waypoint twice (a bug if it ever fires)."""
    seen: set[int] = set()
    for k, (r, c) in enumerate(zip(sol.routes, sol.route_costs, strict=True)):
        if r and not c <= budgets[k]:
            raise AssertionError(f"route {k} costs {c} > budget {budgets[k]}")
        for v in r[1:-1]:
            if v in seen:
                raise AssertionError(f"node {v} visited twice")
            seen.add(v)
