"""The route pool: pooled routes of good solutions and the set packing of the best team."""

from __future__ import annotations

import numpy as np
from numba import njit

from aerospline.planning.orienteering.moves import _ils_init, _score
from aerospline.planning.orienteering.problem import _IMPROVE_EPS, _TUNING, path_cost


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
                for i in range(L[k]):
                    pool[j, 2 + i] = R[k, i]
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
    for i in range(L[k]):
        pool[j, 2 + i] = R[k, i]
    pool_cost[j] = rc[k]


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
            for t in range(d + 1):
                best_cols[t] = chosen[t]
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
    inner = np.ascontiguousarray(pool[:, 3:])  # one layout for _route_bits: one compile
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
        rc[k] = path_cost(cost, R[k, :2])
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
