"""Point paths as CSV: a header line and columns ``x_north_m,y_east_m`` (local frame, m).

Other columns are allowed and ignored; blank lines and lines starting with ``#`` are skipped.
Errors name the line (1-based) and the column.
"""

from __future__ import annotations

import csv
import io
import math
from importlib import resources
from pathlib import Path

import numpy as np

from aerospline.errors import InputError
from aerospline.io import limits

COLUMNS = ("x_north_m", "y_east_m")
#: The example planner path shipped with the package (about 8 km, 150 m turns).
EXAMPLE_PATH = "example_path.csv"


def parse_path_csv(text: str, *, source: str = "path") -> np.ndarray:
    """Points (n, 2) (north_m, east_m) from CSV text; ``source`` prefixes error messages."""
    rows = [(i + 1, line) for i, line in enumerate(text.splitlines())
            if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise InputError(f"{source}: must hold a header line {','.join(COLUMNS)}, got an "
                         f"empty file")
    limits.check_count(len(rows) - 1, f"{source}: points", limits.MAX_PATH_POINTS,
                       what="points")
    header_line, header = rows[0]
    names = [h.strip() for h in next(csv.reader([header]))]
    cols = []
    for name in COLUMNS:
        if name not in names:
            raise InputError(f"{source} line {header_line}: header must name columns "
                             f"{','.join(COLUMNS)}, got {','.join(names)!r}")
        cols.append(names.index(name))
    out = np.empty((len(rows) - 1, 2))
    for k, (line_no, fields) in enumerate(
            zip((r[0] for r in rows[1:]), csv.reader(r[1] for r in rows[1:]), strict=True)):
        for c, (name, j) in enumerate(zip(COLUMNS, cols, strict=True)):
            if j >= len(fields):
                raise InputError(f"{source} line {line_no}, column {name}: must be a number, "
                                 f"got nothing")
            raw = fields[j].strip()
            try:
                v = float(raw)
            except ValueError:
                raise InputError(f"{source} line {line_no}, column {name}: must be a number, "
                                 f"got {limits.got(raw)}") from None
            if not math.isfinite(v):
                raise InputError(f"{source} line {line_no}, column {name}: must be finite, "
                                 f"got {limits.got(raw)}")
            if not abs(v) <= limits.COORD_LIMIT_M:
                raise InputError(f"{source} line {line_no}, column {name}: "
                                 f"{limits.RANGES['coordinate_m'].must()}, got {limits.got(raw)}")
            out[k, c] = v
    if out.shape[0] < 2:
        raise InputError(f"{source}: must hold at least two points, got {out.shape[0]}")
    return out


def read_path_csv(path) -> np.ndarray:
    """Points (n, 2), m, from a CSV file with columns ``x_north_m,y_east_m``."""
    return parse_path_csv(limits.read_text(path, str(path), "path"), source=str(path))


def format_path_csv(points_ne_m) -> str:
    """CSV text of points (n, 2), m, with the header ``x_north_m,y_east_m``."""
    q = np.asarray(points_ne_m, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2:
        raise InputError(f"points_ne_m: must be an (n, 2) array, got shape {q.shape}")
    buf = io.StringIO()
    buf.write(",".join(COLUMNS) + "\n")
    for n, e in q:
        buf.write(f"{float(n)!r},{float(e)!r}\n")
    return buf.getvalue()


def write_path_csv(points_ne_m, path) -> None:
    """Write points (n, 2), m, as a path CSV (lossless: shortest round-trip floats)."""
    Path(path).write_text(format_path_csv(points_ne_m))


def example_path_text() -> str:
    """Text of the packaged example path CSV."""
    return resources.files("aerospline").joinpath("data", EXAMPLE_PATH).read_text()


def read_example_path() -> np.ndarray:
    """The packaged example planner path, (n, 2) m."""
    return parse_path_csv(example_path_text(), source=f"aerospline/data/{EXAMPLE_PATH}")
