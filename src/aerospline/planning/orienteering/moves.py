"""numba kernels of the ILS: random numbers, route edits, local-search moves, perturbation.

A search state is four arrays: ``R`` (m, cap) the node indices of each route (start ... end),
``L`` (m,) each route's length in nodes (0 for an idle vehicle), ``rc`` (m,) each route's
exact cost (:func:`~aerospline.planning.orienteering.problem.path_cost`) and ``wh`` (n,) the
route holding each node, or -1.

Constants handed to another kernel are typed (``np.int64(-1)``, ``np.bool_(True)``), also
where they start a variable: numba compiles a called kernel for the literal type of a plain
constant (``Literal[int](-1)``, ``Literal[bool](True)``), even for one only seen while typing a
loop, so each plain constant would cost the callee another compile.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from aerospline.planning.orienteering.problem import _IMPROVE_EPS, path_cost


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
    """Exact cost of route k (:func:`path_cost` of its nodes)."""
    return path_cost(cost, R[k, : L[k]])


@njit(cache=True, nogil=True)
def _detour(cost, a, u, b):
    """Cost added by visiting u between a and b (saved by leaving it out)."""
    return cost[a, u] + cost[u, b] - cost[a, b]


@njit(cache=True, nogil=True)
def _scratch(cap):
    """Work arrays of the local search for routes of ``cap`` nodes: two prefix-sum arrays
    and two saved-route arrays."""
    return (np.empty(cap + 1), np.empty(cap + 1), np.empty(cap, dtype=np.int64),
            np.empty(cap, dtype=np.int64))


@njit(cache=True, nogil=True)
def _copy_state(R, L, rc, wh, R2, L2, rc2, wh2):
    """Copy the state (R, L, rc, wh) into (R2, L2, rc2, wh2)."""
    for k in range(R.shape[0]):
        for i in range(R.shape[1]):
            R2[k, i] = R[k, i]
        L2[k] = L[k]
        rc2[k] = rc[k]
    for u in range(wh.size):
        wh2[u] = wh[u]


@njit(cache=True, nogil=True)
def _save(R, L, k, saved):
    """Copy route k into ``saved``; returns its length."""
    n = L[k]
    for i in range(n):
        saved[i] = R[k, i]
    return n


@njit(cache=True, nogil=True)
def _restore(R, L, k, saved, n):
    """Put back route k from ``saved`` (``n`` nodes, as :func:`_save` gave)."""
    for i in range(n):
        R[k, i] = saved[i]
    L[k] = n


@njit(cache=True, nogil=True)
def _splice(R, k, w, src, lo, hi):
    """Write src[lo:hi] into route k from position w on; returns the position after it."""
    for q in range(lo, hi):
        R[k, w] = src[q]
        w += 1
    return w


@njit(cache=True, nogil=True)
def _reverse(R, k, lo, hi):
    """Reverse R[k, lo..hi] (both included) in place."""
    while lo < hi:
        t = R[k, lo]
        R[k, lo] = R[k, hi]
        R[k, hi] = t
        lo += 1
        hi -= 1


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
def _commit(cost, budgets, R, L, rc, k, saved, saved_len, improving):
    """Recompute route k exactly; undo the change (restore ``saved``) if it breaks the budget
    or, if ``improving``, unless the exact cost really drops.

    Cost-reducing moves estimate their gain from prefix sums; with large arc costs those carry
    rounding errors above ``_IMPROVE_EPS``, and a move of zero true gain accepted on such an
    estimate can cycle with its inverse forever.
    """
    c = _exact_cost(cost, R, L, k)
    if c <= budgets[k] and (not improving or c < rc[k] - _IMPROVE_EPS):
        rc[k] = c
        return True
    _restore(R, L, k, saved, saved_len)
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
        bu = np.int64(-1)
        bk = np.int64(-1)
        bp = np.int64(-1)
        for u in wps:
            if wh[u] >= 0 or not allowed[u] or blocked[u]:
                continue
            su = scores[u] ** power
            for k in range(m):
                if L[k] == 0:
                    continue
                slack = budgets[k] - rc[k]
                for p in range(1, L[k]):
                    d = _detour(cost, R[k, p - 1], u, R[k, p])
                    if d <= slack:
                        r = su / (d + 1e-9)
                        if noise > 0.0:
                            r *= 1.0 + noise * _rand(rng)
                        if r > best_r:
                            best_r = r
                            bu, bk, bp = u, k, p
        if bu < 0:
            return count
        n_saved = _save(R, L, bk, saved)
        _insert_at(R, L, bk, bp, bu)
        if _commit(cost, budgets, R, L, rc, bk, saved, n_saved, np.bool_(False)):
            wh[bu] = bk
            count += 1
        else:
            blocked[bu] = True


@njit(cache=True, nogil=True)
def _two_opt_step(cost, budgets, R, L, rc, k, fw, bw, saved):
    """Apply the first improving 2-opt move of route k (segment reversal costed in both
    directions, so asymmetric costs are safe); returns True if one was applied."""
    n = L[k]
    if n < 4:
        return False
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
                _save(R, L, k, saved)
                _reverse(R, k, i, j)
                if _commit(cost, budgets, R, L, rc, k, saved, n, np.bool_(True)):
                    return True
    return False


@njit(cache=True, nogil=True)
def _two_opt(cost, budgets, R, L, rc, k, fw, bw, saved):
    """Intra-route 2-opt, first improvement, until no move improves route k."""
    improved = False
    while _two_opt_step(cost, budgets, R, L, rc, k, fw, bw, saved):
        improved = True
    return improved


@njit(cache=True, nogil=True)
def _or_opt_step(cost, budgets, R, L, rc, k, saved):
    """Apply the first improving relocation of a chain of 1-3 consecutive waypoints within
    route k; returns True if one was applied."""
    n = L[k]
    for s in range(1, 4):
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
                    _save(R, L, k, saved)
                    if p < i:  # saved[:p] + chain + saved[p:i] + saved[i+s:]
                        _splice(R, k, _splice(R, k, p, saved, i, i + s), saved, p, i)
                    else:  # saved[:i] + saved[i+s:p] + chain + saved[p:]
                        _splice(R, k, _splice(R, k, i, saved, i + s, p), saved, i, i + s)
                    if _commit(cost, budgets, R, L, rc, k, saved, n, np.bool_(True)):
                        return True
    return False


@njit(cache=True, nogil=True)
def _or_opt(cost, budgets, R, L, rc, k, saved):
    """Intra-route or-opt, first improvement, until no chain relocation improves route k."""
    improved = False
    while _or_opt_step(cost, budgets, R, L, rc, k, saved):
        improved = True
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
            i = np.int64(1)
            while i < L[k1] - 1:
                u = R[k1, i]
                p1 = R[k1, i - 1]
                n1 = R[k1, i + 1]
                gain = _detour(cost, p1, u, n1)
                done = False
                # relocate u from k1 to k2
                slack2 = budgets[k2] - rc[k2]
                for p in range(1, L[k2]):
                    add = _detour(cost, R[k2, p - 1], u, R[k2, p])
                    if add <= slack2 and add < gain - _IMPROVE_EPS:
                        l1 = _save(R, L, k1, saved1)
                        l2 = _save(R, L, k2, saved2)
                        _remove_at(R, L, k1, i)
                        _insert_at(R, L, k2, p, u)
                        # without the triangle inequality a removal can lengthen k1
                        done = _commit_pair(cost, budgets, R, L, rc, wh, k1, k2, saved1, l1,
                                            saved2, l2, np.bool_(False))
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
                        l1 = _save(R, L, k1, saved1)
                        l2 = _save(R, L, k2, saved2)
                        R[k1, i] = v
                        R[k2, j] = u
                        done = _commit_pair(cost, budgets, R, L, rc, wh, k1, k2, saved1, l1,
                                            saved2, l2, np.bool_(False))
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
    else:
        _restore(R, L, k1, s1, l1)
        _restore(R, L, k2, s2, l2)
    for i in range(1, L[k1] - 1):
        wh[R[k1, i]] = k1
    for i in range(1, L[k2] - 1):
        wh[R[k2, i]] = k2
    return ok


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
            bi = np.int64(-1)
            bj = np.int64(-1)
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
                    bi, bj = i, j
            if bi < 0:
                continue
            _save(R, L, k1, s1)
            _save(R, L, k2, s2)
            _exchange_tails(R, L, wh, k1, k2, bi + 1, bj + 1)
            if _commit_pair(cost, budgets, R, L, rc, wh, k1, k2, s1, n1, s2, n2, np.bool_(True)):
                improved = True
    return improved


@njit(cache=True, nogil=True)
def _through(cost, R, f, k, i, a, p, q):
    """Cost of p -> R[k, i .. i+a-1] -> q (p -> q when a = 0), the chain's own arcs from the
    prefix sums ``f`` of route k."""
    if a == 0:
        return cost[p, q]
    return cost[p, R[k, i]] + (f[i + a - 1] - f[i]) + cost[R[k, i + a - 1], q]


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
            ba = bb = bi = bj = np.int64(-1)
            for a in range(max_seg + 1):
                for b in range(max_seg + 1):
                    if a <= 1 and b <= 1:
                        continue
                    # chain A = R1[i .. i+a-1] between p1 = R1[i-1] and q1 = R1[i+a]
                    for i in range(1, n1 - a):
                        p1 = R[k1, i - 1]
                        q1 = R[k1, i + a]
                        out1 = _through(cost, R, f1, k1, i, a, p1, q1)
                        for j in range(1, n2 - b):
                            # chain B = R2[j .. j+b-1] between p2 = R2[j-1] and q2 = R2[j+b]
                            p2 = R[k2, j - 1]
                            q2 = R[k2, j + b]
                            d1 = _through(cost, R, f2, k2, j, b, p1, q1) - out1
                            d2 = (_through(cost, R, f1, k1, i, a, p2, q2)
                                  - _through(cost, R, f2, k2, j, b, p2, q2))
                            if d1 + d2 < best and d1 <= slack1 and d2 <= slack2:
                                best = d1 + d2
                                ba, bb, bi, bj = a, b, i, j
            if ba < 0:
                continue
            _save(R, L, k1, s1)
            _save(R, L, k2, s2)
            L[k1] = _splice(R, k1, _splice(R, k1, bi, s2, bj, bj + bb), s1, bi + ba, n1)
            L[k2] = _splice(R, k2, _splice(R, k2, bj, s1, bi, bi + ba), s2, bj + bb, n2)
            if _commit_pair(cost, budgets, R, L, rc, wh, k1, k2, s1, n1, s2, n2, np.bool_(True)):
                improved = True
    return improved


@njit(cache=True, nogil=True)
def _cheapest_edges(cost, R, k, n, u):
    """The three cheapest insertion edges of u in route k (edge e = (R[e-1], R[e])), as
    (c1, e1, c2, e2, c3, e3), cheapest first; e = -1 where the route has fewer edges."""
    c1 = np.inf
    c2 = np.inf
    c3 = np.inf
    e1 = np.int64(-1)
    e2 = np.int64(-1)
    e3 = np.int64(-1)
    for e in range(1, n):
        d = _detour(cost, R[k, e - 1], u, R[k, e])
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
    add = _detour(cost, p, u, nx)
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
def _swap_cost(cost, R, rc, k, j, u, edges):
    """Route k with its visit j replaced by u at u's cheapest place (:func:`_insert_instead`):
    (cost of the route without visit j, cost u adds, u's index after the removal)."""
    p = R[k, j - 1]
    nx = R[k, j + 1]
    base = rc[k] - _detour(cost, p, R[k, j], nx)
    add, pos = _insert_instead(cost, p, nx, u, j, edges)
    return base, add, pos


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
                    d = _detour(cost, R[k2, p - 1], v, R[k2, p])
                    if d <= slack and d < vc[v]:
                        vc[v] = d
                        vk[v] = k2
                        vp[v] = p
                        any_v = True
    if not any_v:
        return False
    best_s = 0.0
    best_c = np.inf
    bu = bk = bj = bp = np.int64(-1)
    for u in wps:
        if wh[u] >= 0 or scores[u] < best_s:
            continue
        for k in range(m):
            if L[k] < 3:
                continue
            edges = _cheapest_edges(cost, R, k, L[k], u)
            for j in range(1, L[k] - 1):
                v = R[k, j]
                if vk[v] < 0:
                    continue
                base, add, pos = _swap_cost(cost, R, rc, k, j, u, edges)
                if base + add > budgets[k]:
                    continue
                tot = add + vc[v] - (rc[k] - base)
                if scores[u] > best_s or tot < best_c:
                    best_s, best_c = scores[u], tot
                    bu, bk, bj, bp = u, k, j, pos
    if bu < 0:
        return False
    v = R[bk, bj]
    k2 = vk[v]
    l1 = _save(R, L, bk, s1)
    l2 = _save(R, L, k2, s2)
    _remove_at(R, L, bk, bj)
    _insert_at(R, L, bk, bp, bu)
    _insert_at(R, L, k2, vp[v], v)
    if _commit_pair(cost, budgets, R, L, rc, wh, bk, k2, s1, l1, s2, l2, np.bool_(False)):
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
    bu = bk = bj = bp = np.int64(-1)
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
                gain = su - scores[R[k, j]]
                if gain < best_gain:
                    continue
                base, add, pos = _swap_cost(cost, R, rc, k, j, u, edges)
                newc = base + add
                if newc <= budgets[k] and (
                    gain > best_gain or (gain == best_gain and gain > 0.0 and newc < best_cost)
                ):
                    if gain > 0.0:
                        best_gain, best_cost = gain, newc
                        bu, bk, bj, bp = u, k, j, pos
    if bu < 0:
        return False
    n = _save(R, L, bk, saved)
    v = R[bk, bj]
    _remove_at(R, L, bk, bj)
    _insert_at(R, L, bk, bp, bu)
    if _commit(cost, budgets, R, L, rc, bk, saved, n, np.bool_(False)):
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
                    for k in range(L.size):
                        inter_len[k] = L[k]
                        inter_cost[k] = rc[k]
        if _insert_greedy(cost, scores, budgets, wps, allowed_all, R, L, rc, wh, 0.0, 1.0, dummy):
            continue
        if moves & 4 and _eject_insert(cost, scores, budgets, wps, R, L, rc, wh, s1, s2):
            continue
        if not _replace(cost, scores, budgets, wps, R, L, rc, wh, s1):
            return


@njit(cache=True, nogil=True)
def _remove_node(R, L, wh, u):
    k = wh[u]
    for i in range(1, L[k] - 1):
        if R[k, i] == u:
            _remove_at(R, L, k, i)
            break
    wh[u] = -1


@njit(cache=True, nogil=True)
def _take(R, L, wh, removed, k, pos):
    """Remove the visit at ``pos`` of route k and mark it in ``removed``."""
    u = R[k, pos]
    removed[u] = True
    wh[u] = -1
    _remove_at(R, L, k, pos)


@njit(cache=True, nogil=True)
def _visit_at(L, t):
    """(route, position) of the t-th visit of the team, routes in order (0 <= t < visits)."""
    for k in range(L.shape[0]):
        n = L[k] - 2 if L[k] > 2 else 0
        if t < n:
            return k, 1 + t
        t -= n
    return -1, -1


@njit(cache=True, nogil=True)
def _remove_lowest(R, L, wh, removed, vis, val, q):
    """Remove the ``q`` visits ``vis`` of lowest ``val`` (all if fewer), marking them in
    ``removed``; returns how many."""
    order = np.argsort(val)
    count = min(q, vis.size)
    for i in range(count):
        u = vis[order[i]]
        removed[u] = True
        _remove_node(R, L, wh, u)
    return count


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
    for t in range(t2.size):
        R[k1, i + t] = t2[t]
    R[k1, n1 - 1] = e1
    L[k1] = n1
    for t in range(t1.size):
        R[k2, j + t] = t1[t]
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
    nvis = np.int64(0)
    for k in range(m):
        if L[k] > 2:
            nvis += L[k] - 2
    if nvis == 0:
        return 0
    removed[:] = False
    op = _randint(rng, np.int64(5))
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
                _take(R, L, wh, removed, k, start)
                count += 1
    elif op == 1:
        # random removal of q visits
        for _ in range(q):
            tot = np.int64(0)
            for k in range(m):
                if L[k] > 2:
                    tot += L[k] - 2
            if tot == 0:
                break
            k, pos = _visit_at(L, _randint(rng, tot))
            _take(R, L, wh, removed, k, pos)
            count += 1
    elif op == 2:
        # related removal: a random visit and its q-1 nearest visited neighbours
        k, pos = _visit_at(L, _randint(rng, nvis))
        seed = R[k, pos]
        vis = np.empty(nvis, dtype=np.int64)
        dist = np.empty(nvis, dtype=np.float64)
        w = 0
        for k in range(m):
            for i in range(1, L[k] - 1):
                vis[w] = R[k, i]
                dist[w] = cost[seed, R[k, i]] + cost[R[k, i], seed]
                w += 1
        count = _remove_lowest(R, L, wh, removed, vis, dist, q)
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
                sv = _detour(cost, R[k, i - 1], u, R[k, i + 1])
                vis[w] = u
                val[w] = scores[u] / (sv + 1e-9) * (0.5 + _rand(rng))
                w += 1
        count = _remove_lowest(R, L, wh, removed, vis, val, q)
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
            bi = np.int64(1)
            for i in range(1, L[k] - 1):
                sv = _detour(cost, R[k, i - 1], R[k, i], R[k, i + 1])
                if sv > best:
                    best = sv
                    bi = i
            wh[R[k, bi]] = -1
            _remove_at(R, L, k, bi)
            rc[k] = _exact_cost(cost, R, L, k)


@njit(cache=True, nogil=True)
def _ils_init(cost, scores, budgets, wps, R, L, rc, wh, insert, moves):
    """Starting solution: best-ratio insertion (if ``insert``) then the local optimisation."""
    fw, bw, s1, s2 = _scratch(R.shape[1])
    allowed = np.ones(cost.shape[0], dtype=np.bool_)
    rng = np.zeros(1, dtype=np.uint64)
    if insert:
        _insert_greedy(cost, scores, budgets, wps, allowed, R, L, rc, wh, 0.0, 2.0, rng)
    _local_opt(cost, scores, budgets, wps, allowed, R, L, rc, wh, fw, bw, s1, s2, moves)
