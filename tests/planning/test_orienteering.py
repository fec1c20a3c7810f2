"""Team orienteering: greedy baseline and ILS (docs/background.md §4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aerospline.errors import InfeasibleError, InputError
from aerospline.planning import orienteering
from aerospline.planning.orienteering import (
    DEFAULT_ITERATIONS,
    Method,
    StoppingCriterion,
    StopReason,
    greedy_team_orienteering,
    route_cost,
    solve_team_orienteering,
)


def _random_problem(seed: int, n_wp: int, *, asymmetric: bool):
    """Waypoints 0..n_wp-1, then two vehicles with their own start, end and budget."""
    rng = np.random.default_rng(seed)
    n = n_wp + 4
    pts = rng.uniform(0.0, 10.0, size=(n, 2))
    cost = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    if asymmetric:
        cost = cost * rng.uniform(1.0, 1.5, size=(n, n))
        np.fill_diagonal(cost, 0.0)
    scores = rng.integers(1, 10, size=n).astype(float)
    starts = [n_wp, n_wp + 1]
    ends = [n_wp + 2, n_wp + 3]
    budgets = [cost[starts[k], ends[k]] + rng.uniform(5.0, 15.0) for k in range(2)]
    return cost, scores, starts, ends, budgets


def _best_path_costs(cost, wps, start, end):
    """Held-Karp: cheapest start -> (all of subset) -> end cost for every subset mask."""
    n = len(wps)
    full = 1 << n
    dp = np.full((full, n), np.inf)
    for i, w in enumerate(wps):
        dp[1 << i, i] = cost[start, w]
    for mask in range(full):
        for i in range(n):
            if not mask >> i & 1 or not np.isfinite(dp[mask, i]):
                continue
            for j in range(n):
                if mask >> j & 1:
                    continue
                c = dp[mask, i] + cost[wps[i], wps[j]]
                if c < dp[mask | 1 << j, j]:
                    dp[mask | 1 << j, j] = c
    best = np.full(full, np.inf)
    best[0] = cost[start, end]
    for mask in range(1, full):
        best[mask] = min(dp[mask, i] + cost[wps[i], end] for i in range(n) if mask >> i & 1)
    return best


def _brute_force_optimum(cost, scores, starts, ends, budgets, n_wp):
    """Exact optimum over disjoint subsets for two vehicles (independent of the solver)."""
    wps = list(range(n_wp))
    full = 1 << n_wp
    sub_score = np.array([sum(scores[w] for w in wps if mask >> w & 1) for mask in range(full)])
    feas = []
    for k in range(2):
        # 1e-9 margin: the brute force sums in another order than the routes are costed
        c = _best_path_costs(cost, wps, starts[k], ends[k])
        feas.append(np.flatnonzero(c <= budgets[k] - 1e-9))
    best = 0.0
    for a in feas[0]:
        for b in feas[1]:
            if a & b == 0:
                best = max(best, sub_score[a] + sub_score[b])
    return best


def _check_routes(sol, cost, scores, starts, ends, budgets):
    seen = set()
    for k, r in enumerate(sol.routes):
        assert r[0] == starts[k] and r[-1] == ends[k]
        assert route_cost(cost, r) <= budgets[k]
        assert sol.route_costs[k] == route_cost(cost, r)
        for v in r[1:-1]:
            assert v not in seen and v not in starts and v not in ends
            seen.add(v)
    assert sol.score == sum(scores[v] for v in seen)


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("asymmetric", [False, True])
def test_ils_finds_brute_force_optimum(seed, asymmetric):
    """On 9-waypoint two-vehicle problems (own starts, ends, budgets) the ILS is optimal."""
    n_wp = 9
    prob = _random_problem(seed, n_wp, asymmetric=asymmetric)
    opt = _brute_force_optimum(*prob, n_wp)
    sol = solve_team_orienteering(*prob, max_iterations=300, time_limit_s=30.0, seed=seed)
    _check_routes(sol, *prob)
    assert sol.score >= opt


@settings(deadline=None, max_examples=15)
@given(seed=st.integers(0, 10_000), n_wp=st.integers(0, 14), asym=st.booleans())
def test_routes_within_budget(seed, n_wp, asym):
    """Greedy and ILS routes stay within budget, visit waypoints once; ILS >= greedy."""
    prob = _random_problem(seed, n_wp, asymmetric=asym)
    g = greedy_team_orienteering(*prob)
    s = solve_team_orienteering(*prob, max_iterations=50, seed=seed)
    _check_routes(g, *prob)
    _check_routes(s, *prob)
    assert g.method is Method.GREEDY and s.method is Method.ILS
    assert s.score >= g.score


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_deterministic_for_a_seed(workers):
    """Same seed, workers and iteration budget give the same valid routes; every worker
    runs the whole budget."""
    prob = _random_problem(7, 30, asymmetric=True)
    kw = {"max_iterations": 200, "time_limit_s": 60.0, "seed": 5, "workers": workers}
    a = solve_team_orienteering(*prob, **kw)
    b = solve_team_orienteering(*prob, **kw)
    _check_routes(a, *prob)
    assert a.routes == b.routes and a.iterations == b.iterations == 200 * workers


def test_two_workers_keep_the_single_worker_search():
    """Worker 0 of two is the search of workers=1 (same start, same stream; no recombination
    round before pool_every iterations), so under an iteration budget two workers never
    score less; the seed changes the result."""
    prob = _random_problem(8, 80, asymmetric=False)
    kw = {"max_iterations": 60, "time_limit_s": 60.0}
    one = solve_team_orienteering(*prob, workers=1, seed=2, **kw)
    two = solve_team_orienteering(*prob, workers=2, seed=2, **kw)
    _check_routes(two, *prob)
    assert two.score >= one.score
    runs = {tuple(map(tuple, solve_team_orienteering(*prob, workers=1, seed=s, **kw).routes))
            for s in range(4)}
    assert len(runs) > 1


@pytest.mark.parametrize("workers", [0, -1, 1.5, True, "2"])
def test_bad_workers_names_the_field(workers):
    """workers other than an integer >= 1 (or None) raises InputError naming it."""
    prob = _random_problem(1, 5, asymmetric=False)
    with pytest.raises(InputError, match="workers"):
        solve_team_orienteering(*prob, workers=workers)


def test_stall_stop_is_deterministic():
    """A stall count ends the search early, at the same iteration with the same routes."""
    prob = _random_problem(11, 25, asymmetric=False)
    kw = {"max_iterations": 10**6, "stall_iterations": 100, "time_limit_s": 60.0, "seed": 3}
    a = solve_team_orienteering(*prob, **kw, workers=2)
    b = solve_team_orienteering(*prob, **kw, workers=2)
    assert a.routes == b.routes and a.iterations == b.iterations < 10**6
    # the stall check is per iteration, so one worker stops at exactly a stall after its
    # last best-score rise, whatever the size of the compiled calls
    one = solve_team_orienteering(*prob, **kw, workers=1)
    assert one.iterations >= 100 and one.iterations != 10**6


def test_more_iterations_never_lower_the_score():
    """Past the default budget the search runs new annealing cycles; the best never drops."""
    prob = _random_problem(4, 20, asymmetric=True)
    short = solve_team_orienteering(*prob, max_iterations=DEFAULT_ITERATIONS, time_limit_s=60.0,
                                    workers=1)
    long = solve_team_orienteering(*prob, max_iterations=DEFAULT_ITERATIONS + 600,
                                   time_limit_s=60.0, workers=1)
    _check_routes(long, *prob)
    assert long.iterations == DEFAULT_ITERATIONS + 600
    assert long.score >= short.score


def test_bad_stall_count_names_the_field():
    """stall_iterations below 1 raises InputError naming it."""
    prob = _random_problem(1, 5, asymmetric=False)
    with pytest.raises(InputError, match="stall_iterations"):
        solve_team_orienteering(*prob, stall_iterations=0)


def test_shared_depot_round_trip():
    """Vehicles sharing one base (start == end) return to it; the base is never a waypoint."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    cost = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    scores = np.array([100.0, 1.0, 1.0, 1.0, 1.0])
    sol = solve_team_orienteering(cost, scores, [0, 0], [0, 0], [2.0, 2.0], max_iterations=20)
    assert sol.score == 2.0
    assert all(r[0] == 0 and r[-1] == 0 and len(r) == 3 for r in sol.routes)


