"""``solve_team_orienteering``: checks, the ILS workers, the route-pool rounds, the result."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from aerospline import warmup
from aerospline.errors import InputError
from aerospline.planning.orienteering.greedy import greedy_team_orienteering
from aerospline.planning.orienteering.ils import (
    _WORKER_SEED_STEP,
    _adopt,
    _check_workers,
    _new_search,
    _run_search,
)
from aerospline.planning.orienteering.moves import _ils_init, _score, _total
from aerospline.planning.orienteering.pool import _recombine, _vehicle_classes
from aerospline.planning.orienteering.problem import (
    _PACK_CHECKS_PER_S,
    _PACK_MARGIN_S,
    _TUNING,
    Method,
    TeamOrienteeringSolution,
    _assert_feasible,
    _check_problem,
    _reachable,
    _solution,
    _waypoints,
    route_cost,
)
from aerospline.planning.orienteering.stop import (
    DEFAULT_ITERATIONS,
    StoppingCriterion,
    StopReason,
)


def solve_team_orienteering(
    cost,
    scores,
    starts,
    ends,
    budgets,
    *,
    method: Method = Method.ILS,
    time_limit_s: float | None = None,
    max_iterations: int | None = None,
    stall_iterations: int | None = None,
    stop: StoppingCriterion | None = None,
    seed: int = 0,
    skip_unreachable: bool = False,
    workers: int | None = None,
) -> TeamOrienteeringSolution:
    """Solve a team orienteering problem (docs/background.md §4) with the greedy or the ILS.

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
        Wall-clock limit of the search, s (> 0; None: 5 s); the ILS workers check it about
        every 10 ms. The first call in a process first loads numba's compiled kernels (about
        1 s; about 30 s once per machine, when it compiles them), before this clock starts.
    max_iterations
        ILS iterations of each worker (perturbation + repair + local search); None picks a
        default. The result is deterministic for a seed when this budget, not the time limit,
        ends the search. Annealing cycles of at most :data:`DEFAULT_ITERATIONS` iterations
        repeat, each from the best solution, so a large budget with a time limit searches
        until the limit.
    stall_iterations
        If given (>= 1), a worker also stops once its best score has not risen for this many
        iterations (deterministic, like the iteration budget).
    stop
        The three limits above as one :class:`StoppingCriterion` (with its own clock); when
        given, ``time_limit_s``, ``max_iterations`` and ``stall_iterations`` stay None.
        ``time_limit_s=T, max_iterations=N, stall_iterations=S`` is short for
        ``stop=StoppingCriterion(T, N, S)``.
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
        ``iterations`` is summed over the workers, ``stop_reason`` says which limit ended
        the search.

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
    stop = _stopping_criterion(stop, time_limit_s, max_iterations, stall_iterations)
    n_workers = _check_workers(workers)
    t_call = stop.clock()
    cost, scores, starts, ends, budgets = _check_problem(cost, scores, starts, ends, budgets)
    ok = _reachable(cost, starts, ends, budgets, skip_unreachable)
    warmup.warm("team")  # once per process: compile or load the kernels before the clock
    stop.start()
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
    total_iter = stop.iterations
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
    pack_checks = int(_TUNING["pack_share"] * stop.time_limit_s * _PACK_CHECKS_PER_S)
    share = 1.0 - (_TUNING["pack_share"] if pool_size > 0 else 0.0)  # the workers' time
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
                    job = (*args, s, until, stop, share)
                    jobs.append((j, executor.submit(_run_search, *job) if executor else job))
                for j, job in jobs:
                    finished[j] = job.result() if executor else _run_search(*job)
                if all(finished) or stop.time_up(share=share):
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
        left_s = stop.remaining_s() - _PACK_MARGIN_S
        final_checks = int(min(pack_checks, max(0.0, left_s) * _PACK_CHECKS_PER_S))
        rec = _recombine(cost, scores, starts, ends, budgets, wps, vclass, searches,
                         final_checks)
        if rec is not None:  # only a team above every worker's best comes back
            R, L = rec[1][:2]
            routes = [list(R[k, : L[k]]) for k in range(m)]
    iterations = sum(s.iterations for s in searches)
    reason = None
    if wps.size > 0 and total_iter == 0:
        reason = StopReason.ITERATIONS
    elif wps.size > 0:
        # a worker left unfinished was cut off by the time limit between pool rounds
        reasons = {StopReason.TIME if s.stopped is None else s.stopped for s in searches}
        reason = next(r for r in (StopReason.TIME, StopReason.ITERATIONS,
                                  StopReason.NO_IMPROVEMENT) if r in reasons)
    sol = _solution(cost, scores, routes, Method.ILS, iterations, stop.clock() - t_call, reason)
    _assert_feasible(sol, budgets)
    return sol


def warm_up_kernels() -> None:
    """Run the ILS once on a four-node, two-vehicle problem (the ``team`` group of
    :mod:`aerospline.warmup`, which runs it once per process before a time limit's clock
    starts), so that numba's compile or cache load of every kernel falls outside the limit."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    cost = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    # no time limit to speak of: a first compile takes longer than any default limit, and a
    # search stopped by its clock before the ILS loop would leave the loop's kernels uncompiled
    solve_team_orienteering(cost, np.ones(4), [0, 0], [3, 3], [3.0, 3.0], max_iterations=20,
                            time_limit_s=3600.0, workers=1)


def _stopping_criterion(stop, time_limit_s, max_iterations, stall_iterations):
    """The criterion of a solve: ``stop``, or one built from the three limits."""
    if stop is None:
        return StoppingCriterion(5.0 if time_limit_s is None else time_limit_s,
                                 max_iterations, stall_iterations)
    if not isinstance(stop, StoppingCriterion):
        raise InputError(f"stop: must be a StoppingCriterion, got {stop!r}")
    given = [name for name, v in (("time_limit_s", time_limit_s),
                                  ("max_iterations", max_iterations),
                                  ("stall_iterations", stall_iterations)) if v is not None]
    if given:
        raise InputError(f"stop: must be given without {', '.join(given)} (it holds them), "
                         f"got both")
    return stop
