"""The iterated local search: its compiled loop and the workers that drive it."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from numba import njit

from aerospline.errors import InputError
from aerospline.planning.orienteering import problem as _problem
from aerospline.planning.orienteering.moves import (
    _insert_greedy,
    _local_opt,
    _perturb,
    _rand,
    _refresh_costs,
    _score,
    _total,
)
from aerospline.planning.orienteering.pool import _pool_add
from aerospline.planning.orienteering.problem import _TUNING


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


#: Default ILS iteration budget of each worker; about 3 s on the largest Chao instances.
DEFAULT_ITERATIONS = 5000

#: Worker j draws from the random stream of ``seed + j * _WORKER_SEED_STEP``: worker 0 keeps
#: the stream of ``seed``, and as the step is odd the workers' seeds differ modulo 2**64.
_WORKER_SEED_STEP = 0x632BE59BD9B4E019

#: Wall-clock time one compiled ILS call aims at, s. The Python loop between calls holds the
#: GIL; at this length it costs the other workers nothing, and the time limit is overrun by
#: at most about one call.
_CHUNK_TARGET_S = 0.01

# Parallel workers: independent searches; the variants measured are in bench/README.md.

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
        t = _problem._clock()
        got = _ils_run(cost, scores, budgets, wps, s.R, s.L, s.rc, s.wh, s.Rb, s.Lb, s.rcb,
                       s.whb, s.ctl, s.rng, step, stall, s.pool, s.pool_cost, s.hashes, keys,
                       vclass, _TUNING["pool_frac"])
        now = _problem._clock()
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
