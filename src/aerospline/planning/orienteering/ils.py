"""The iterated local search: its compiled loop and the workers that drive it."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from numba import njit

from aerospline.errors import InputError
from aerospline.planning.orienteering.moves import (
    _copy_state,
    _insert_greedy,
    _local_opt,
    _perturb,
    _rand,
    _refresh_costs,
    _score,
    _scratch,
    _total,
)
from aerospline.planning.orienteering.pool import _pool_add
from aerospline.planning.orienteering.problem import _TUNING
from aerospline.planning.orienteering.stop import StoppingCriterion, StopReason

# Slots of the loop-state array ``ctl`` (float64) that :func:`_ils_run` keeps across calls.
#: Iterations run so far.
CTL_ITERATION = 0
#: Iterations since the best solution last improved (score, or cost at equal score); a
#: restart from the best follows after ``restart factor x waypoints`` of them.
CTL_IDLE = 1
#: Shake position and length of the next shake (docs/background.md §4).
CTL_SHAKE_POS = 2
CTL_SHAKE_LEN = 3
#: Score of the current and of the best solution.
CTL_CURRENT = 4
CTL_BEST = 5
#: Annealing temperature scale (score units).
CTL_TEMPERATURE = 6
#: Restart factor (idle iterations per waypoint before a restart).
CTL_RESTART = 7
#: Largest fraction of the visits a removal takes out.
CTL_REMOVAL = 8
#: Length of one annealing cycle, iterations.
CTL_CYCLE = 9
#: Iteration of the last rise of the best score (the no-improvement limit counts from it).
CTL_LAST_RISE = 10
#: Bits of the inter-route segment moves the local search uses (see ``problem._MOVES``).
CTL_MOVES = 11
#: Number of slots.
CTL_SIZE = 12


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
    search is split into calls. ``ctl`` holds the loop state across calls, its slots named by
    the ``CTL_*`` constants of this module.
    """
    n = cost.shape[0]
    fw, bw, s1, s2 = _scratch(R.shape[1])
    allowed_all = np.ones(n, dtype=np.bool_)
    removed = np.zeros(n, dtype=np.bool_)
    notremoved = np.ones(n, dtype=np.bool_)
    Rc = R.copy()
    Lc = L.copy()
    rcc = rc.copy()
    whc = wh.copy()
    n_wps = wps.shape[0]
    restart_after = max(200, int(ctl[CTL_RESTART] * n_wps))
    cycle = max(1.0, ctl[CTL_CYCLE])
    done = 0
    for _ in range(n_iter):
        if ctl[CTL_ITERATION] - ctl[CTL_LAST_RISE] >= stall:
            break
        it = int(ctl[CTL_ITERATION])
        if it > 0 and it % int(cycle) == 0:
            # a new annealing cycle starts from the best solution
            _copy_state(Rb, Lb, rcb, whb, R, L, rc, wh)
            ctl[CTL_CURRENT] = ctl[CTL_BEST]
            ctl[CTL_IDLE] = 0
        _copy_state(R, L, rc, wh, Rc, Lc, rcc, whc)
        _perturb(cost, scores, wps, Rc, Lc, rcc, whc, removed, rng, int(ctl[CTL_SHAKE_POS]),
                 int(ctl[CTL_SHAKE_LEN]), ctl[CTL_REMOVAL])
        _refresh_costs(cost, budgets, Rc, Lc, rcc, whc)
        for i in range(n):
            notremoved[i] = not removed[i]
        noise = 0.5 * _rand(rng)
        power = 1.0 if _rand(rng) < 0.5 else 2.0
        _insert_greedy(cost, scores, budgets, wps, notremoved, Rc, Lc, rcc, whc, noise, power, rng)
        _local_opt(cost, scores, budgets, wps, allowed_all, Rc, Lc, rcc, whc, fw, bw, s1, s2,
                   int(ctl[CTL_MOVES]))
        sc = _score(scores, Rc, Lc)
        if sc >= pool_frac * ctl[CTL_BEST]:
            for k in range(Rc.shape[0]):
                if Lc[k] > 2:
                    _pool_add(pool, pool_cost, hashes, keys, vclass, Rc, Lc, rcc, k)
        cur = ctl[CTL_CURRENT]
        # annealing cycles of ctl[CTL_CYCLE] iterations (one spans the whole default budget)
        frac = (it % cycle) / cycle
        temp = ctl[CTL_TEMPERATURE] * max(0.0, 1.0 - frac)
        accept = sc >= cur
        if not accept and temp > 0.0:
            accept = _rand(rng) < np.exp((sc - cur) / temp)
        if accept:
            _copy_state(Rc, Lc, rcc, whc, R, L, rc, wh)
            ctl[CTL_CURRENT] = sc
        # shake schedule (§4.3): R <- R + S, S <- S + 1, reset S when large
        ctl[CTL_SHAKE_POS] += ctl[CTL_SHAKE_LEN]
        ctl[CTL_SHAKE_LEN] += 1
        if ctl[CTL_SHAKE_LEN] > max(2.0, n_wps / (3.0 * R.shape[0])):
            ctl[CTL_SHAKE_LEN] = 1
        better = sc > ctl[CTL_BEST] or (
            sc == ctl[CTL_BEST] and _total(rcc, Lc) < _total(rcb, Lb) - 1e-9)
        if better:
            if sc > ctl[CTL_BEST]:
                ctl[CTL_IDLE] = 0
                ctl[CTL_LAST_RISE] = it
            _copy_state(Rc, Lc, rcc, whc, Rb, Lb, rcb, whb)
            ctl[CTL_BEST] = sc
        else:
            ctl[CTL_IDLE] += 1
        if ctl[CTL_IDLE] >= restart_after:
            _copy_state(Rb, Lb, rcb, whb, R, L, rc, wh)
            ctl[CTL_CURRENT] = ctl[CTL_BEST]
            ctl[CTL_IDLE] = 0
        ctl[CTL_ITERATION] += 1
        done += 1
    return done


