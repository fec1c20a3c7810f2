"""Fit benchmark (App. C): one 400-point fit against scipy in one process, and fit_path.

Prints medians (µs) of aerospline's fit_piece (and its unchecked fast path) against scipy's
design_matrix + lstsq (pinned ends) and make_lsq_spline (free ends), the numba first-call time
in a fresh cache, and the deviations of a single fit and of fit_path on the packaged example.

``--planner 8x100`` instead takes the paths the planner hands to the fit on the large missions
of ``bench/plan_bench.py`` (seeds 0.. of ``--seeds``) and fits them with both methods of
``fit_feasible``: within the limits with a certificate (the default) and fit-then-check (the
method before); prints CPU time, deviation from the planner's paths, the independent check's
verdict and how often each leg took each path (certified fast fit, fit within limits, exact
check, fallback attempts).

    .venv/bin/python bench/fit_bench.py [--repeat 15] [--json]
    .venv/bin/python bench/fit_bench.py --planner 16x200 --seeds 5
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np
import scipy.interpolate as si

from aerospline.io.path_csv import read_example_path
from aerospline.spline import clamped_uniform_knots
from aerospline.spline import fit as fitmod

T = clamped_uniform_knots()


def scipy_pinned(q):
    """Endpoint-constrained least squares on BSpline.design_matrix + lstsq (App. C)."""
    d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(q, axis=0).T))]
    b = si.BSpline.design_matrix(d * (8.0 / d[-1]), T, 4).toarray()
    rhs = q[1:-1] - np.outer(b[1:-1, 0], q[0]) - np.outer(b[1:-1, -1], q[-1])
    return np.linalg.lstsq(b[1:-1, 1:-1], rhs, rcond=None)[0]


def scipy_lsq(q):
    d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(q, axis=0).T))]
    return si.make_lsq_spline(d * (8.0 / d[-1]), q, T, 4).c


def medians(fns: dict, repeat: int, number: int = 50) -> dict:
    """Median µs per call, the candidates interleaved so machine load hits them alike."""
    runs = {k: [] for k in fns}
    for f in fns.values():
        f()
    for _ in range(repeat):
        for k, f in fns.items():
            t0 = time.perf_counter()
            for _ in range(number):
                f()
            runs[k].append((time.perf_counter() - t0) / number * 1e6)
    return {k: float(np.median(v)) for k, v in runs.items()}


def first_call_s() -> float:
    """Import + first fit in a fresh process with an empty numba cache (compile time)."""
    code = ("import time; t=time.perf_counter(); from aerospline.spline.fit import fit_piece, "
            "deviation; import numpy as np; q=np.c_[np.linspace(0,1e3,50), np.zeros(50)]; "
            "p=fit_piece(q); deviation(p, q); print(time.perf_counter()-t)")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def planner_paths(n_vehicles: int, n_locations: int, seeds) -> list[tuple]:
    """(points, airframe, breaks, vehicle id) of every path plan_mission fits, per seed."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from plan_bench import large_mission_doc

    from aerospline.io.mission_file import load_mission
    from aerospline.mission import planner

    got = []
    real = planner.fit_feasible

    def spy(pts, airframe, breaks, tol, **kw):
        got.append((np.array(pts), airframe, tuple(breaks), kw.get("name")))
        return real(pts, airframe, breaks, tol, **kw)

    planner.fit_feasible = spy
    try:
        for seed in seeds:
            planner.plan_mission(load_mission(large_mission_doc(seed, n_vehicles, n_locations)),
                                 seed=seed)
    finally:
        planner.fit_feasible = real
    return got


