"""numba kernels of the ILS: random numbers, route edits, local-search moves, perturbation."""

from __future__ import annotations

import numpy as np
from numba import njit

from aerospline.planning.orienteering.problem import _IMPROVE_EPS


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
    """Best-ratio insertion until nothing fits (docs/background.md §4, move 1).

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
    """Ruin part of the solution (docs/background.md §4 move 4, with random, related and worst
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
