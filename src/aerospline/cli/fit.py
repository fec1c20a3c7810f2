"""``aerospline fit [PATH.csv]``: fit a planner's point path with B-spline pieces (Sec. 6.2.2).

Without PATH the example path shipped with the package is used. Exit code 0 when the fit meets
its tolerance (or when ``--pieces`` fixes the count), 1 when the tolerance cannot be met, 2 on
bad input.
"""

from __future__ import annotations

import sys
import warnings

from aerospline import warmup
from aerospline.cli import _options
from aerospline.errors import FidelityWarning
from aerospline.io.path_csv import EXAMPLE_PATH, read_example_path, read_path_csv
from aerospline.io.trajectory_json import dumps_trajectory
from aerospline.spline.fit import FitResult, fit_path
from aerospline.spline.knots import DEFAULT_CONTROL_POINTS, DEFAULT_DEGREE


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fit", help="fit a point path (CSV x_north_m,y_east_m) with B-spline pieces",
        description="Least-squares quartic B-spline fit of a point path (Keller et al. Sec. "
                    "6.2.2, App. C): the fewest 12-point pieces, joined with continuous "
                    "position, heading and curvature, that each stay within the tolerance. "
                    "Without PATH.csv the packaged example path is fitted.")
    p.add_argument("path", nargs="?", default=None, metavar="PATH.csv",
                   help="CSV with a header and columns x_north_m,y_east_m (default: the "
                        "packaged example path)")
    _options.add_output(p, None, metavar="TRAJ.json",
                        help="write the trajectory JSON (aerospline.trajectory/1) here")
    p.add_argument("--tolerance", type=_options.number("tolerance_m"), default=2.0, metavar="M",
                   help="largest deviation from the path per piece, m (default 2)")
    p.add_argument("--pieces", type=_options.count(1, 10_000), default=None, metavar="N",
                   help="force N pieces (1: the paper's single fit); the tolerance is then "
                        "only reported")
    p.add_argument("--control-points", type=_options.count(2, 64),
                   default=DEFAULT_CONTROL_POINTS, metavar="K",
                   help=f"control points per piece (default {DEFAULT_CONTROL_POINTS})")
    p.add_argument("--degree", type=_options.count(1, 7), default=DEFAULT_DEGREE, metavar="D",
                   help=f"spline degree (default {DEFAULT_DEGREE})")
    p.add_argument("--speed", type=_options.number("airspeed_mps"), default=22.0, metavar="MPS",
                   help="trajectory speed, m/s (default 22)")
    _options.add_results(p, json_help="print the trajectory JSON to stdout instead of the "
                                      "summary")
    p.set_defaults(func=run)


def summary(res: FitResult, *, source: str, n_points: int, load_s: float = 0.0) -> str:
    """The human-readable summary of a fit."""
    traj = res.trajectory
    p0 = traj.pieces[0]
    verdict = "met" if res.tolerance_met else "NOT met"
    return "\n".join([
        f"path:      {source} ({n_points} points)",
        f"pieces:    {res.n_pieces} x {p0.n_control} control points, degree {p0.degree}",
        f"length:    {traj.length_m:.1f} m, {traj.duration_s:.1f} s at {traj.speed_mps:g} m/s",
        f"deviation: max {res.max_deviation_m:.3f} m, RMS {res.rms_deviation_m:.3f} m "
        f"(tolerance {res.tolerance_m:g} m: {verdict})",
        f"fit time:  {res.seconds * 1e3:.1f} ms (kernel load, once: {load_s * 1e3:.0f} ms)",
    ])


def run(args) -> int:
    from aerospline.io.run_dir import check_output_file, write_file_whole

    if args.output is not None:
        check_output_file(args.output)
    if args.path is None:
        points, source = read_example_path(), f"example path (aerospline/data/{EXAMPLE_PATH})"
    else:
        points, source = read_path_csv(args.path), args.path
    load_s = warmup.warm("spline")  # so the fit time below is the fit's own
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", FidelityWarning)
        res = fit_path(points, args.tolerance, pieces=args.pieces, degree=args.degree,
                       n_control=args.control_points, speed_mps=args.speed)
    extra = {"max_deviation_m": res.max_deviation_m, "rms_deviation_m": res.rms_deviation_m,
             "tolerance_m": res.tolerance_m}
    if args.output is not None:
        write_file_whole(args.output, dumps_trajectory(res.trajectory, **extra) + "\n")
    if args.json:
        print(dumps_trajectory(res.trajectory, **extra))
    else:
        print(summary(res, source=source, n_points=len(points), load_s=load_s))
        if args.output is not None:
            print(f"wrote:     {args.output}")
    for w in caught:
        if issubclass(w.category, FidelityWarning):
            print(f"aerospline fit: warning: {w.message}", file=sys.stderr)
    return 0 if (res.tolerance_met or args.pieces is not None) else 1