def compare_methods(paths) -> dict:
    """Both fit_feasible methods on the same paths: CPU s, deviations, verdicts, leg counts."""
    from aerospline.spline import flyable
    from aerospline.spline.feasibility import check_feasibility

    out = {}
    for method in flyable.FitMethod:
        flyable.clear_fit_cache()
        cpu, devs, rms, infeasible, refused = 0.0, [], [], 0, 0
        for pts, airframe, breaks, _ in paths:
            c0 = time.process_time()
            fit, rep = flyable.fit_feasible(pts, airframe, breaks, method=method)
            cpu += time.process_time() - c0
            devs.append(fit.max_deviation_m)
            rms.append(fit.rms_deviation_m)
            refused += not rep.feasible
            infeasible += not check_feasibility(fit.trajectory, airframe).feasible
        out[method.value] = {"cpu_s": cpu, "max_dev_m": float(np.max(devs)),
                             "mean_max_dev_m": float(np.mean(devs)),
                             "mean_rms_dev_m": float(np.mean(rms)),
                             "not_feasible_by_own_report": refused,
                             "not_feasible_by_independent_check": infeasible,
                             "legs": flyable.fit_stats()}
    return out


def _planner(args) -> int:
    n_v, n_l = (int(x) for x in args.planner.lower().split("x"))
    paths = planner_paths(n_v, n_l, range(args.seeds))
    res = compare_methods(paths)
    print(f"{len(paths)} paths of {args.seeds} plans {n_v} x {n_l} (bench/plan_bench.py "
          f"missions); load {os.getloadavg()[0]:.1f}")
    for name, r in res.items():
        print(f"  {name:14s} {r['cpu_s']:6.2f} s CPU; deviation max {r['max_dev_m']:.2f} m, "
              f"mean of maxima {r['mean_max_dev_m']:.3f} m, mean RMS {r['mean_rms_dev_m']:.3f} m;"
              f" infeasible: {r['not_feasible_by_independent_check']} by the independent "
              f"check, {r['not_feasible_by_own_report']} by the fit's report")
        print(f"  {'':14s} legs: {r['legs']}")
    if args.json:
        print(json.dumps(res))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--planner", help="VEHICLESxLOCATIONS: compare the fit methods on the "
                                      "planner's paths of bench/plan_bench.py --large")
    ap.add_argument("--seeds", type=int, default=3, help="with --planner: plans 0..seeds-1")
    args = ap.parse_args(argv)
    if args.planner:
        return _planner(args)
    q = read_example_path()
    t = medians({"fit_piece": lambda: fitmod.fit_piece(q),
                 "fit_piece_trusted": lambda: fitmod._fit_piece_trusted(q),
                 "scipy_design_matrix_lstsq": lambda: scipy_pinned(q),
                 "scipy_make_lsq_spline": lambda: scipy_lsq(q)}, args.repeat)
    best_scipy = min(t["scipy_design_matrix_lstsq"], t["scipy_make_lsq_spline"])
    single = fitmod.fit_piece(q)
    dev1 = fitmod.deviation(single, q)
    res = min((fitmod.fit_path(q, 2.0) for _ in range(3)), key=lambda r: r.seconds)
    compile_s = first_call_s()
    path_len = float(np.hypot(*np.diff(q, axis=0).T).sum())
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"load {os.getloadavg()[0]:.1f}")
    print(f"path: packaged example, {len(q)} points, {path_len:.0f} m")
    for k, v in t.items():
        print(f"  {k:28s} {v:9.1f} us")
    print(f"ratio scipy/aerospline (fastest scipy route): {best_scipy / t['fit_piece']:.1f} "
          f"(fast path {best_scipy / t['fit_piece_trusted']:.1f})")
    print(f"first call with empty numba cache (compile): {compile_s:.2f} s")
    print(f"single fit: max {dev1[0]:.2f} m, RMS {dev1[1]:.2f} m")
    print(f"fit_path(tol=2 m): {res.n_pieces} pieces, max {res.max_deviation_m:.3f} m, "
          f"RMS {res.rms_deviation_m:.3f} m, {res.seconds * 1e3:.0f} ms")
    if args.json:
        print(json.dumps({"fit_us": t, "ratio_fit": best_scipy / t["fit_piece"],
                          "compile_s": compile_s, "single_fit_max_dev_m": dev1[0],
                          "single_fit_rms_dev_m": dev1[1], "fit_path_pieces": res.n_pieces,
                          "fit_path_max_dev_m": res.max_deviation_m,
                          "fit_path_rms_dev_m": res.rms_deviation_m,
                          "fit_path_s": res.seconds}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