def test_unreachable_end_raises_or_idles():
    """A budget shorter than start-to-end raises InfeasibleError, or idles the vehicle."""
    cost = np.array([[0.0, 1.0, 5.0], [1.0, 0.0, 5.0], [5.0, 5.0, 0.0]])
    scores = np.array([0.0, 3.0, 0.0])
    with pytest.raises(InfeasibleError, match=r"budgets\[1\]"):
        solve_team_orienteering(cost, scores, [0, 0], [2, 2], [20.0, 4.0])
    sol = solve_team_orienteering(cost, scores, [0, 0], [2, 2], [20.0, 4.0],
                                  skip_unreachable=True, max_iterations=10)
    assert sol.routes[1] == [] and sol.score == 3.0 and sol.route_costs[1] == 0.0


def test_budget_exactly_met_is_feasible():
    """A route costing exactly its budget is kept (no slack either way)."""
    cost = np.array([[0.0, 0.5, 1.0], [0.5, 0.0, 0.5], [1.0, 0.5, 0.0]])
    scores = np.array([0.0, 1.0, 0.0])
    for method in Method:
        sol = solve_team_orienteering(cost, scores, [0], [2], [1.0], method=method)
        assert sol.routes == [[0, 1, 2]] and sol.route_costs == [1.0]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"cost": np.ones((3, 2))}, "cost"),
        ({"cost": np.array([[0.0, np.nan, 1], [1, 0, 1], [1, 1, 0]])}, r"cost\[0, 1\]"),
        ({"scores": np.array([0.0, -1.0, 0.0])}, r"scores\[1\]"),
        ({"starts": [3]}, r"starts\[0\]"),
        ({"ends": [0, 2]}, "ends"),
        ({"budgets": [np.inf]}, r"budgets\[0\]"),
    ],
)
def test_bad_input_names_the_field(kwargs, field):
    """Malformed arrays raise InputError naming the field."""
    base = {
        "cost": np.ones((3, 3)) - np.eye(3),
        "scores": np.array([0.0, 1.0, 0.0]),
        "starts": [0],
        "ends": [2],
        "budgets": [5.0],
    }
    base.update(kwargs)
    with pytest.raises(InputError, match=field):
        solve_team_orienteering(**base)


