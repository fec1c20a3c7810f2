"""Hypothesis strategies: valid inputs of every reader, and ways to break them.

Each ``valid_*`` strategy draws a document the reader accepts (a mission, a trajectory, a
scenario, a path CSV, a TOP instance, a link message); :func:`broken` then changes one to three
places of it: a key deleted, a value replaced by a hostile one (wrong type, out of range,
huge, tiny, NaN, a path-like id, a long string, deep nesting), a list emptied or blown up.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import yaml
from hypothesis import strategies as st

from aerospline.io import messages as msg
from aerospline.io.trajectory_json import trajectory_to_dict
from aerospline.spline import SplinePiece, Trajectory, clamped_uniform_knots

DATA = Path(__file__).resolve().parents[1] / "data"
MISSIONS = [yaml.safe_load((DATA / "missions" / n).read_text())
            for n in ("local_two_uav.yaml", "small_search.yaml")] + [
    json.loads((DATA / "missions" / "geo_one_uav.json").read_text())]
SCENARIO = json.loads((DATA / "scenarios" / "nfz-10km.json").read_text())


def _deep(n: int):
    out: list = []
    for _ in range(n):
        out = [out]
    return out


#: Values that break a field: types, ranges, sizes, ids that are paths, nesting.
HOSTILE = [
    None, True, False, "", " ", "x" * 10_000, "../../escaped", ".", "..", "a/b", "uav\n1",
    "\x00", "é", "1e308", 0, -1, 1, 10**400, -(10**400), 2**63, 1e308, -1e308, 1e154, -1e154,
    1e-308, 5e-324, 1e-9, 720, -720, 361, 1e6 + 1, 1e7 + 1, 65536, 2**32, [], {}, [1, 2],
    {"a": 1}, _deep(40), [[0.0, 0.0]] * 3,
]
#: Hostile values that only a mapping (not JSON text) can carry.
NON_JSON = [math.nan, math.inf, -math.inf]


def _paths(doc, prefix=()):
    """Every (path, value) of a JSON tree, the root excluded."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append((prefix + (k,), v))
            out.extend(_paths(v, prefix + (k,)))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.append((prefix + (i,), v))
            out.extend(_paths(v, prefix + (i,)))
    return out


def _parent(doc, path):
    node = doc
    for k in path[:-1]:
        node = node[k]
    return node


@st.composite
def broken(draw, valid, *, json_only: bool = True, max_changes: int = 3):
    """A document of ``valid`` with one to ``max_changes`` hostile changes."""
    doc = copy.deepcopy(draw(valid))
    pool = HOSTILE if json_only else HOSTILE + NON_JSON
    for _ in range(draw(st.integers(1, max_changes))):
        paths = _paths(doc)
        if not paths:
            break
        path, value = draw(st.sampled_from(paths))
        parent = _parent(doc, path)
        op = draw(st.sampled_from(["replace", "replace", "replace", "delete", "grow", "wrap",
                                   "key"]))
        key = path[-1]
        if op == "delete":
            del parent[key]
        elif op == "grow" and isinstance(value, list) and value:
            parent[key] = copy.deepcopy(value) * draw(st.sampled_from([2, 50, 3000]))
        elif op == "wrap":
            value = copy.deepcopy(value)
            parent[key] = [value] if draw(st.booleans()) else {"x": value}
        elif op == "key" and isinstance(parent, dict):
            parent[draw(st.sampled_from(["bogus", "Name", "id ", "speed", "\x00"]))] = \
                copy.deepcopy(value)
        else:
            parent[key] = copy.deepcopy(draw(st.sampled_from(pool)))
    return doc


# -- valid inputs -------------------------------------------------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def valid_mission(draw):
    """One of the test missions with a few of its values moved within their ranges."""
    doc = copy.deepcopy(draw(st.sampled_from(MISSIONS)))
    v = doc["vehicles"][0]
    v["start"]["heading_deg"] = draw(st.floats(-360, 360))
    v["time_budget_s"] = draw(st.floats(600, 5000))
    if "wind" in doc:
        doc["wind"]["from_deg"] = draw(st.floats(0, 359))
    doc["vehicles"][0]["id"] = draw(st.from_regex(r"\A[A-Za-z0-9][A-Za-z0-9_-]{0,8}\Z"))
    ids = [x["id"] for x in doc["vehicles"]]
    if len(set(ids)) != len(ids) or any(f["vehicle"] not in ids for f in doc.get("faults", [])):
        doc.pop("faults", None)
        doc["vehicles"][0]["id"] = "uav1" if doc["vehicles"][-1]["id"] != "uav1" else "uav9"
    return doc