#: Worker j draws from the random stream of ``seed + j * _WORKER_SEED_STEP``: worker 0 keeps
#: the stream of ``seed``, and as the step is odd the workers' seeds differ modulo 2**64.
_WORKER_SEED_STEP = 0x632BE59BD9B4E019

#: Wall-clock time one compiled ILS call aims at, s. The Python loop between calls holds the
#: GIL; at this length it costs the other workers nothing, and the time limit is overrun by
#: at most about one call.
_CHUNK_TARGET_S = 0.01

# Parallel workers: independent searches; the variants measured are in bench/README.md.


@dataclass
class _Search:
    """One ILS worker: current state (R, L, rc, wh), best state (Rb, ...), loop state ``ctl``
    (slots ``CTL_*``), random state ``rng``, the iterations it has run and why it stopped."""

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
    stopped: StopReason | None = None

    def pooled(self):
        """The filled part of the route pool (layout: :func:`_pool_add`): rows, their costs
        and their node-set hashes."""
        P = self.pool.shape[0]
        H = self.hashes.size - P - 1
        k = int(self.hashes[H + P])
        return self.pool[:k], self.pool_cost[:k], self.hashes[H:H + k]

    def since_improvement(self) -> int:
        """Iterations since the best score last rose."""
        return int(self.ctl[CTL_ITERATION] - self.ctl[CTL_LAST_RISE])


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
    ctl = np.zeros(CTL_SIZE)
    ctl[CTL_SHAKE_LEN] = 1.0
    ctl[CTL_CURRENT] = ctl[CTL_BEST] = sc0
    ctl[CTL_TEMPERATURE] = _TUNING["temperature"] * mean_score
    ctl[CTL_RESTART] = _TUNING["restart_factor"]
    ctl[CTL_REMOVAL] = _TUNING["removal_frac"]
    ctl[CTL_CYCLE] = cycle
    ctl[CTL_MOVES] = float(moves)
    return _Search(R, L, rc, wh, R.copy(), L.copy(), rc.copy(), wh.copy(), ctl,
                   _rng_state(seed), pool, pool_cost, hashes)


def _run_search(cost, scores, budgets, wps, keys, vclass, s: _Search, until: int,
                stop: StoppingCriterion, share: float) -> bool:
    """Advance one worker to ``until`` iterations unless ``stop`` ends it first (``share`` of
    its time limit is the workers'); compiled calls of about :data:`_CHUNK_TARGET_S`. Returns
    True once the worker is finished, with the reason in ``s.stopped``."""
    chunk = 10
    while s.iterations < until:
        s.stopped = stop.reason(iterations=s.iterations,
                                since_improvement=s.since_improvement(), share=share)
        if s.stopped is not None:
            return True
        step = min(chunk, until - s.iterations)
        t = stop.clock()
        got = _ils_run(cost, scores, budgets, wps, s.R, s.L, s.rc, s.wh, s.Rb, s.Lb, s.rcb,
                       s.whb, s.ctl, s.rng, step, stop.stall, s.pool, s.pool_cost, s.hashes,
                       keys, vclass, _TUNING["pool_frac"])
        now = stop.clock()
        s.iterations += got
        if got < step:  # the compiled loop's own no-improvement stop
            s.stopped = StopReason.NO_IMPROVEMENT
            return True
        if stop.time_up(share=share):
            s.stopped = StopReason.TIME
            return True
        per_iter = max((now - t) / got, 1e-7)
        fit = min(_CHUNK_TARGET_S, share * stop.time_limit_s - stop.elapsed_s()) / per_iter
        chunk = max(1, min(2 * chunk, int(fit)))
    if s.iterations >= stop.iterations:
        s.stopped = StopReason.ITERATIONS
        return True
    return False


def _adopt(s: _Search, state, score: float) -> None:
    """Make ``state`` (R, L, rc, wh) the worker's current and best solution."""
    for dst, src in zip((s.R, s.L, s.rc, s.wh), state, strict=True):
        dst[...] = src
    for dst, src in zip((s.Rb, s.Lb, s.rcb, s.whb), state, strict=True):
        dst[...] = src
    s.ctl[CTL_CURRENT] = s.ctl[CTL_BEST] = score
    s.ctl[CTL_IDLE] = 0.0
    s.ctl[CTL_LAST_RISE] = s.ctl[CTL_ITERATION]


def _check_workers(workers) -> int:
    if workers is None:
        return min(2, os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InputError(f"workers: must be an integer >= 1 or None, got {workers!r}")
    return int(workers)