def test_greedy_matches_hand_trace():
    """The greedy moves to the best score/cost waypoint still able to reach the end."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [0.0, 4.0], [4.0, 0.0]])
    cost = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    scores = np.array([0.0, 1.0, 5.0, 50.0, 0.0])
    # from 0: 3 is out of reach (4 + 5.66 > 9); ratios 1/1 and 5/3 -> 2; then 1 (2 + 3 more)
    sol = greedy_team_orienteering(cost, scores, [0], [4], [9.0])
    assert sol.routes == [[0, 2, 1, 4]]
    assert sol.score == 6.0 and sol.route_costs == [8.0]


def _move_state(seed: int, n_wp: int = 30, m: int = 3):
    """A shared-depot problem and the greedy's routes as the numba state (R, L, rc, wh)."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0.0, 10.0, size=(n_wp + 2, 2))
    cost = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    scores = rng.integers(1, 10, size=n_wp + 2).astype(float)
    scores[[0, n_wp + 1]] = 0.0
    budgets = np.full(m, cost[0, n_wp + 1] + 12.0)
    g = greedy_team_orienteering(cost, scores, [0] * m, [n_wp + 1] * m, budgets)
    cap = n_wp + 2
    R = np.zeros((m, cap), dtype=np.int64)
    L = np.array([len(r) for r in g.routes], dtype=np.int64)
    wh = np.full(n_wp + 2, -1, dtype=np.int64)
    for k, r in enumerate(g.routes):
        R[k, : len(r)] = r
        wh[r[1:-1]] = k
    rc = np.array(g.route_costs)
    wps = np.arange(1, n_wp + 1, dtype=np.int64)
    return cost, scores, budgets, wps, R, L, rc, wh


