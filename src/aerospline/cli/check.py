"""``aerospline check TRAJ.json``: the feasibility report of a trajectory (Sec. 6.1).

Exit code 0 when the trajectory is feasible for the airframe, 1 when it is not, 2 on bad input.
Angles are printed in degrees (the I/O edge); everything inside is SI. ``--wind SPEED@FROM_DEG``
checks the trajectory as a ground path flown at constant airspeed in that steady wind (blowing
from FROM_DEG, clockwise from north) and ``--gust MPS`` adds the worst-case gust margin
(docs/wind.md).
"""

from __future__ import annotations

import json
import math

from aerospline.cli import _options
from aerospline.errors import InputError
from aerospline.io import limits
from aerospline.io.trajectory_json import read_trajectory
from aerospline.model.airframe import PRESETS, airframe_preset
from aerospline.spline.feasibility import FeasibilityReport, LimitKind, check_feasibility
from aerospline.units import deg_to_rad, rad_to_deg, wind_vector

#: Unit of each violation kind at the edge, and whether it converts from radians.
_KIND_UNIT = {
    LimitKind.BANK: ("deg", True),
    LimitKind.ROLL_RATE: ("deg/s", True),
    LimitKind.AILERON: ("deg/s", True),
    LimitKind.SPEED: ("m/s", False),
    LimitKind.WIND: ("m/s", False),
    LimitKind.POSITION_JUMP: ("m", False),
    LimitKind.HEADING_JUMP: ("deg", True),
    LimitKind.BANK_JUMP: ("deg", True),
    LimitKind.ROLL_RATE_JUMP: ("deg/s", True),
}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "check", help="check a trajectory's bank, roll rate and aileron against an airframe",
        description="Feasibility of a trajectory JSON (aerospline.trajectory/1) at constant "
                    "speed: maxima of bank, roll rate and aileron, the intervals where a limit "
                    "is exceeded, junction jumps. Exit 0 feasible, 1 infeasible, 2 bad input.")
    p.add_argument("trajectory", metavar="TRAJ.json", help="trajectory JSON file")
    p.add_argument("--airframe", default="rascal", choices=sorted(PRESETS),
                   help="airframe preset (default: rascal)")
    p.add_argument("--speed", type=_options.number("airspeed_mps"), default=None, metavar="MPS",
                   help="check at this speed, m/s (default: the trajectory's speed)")
    p.add_argument("--wind", type=_options.wind, default=None, metavar="SPEED@FROM_DEG",
                   help="steady wind, m/s blowing from FROM_DEG (e.g. 6@45): the trajectory is "
                        "the ground path flown at constant airspeed (default: still air)")
    p.add_argument("--gust", type=_options.number("gust_mps"), default=0.0, metavar="MPS",
                   help="gust margin, m/s: worst case over gusts of this size in any direction "
                        "(default 0)")
    _options.add_results(p, json_help="print the report as JSON")
    p.set_defaults(func=run)


def parse_wind(text: str | None) -> tuple[float, float]:
    """``SPEED@FROM_DEG`` -> (speed m/s, from rad); None -> calm.

    >>> s, f = parse_wind("6@45"); (s, round(f, 4))
    (6.0, 0.7854)
    """
    if text is None:
        return 0.0, 0.0
    parts = str(text).split("@")
    try:
        speed, from_deg = float(parts[0]), float(parts[1])
        ok = len(parts) == 2 and math.isfinite(speed) and speed >= 0 and math.isfinite(from_deg)
    except (ValueError, IndexError):
        ok = False
    if not ok:
        raise InputError(f"--wind: must be SPEED@FROM_DEG with SPEED >= 0 m/s (e.g. 6@45), "
                         f"got {text!r}")
    return speed, float(deg_to_rad(from_deg))


def _deg(x: float) -> float:
    return float(rad_to_deg(x))


def _edge(kind: LimitKind, value: float) -> float:
    return _deg(value) if _KIND_UNIT[kind][1] else float(value)


def _finite(x: float) -> float | None:
    """JSON has no inf/NaN: a non-finite value (a cusp) is written as null."""
    return float(x) if math.isfinite(x) else None


def report_to_dict(rep: FeasibilityReport, *, airframe: str, path: str) -> dict:
    """JSON-ready report: angles in degrees (names say so), lengths in m."""
    return {
        "trajectory": path,
        "airframe": airframe,
        "feasible": rep.feasible,
        "speed_mps": rep.speed_mps,
        "length_m": rep.length_m,
        "max_bank_deg": _finite(_deg(rep.max_bank_rad)),
        "max_bank_at_m": rep.max_bank_at_m,
        "max_roll_rate_degps": _finite(_deg(rep.max_roll_rate_radps)),
        "max_roll_rate_at_m": rep.max_roll_rate_at_m,
        "max_aileron_degps": _finite(_deg(rep.max_aileron_radps)),
        "max_aileron_at_m": rep.max_aileron_at_m,
        "max_curvature_per_m": _finite(rep.max_curvature_per_m),
        "min_turn_radius_m": _finite(rep.min_turn_radius_m),
        "limits": {
            "bank_deg": _deg(rep.bank_limit_rad),
            "roll_rate_degps": _deg(rep.roll_rate_limit_radps),
            "aileron_degps": _deg(rep.aileron_limit_radps),
        },
        "violations": [
            {"kind": v.kind.value, "unit": _KIND_UNIT[v.kind][0], "start_m": v.start_m,
             "end_m": v.end_m, "peak": _finite(_edge(v.kind, v.peak)),
             "limit": _edge(v.kind, v.limit)}
            for v in rep.violations
        ],
        "junctions": [
            {"index": j.index, "at_m": j.at_m, "gap_m": j.gap_m,
             "heading_jump_deg": _deg(j.heading_jump_rad),
             "bank_jump_deg": _finite(_deg(j.bank_jump_rad)),
             "roll_rate_jump_degps": _finite(_deg(j.roll_rate_jump_radps))}
            for j in rep.junctions
        ],
        "n_samples": rep.n_samples,
        "wind_ne_mps": list(rep.wind_ne_mps),
        "gust_mps": rep.gust_mps,
        "min_ground_speed_mps": _finite(rep.min_ground_speed_mps),
        "max_ground_speed_mps": _finite(rep.max_ground_speed_mps),
    }


