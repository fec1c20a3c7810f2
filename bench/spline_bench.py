"""Trajectory-core benchmark: aerospline against the fastest scipy route, one process.

Prints medians (µs) per step and the ratio scipy time / aerospline time, then the accuracy
figures. ``--json`` prints the table as one JSON object on the last line.

    .venv/bin/python bench/spline_bench.py [--repeat 7] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np
import scipy.integrate as sq
import scipy.interpolate as si

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
from conftest import planner_like_path  # noqa: E402

from aerospline.spline import ArcLengthMode, SplinePiece, clamped_uniform_knots  # noqa: E402
from aerospline.spline import arclength as arc  # noqa: E402
from aerospline.spline import fit as fitmod  # noqa: E402
from aerospline.spline import subdivision as sub  # noqa: E402

T = clamped_uniform_knots()
APP_D = np.array([0, 0.3408, 0.872, 1.605, 2.5, 3.5, 4.5, 5.5, 6.395, 7.128, 7.6585, 8])


def timeit(fn, *, repeat: int, min_time_s: float = 0.05) -> float:
    """Median seconds per call over ``repeat`` batches of at least ``min_time_s``."""
    fn()
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        if time.perf_counter() - t0 >= min_time_s:
            break
        n *= 2
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        runs.append((time.perf_counter() - t0) / n)
    return float(np.median(runs))


# ---- the arc-length call's floor ----------------------------------------------------------------
def arclength_floor(c, b, *, repeat: int) -> dict:
    """Where an arc-length call's time goes, µs: numba's dispatch of the kernel's three arrays
    (an empty kernel), the table's np.empty, and each mode's arithmetic alone (the kernel
    repeated inside a compiled loop, no dispatch)."""
    from numba import njit

    from aerospline.spline import _kernels

    @njit(cache=False)
    def empty_kernel(coeffs, breaks, work):
        return 0

    @njit(cache=False)
    def repeated(kernel, coeffs, breaks, work, n):
        for _ in range(n):
            kernel(coeffs, breaks, work)
        return work[-1]

    n = 1000
    work = np.empty(2 * (b.size - 1) * _kernels.MAX_PARTS_PER_SPAN * 2**arc.ACCURATE_MAX_DEPTH
                    + 2)
    acc, paper = _kernels.length_table_accurate, _kernels.length_table_paper
    return {
        "dispatch_3_arrays_us": timeit(lambda: empty_kernel(c, b, work), repeat=repeat) * 1e6,
        "np_empty_us": timeit(lambda: np.empty(8 * b.size - 6), repeat=repeat) * 1e6,
        "accurate_work_us": timeit(lambda: repeated(acc, c, b, work, n), repeat=repeat) / n * 1e6,
        "gauss3_work_us": timeit(lambda: repeated(paper, c, b, work[:2 * b.size], n),
                                 repeat=repeat) / n * 1e6,
    }


# ---- scipy routes -----------------------------------------------------------------------------
def scipy_fit(q):
    """Endpoint-constrained least squares with BSpline.design_matrix + lstsq (App. C)."""
    d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(q, axis=0).T))]
    u = d * (8.0 / d[-1])
    b = si.BSpline.design_matrix(u, T, 4).toarray()
    rhs = q[1:-1] - np.outer(b[1:-1, 0], q[0]) - np.outer(b[1:-1, -1], q[-1])
    inner = np.linalg.lstsq(b[1:-1, 1:-1], rhs, rcond=None)[0]
    return np.vstack([q[0], inner, q[-1]])


def scipy_fit_lsq(q):
    d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(q, axis=0).T))]
    return si.make_lsq_spline(d * (8.0 / d[-1]), q, T, 4).c


_GX, _GW = np.polynomial.legendre.leggauss(3)
_GX, _GW = 0.5 * (_GX + 1), 0.5 * _GW


# the 3-point nodes of all eight spans depend only on the knot vector: built once, as the
# aerospline side's span tables are
_KNOT_GAUSS_NODES = (np.arange(8.0)[:, None] + _GX[None, :]).ravel()


def scipy_knot_lengths(dspl):
    nodes = _KNOT_GAUSS_NODES
    v = np.hypot(*dspl(nodes).T).reshape(8, 3)
    return np.concatenate([[0.0], (v @ _GW).cumsum()])


def scipy_inverse(dspl, knot_len, s):
    """Vectorized Newton (Eq. B.3) with 3-point Gauss partial integrals, scipy BSpline(nu=1)."""
    k = np.clip(np.searchsorted(knot_len, s, side="right") - 1, 0, 7)
    a = k.astype(float)
    tau = a + (s - knot_len[k]) / (knot_len[k + 1] - knot_len[k])
    for _ in range(4):
        h = tau - a
        nodes = a[:, None] + h[:, None] * _GX[None, :]
        v = np.hypot(*dspl(nodes.ravel()).T).reshape(-1, 3)
        f = knot_len[k] + h * (v @ _GW) - s
        tau = np.clip(tau - f / np.hypot(*dspl(tau).T), a, a + 1)
    return tau


_NPRIME_INV = np.linalg.inv(si.BSpline.design_matrix(APP_D, T, 4).toarray())


def scipy_subdivide(spl, dspl, knot_len, s_cut):
    tau_cut = scipy_inverse(dspl, knot_len, np.array([s_cut]))[0]
    q1 = spl(np.linspace(0, tau_cut, 12))
    q2 = spl(np.linspace(tau_cut, 8, 12))
    return (si.make_interp_spline(APP_D, q1, k=4, t=T).c,
            si.make_interp_spline(APP_D, q2, k=4, t=T).c)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    r = args.repeat

    q = planner_like_path(400, seed=0)
    t0 = time.perf_counter()
    piece = fitmod.fit_piece(q)  # first call: numba loads or compiles its cache
    first_call_s = time.perf_counter() - t0
    ctrl = piece.control_points_ne_m
    spl = si.BSpline(T, ctrl, 4)
    dspl = spl.derivative()
    ppx = si.PPoly.from_spline(si.BSpline(T, ctrl[:, 0], 4))
    ppy = si.PPoly.from_spline(si.BSpline(T, ctrl[:, 1], 4))
    pp = si.PPoly(np.stack([ppx.c, ppy.c], axis=-1), ppx.x)  # one PPoly with 2-D values
    c, b = piece._pp
    tau = np.random.default_rng(1).uniform(0, 8, 100_000)
    s_q = np.random.default_rng(2).uniform(0, piece.length_m, 10_000)
    knot_len = scipy_knot_lengths(dspl)
    s_cut = 0.37 * piece.length_m
    rows = {}

    def row(name, ours, theirs, label):
        rows[name] = {"aerospline_us": ours * 1e6, "scipy_us": theirs * 1e6,
                      "ratio": theirs / ours, "scipy_route": label}

    t_fit_s = min(timeit(lambda: scipy_fit(q), repeat=r),
                  timeit(lambda: scipy_fit_lsq(q), repeat=r))
    row("fit", timeit(lambda: fitmod.fit_piece(q), repeat=r), t_fit_s,
        "design_matrix+lstsq / make_lsq_spline (faster)")
    row("eval", timeit(lambda: piece.position(tau), repeat=r), timeit(lambda: pp(tau), repeat=r),
        "PPoly")
    row("eval_derivs", timeit(lambda: piece.derivatives(tau, 4), repeat=r),
        timeit(lambda: [pp(tau, nu) for nu in range(5)], repeat=r), "PPoly, nu=0..4")
    row("arclength", timeit(lambda: arc.length_table(c, b), repeat=r),
        timeit(lambda: scipy_knot_lengths(dspl), repeat=r), "BSpline(nu=1) at 3-pt Gauss nodes")
    paper = ArcLengthMode.PAPER  # an Enum member lookup costs 0.16 µs, the routes' setup is hoisted
    t_paper = timeit(lambda: arc.length_table(c, b, paper), repeat=r)
    # the same work as the scipy route (3-point Gauss per span, the paper's mode); the default
    # (accurate) mode above evaluates the speed about nine times as often here (14 sub-intervals
    # of 16 nodes)
    row("arclength_gauss3", t_paper, rows["arclength"]["scipy_us"] * 1e-6,
        "BSpline(nu=1) at 3-pt Gauss nodes (same rule)")
    row("inverse", timeit(lambda: piece.param_at_length(s_q), repeat=r),
        timeit(lambda: scipy_inverse(dspl, knot_len, s_q), repeat=r), "Newton, BSpline(nu=1)")
    # a piece builds its fine table (length, s(tau)) and inverse table once, on first use
    t_tables = timeit(lambda: arc.inverse_table(c, b, arc.fine_table(c, b)), repeat=r)
    fresh = SplinePiece(4, T, ctrl)
    fresh.length_table  # noqa: B018  (a trajectory piece holds its table)
    row("subdivide", timeit(lambda: sub.subdivide(fresh, s_cut), repeat=r),
        timeit(lambda: scipy_subdivide(spl, dspl, knot_len, s_cut), repeat=r),
        "Newton + make_interp_spline x2")

    floor = arclength_floor(c, b, repeat=r)
    floor["budget_at_ratio_20_us"] = rows["arclength"]["scipy_us"] / 20.0

    # accuracy
    ref = sum(sq.quad(lambda x: float(np.hypot(*dspl(x))), a, a + 1, epsabs=0, epsrel=1e-13,
                      limit=400)[0] for a in range(8))
    paper_len = arc.length_table(c, b, ArcLengthMode.PAPER).total_m
    inv_err = float(np.abs(piece.length_at(piece.param_at_length(s_q)) - s_q).max())
    # against the independent reference: quad from 0 to tau(s), 100 random lengths
    s_ref = s_q[:100]
    tau_ref = piece.param_at_length(s_ref)
    quad_s = np.array([sum(sq.quad(lambda x: float(np.hypot(*dspl(x))), a, min(a + 1.0, t),
                                   epsabs=0, epsrel=1e-13, limit=400)[0]
                           for a in range(int(min(t, 7.999999)) + 1)) for t in tau_ref])
    inv_err_quad = float(np.abs(quad_s - s_ref).max())
    dev = fitmod.deviation(piece, q)
    accuracy = {
        "quad_length_m": ref,
        "gauss3_rel_error": abs(paper_len - ref) / ref,
        "accurate_rel_error": abs(arc.length_table(c, b).total_m - ref) / ref,
        "piece_length_rel_error": abs(piece.length_m - ref) / ref,  # its fine table
        "accurate_cost_vs_paper": rows["arclength"]["aerospline_us"] / (t_paper * 1e6),
        "inverse_max_error_m": inv_err,
        "inverse_max_error_vs_quad_m": inv_err_quad,
        "piece_tables_build_us": t_tables * 1e6,
        "single_fit_max_dev_m": dev[0],
        "single_fit_rms_dev_m": dev[1],
        "first_call_s": first_call_s,
    }
    try:
        for mode in sub.SubdivisionMode:
            a, b2 = sub.subdivide(fresh, s_cut, mode=mode)
            e = sub.subdivision_error(fresh, s_cut, (a, b2))
            d = {k: float(v) for k, v in vars(e).items()
                 if isinstance(v, (int, float, np.floating))}
            d["max_deviation_m"] = float(e.max_m)
            accuracy[f"subdivide_{mode.value}"] = d
    except Exception as exc:  # report, don't hide
        accuracy["subdivide_error"] = repr(exc)

    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, " \
              f"Python {platform.python_version()}, numpy {np.__version__}"
    print(f"# spline_bench on {machine}")
    print(f"{'step':<12} {'aerospline µs':>14} {'scipy µs':>10} {'ratio':>7}  scipy route")
    for name, v in rows.items():
        print(f"{name:<12} {v['aerospline_us']:14.2f} {v['scipy_us']:10.2f} {v['ratio']:7.1f}  "
              f"{v['scipy_route']}")
    print("# arclength call floor, µs (a ratio of 20 leaves budget_at_ratio_20_us per call)")
    for k, v in floor.items():
        print(f"{k}: {v:.3f}")
    print("# accuracy")
    for k, v in accuracy.items():
        print(f"{k}: {v}")
    if args.json:
        print(json.dumps({"ratios": {k: v["ratio"] for k, v in rows.items()}, "rows": rows,
                          "accuracy": accuracy, "arclength_floor": floor,
                          "machine": machine}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