def _apply_move(name, seed):
    """Run one segment move on the greedy state; return (applied, state, state before)."""
    cost, scores, budgets, wps, R, L, rc, wh = _move_state(seed)
    before = (R.copy(), L.copy(), rc.copy(), wh.copy())
    cap = R.shape[1]
    f1, f2 = np.empty(cap + 1), np.empty(cap + 1)
    s1, s2 = np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64)
    if name == "two_opt_star":
        ok = orienteering._two_opt_star(cost, budgets, R, L, rc, wh, f1, f2, s1, s2)
    elif name == "cross_exchange":
        ok = orienteering._cross_exchange(cost, budgets, R, L, rc, wh, f1, f2, s1, s2, 3)
    else:
        ok = orienteering._eject_insert(cost, scores, budgets, wps, R, L, rc, wh, s1, s2)
    return ok, (cost, scores, budgets, R, L, rc, wh), before


def _routes_of(R, L):
    return [list(R[k, : L[k]]) for k in range(R.shape[0])]


@pytest.mark.parametrize("name", ["two_opt_star", "cross_exchange", "eject_insert"])
def test_segment_moves_keep_budgets_and_score(name):
    """Each inter-route move keeps routes within budget, never lowers the score, and (the
    cost moves) lowers the summed cost; it applies on some seeds and is deterministic."""
    applied = 0
    for seed in range(12):
        ok, (cost, scores, budgets, R, L, rc, wh), (R0, L0, rc0, wh0) = _apply_move(name, seed)
        again = _apply_move(name, seed)
        assert again[0] == ok and _routes_of(*again[1][3:5]) == _routes_of(R, L)
        routes, old = _routes_of(R, L), _routes_of(R0, L0)
        seen = [v for r in routes for v in r[1:-1]]
        assert len(seen) == len(set(seen))
        for k, r in enumerate(routes):
            assert r[0] == 0 and r[-1] == cost.shape[0] - 1
            assert route_cost(cost, r) <= budgets[k] and rc[k] == route_cost(cost, r)
            assert all(wh[v] == k for v in r[1:-1])
        gain = sum(scores[v] for v in seen) - sum(scores[v] for r in old for v in r[1:-1])
        if not ok:
            assert routes == old
            continue
        applied += 1
        if name == "eject_insert":
            assert gain > 0.0 and len(seen) == sum(len(r) - 2 for r in old) + 1
        else:
            assert gain == 0.0 and rc.sum() < rc0.sum()
    assert applied >= 3


def _brute_pack(bits, score, cls, count):
    """Best node-disjoint team by enumeration of all column subsets (independent check)."""
    n = len(score)
    best = 0.0
    for mask in range(1 << n):
        cols = [i for i in range(n) if mask >> i & 1]
        if any(sum(cls[i] == c for i in cols) > count[c] for c in range(len(count))):
            continue
        used = 0
        ok = True
        for i in cols:
            if used & bits[i]:
                ok = False
                break
            used |= bits[i]
        if ok:
            best = max(best, sum(score[i] for i in cols))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_route_packing_matches_enumeration(seed):
    """The set packing over pooled routes finds the best node-disjoint team within the class
    counts (checked against enumerating every subset of 14 random routes)."""
    rng = np.random.default_rng(seed)
    n_col, n_wp = 14, 70  # bitsets of two words
    sets = [rng.choice(n_wp, size=rng.integers(1, 12), replace=False) for _ in range(n_col)]
    score = np.array([float(len(s)) + rng.integers(0, 3) for s in sets])
    order = np.argsort(-score, kind="stable")
    sets = [sets[i] for i in order]
    score = score[order]
    cls = rng.integers(0, 2, n_col)
    count = np.array([2, 1])
    bits = np.zeros((n_col, 2), dtype=np.uint64)
    masks = []
    for i, s in enumerate(sets):
        for u in s:
            bits[i, u >> 6] |= np.uint64(1) << np.uint64(u & 63)
        masks.append(sum(1 << int(u) for u in s))
    cols, val = orienteering._pack_routes(bits, score, cls, count, 0.0, 10**9)
    assert val == _brute_pack(masks, score, cls, count)
    chosen = cols[cols >= 0]
    assert score[chosen].sum() == val
    assert len(set().union(*(set(sets[i]) for i in chosen))) == sum(len(sets[i]) for i in chosen)
    # only teams above the lower bound count
    _, none = orienteering._pack_routes(bits, score, cls, count, val, 10**9)
    assert none == val


