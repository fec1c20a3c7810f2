"""The trajectory JSON interchange format ``aerospline.trajectory/1``.

``{"format": "aerospline.trajectory/1", "frame": "local-ned", "speed_mps": V,
"pieces": [{"degree": 4, "knots": [...], "control_points": [[north_m, east_m], ...],
"length_m": L}, ...]}``; pieces are consecutive (one ends where the next begins).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from aerospline.errors import InputError
from aerospline.io import limits
from aerospline.spline import SplinePiece, Trajectory

FORMAT = "aerospline.trajectory/1"
FRAME = "local-ned"
#: Largest gap allowed between one piece's end and the next one's start, m.
JUNCTION_TOL_M = 1e-3


def trajectory_to_dict(traj: Trajectory, **extra) -> dict:
    """The JSON-ready mapping of a trajectory (extra keys are added at the top level)."""
    d = {
        "format": FORMAT,
        "frame": FRAME,
        "speed_mps": traj.speed_mps,
        "length_m": traj.length_m,
        "duration_s": traj.duration_s,
        "pieces": [
            {
                "degree": p.degree,
                "knots": p.knots.tolist(),
                "control_points": p.control_points_ne_m.tolist(),
                "length_m": p.length_m,
            }
            for p in traj.pieces
        ],
    }
    d.update(extra)
    return d


def dumps_trajectory(traj: Trajectory, **extra) -> str:
    return json.dumps(trajectory_to_dict(traj, **extra), indent=1)


def write_trajectory(traj: Trajectory, path, **extra) -> None:
    Path(path).write_text(dumps_trajectory(traj, **extra) + "\n")


#: Keys of one piece (anything else is refused: a typo would otherwise be ignored silently).
PIECE_KEYS = ("degree", "knots", "control_points", "length_m")
#: Smallest non-zero gap between consecutive knots, relative to the knot range.
KNOT_GAP_RTOL = 1e-9
#: Relative disagreement allowed between a stated length or duration and the control points'
#: (the writer's own arithmetic agrees to rounding, about 1e-15).
STATED_RTOL = 1e-6


def _stated(d: dict, key: str, field: str, actual: float, unit: str) -> None:
    """A stated ``length_m`` / ``duration_s`` must agree with the control points."""
    if key not in d:
        return
    rng = limits.RANGES["time_s"] if unit == "s" else None
    v = limits.check_number(d[key], field, rng)
    if not abs(v - actual) <= STATED_RTOL * max(1.0, abs(actual)):
        raise InputError(f"{field}: must agree with the control points ({actual:.6g} {unit}), "
                         f"got {v!r}")


def trajectory_from_dict(d, *, speed_mps: float | None = None) -> Trajectory:
    """Parse and validate a trajectory mapping; errors name the field.

    Beyond shape, the input policy of :mod:`aerospline.io.limits` applies: the speed is an
    airspeed, coordinates lie within ``COORD_LIMIT_M`` of the origin, counts of pieces and
    control points are bounded, a piece has no unknown keys and does not collapse to a point,
    and stated lengths and the duration agree with the control points.
    """
    if not isinstance(d, dict):
        raise InputError(f"trajectory: must be a JSON object, got {type(d).__name__}")
    if d.get("format") != FORMAT:
        raise InputError(f"format: must be {FORMAT!r}, got {limits.got(d.get('format'))}")
    if d.get("frame", FRAME) != FRAME:
        raise InputError(f"frame: must be {FRAME!r}, got {limits.got(d.get('frame'))}")
    file_v = limits.check_number(d.get("speed_mps"), "speed_mps", "airspeed_mps")
    v = file_v if speed_mps is None else limits.check_number(speed_mps, "speed_mps",
                                                             "airspeed_mps")
    raw = d.get("pieces")
    if not isinstance(raw, list) or not raw:
        raise InputError(f"pieces: must be a non-empty list, got {limits.got(raw)}")
    limits.check_count(len(raw), "pieces", limits.MAX_PIECES, lo=1, what="pieces")
    pieces = []
    for i, p in enumerate(raw):
        if not isinstance(p, dict):
            raise InputError(f"pieces[{i}]: must be an object, got {limits.got(p)}")
        for key in p:
            if key not in PIECE_KEYS:
                raise InputError(f"pieces[{i}].{key}: unknown key; allowed keys are "
                                 f"{', '.join(PIECE_KEYS)}")
        for key in ("degree", "knots", "control_points"):
            if key not in p:
                raise InputError(f"pieces[{i}].{key}: is required, got nothing")
        deg = limits.check_int(p["degree"], f"pieces[{i}].degree", 1, limits.MAX_DEGREE)
        for key in ("knots", "control_points"):
            if not isinstance(p[key], list):
                raise InputError(f"pieces[{i}].{key}: must be a list, got {limits.got(p[key])}")
        limits.check_count(len(p["control_points"]), f"pieces[{i}].control_points",
                           limits.MAX_CONTROL_POINTS, lo=deg + 1, what="control points")
        limits.check_count(len(p["knots"]), f"pieces[{i}].knots",
                           limits.MAX_CONTROL_POINTS + limits.MAX_DEGREE + 1, what="knots")
        try:
            cp = np.asarray(p["control_points"], dtype=float)
            kn = np.asarray(p["knots"], dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"pieces[{i}]: knots and control_points must be numbers") from None
        if cp.ndim == 2 and cp.shape[1] == 2:
            limits.check_coordinates(cp, f"pieces[{i}].control_points")
        if kn.ndim == 1 and not np.all(np.abs(kn) <= 1e6):
            raise InputError(f"pieces[{i}].knots: must be finite numbers within +-1e6, got "
                             f"{limits.got(p['knots'])}")
        if kn.ndim == 1 and kn.size >= 2:
            gaps = np.diff(kn)
            width = float(kn[-1] - kn[0])
            tiny = gaps[(gaps != 0) & (np.abs(gaps) < KNOT_GAP_RTOL * abs(width))]
            if tiny.size:
                raise InputError(f"pieces[{i}].knots: must be equal or at least "
                                 f"{KNOT_GAP_RTOL:g} of the knot range apart (the span "
                                 f"polynomials overflow otherwise), got a gap of {tiny[0]!r}")
        try:
            piece = SplinePiece(deg, kn, cp)
        except InputError as exc:
            raise InputError(f"pieces[{i}].{exc}") from None
        if np.all(cp == cp[0]):
            raise InputError(f"pieces[{i}].control_points: must not all be equal (a piece of "
                             f"zero length), got {cp.shape[0]} equal points")
        _stated(p, "length_m", f"pieces[{i}].length_m", piece.length_m, "m")
        if pieces:
            gap = float(np.hypot(*(piece.start_ne_m - pieces[-1].end_ne_m)))
            if gap > JUNCTION_TOL_M:
                raise InputError(f"pieces[{i}].control_points: must start where piece {i - 1} "
                                 f"ends (consecutive pieces), got a gap of {gap:.3f} m")
        pieces.append(piece)
    traj = Trajectory(tuple(pieces), float(v))
    _stated(d, "length_m", "length_m", traj.length_m, "m")
    _stated(d, "duration_s", "duration_s", traj.length_m / file_v, "s")
    return traj


def loads_trajectory(text: str, **kw) -> Trajectory:
    """Parse trajectory JSON text (depth, size and tree checks of the input policy first)."""
    return trajectory_from_dict(limits.load_json_text(text, "trajectory"), **kw)


def read_trajectory(path, **kw) -> Trajectory:
    """Read a trajectory JSON file of at most ``MAX_BYTES['trajectory']`` bytes."""
    return loads_trajectory(limits.read_text(path, str(path), "trajectory"), **kw)
