"""Reader of the Chao, Golden & Wasil (1996) team orienteering instance files.

Format (docs/background.md §6)::

    n N          number of points
    m P          number of vehicles
    tmax T       route length limit of every vehicle
    x y S        N lines: coordinates and score; the first point is the start, the last the end

Distances are Euclidean. Fields may be separated by any whitespace; blank lines at the end are
ignored. Every malformed line raises :class:`InputError` naming the line and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aerospline.errors import InputError
from aerospline.io import limits

__all__ = ["TopInstance", "euclidean_route_length", "load_top_instance", "parse_top_instance"]


@dataclass(frozen=True)
class TopInstance:
    """A Chao-Golden-Wasil team orienteering instance.

    Attributes
    ----------
    name
        Instance name (file name without ``.txt``), e.g. ``"p4.2.a"``.
    points
        (N, 2) point coordinates (x, y), in the file's unit (dimensionless).
    scores
        (N,) point scores; point 0 is the start and point N-1 the end.
    n_vehicles
        Number of vehicles m.
    tmax
        Route length limit of every vehicle.
    """

    name: str
    points: np.ndarray
    scores: np.ndarray
    n_vehicles: int
    tmax: float

    @property
    def start(self) -> int:
        """Index of the start point (0)."""
        return 0

    @property
    def end(self) -> int:
        """Index of the end point (N - 1)."""
        return self.points.shape[0] - 1

    def distance_matrix(self) -> np.ndarray:
        """(N, N) Euclidean distances, ``np.hypot`` of the coordinate differences."""
        d = self.points[:, None, :] - self.points[None, :, :]
        return np.hypot(d[..., 0], d[..., 1])

    def route_length(self, route) -> float:
        """Length of a route of point indices: ``math.hypot`` of each leg, summed left to right
        in visiting order (what a reader of the file would compute)."""
        return euclidean_route_length(self.points.tolist(), route)

    def within_tmax(self, routes) -> list[list[int]]:
        """Copies of ``routes`` whose :meth:`route_length` is <= ``tmax``.

        A solver checks ``np.hypot`` legs; should a route's ``math.hypot`` sum exceed ``tmax``
        at the last ulp, its lowest-score visits are dropped until it fits (a route that cannot
        fit even without visits becomes empty).
        """
        out = []
        for r in routes:
            r = [int(v) for v in r]
            while len(r) > 2 and not self.route_length(r) <= self.tmax:
                del r[min(range(1, len(r) - 1), key=lambda i: self.scores[r[i]])]
            if r and not self.route_length(r) <= self.tmax:
                r = []
            out.append(r)
        return out


def euclidean_route_length(points, route) -> float:
    """Route length over ``points`` (a list of (x, y)): ``math.hypot`` of each leg, summed left
    to right in visiting order."""
    total = 0.0
    for a, b in zip(route[:-1], route[1:], strict=True):
        total += math.hypot(points[b][0] - points[a][0], points[b][1] - points[a][1])
    return total


def _header(lines: list[str], index: int, key: str, where: str) -> str:
    if index >= len(lines):
        raise InputError(f"{where}:{index + 1}: {key}: must be a '{key} <value>' line, got EOF")
    fields = lines[index].split()
    if len(fields) != 2 or fields[0] != key:
        raise InputError(
            f"{where}:{index + 1}: {key}: must be a '{key} <value>' line, got {lines[index]!r}"
        )
    return fields[1]


def _number(text: str, field: str, *, integer: bool = False) -> float:
    try:
        value = int(text) if integer else float(text)
    except ValueError:
        kind = "an integer" if integer else "a number"
        raise InputError(f"{field}: must be {kind}, got {limits.got(text)}") from None
    if integer:
        if abs(value) > 10**15:
            raise InputError(f"{field}: must be an integer below 1e15, got an integer of "
                             f"{len(str(abs(value)))} digits")
        return value
    if not math.isfinite(value):
        raise InputError(f"{field}: must be finite, got {limits.got(text)}")
    return limits.check_number(value, field, "top_value")


def parse_top_instance(text: str, *, name: str = "instance") -> TopInstance:
    """Parse the text of a Chao-Golden-Wasil file.

    Parameters
    ----------
    text
        File contents.
    name
        Instance name used in the result and in error messages.

    Raises
    ------
    InputError
        A missing or malformed header, a point line without exactly three numbers, a negative
        score or tmax, fewer than 2 or more than ``n`` points, or m < 1.
    """
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    where = name
    n = int(_number(_header(lines, 0, "n", where), f"{where}:1: n", integer=True))
    if not 2 <= n <= limits.MAX_TOP_POINTS:
        raise InputError(f"{where}:1: n: must be in [2, {limits.MAX_TOP_POINTS}] (a start, an "
                         f"end, and an N x N distance matrix that fits in memory), got {n}")
    m = int(_number(_header(lines, 1, "m", where), f"{where}:2: m", integer=True))
    if not 1 <= m <= limits.MAX_TOP_VEHICLES:
        raise InputError(f"{where}:2: m: must be in [1, {limits.MAX_TOP_VEHICLES}], got {m}")
    tmax = _number(_header(lines, 2, "tmax", where), f"{where}:3: tmax")
    if tmax < 0.0:
        raise InputError(f"{where}:3: tmax: must be >= 0, got {tmax}")
    body = lines[3:]
    if len(body) != n:
        raise InputError(
            f"{where}: points: must be n = {n} lines after the header, got {len(body)}"
        )
    pts = np.empty((n, 2))
    scores = np.empty(n)
    for i, line in enumerate(body):
        lineno = i + 4
        fields = line.split()
        if len(fields) != 3:
            raise InputError(
                f"{where}:{lineno}: point {i}: must be 'x y score' (3 numbers), got {line!r}"
            )
        pts[i, 0] = _number(fields[0], f"{where}:{lineno}: point {i} x")
        pts[i, 1] = _number(fields[1], f"{where}:{lineno}: point {i} y")
        scores[i] = _number(fields[2], f"{where}:{lineno}: point {i} score")
        if scores[i] < 0.0:
            raise InputError(f"{where}:{lineno}: point {i} score: must be >= 0, got {fields[2]}")
    return TopInstance(name=name, points=pts, scores=scores, n_vehicles=m, tmax=float(tmax))


def load_top_instance(path: str | Path) -> TopInstance:
    """Read a Chao-Golden-Wasil instance file; the name is the file name without ``.txt``."""
    path = Path(path)
    name = path.name[:-4] if path.name.endswith(".txt") else path.name
    return parse_top_instance(limits.read_text(path, str(path), "top"), name=name)
