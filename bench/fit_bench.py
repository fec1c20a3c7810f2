"""Fit benchmark (issue 2, App. C): one 400-point fit against scipy in one process, and fit_path.

Prints medians (µs) of aerospline's fit_piece (and its unchecked fast path) against scipy's
design_matrix + lstsq (pinned ends) and make_lsq_spline (free ends), the numba first-call time
in a fresh cache, and the deviations of a single fit and of fit_path on the packaged example.

    .venv/bin/python bench/fit_bench.py [--repeat 15] [--json]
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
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