def test_route_pool_keeps_the_cheapest_order_of_a_node_set():
    """The pool stores a node set once per vehicle class, in its cheapest order seen."""
    n = 6
    R = np.array([[0, 1, 2, 3, 5, 0], [0, 1, 2, 3, 5, 0]], dtype=np.int64)
    L = np.array([5, 5])
    rc = np.array([4.0, 3.0])
    pool = np.zeros((8, R.shape[1] + 2), dtype=np.int64)
    pool_cost = np.zeros(8)
    hashes = np.zeros(16 + 8 + 1, dtype=np.uint64)
    keys = np.arange(1, n + 1, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15)
    vclass = np.array([0, 0])
    orienteering._pool_add(pool, pool_cost, hashes, keys, vclass, R, L, rc, 0)
    R[1, 1:4] = [3, 1, 2]  # the same nodes in another order, cheaper
    orienteering._pool_add(pool, pool_cost, hashes, keys, vclass, R, L, rc, 1)
    assert hashes[-1] == 1 and pool_cost[0] == 3.0
    assert list(pool[0, 2:7]) == [0, 3, 1, 2, 5]
    vclass[1] = 1  # another class: a row of its own
    orienteering._pool_add(pool, pool_cost, hashes, keys, vclass, R, L, rc, 1)
    assert hashes[-1] == 2


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_exchange_tails_keeps_ends_and_visits(data):
    """The perturbation's tail exchange swaps R1[i:-1] and R2[j:-1], each route keeping its own
    start and end (vehicles may differ), and moves no visit out of the team."""
    n_wp = data.draw(st.integers(0, 12))
    order = data.draw(st.permutations(range(n_wp)))
    cut = data.draw(st.integers(0, n_wp))
    # depots n_wp..n_wp+3: vehicle 0 from n_wp to n_wp+1, vehicle 1 from n_wp+2 to n_wp+3
    old = [[n_wp, *order[:cut], n_wp + 1], [n_wp + 2, *order[cut:], n_wp + 3]]
    cap = data.draw(st.integers(max(map(len, old)), n_wp + 2))
    R = np.zeros((2, cap), dtype=np.int64)
    L = np.array([len(r) for r in old], dtype=np.int64)
    wh = np.full(n_wp + 4, -1, dtype=np.int64)
    for k, r in enumerate(old):
        R[k, : len(r)] = r
        wh[r[1:-1]] = k
    i = data.draw(st.integers(1, len(old[0]) - 1))
    j = data.draw(st.integers(1, len(old[1]) - 1))
    want = [old[0][:i] + old[1][j:-1] + old[0][-1:], old[1][:j] + old[0][i:-1] + old[1][-1:]]
    ok = orienteering._exchange_tails(R, L, wh, 0, 1, i, j)
    routes = _routes_of(R, L)
    assert ok == (max(map(len, want)) <= cap)
    assert routes == (want if ok else old)
    for k, r in enumerate(routes):
        assert all(wh[v] == k for v in r[1:-1])
    assert sorted(v for r in routes for v in r[1:-1]) == list(range(n_wp))


