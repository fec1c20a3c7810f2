"""The input policy: one table of limits and the checks every reader uses (docs/input-limits.md).

Every reader (mission file, scenario, trajectory JSON, path CSV, TOP instance, link message)
and every command-line option takes its ranges from here, so a quantity has one allowed range
wherever it enters. A refusal is one line that names the field, the allowed range and the
value::

    vehicles[0].start.heading_deg: must be in [-360, 360] deg, got 720.0

The limits are of three kinds:

* **physical ranges** (:data:`RANGES`): what a fixed-wing surveillance mission can contain
  (airspeeds, bank and roll rates, times, radii, rates, coordinates within
  :data:`COORD_LIMIT_M` of the origin). Outside them the arithmetic of the planner, the
  spline fit or the simulator either overflows or answers something meaningless.
* **sizes** (:data:`MAX_BYTES`, :data:`MAX_DEPTH`, the ``MAX_*`` counts): they keep memory and
  time bounded before any parsing starts (a size cap, a nesting-depth check on the token
  stream, no YAML aliases).
* **names**: vehicle and target ids are names, never paths (:data:`ID_PATTERN`); labels (zone
  and mission names) are one printable line.

The functions raise :class:`~aerospline.errors.InputError`; they accept Python and numpy
numbers, refuse ``bool``, NaN, infinities and integers too large for a float.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from aerospline.errors import InputError

__all__ = [
    "COORD_LIMIT_M", "ID_PATTERN", "LABEL_MAX_CHARS", "MAX_BYTES", "MAX_DEPTH", "MAX_NODES",
    "RANGES", "Range", "check_coordinates", "check_count", "check_depth_json", "check_gust",
    "check_id",
    "check_int", "check_label", "check_number", "check_tree", "got", "limit", "load_json_text",
    "read_text",
]


def got(value: Any, width: int = 60) -> str:
    """``repr`` of a refused value, cut to ``width`` characters (a 10,000-character id)."""
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def _fmt(x: float) -> str:
    return f"{x:g}"


@dataclass(frozen=True)
class Range:
    """An allowed interval of one quantity, in its edge unit, with the reason for the bounds."""

    lo: float
    hi: float
    unit: str
    reason: str
    lo_open: bool = False
    hi_open: bool = False

    def must(self) -> str:
        """``must be in [lo, hi] unit`` (open ends as parentheses)."""
        unit = f" {self.unit}" if self.unit else ""
        return (f"must be in {'(' if self.lo_open else '['}{_fmt(self.lo)}, {_fmt(self.hi)}"
                f"{')' if self.hi_open else ']'}{unit}")

    def contains(self, v: float) -> bool:
        lo_ok = v > self.lo if self.lo_open else v >= self.lo
        hi_ok = v < self.hi if self.hi_open else v <= self.hi
        return bool(lo_ok and hi_ok)


#: Largest |north| or |east| of any position, m, from the local frame's origin. The local
#: tangent plane stays within about 0.1 % of the ellipsoid's distances out to a few hundred
#: kilometres; 1,000 km keeps squares and sums of coordinates far from overflow and fits the
#: link message's int32 centimetres (21,474 km) with room to spare.
COORD_LIMIT_M = 1.0e6

#: Every physical quantity that enters through a file or an option: name -> Range.
RANGES: dict[str, Range] = {
    "coordinate_m": Range(-COORD_LIMIT_M, COORD_LIMIT_M, "m",
                          "1,000 km of the origin: the local tangent plane's validity"),
    "airspeed_mps": Range(1.0, 300.0, "m/s",
                          "fixed-wing flight below Mach 0.9; below 1 m/s no aircraft flies and "
                          "turn radii V^2 / (g tan phi) collapse"),
    "wind_mps": Range(0.0, 100.0, "m/s", "above hurricane force; also below the airspeed"),
    "gust_mps": Range(0.0, 50.0, "m/s", "standard deviation of a gust component"),
    "heading_deg": Range(-360.0, 360.0, "deg", "one turn either way; wrapped inside"),
    "heading_rad": Range(-2 * math.pi, 2 * math.pi, "rad", "one turn either way; wrapped "
                         "inside"),
    "bank_deg": Range(0.0, 80.0, "deg", "tan(80 deg) = 5.7 g already", lo_open=True,
                      hi_open=True),
    "roll_rate_dps": Range(1.0, 720.0, "deg/s",
                           "below 1 deg/s a 30 deg bank takes half a minute; two turns a "
                           "second is aerobatic"),
    "roll_time_constant_s": Range(0.01, 10.0, "s", "first-order roll response (Eq. 1)"),
    "roll_control_derivative": Range(1e-3, 1e3, "1/s", "L_delta_a of Eq. 1"),
    "time_s": Range(0.0, 1.0e7, "s",
                    "115 days: longer than any sortie, and small enough that a time plus a "
                    "step is still a different float at millisecond resolution"),
    "budget_s": Range(1.0, 1.0e6, "s", "one second to 11.6 days of flight"),
    "orbit_s": Range(0.0, 86400.0, "s", "one day of confirmation orbit"),
    "altitude_m": Range(0.0, 20000.0, "m", "the geodetic conversion is done at this height",
                        lo_open=True),
    "height_m": Range(-500.0, 10000.0, "m", "origin heights on the Earth's surface"),
    "radius_m": Range(0.0, 100000.0, "m", "sensor footprints, ranges and turn radii up to "
                      "100 km", lo_open=True),
    "buffer_m": Range(0.0, 100000.0, "m", "a zone buffer up to 100 km"),
    "rate_hz": Range(0.01, 1000.0, "Hz", "one message per 100 s to one per millisecond: the "
                     "simulator steps at most this often"),
    "probability": Range(0.0, 1.0, "", "a probability"),
    "tolerance_m": Range(0.01, 10000.0, "m",
                         "1 cm is the link message's resolution; below it the fit needs a "
                         "piece per input point"),
    "segment_s": Range(0.1, 3600.0, "s", "a coordination segment between 0.1 s and one hour"),
    "time_limit_s": Range(0.001, 86400.0, "s", "a search limit between 1 ms and one day"),
    "time_scale": Range(0.0, 1000.0, "", "mission seconds per wall second: the flying "
                        "system runs up to 1000 times real time", lo_open=True),
    "epoch_s": Range(0.0, 1.0e10, "s", "a UNIX time, up to the year 2286"),
    "tick_rate_hz": Range(1.0, 100.0, "Hz", "the companion computer's guidance loop"),
    "link_loss": Range(0.0, 0.95, "", "artificial loss on every link of the flying system; "
                       "above 95 % the mission upload and the heartbeats seldom get through"),
    "startup_s": Range(1.0, 300.0, "s", "wall time the fleet waits for its programs to start"),
    "top_value": Range(-1.0e9, 1.0e9, "", "TOP coordinates, scores and tmax: sums of a "
                       "few thousand of them stay exact to far below one unit"),
}


def limit(name: str) -> Range:
    """The :class:`Range` called ``name`` (a key of :data:`RANGES`)."""
    return RANGES[name]


#: Largest input file, bytes, per kind. Reading and parsing stay well under a second.
MAX_BYTES: dict[str, int] = {
    "mission": 1 << 20,  # 1 MiB of YAML: pure-Python YAML parses it in about a second
    "scenario": 4 << 20,
    "trajectory": 16 << 20,  # JSON: about 10,000 pieces written with indent
    "path": 16 << 20,  # about 400,000 CSV points
    "top": 1 << 20,
    "plan": 16 << 20,
}
#: Deepest nesting of lists and mappings in a JSON or YAML document. The deepest legal
#: document (a mission: mission > targets > [i] > locations > [j] > path > [k] > position)
#: has 8 levels; Python's recursion limit is about 1,000.
MAX_DEPTH = 32
#: Most lists, mappings and scalars in one parsed document.
MAX_NODES = 2_000_000
#: Counts that keep a plan's work bounded.
MAX_VEHICLES = 64
MAX_TARGETS = 256
MAX_LOCATIONS = 256  # per target
MAX_ZONES = 256
MAX_POLYGON_POINTS = 10_000  # area, zone or location path
MAX_PATH_POINTS = 400_000  # path CSV rows
MAX_PIECES = 10_000  # trajectory pieces
MAX_CONTROL_POINTS = 64  # per piece (the paper's pieces have 12)
MAX_DEGREE = 7
MAX_TOP_POINTS = 1_000  # TOP instance: an N x N distance matrix of 8 MB
MAX_TOP_VEHICLES = 64
#: Longest string anywhere in a document (ids and labels are shorter still).
MAX_STRING_CHARS = 4096
#: Vehicle and target ids: a letter or digit, then letters, digits, ``_`` or ``-``; 1 to 32
#: characters. They name files and folders, so ``.``, ``..``, ``/``, spaces and newlines are
#: never part of one.
ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,31}")
#: Labels (mission, zone and airframe names): printable, one line, not blank.
LABEL_MAX_CHARS = 64
_INT_FLOAT_LIMIT = 2**1023  # float(int) overflows beyond about 1.8e308


# -- numbers ----------------------------------------------------------------------------------

def check_number(value: Any, field: str, rng: Range | str | None = None) -> float:
    """``value`` as a float, refusing non-numbers, bool, NaN, infinities, huge integers and
    values outside ``rng`` (a :class:`Range` or a key of :data:`RANGES`)."""
    if isinstance(rng, str):
        rng = RANGES[rng]
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)):
        raise InputError(f"{field}: must be a number, got {got(value)}")
    if isinstance(value, (int, np.integer)) and abs(int(value)) >= _INT_FLOAT_LIMIT:
        raise InputError(f"{field}: must be a number a float can hold"
                         f"{(', ' + rng.must()) if rng else ''}, got an integer of "
                         f"{len(str(abs(int(value))))} digits")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{field}: must be a finite number"
                         f"{(', ' + rng.must()[5:]) if rng else ''}, got {got(value)}")
    if rng is not None and not rng.contains(v):
        raise InputError(f"{field}: {rng.must()}, got {got(value)}")
    return v


def check_gust(wind_mps: float, gust_mps: float, min_airspeeds_mps, field: str) -> None:
    """A gust must leave every vehicle flyable: wind + gust below each minimum airspeed.

    ``gust_mps`` is the standard deviation of one gust component. With gusts (``gust_mps >
    0``), an aircraft slowed to its minimum airspeed ``V_min`` for coordination keeps a ground
    speed upwind only while ``wind + gust < V_min``; so the gust must lie in ``[0, V_min -
    wind)`` for every vehicle (``min_airspeeds_mps``: vehicle name -> ``V_min`` in m/s). Calm
    gusts (0) leave the rule to the wind's own check (below the cruise airspeed).

    >>> check_gust(5.0, 30.0, {"uav1": 17.0}, "wind.gust_mps")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    aerospline.errors.InputError: wind.gust_mps: must be in [0, 12) m/s (wind 5 m/s + gust ...
    """
    if not gust_mps > 0:
        return
    for name, v_min in min_airspeeds_mps.items():
        if not wind_mps + gust_mps < v_min:
            room = max(v_min - wind_mps, 0.0)
            raise InputError(f"{field}: must be in [0, {_fmt(room)}) m/s (wind {_fmt(wind_mps)} "
                             f"m/s + gust below {name}'s minimum airspeed {_fmt(v_min)} m/s), "
                             f"got {_fmt(gust_mps)}")


def check_int(value: Any, field: str, lo: int, hi: int) -> int:
    """``value`` as an int in [lo, hi] (bool and floats refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{field}: must be an integer in [{lo}, {hi}], got {got(value)}")
    if not lo <= int(value) <= hi:
        text = str(int(value))
        shown = text if len(text) <= 24 else f"an integer of {len(text.lstrip('-'))} digits"
        raise InputError(f"{field}: must be an integer in [{lo}, {hi}], got {shown}")
    return int(value)


def check_count(n: int, field: str, hi: int, *, lo: int = 0, what: str = "items") -> None:
    """A count of things (vehicles, points, pieces) in [lo, hi]."""
    if not lo <= n <= hi:
        raise InputError(f"{field}: must hold {lo} to {hi} {what}, got {n}")


def check_coordinates(pts: np.ndarray, field: str) -> None:
    """Every coordinate of an (n, 2) array finite and within :data:`COORD_LIMIT_M` (m)."""
    a = np.asarray(pts, dtype=float)
    bad = ~(np.abs(a) <= COORD_LIMIT_M)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        where = "".join(f"[{i}]" for i in idx)
        raise InputError(f"{field}{where}: {RANGES['coordinate_m'].must()} (within "
                         f"{COORD_LIMIT_M:g} m of the origin), got {a[idx]!r}")


# -- names ------------------------------------------------------------------------------------

def check_id(value: Any, field: str) -> str:
    """A vehicle or target id: :data:`ID_PATTERN` (a name, never a path)."""
    if not isinstance(value, str):
        raise InputError(f"{field}: must be an id (a string), got {got(value)}")
    if ID_PATTERN.fullmatch(value) is None:
        raise InputError(f"{field}: must be an id of 1-32 letters, digits, '_' or '-' "
                         f"starting with a letter or digit, got {got(value, 40)}")
    return value


def check_label(value: Any, field: str) -> str:
    """A display name: a printable, non-blank line of at most :data:`LABEL_MAX_CHARS`."""
    if not isinstance(value, str):
        raise InputError(f"{field}: must be a string, got {got(value)}")
    if not value.strip() or len(value) > LABEL_MAX_CHARS or not value.isprintable():
        raise InputError(f"{field}: must be a printable, non-blank name of at most "
                         f"{LABEL_MAX_CHARS} characters, got {got(value, 40)}")
    return value


# -- files and documents ----------------------------------------------------------------------

def read_text(path: str | os.PathLike, field: str, kind: str) -> str:
    """Text of a UTF-8 file of at most ``MAX_BYTES[kind]`` bytes, without NUL characters."""
    p = Path(path)
    limit_bytes = MAX_BYTES[kind]
    named = "" if str(p) == field else f" ({str(p)!r})"
    try:
        size = p.stat().st_size
        if not p.is_file():
            raise InputError(f"{field}: must be a regular file, got a directory or device"
                             f"{named}")
        if size > limit_bytes:
            raise InputError(f"{field}: must be at most {limit_bytes} bytes, got {size}{named}")
        with open(p, "rb") as fh:
            data = fh.read(limit_bytes + 1)
    except FileNotFoundError:
        raise InputError(f"{field}: must be an existing file, got no such file{named}") from None
    except OSError as exc:
        raise InputError(f"{field}: must be a readable file, got {exc.strerror or exc}{named}"
                         ) from None
    if len(data) > limit_bytes:
        raise InputError(f"{field}: must be at most {limit_bytes} bytes, got more{named}")
    return decode_text(data, field)


def decode_text(data: bytes, field: str) -> str:
    """UTF-8 text of ``data``; a refusal names the byte offset, and NUL characters are refused."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{field}: must be UTF-8 text, got byte {data[exc.start]:#04x} at "
                         f"offset {exc.start}") from None
    nul = text.find("\x00")
    if nul >= 0:
        line = text.count("\n", 0, nul) + 1
        raise InputError(f"{field}: must be text without NUL characters, got one on line {line}")
    return text


_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.DOTALL)


def check_depth_json(text: str, field: str, max_depth: int = MAX_DEPTH) -> None:
    """Refuse JSON text nested deeper than ``max_depth`` before ``json.loads`` recurses."""
    raw = _JSON_STRING.sub(b"", text.encode("utf-8", "surrogatepass"))
    a = np.frombuffer(raw, dtype=np.uint8)
    if not a.size:
        return
    step = ((a == ord("[")) | (a == ord("{"))).astype(np.int32) - (
        (a == ord("]")) | (a == ord("}"))).astype(np.int32)
    depth = int(np.max(np.cumsum(step)))
    if depth > max_depth:
        raise InputError(f"{field}: must nest lists and objects at most {max_depth} deep, "
                         f"got {depth} levels")


def load_json_text(text: str, field: str) -> Any:
    """Parse JSON text with the depth and tree checks of this policy."""
    check_depth_json(text, field)
    try:
        doc = json.loads(text, parse_constant=_refuse_constant)
    except json.JSONDecodeError as exc:
        raise InputError(f"{field}: must be valid JSON, got {exc.msg} at line {exc.lineno}, "
                         f"column {exc.colno}") from None
    except _ConstantError as exc:
        raise InputError(f"{field}: must be valid JSON (no NaN or Infinity), got {exc}"
                         ) from None
    except RecursionError:  # pragma: no cover - the depth check comes first
        raise InputError(f"{field}: must nest at most {MAX_DEPTH} deep, got deeper") from None
    check_tree(doc, field)
    return doc


class _ConstantError(ValueError):
    pass


def _refuse_constant(name: str):
    raise _ConstantError(name)


def check_tree(doc: Any, field: str) -> None:
    """Walk a parsed document: depth, node count, integers a float cannot hold, long strings.

    Every refusal names the key path (``pieces[3].knots[0]``).
    """
    stack: list[tuple[Any, str, int]] = [(doc, "", 0)]
    nodes = 0
    while stack:
        node, path, depth = stack.pop()
        nodes += 1
        if nodes > MAX_NODES:
            raise InputError(f"{field}: must hold at most {MAX_NODES} values, got more")
        where = path or field
        if isinstance(node, dict):
            if depth >= MAX_DEPTH:
                raise InputError(f"{where}: must nest at most {MAX_DEPTH} deep, got deeper")
            for k, v in node.items():
                if not isinstance(k, str):
                    raise InputError(f"{where}: keys must be strings, got {got(k)}")
                if len(k) > MAX_STRING_CHARS:
                    raise InputError(f"{where}: keys must be at most {MAX_STRING_CHARS} "
                                     f"characters, got {len(k)}")
                stack.append((v, f"{path}.{k}" if path else k, depth + 1))
        elif isinstance(node, list):
            if depth >= MAX_DEPTH:
                raise InputError(f"{where}: must nest at most {MAX_DEPTH} deep, got deeper")
            stack.extend((v, f"{path}[{i}]", depth + 1) for i, v in enumerate(node))
        elif isinstance(node, bool) or node is None:
            continue
        elif isinstance(node, int):
            if abs(node) >= _INT_FLOAT_LIMIT:
                raise InputError(f"{where}: must be a number a float can hold, got an integer "
                                 f"of {len(str(abs(node)))} digits")
        elif isinstance(node, float):
            if not math.isfinite(node):
                raise InputError(f"{where}: must be a finite number, got {node!r}")
        elif isinstance(node, str):
            if len(node) > MAX_STRING_CHARS:
                raise InputError(f"{where}: must be a string of at most {MAX_STRING_CHARS} "
                                 f"characters, got {len(node)}")


# -- YAML -------------------------------------------------------------------------------------

class BoundedComposer:
    """Mixin for a PyYAML loader: refuses aliases and nesting deeper than :data:`MAX_DEPTH`
    while the node tree is composed, before any object is built (an alias bomb never
    expands)."""

    _depth = 0

    def compose_node(self, parent, index):  # noqa: D102 (PyYAML hook)
        if self.check_event(yaml.events.AliasEvent):
            event = self.peek_event()
            mark = event.start_mark
            raise yaml.composer.ComposerError(
                None, None, f"aliases (*{event.anchor}) are not allowed", mark)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                event = self.peek_event()
                raise yaml.composer.ComposerError(
                    None, None, f"nesting deeper than {MAX_DEPTH} levels", event.start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1
