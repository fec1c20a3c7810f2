"""Exact team orienteering optimum of small Chao-Golden-Wasil instances.

Independent of the ILS. Two steps:

1. Every waypoint set one vehicle can visit within ``tmax``: a Held-Karp label DP over
   (visited set, last point) that keeps the cheapest cost per label, layer by layer (set size),
   pruned by ``cost + d(last, end) <= tmax + slack``. The maximal sets (no one-point extension
   is feasible) are kept.
2. The team optimum: choose m maximal sets maximising the score of their union (a max-coverage
   MILP, scipy's HiGHS). Any subset of a feasible set is feasible (triangle inequality), so the
   union splits into m disjoint feasible routes and the coverage optimum is the team optimum.

With ``slack > 0`` (default 1e-9) the result is an upper bound that floating-point rounding
cannot undercut: a reference score above it is unreachable with that tmax. ``--tmax`` overrides
the file's value (e.g. the unrounded 40/3 behind ``tmax 13.3``).

Usage::

    .venv/bin/python bench/top_exact.py p1.3.h [p2.3.h ...] [--tmax 13.3333333] [--slack 1e-9]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from fractions import Fraction
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
#: The Chao-Golden-Wasil instance folder (``Set_*`` files, bks.csv, chao_reference.csv; public
#: data, not in this repository): ``--dir``, else ``$AEROSPLINE_TOP_DIR``.
DEFAULT_DIR = os.environ.get("AEROSPLINE_TOP_DIR")


def feasible_sets(d: np.ndarray, start: int, end: int, wps: np.ndarray, tmax: float,
                  max_states: int = 60_000_000):
    """Maximal waypoint sets one vehicle can visit; returns (masks uint64 array, layers, states)."""
    w = wps.size
    if w > 63:
        raise ValueError(f"waypoints: must be at most 63 reachable, got {w}")
    dw = d[np.ix_(wps, wps)]
    d0 = d[start, wps]
    de = d[wps, end]
    ok = d0 + de <= tmax
    idx = np.flatnonzero(ok)
    masks = (np.uint64(1) << idx.astype(np.uint64))
    last = idx.astype(np.int64)
    cost = d0[idx]
    maximal = []
    n_states = 0
    layers = 0
    bits = np.uint64(1) << np.arange(w, dtype=np.uint64)
    while masks.size:
        layers += 1
        n_states += masks.size
        if n_states > max_states:
            raise RuntimeError(f"too many DP states (> {max_states})")
        # extend every label by every point not yet in its set
        new_m, new_l, new_c = [], [], []
        chunk = max(1, 4_000_000 // max(1, w))
        for s in range(0, masks.size, chunk):
            mk = masks[s:s + chunk, None]
            lk = last[s:s + chunk, None]
            ck = cost[s:s + chunk, None]
            c2 = ck + dw[lk, np.arange(w)[None, :]]
            fit = ((mk & bits[None, :]) == 0) & (c2 + de[None, :] <= tmax)
            r, j = np.nonzero(fit)
            new_m.append(mk[r, 0] | bits[j])
            new_l.append(j.astype(np.int64))
            new_c.append(c2[r, j])
        nm = np.concatenate(new_m) if new_m else np.empty(0, np.uint64)
        nl = np.concatenate(new_l) if new_l else np.empty(0, np.int64)
        nc = np.concatenate(new_c) if new_c else np.empty(0)
        # cheapest cost per (set, last)
        order = np.lexsort((nc, nl, nm))
        nm, nl, nc = nm[order], nl[order], nc[order]
        first = np.ones(nm.size, dtype=bool)
        first[1:] = (nm[1:] != nm[:-1]) | (nl[1:] != nl[:-1])
        nm, nl, nc = nm[first], nl[first], nc[first]
        # sets of this layer with no feasible one-point extension are maximal
        cur = np.unique(masks)
        has_ext = _mark_extended(cur, np.unique(nm), bits)
        maximal.append(cur[~has_ext])
        masks, last, cost = nm, nl, nc
    out = np.unique(np.concatenate(maximal)) if maximal else np.empty(0, np.uint64)
    return out, layers, n_states


def _mark_extended(cur: np.ndarray, ext: np.ndarray, bits: np.ndarray) -> np.ndarray:
    """Which sets of ``cur`` (sorted, unique) are one-point subsets of some set of ``ext``."""
    has_ext = np.zeros(cur.size, dtype=bool)
    for b in bits:
        sub = ext[(ext & b) != 0] ^ b
        pos = np.searchsorted(cur, sub)
        inside = pos < cur.size
        pos, sub = pos[inside], sub[inside]
        has_ext[pos[cur[pos] == sub]] = True
    return has_ext


def team_optimum(masks: np.ndarray, scores_w: np.ndarray, m: int, time_limit_s: float = 600.0):
    """Max-coverage MILP: m of ``masks`` maximising the covered score; (value, sets, result)."""
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse import coo_matrix, eye, hstack, vstack

    w = scores_w.size
    n_sets = masks.size
    bits = np.uint64(1) << np.arange(w, dtype=np.uint64)
    member = (masks[:, None] & bits[None, :]) != 0  # (sets, points)
    rows, cols = np.nonzero(member.T)  # constraint row = point, column = set
    # variables: x_s (sets) then z_i (points); z_i <= sum_{s contains i} x_s, sum x_s <= m
    a_cov = coo_matrix((-np.ones(rows.size), (rows, cols)), shape=(w, n_sets)).tocsr()
    cov = hstack([a_cov, eye(w)])
    card = hstack([coo_matrix(np.ones((1, n_sets))), coo_matrix((1, w))])
    a = vstack([cov, card]).tocsr()
    lo = np.r_[np.full(w, -np.inf), -np.inf]
    hi = np.r_[np.zeros(w), float(m)]
    c = -np.r_[np.zeros(n_sets), scores_w]
    res = milp(c, constraints=LinearConstraint(a, lo, hi), integrality=np.ones(n_sets + w),
               bounds=Bounds(0, 1), options={"time_limit": time_limit_s, "disp": False})
    if res.x is None:
        raise RuntimeError(f"MILP failed: {res.message}")
    chosen = np.flatnonzero(res.x[:n_sets] > 0.5)
    return -res.fun, masks[chosen], res


def shortest_route(d: np.ndarray, start: int, end: int, nodes: list[int]):
    """Cheapest start -> all ``nodes`` -> end order (Held-Karp) and its left-to-right length."""
    import math

    k = len(nodes)
    if k == 0:
        return [start, end], float(d[start, end])
    full = 1 << k
    dp = np.full((full, k), np.inf)
    par = np.full((full, k), -1, dtype=np.int64)
    for i, v in enumerate(nodes):
        dp[1 << i, i] = d[start, v]
    sub = d[np.ix_(nodes, nodes)]
    for mask in range(1, full):
        row = dp[mask]
        for i in range(k):
            if not mask >> i & 1 or not math.isfinite(row[i]):
                continue
            c = row[i] + sub[i]
            for j in range(k):
                if mask >> j & 1:
                    continue
                nmask = mask | 1 << j
                if c[j] < dp[nmask, j]:
                    dp[nmask, j] = c[j]
                    par[nmask, j] = i
    tot = dp[full - 1] + d[nodes, end]
    j = int(np.argmin(tot))
    order = []
    mask = full - 1
    while j >= 0:
        order.append(nodes[j])
        pj = par[mask, j]
        mask ^= 1 << j
        j = int(pj)
    route = [start, *order[::-1], end]
    return route, float(sum(d[a, b] for a, b in zip(route[:-1], route[1:], strict=True)))


def _tmax_arg(text: str) -> float:
    return float(Fraction(text)) if "/" in text else float(text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="+", help="instance names, e.g. p1.3.h")
    p.add_argument("--dir", type=Path, default=DEFAULT_DIR,
                   help="instance folder (default: $AEROSPLINE_TOP_DIR)")
    p.add_argument("--tmax", type=_tmax_arg, default=None, help="override tmax (e.g. 40/3)")
    p.add_argument("--slack", type=float, default=1e-9, help="added to tmax (upper bound)")
    p.add_argument("--max-states", type=int, default=20_000_000, help="DP label limit")
    a = p.parse_args(argv)
    if a.dir is None:
        p.error("--dir: the folder of the Chao-Golden-Wasil instances is required "
                "(or set AEROSPLINE_TOP_DIR)")
    a.dir = Path(a.dir)
    sys.path.insert(0, str(REPO / "src"))
    from aerospline.io.top_instance import load_top_instance

    for name in a.names:
        t0 = time.perf_counter()
        inst = load_top_instance(a.dir / "instances" / f"{name}.txt")
        tmax = inst.tmax if a.tmax is None else a.tmax
        d = inst.distance_matrix()
        # waypoints worth visiting that one vehicle can reach at all
        wps = np.array([i for i in range(1, inst.end) if inst.scores[i] > 0
                        and d[0, i] + d[i, inst.end] <= tmax + a.slack], dtype=np.int64)
        if wps.size == 0:
            print(f"{name}: tmax {tmax!r}: optimum 0 (no waypoint within reach)")
            continue
        try:
            masks, layers, states = feasible_sets(d, 0, inst.end, wps, tmax + a.slack,
                                                  max_states=a.max_states)
        except RuntimeError as exc:
            print(f"{name}: skipped: {exc}")
            continue
        value, chosen, res = team_optimum(masks, inst.scores[wps], inst.n_vehicles)
        bound = getattr(res, "mip_dual_bound", None)
        # witness: give each covered point to the first chosen set holding it, order each
        # vehicle's points optimally and measure it as the benchmark does (math.hypot legs)
        from aerospline.io.top_instance import euclidean_route_length

        taken: set[int] = set()
        routes, lengths = [], []
        for s_mask in chosen:
            nodes = [int(wps[b]) for b in range(wps.size)
                     if int(s_mask) >> b & 1 and int(wps[b]) not in taken]
            taken.update(nodes)
            route, _ = shortest_route(d, 0, inst.end, nodes)
            routes.append(route)
            lengths.append(euclidean_route_length(inst.points.tolist(), route))
        witness = sum(inst.scores[v] for r in routes for v in r[1:-1])
        fits = all(x <= tmax for x in lengths)
        print(f"{name}: tmax {tmax!r} (+{a.slack:g}) m {inst.n_vehicles}: optimum {value:g} "
              f"(MILP status {res.status}, dual bound {bound}); {masks.size} maximal sets, "
              f"{states} DP labels, {layers} layers, {time.perf_counter() - t0:.1f} s")
        print(f"  witness score {witness:g}, every route <= tmax: {fits}; lengths "
              f"{[round(x, 6) for x in lengths]}; routes {routes}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