def format_report(rep: FeasibilityReport, *, airframe: str, path: str, n_pieces: int) -> str:
    """Human-readable report, degrees at the edge."""
    def mark(value: float, limit: float) -> str:
        return "ok" if value <= limit * (1 + 1e-9) else "EXCEEDED"

    lines = [
        f"trajectory: {path}  ({n_pieces} piece{'s' if n_pieces != 1 else ''}, "
        f"{rep.length_m:.1f} m, {rep.length_m / rep.speed_mps:.1f} s at {rep.speed_mps:g} m/s)",
        f"airframe:   {airframe}  (bank <= {_deg(rep.bank_limit_rad):.1f} deg, roll rate <= "
        f"{_deg(rep.roll_rate_limit_radps):.1f} deg/s, aileron <= "
        f"{_deg(rep.aileron_limit_radps):.1f} deg/s)",
        f"max bank        {_deg(rep.max_bank_rad):9.3f} deg    at {rep.max_bank_at_m:9.1f} m   "
        f"limit {_deg(rep.bank_limit_rad):7.1f}    "
        f"{mark(rep.max_bank_rad, rep.bank_limit_rad)}",
        f"max roll rate   {_deg(rep.max_roll_rate_radps):9.3f} deg/s  at "
        f"{rep.max_roll_rate_at_m:9.1f} m   limit {_deg(rep.roll_rate_limit_radps):7.1f}    "
        f"{mark(rep.max_roll_rate_radps, rep.roll_rate_limit_radps)}",
        f"max aileron     {_deg(rep.max_aileron_radps):9.3f} deg/s  at "
        f"{rep.max_aileron_at_m:9.1f} m   limit {_deg(rep.aileron_limit_radps):7.1f}    "
        f"{mark(rep.max_aileron_radps, rep.aileron_limit_radps)}",
        f"max curvature   {rep.max_curvature_per_m:9.5f} 1/m    (min turn radius "
        f"{rep.min_turn_radius_m:.1f} m)",
    ]
    if any(rep.wind_ne_mps) or rep.gust_mps > 0:
        wn, we = rep.wind_ne_mps
        lines.insert(2, f"wind:       {math.hypot(wn, we):.1f} m/s from "
                        f"{_deg(math.atan2(-we, -wn)) % 360:.0f} deg, gust margin "
                        f"{rep.gust_mps:g} m/s; ground speed {rep.min_ground_speed_mps:.1f}-"
                        f"{rep.max_ground_speed_mps:.1f} m/s at airspeed {rep.speed_mps:g} m/s")
    if rep.junctions:
        lines.append(
            f"junctions: {len(rep.junctions)}, largest jumps: "
            f"gap {max(j.gap_m for j in rep.junctions):.2g} m, heading "
            f"{max(abs(_deg(j.heading_jump_rad)) for j in rep.junctions):.3g} deg, bank "
            f"{max(abs(_deg(j.bank_jump_rad)) for j in rep.junctions):.3g} deg, roll rate "
            f"{max(abs(_deg(j.roll_rate_jump_radps)) for j in rep.junctions):.3g} deg/s")
    if rep.violations:
        lines.append(f"violations: {len(rep.violations)}")
        for v in rep.violations:
            unit = _KIND_UNIT[v.kind][0]
            where = (f"at {v.start_m:.1f} m" if v.start_m == v.end_m
                     else f"{v.start_m:.1f}-{v.end_m:.1f} m")
            lines.append(f"  {v.kind.value:<15} {where:<22} peak {_edge(v.kind, v.peak):.3f} "
                         f"{unit} > limit {_edge(v.kind, v.limit):.3g} {unit}")
    else:
        lines.append("violations: none")
    lines.append(f"verdict: {'FEASIBLE' if rep.feasible else 'INFEASIBLE'}")
    return "\n".join(lines)


def run(args) -> int:
    airframe = airframe_preset(args.airframe)
    speed, from_rad = parse_wind(args.wind)
    if not (math.isfinite(args.gust) and args.gust >= 0):
        raise InputError(f"--gust: must be a finite number >= 0 m/s, got {args.gust!r}")
    traj = read_trajectory(args.trajectory, speed_mps=args.speed)
    limits.check_gust(speed, float(args.gust), {args.airframe: airframe.min_speed_mps}, "--gust")
    wind = wind_vector(speed, from_rad) if speed > 0 else None
    rep = check_feasibility(traj, airframe, wind_ne_mps=wind, gust_mps=float(args.gust))
    if args.json:
        print(json.dumps(report_to_dict(rep, airframe=args.airframe, path=args.trajectory),
                         indent=1))
    else:
        print(format_report(rep, airframe=args.airframe, path=args.trajectory,
                            n_pieces=len(traj.pieces)))
    return 0 if rep.feasible else 1
