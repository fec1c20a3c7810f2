"""The trajectory JSON interchange format ``aerospline.trajectory/1``.

``{"format": "aerospline.trajectory/1", "frame": "local-ned", "speed_mps": V,
"pieces": [{"degree": 4, "knots": [...], "control_points": [[north_m, east_m], ...],
"length_m": L}, ...]}``; pieces are consecutive (one ends where the next begins).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from aerospline.errors import InputError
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


def trajectory_from_dict(d, *, speed_mps: float | None = None) -> Trajectory:
    """Parse and validate a trajectory mapping; errors name the field."""
    if not isinstance(d, dict):
        raise InputError(f"trajectory: must be a JSON object, got {type(d).__name__}")
    if d.get("format") != FORMAT:
        raise InputError(f"format: must be {FORMAT!r}, got {d.get('format')!r}")
    if d.get("frame", FRAME) != FRAME:
        raise InputError(f"frame: must be {FRAME!r}, got {d.get('frame')!r}")
    v = d.get("speed_mps") if speed_mps is None else speed_mps
    if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            and v > 0):
        raise InputError(f"speed_mps: must be a finite number > 0, got {v!r}")
    raw = d.get("pieces")
    if not isinstance(raw, list) or not raw:
        raise InputError(f"pieces: must be a non-empty list, got {raw!r}")
    pieces = []
    for i, p in enumerate(raw):
        if not isinstance(p, dict):
            raise InputError(f"pieces[{i}]: must be an object, got {p!r}")
        for key in ("degree", "knots", "control_points"):
            if key not in p:
                raise InputError(f"pieces[{i}].{key}: is required, got nothing")
        deg = p["degree"]
        if not (isinstance(deg, int) and not isinstance(deg, bool)):
            raise InputError(f"pieces[{i}].degree: must be an integer, got {deg!r}")
        try:
            cp = np.asarray(p["control_points"], dtype=float)
            kn = np.asarray(p["knots"], dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"pieces[{i}]: knots and control_points must be numbers") from None
        try:
            piece = SplinePiece(deg, kn, cp)
        except InputError as exc:
            raise InputError(f"pieces[{i}].{exc}") from None
        if pieces:
            gap = float(np.hypot(*(piece.start_ne_m - pieces[-1].end_ne_m)))
            if gap > JUNCTION_TOL_M:
                raise InputError(f"pieces[{i}].control_points: must start where piece {i - 1} "
                                 f"ends (consecutive pieces), got a gap of {gap:.3f} m")
        pieces.append(piece)
    return Trajectory(tuple(pieces), float(v))


def loads_trajectory(text: str, **kw) -> Trajectory:
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"trajectory: must be valid JSON, got {exc}") from None
    return trajectory_from_dict(d, **kw)


def read_trajectory(path, **kw) -> Trajectory:
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{path}: must be an existing trajectory JSON file, got no such file")
    return loads_trajectory(p.read_text(), **kw)