def _piece(rng: np.random.Generator, start: np.ndarray, length: float) -> SplinePiece:
    psi = rng.uniform(-np.pi, np.pi)
    steps = np.linspace(0.0, length, 12)
    bend = rng.uniform(-0.2, 0.2) * steps**2 / max(length, 1.0)
    cp = start + np.column_stack([steps * np.cos(psi) - bend * np.sin(psi),
                                  steps * np.sin(psi) + bend * np.cos(psi)])
    return SplinePiece(4, clamped_uniform_knots(4, 12), cp)


@st.composite
def valid_trajectory(draw):
    """A trajectory document of 1-4 consecutive 12-point quartic pieces."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(1, 4))
    pieces, start = [], rng.uniform(-5000, 5000, 2)
    for _ in range(n):
        p = _piece(rng, start, float(rng.uniform(50, 2000)))
        pieces.append(p)
        start = p.end_ne_m
    return trajectory_to_dict(Trajectory(tuple(pieces), draw(st.floats(5.0, 60.0))))


@st.composite
def valid_scenario(draw):
    """The 10 km obstacle scenario with its radius, speed and poses moved."""
    doc = copy.deepcopy(SCENARIO)
    doc["turning_radius_m"] = draw(st.floats(60.0, 400.0))
    doc["aircraft"]["V_ms"] = draw(st.floats(10.0, 40.0))
    doc["start"]["heading_deg"] = draw(st.floats(-180, 180))
    doc["start"].pop("yaw_rad", None)
    return doc


@st.composite
def valid_path_csv(draw):
    """CSV text of 2-60 points, with an optional extra column and comment lines."""
    pts = draw(st.lists(st.tuples(st.floats(-1e5, 1e5), st.floats(-1e5, 1e5)),
                        min_size=2, max_size=60))
    extra = draw(st.booleans())
    lines = ["x_north_m,y_east_m" + (",note" if extra else "")]
    for n, e in pts:
        lines.append(f"{n!r},{e!r}" + (",x" if extra else ""))
    if draw(st.booleans()):
        lines.insert(1, "# a comment")
    return "\n".join(lines) + "\n"


@st.composite
def valid_top(draw):
    """A small Chao-Golden-Wasil instance."""
    n = draw(st.integers(2, 12))
    m = draw(st.integers(1, 4))
    tmax = draw(st.floats(0.0, 100.0))
    pts = draw(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(0, 30)),
                        min_size=n, max_size=n))
    body = "\n".join(f"{x!r} {y!r} {s!r}" for x, y, s in pts)
    return f"n {n}\nm {m}\ntmax {tmax!r}\n{body}\n"


TEXT_HOSTILE = ["", "nan", "inf", "-inf", "1e308", "1e-308", "10" + "0" * 400, "abc",
                "\x00", "\xff", "é", " ", ",", "1,2,3", "x_north_m,y_east_m", "#",
                "n 60000", "m 1000000000000", "tmax -1"]


@st.composite
def broken_text(draw, valid):
    """Text of ``valid`` with tokens or lines replaced, deleted or repeated."""
    lines = draw(valid).split("\n")
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["token", "token", "delete", "repeat", "insert"]))
        if op == "token":
            toks = lines[i].replace(",", " , ").split(" ")
            j = draw(st.integers(0, len(toks) - 1))
            toks[j] = draw(st.sampled_from(TEXT_HOSTILE))
            lines[i] = " ".join(toks).replace(" , ", ",")
        elif op == "delete":
            del lines[i]
            if not lines:
                lines = [""]
        elif op == "repeat":
            lines[i:i + 1] = [lines[i]] * draw(st.sampled_from([2, 100]))
        else:
            lines.insert(i, draw(st.sampled_from(TEXT_HOSTILE)))
    return "\n".join(lines)


@st.composite
def valid_message(draw):
    """An encoded piece message with its fields drawn from the encoder's ranges."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    piece = _piece(rng, rng.uniform(-9e5, 9e5, 2), float(rng.uniform(1, 3000)))
    return msg.encode_piece(piece, vehicle_id=draw(st.integers(0, 0xFFFF)),
                            segment_index=draw(st.integers(0, 0xFFFFFFFF)),
                            start_time_s=draw(st.floats(0, 1e7)),
                            speed_mps=draw(st.floats(1.0, 300.0)))
