"""The paper's greedy multi-agent search (Sec. 4): :attr:`Method.GREEDY`."""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from aerospline.planning.orienteering.problem import (
    Method,
    TeamOrienteeringSolution,
    _check_problem,
    _reachable,
    _solution,
    _waypoints,
)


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
    t0 = time.perf_counter()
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
    return _solution(cost, scores, routes, Method.GREEDY, 0, time.perf_counter() - t0)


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