def test_time_limit_starts_after_the_kernels_load(monkeypatch):
    """The first ILS call of a process loads (or compiles) numba's kernels before the time
    limit's clock starts: a load that takes longer than the limit leaves the search whole,
    and the reported seconds include it."""
    from aerospline import warmup

    clock = [0.0]
    monkeypatch.setattr(warmup, "_warm", {})  # this process has not warmed the team group
    real_warm_up = orienteering.solve.warm_up_kernels

    def slow_warm_up():
        real_warm_up()
        clock[0] += 100.0  # a cold compile, longer than the limit below

    monkeypatch.setattr(orienteering.solve, "warm_up_kernels", slow_warm_up)
    cost, scores, starts, ends, budgets = _random_problem(3, 12, asymmetric=False)
    stop = StoppingCriterion(time_limit_s=1.0, max_iterations=300, clock=lambda: clock[0])
    sol = solve_team_orienteering(cost, scores, starts, ends, budgets, stop=stop, workers=1)
    assert sol.iterations == 300  # the frozen clock never reaches the deadline after the load
    assert sol.stop_reason is StopReason.ITERATIONS
    assert sol.seconds == 100.0
    assert "team" in warmup._warm


def test_stopping_criterion_names_the_limit_that_ends_the_search():
    """Each of the three limits ends the search and is named as its reason; a clock that
    passes the limit during the search ends it before the iteration budget."""
    cost, scores, starts, ends, budgets = _random_problem(3, 14, asymmetric=True)
    by_iterations = solve_team_orienteering(cost, scores, starts, ends, budgets,
                                            max_iterations=50, time_limit_s=60.0, workers=1)
    assert by_iterations.stop_reason is StopReason.ITERATIONS
    assert by_iterations.iterations == 50
    by_stall = solve_team_orienteering(cost, scores, starts, ends, budgets, workers=1,
                                       max_iterations=10**6, stall_iterations=5,
                                       time_limit_s=60.0)
    assert by_stall.stop_reason is StopReason.NO_IMPROVEMENT
    assert by_stall.iterations < 10**6
    clock = [0.0]

    def ticking():  # every reading of the clock is 0.1 s later
        clock[0] += 0.1
        return clock[0]

    stop = StoppingCriterion(time_limit_s=2.0, max_iterations=5000, clock=ticking)
    by_time = solve_team_orienteering(cost, scores, starts, ends, budgets, stop=stop, workers=1)
    assert by_time.stop_reason is StopReason.TIME
    assert by_time.iterations < 5000
    assert stop.elapsed_s() >= 2.0 * (1.0 - orienteering._TUNING["pack_share"])


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"time_limit_s": 0.0}, "time_limit_s"),
    ({"time_limit_s": math.nan}, "time_limit_s"),
    ({"max_iterations": -1}, "max_iterations"),
    ({"max_iterations": 1.5}, "max_iterations"),
    ({"no_improvement_iterations": 0}, "stall_iterations"),
])
def test_stopping_criterion_checks_its_limits(kwargs, field):
    """A bad limit names its field once, at construction."""
    with pytest.raises(InputError, match=f"^{field}: "):
        StoppingCriterion(**kwargs)


def test_stop_and_limits_together_are_refused():
    """A criterion and loose limits in the same call would contradict each other."""
    cost, scores, starts, ends, budgets = _random_problem(2, 6, asymmetric=False)
    with pytest.raises(InputError, match="^stop: .*max_iterations"):
        solve_team_orienteering(cost, scores, starts, ends, budgets, max_iterations=5,
                                stop=StoppingCriterion())


def test_route_cost_is_the_kernels_route_cost():
    """The public route cost and the kernels' exact cost of a route are one function."""
    from aerospline.planning.orienteering import moves

    rng = np.random.default_rng(3)
    cost = rng.uniform(0.0, 1e5, (9, 9))
    route = [0, 4, 2, 7, 1, 8]
    R = np.zeros((2, 12), dtype=np.int64)
    R[1, :6] = route
    L = np.array([0, 6], dtype=np.int64)
    want = 0.0
    for a, b in zip(route[:-1], route[1:], strict=True):
        want += cost[a, b]
    assert orienteering.route_cost(cost, route) == want
    assert moves._exact_cost(cost, R, L, 1) == want
    assert moves._exact_cost(cost, R, L, 0) == 0.0
