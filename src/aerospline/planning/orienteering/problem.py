"""The team orienteering problem: input checks, the solution type, route cost, tunables."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from aerospline.errors import InfeasibleError, InputError
from aerospline.planning.orienteering.stop import StopReason

#: Search tunables (module level so the benchmark can study them; not part of the API).
#: ``moves``: bits of :data:`_MOVES`, the inter-route segment moves of the local search (0:
#: none); ``moves_odd`` the same for the odd workers. Route pool (see ``_recombine``): routes
#: of solutions scoring at least ``pool_frac`` of the worker's best are pooled (at most
#: ``pool_size`` distinct ones per worker); every ``pool_every`` iterations of each worker and
#: at the end the best team of pooled routes is sought, with ``pack_share`` of the time limit
#: for the final set packing. How each value was chosen: bench/README.md.
_TUNING = {"temperature": 2.0, "restart_factor": 10.0, "removal_frac": 0.35, "moves": 0,
           "pool_frac": 0.97, "pool_size": 20000, "pool_every": 2000, "pack_share": 0.1,
           "moves_odd": 4}

#: Compatibility checks of the route packing per second of budget (one takes about 5.3 ns
#: here): the check budget follows from the time limit, never from the clock, so the packing
#: stays deterministic.
_PACK_CHECKS_PER_S = 1.6e8
#: Time kept back from the final packing for the polish after it, s.
_PACK_MARGIN_S = 0.03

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
    stop_reason
        Why the ILS stopped (None for the greedy, or when there was nothing to search): the
        time limit if it ended any worker, else the iteration limit if it ended any, else
        the no-improvement limit. Only a search that the time limit did not end is
        reproducible.
    """

    routes: list[list[int]]
    score: float
    route_costs: list[float]
    method: Method
    iterations: int = 0
    seconds: float = 0.0
    stop_reason: StopReason | None = None


@njit(cache=True, nogil=True)
def path_cost(cost, nodes):
    """Cost of the node sequence ``nodes`` (1-D int array): its arcs' costs summed left to
    right in visiting order. The one route cost of the package: the greedy, the local-search
    moves, the ILS and the route pool all cost routes with it, so that a budget check gives
    the same answer wherever it is made."""
    total = 0.0
    for i in range(nodes.shape[0] - 1):
        total += cost[nodes[i], nodes[i + 1]]
    return total


def route_cost(cost: np.ndarray, route: list[int] | np.ndarray) -> float:
    """Cost of a route: its arcs' costs summed left to right in visiting order
    (:func:`path_cost`).

    >>> route_cost(np.array([[0.0, 1.0], [2.0, 0.0]]), [0, 1, 0])
    3.0
    >>> route_cost(np.zeros((2, 2)), [])
    0.0
    """
    return float(path_cost(np.asarray(cost, dtype=np.float64),
                           np.asarray(route, dtype=np.int64)))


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


def _solution(cost, scores, routes, method, iterations, seconds, stop_reason=None):
    routes = [[int(v) for v in r] for r in routes]
    visited = [v for r in routes for v in r[1:-1]]
    return TeamOrienteeringSolution(
        routes=routes,
        score=float(sum(scores[v] for v in visited)),
        route_costs=[route_cost(cost, r) for r in routes],
        method=method,
        iterations=iterations,
        seconds=seconds,
        stop_reason=stop_reason,
    )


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
