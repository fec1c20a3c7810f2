"""The run viewer: one offline HTML page built from a run folder's files alone.

The page is a template (``assets/viewer.html``) with its style (``viewer.css``), its script
(``viewer.js``, vanilla JavaScript drawing on canvases) and the run's data (one JSON object)
inlined, so it opens from disk with no network access. The build is deterministic: the same
folder gives the same bytes (files are read in sorted order, numbers are rounded to fixed
decimals, nothing depends on the clock or the machine).

The data object (``viewer_data``) holds, in the mission's local frame (x north, y east, m):

* ``mission``: area, no-fly zones with their buffered outlines, targets (probable locations as
  polylines, true positions), vehicles (airframe limits, sensor footprint radius, start, goal)
  and, when the mission has an ``origin``, a cubic fit of WGS-84 latitude and longitude over
  the map (from :func:`aerospline.io.geodesy.ne_to_geodetic`, i.e. pymap3d), used on hover;
* ``logs``: each vehicle's flown log (time, position, heading, bank, speed, command,
  cross-track error, phase, coordination state), as in its CSV;
* ``legs``: every trajectory sent (by phase), sampled every 20 m at most, with the positions
  of its segment boundaries (a coordinated trajectory holds one piece per equal-duration
  segment, so these are its pieces' starts) and their nominal mission times;
* ``events``: ``events.jsonl`` as written; ``detections`` and ``orbits`` derived from it;
* ``team``: least separation between aircraft over time and, when the logs carry the
  coordination states ξ, the coordination error max |ξ_i − ξ_j| (Sec. 6.3).
"""

from __future__ import annotations

import csv
import html
import json
import math
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

import numpy as np

from aerospline.errors import InputError

__all__ = ["VIEWER_FILE", "build_viewer", "viewer_data", "write_run_context", "write_viewer"]

#: The page every command writes in its output folder.
VIEWER_FILE = "viewer.html"
#: The mission copied into a run folder (what the page draws the area, zones and limits from).
MISSION_COPY = "mission.yaml"
_MISSION_NAMES = (MISSION_COPY, "mission.yml", "mission.json")
_SUMMARIES = (("summary.json", "run"), ("simulate.json", "simulate"), ("fly.json", "fly"))
#: Largest spacing of the sampled sent trajectories, m.
LEG_SPACING_M = 20.0
#: Grid step of the team series (separation, coordination error), s.
TEAM_STEP_S = 0.5
_PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b",
            "#e377c2")
# CSV column -> key in the page's data, decimals kept
_LOG_COLUMNS = (("time_s", "t", 3), ("north_m", "n", 2), ("east_m", "e", 2),
                ("heading_deg", "hdg", 2), ("bank_deg", "bank", 2), ("speed_mps", "spd", 2),
                ("airspeed_mps", "spd", 2), ("speed_command_mps", "cmd", 2),
                ("cross_track_m", "xt", 2), ("phase", "phase", 0), ("xi_s", "xi", 3))


# -- writing what the page needs ---------------------------------------------------------------
def write_run_context(out_dir, *, mission_text: str | None = None,
                      mission_file: str | Path | None = None, trajectories=None,
                      segment_start_s=None) -> list[Path]:
    """Copy into a run folder what its page needs and the folder does not hold yet.

    Parameters
    ----------
    out_dir : path
        The run folder.
    mission_text : str, optional
        The mission document; written as ``mission.yaml``.
    mission_file : path, optional
        A mission file, or a folder holding ``mission.yaml``/``.yml``/``.json`` (a plan
        folder); copied as ``mission.yaml`` when ``mission_text`` is None. A path that is
        neither is ignored (the page then shows no area, zones or limits).
    trajectories : mapping of str to Trajectory, optional
        The trajectory each vehicle flew, written as ``trajectories/<vehicle>_p00.json``
        unless the folder already has trajectories.
    segment_start_s : sequence of float, optional
        Mission times at which the team's segments start (one piece of each trajectory per
        segment), stored with them.

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if mission_text is None and mission_file is not None:
        src = Path(mission_file)
        if src.is_dir():
            src = next((src / n for n in _MISSION_NAMES if (src / n).is_file()), src)
        if src.is_file():
            mission_text = src.read_text(encoding="utf-8")
    if mission_text is not None:
        p = out / MISSION_COPY
        p.write_text(mission_text, encoding="utf-8")
        written.append(p)
    tdir = out / "trajectories"
    if trajectories and not (tdir.is_dir() and any(tdir.glob("*.json"))):
        from aerospline.io.trajectory_json import write_trajectory

        tdir.mkdir(exist_ok=True)
        seg = [float(s) for s in segment_start_s] if segment_start_s is not None else []
        for vid, traj in trajectories.items():
            p = tdir / f"{vid}_p00.json"
            write_trajectory(traj, p, vehicle=vid, phase=0, kind="search", target=None,
                             start_s=0.0, end_s=float(traj.duration_s), segment_start_s=seg)
            written.append(p)
    return written


def write_viewer(out_dir, *, mission_text: str | None = None,
                 mission_file: str | Path | None = None, default_mission: bool = False,
                 trajectories=None, segment_start_s=None) -> Path:
    """Write what the page needs (:func:`write_run_context`), then ``viewer.html``.

    ``default_mission=True`` copies the embedded default mission when neither
    ``mission_text`` nor ``mission_file`` gives one. Returns the page's path.
    """
    if default_mission and mission_text is None and mission_file is None:
        from aerospline.io.mission_file import default_mission_text

        mission_text = default_mission_text()
    write_run_context(out_dir, mission_text=mission_text, mission_file=mission_file,
                      trajectories=trajectories, segment_start_s=segment_start_s)
    path = Path(out_dir) / VIEWER_FILE
    path.write_text(build_viewer(out_dir), encoding="utf-8")
    return path


# -- reading the folder ------------------------------------------------------------------------
def _round(a, nd: int) -> list:
    a = np.asarray(a, dtype=float)
    if nd == 0:
        return [int(x) for x in np.rint(a)]
    r = np.round(a, nd)
    return [None if not math.isfinite(x) else float(x) for x in r.tolist()]


def _pt(p) -> list[float]:
    return _round(np.asarray(p, dtype=float).reshape(2), 2)


def _plain(x):
    """JSON-safe copy: non-finite floats become None."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _read_json(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: must be JSON, got a syntax error ({exc.msg}, line "
                         f"{exc.lineno})") from None


def _mission(d: Path):
    for name in _MISSION_NAMES:
        p = d / name
        if p.is_file():
            from aerospline.io.mission_file import load_mission

            try:
                return load_mission(p)
            except InputError as exc:
                raise InputError(f"{p}: {exc}") from None
    return None


def _summary(d: Path) -> tuple[dict, str]:
    for name, kind in _SUMMARIES:
        p = d / name
        if p.is_file():
            return _read_json(p), kind
    return {}, "folder"


def _events(d: Path) -> list[dict]:
    p = d / "events.jsonl"
    if not p.is_file():
        return []
    out = []
    for k, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            e = json.loads(line)
        except json.JSONDecodeError:
            raise InputError(f"{p}: line {k}: must be one JSON object, got {line[:60]!r}") \
                from None
        if not (isinstance(e, dict) and isinstance(e.get("time_s"), (int, float))):
            raise InputError(f"{p}: line {k}.time_s: must be a number, got "
                             f"{e.get('time_s') if isinstance(e, dict) else e!r}")
        out.append(_plain(e))
    return out


def _column(rows: list, j: int, name: str) -> np.ndarray:
    """Column ``j`` of CSV rows ``(file, line, row)`` as floats; InputError at a bad cell."""
    cells = [r[j] for _f, _k, r in rows]
    try:
        return np.array(cells, dtype=float)
    except ValueError:
        for fn, k, r in rows:
            try:
                float(r[j])
            except ValueError:
                raise InputError(f"{fn}: line {k}.{name}: must be a number, got {r[j]!r}") \
                    from None
        raise


def _logs(d: Path) -> dict[str, dict[str, np.ndarray]]:
    """Vehicle -> column arrays of every flown log in the folder (``<vehicle>.csv`` files, or
    one ``tracks.csv`` with a ``vehicle`` column)."""
    rows_by_vehicle: dict[str, list] = {}
    headers: dict[str, list[str]] = {}
    for p in sorted(d.glob("*.csv")):
        with open(p, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if not header or not {"time_s", "north_m", "east_m"} <= set(header):
                continue
            vcol = header.index("vehicle") if "vehicle" in header else None
            fname, stem = p.name, p.stem
            for k, row in enumerate(reader, 2):
                if len(row) != len(header):
                    if not row:
                        continue
                    raise InputError(f"{fname}: line {k}: must have {len(header)} cells, "
                                     f"got {len(row)}")
                vid = row[vcol] if vcol is not None else stem
                if vid not in headers:
                    headers[vid] = header
                elif headers[vid] != header:
                    raise InputError(f"{fname}: line {k}.vehicle: must be logged in one file, "
                                     f"got {vid!r} in two with different columns")
                rows_by_vehicle.setdefault(vid, []).append((fname, k, row))
    logs = {}
    for vid, rows in rows_by_vehicle.items():
        header = headers[vid]
        cols: dict[str, np.ndarray] = {}
        for name, key, _nd in _LOG_COLUMNS:
            if name in header and key not in cols:
                cols[key] = _column(rows, header.index(name), name)
        order = np.argsort(cols["t"], kind="stable")
        logs[vid] = {k: v[order] for k, v in cols.items()}
    return logs


def _legs(d: Path) -> list[dict]:
    from aerospline.io.trajectory_json import trajectory_from_dict

    out = []
    tdir = d / "trajectories"
    for p in sorted(tdir.glob("*.json")) if tdir.is_dir() else []:
        raw = _read_json(p)
        try:
            traj = trajectory_from_dict(raw)
        except InputError as exc:
            raise InputError(f"{p}: {exc}") from None
        vid = raw.get("vehicle") or p.stem.rsplit("_p", 1)[0]
        start = float(raw.get("start_s") or 0.0)
        dur = float(traj.duration_s)
        n = int(min(4000, max(2, math.ceil(traj.length_m / LEG_SPACING_M) + 1)))
        pts = traj.position_at_time(np.linspace(0.0, dur, n))
        # a coordinated trajectory holds one piece per segment: the boundaries are the
        # pieces' starts (exact geometry; the segment times are nominal mission times)
        k = len(traj.pieces)
        seg_pts = traj.position_at_length(traj.piece_start_m[:k])
        seg_all = [float(s) for s in raw.get("segment_start_s") or []]
        seg_t = seg_all[:k] if len(seg_all) >= k else [None] * k
        end = raw.get("end_s")
        out.append({"vehicle": str(vid), "phase": int(raw.get("phase") or 0),
                    "kind": raw.get("kind"), "target": raw.get("target"),
                    "start_s": round(start, 3),
                    "end_s": None if end is None or not math.isfinite(float(end))
                    else round(float(end), 3),
                    "duration_s": round(dur, 3), "n": _round(pts[:, 0], 2),
                    "e": _round(pts[:, 1], 2), "segments": {
                        "t": [None if x is None else round(x, 3) for x in seg_t],
                        "n": _round(seg_pts[:, 0], 2),
                        "e": _round(seg_pts[:, 1], 2)}})
    return out


def _geo_fit(mission, bounds) -> dict | None:
    """Cubic polynomials in (north, east) km giving latitude and longitude, degrees."""
    if mission is None or mission.origin is None:
        return None
    from aerospline.io.geodesy import ne_to_geodetic, origin_to_deg

    n0, n1, e0, e1 = bounds
    pad = 0.25 * max(n1 - n0, e1 - e0, 1.0)
    nn, ee = np.meshgrid(np.linspace(n0 - pad, n1 + pad, 9), np.linspace(e0 - pad, e1 + pad, 9))
    pts = np.column_stack([nn.ravel(), ee.ravel()])
    lat, lon = ne_to_geodetic(pts, mission.origin, altitude_m=mission.altitude_m)
    x, y = pts[:, 0] / 1000.0, pts[:, 1] / 1000.0
    basis = np.column_stack([np.ones_like(x), x, y, x * x, x * y, y * y, x ** 3, x * x * y,
                             x * y * y, y ** 3])
    lat0, lon0 = origin_to_deg(mission.origin)
    c_lat = np.linalg.lstsq(basis, np.asarray(lat) - lat0, rcond=None)[0]
    c_lon = np.linalg.lstsq(basis, np.asarray(lon) - lon0, rcond=None)[0]
    err = max(float(np.max(np.abs(basis @ c_lat - (np.asarray(lat) - lat0)))),
              float(np.max(np.abs(basis @ c_lon - (np.asarray(lon) - lon0)))))
    return {"lat0_deg": round(float(lat0), 9), "lon0_deg": round(float(lon0), 9),
            "lat": [float(f"{c:.12g}") for c in c_lat],
            "lon": [float(f"{c:.12g}") for c in c_lon], "fit_error_deg": float(f"{err:.3g}")}


def _mission_data(mission) -> dict | None:
    if mission is None:
        return None
    from shapely.geometry import Polygon

    from aerospline.planning.airspace import QUAD_SEGS

    zones = []
    for z in mission.zones:
        poly = Polygon(z.vertices_ne_m)
        buf = poly.buffer(z.buffer_m, quad_segs=QUAD_SEGS) if z.buffer_m > 0 else poly
        ring = np.asarray(buf.exterior.coords)
        zones.append({"name": z.name, "buffer_m": z.buffer_m,
                      "polygon": [_pt(p) for p in z.vertices_ne_m],
                      "buffered": [_pt(p) for p in ring]})
    targets = [{"id": t.id, "locations": [[_pt(p) for p in loc.path_ne_m] for loc in t.locations],
                "true": None if t.true_location_ne_m is None else _pt(t.true_location_ne_m),
                "confirm_orbit_s": t.confirm_orbit_s} for t in mission.targets]
    vehicles = {}
    for v in mission.vehicles:
        a = v.airframe
        vehicles[v.id] = {"airframe": a.name,
                          "max_bank_deg": round(math.degrees(a.max_bank_rad), 3),
                          "min_speed_mps": a.min_speed_mps, "max_speed_mps": a.max_speed_mps,
                          "speed_mps": a.speed_mps, "footprint_m": v.sensor.footprint_radius_m,
                          "start": _pt(v.start_ne_m),
                          "goal": None if v.goal_ne_m is None else _pt(v.goal_ne_m),
                          "time_budget_s": v.time_budget_s}
    return {"name": mission.name, "area": [_pt(p) for p in mission.area_ne_m], "zones": zones,
            "targets": targets, "vehicles": vehicles,
            "wind": {"speed_mps": mission.wind.speed_mps,
                     "from_deg": round(math.degrees(mission.wind.from_rad), 3)}}


def _team(logs: dict, t0: float, t1: float) -> dict | None:
    """Least separation between aircraft and max |xi_i - xi_j| on a common time grid."""
    if len(logs) < 2 or not t1 > t0:
        return None
    grid = np.arange(t0, t1 + 1e-9, TEAM_STEP_S)
    ids = list(logs)
    pos, xi, act = [], [], []
    for vid in ids:
        lg = logs[vid]
        a = (grid >= lg["t"][0]) & (grid <= lg["t"][-1])
        act.append(a)
        pos.append(np.column_stack([np.interp(grid, lg["t"], lg["n"]),
                                    np.interp(grid, lg["t"], lg["e"])]))
        xi.append(np.interp(grid, lg["t"], lg["xi"]) if "xi" in lg else None)
    sep = np.full(grid.size, np.inf)
    pair_at = [None] * grid.size
    for i in range(len(ids)):
        for j in range(i + 1, len(ids)):
            dd = np.linalg.norm(pos[i] - pos[j], axis=1)
            both = act[i] & act[j]
            better = both & (dd < sep)
            sep[better] = dd[better]
            for k in np.flatnonzero(better):
                pair_at[k] = (ids[i], ids[j])
    out: dict = {"t": _round(grid, 2), "separation_m": _round(np.where(np.isfinite(sep), sep,
                                                                      np.nan), 2)}
    if np.isfinite(sep).any():
        k = int(np.argmin(sep))
        out["least_separation"] = {"value_m": round(float(sep[k]), 2),
                                   "time_s": round(float(grid[k]), 2),
                                   "vehicles": list(pair_at[k])}
    if all(x is not None for x in xi):
        xs = np.array(xi)
        am = np.array(act)
        hi = np.where(am, xs, -np.inf).max(axis=0)
        lo = np.where(am, xs, np.inf).min(axis=0)
        ce = np.where(am.sum(axis=0) >= 2, hi - lo, np.nan)
        out["coordination_error_s"] = _round(ce, 3)
    return out


def _scalar_summary(summary: Mapping) -> dict:
    return {k: _plain(v) for k, v in summary.items()
            if isinstance(v, (int, float, str, bool)) or v is None}


def viewer_data(run_dir) -> dict:
    """The page's data object of a run folder (module docstring); deterministic."""
    d = Path(run_dir)
    if not d.is_dir():
        raise InputError(f"DIR: must be a run folder, got {str(d)!r} (no such folder)")
    logs = _logs(d)
    if not logs:
        raise InputError(f"DIR: must hold a flown log (<vehicle>.csv or tracks.csv with "
                         f"time_s, north_m, east_m), got none in {str(d)!r}")
    mission = _mission(d)
    summary, kind = _summary(d)
    events = _events(d)
    legs = _legs(d)
    t0 = min(float(lg["t"][0]) for lg in logs.values())
    t1 = max(float(lg["t"][-1]) for lg in logs.values())
    ids = list(mission.vehicle_ids) if mission is not None else []
    ids = [v for v in ids if v in logs] + sorted(v for v in logs if v not in ids)
    nd = {key: n for _name, key, n in _LOG_COLUMNS}
    log_data = {vid: {k: _round(a, nd[k]) for k, a in logs[vid].items()} for vid in ids}
    # map extent: the flown tracks and the operating area
    pts = [np.column_stack([logs[v]["n"], logs[v]["e"]]) for v in ids]
    if mission is not None:
        pts.append(mission.area_ne_m)
    lo, hi = np.vstack(pts).min(axis=0), np.vstack(pts).max(axis=0)
    bounds = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    detections, orbits = [], []
    for e in events:
        data = e.get("data") or {}
        if e.get("kind") == "detected" and e.get("vehicle") in logs:
            lg = logs[e["vehicle"]]
            t = float(e["time_s"])
            detections.append({"time_s": t, "vehicle": e["vehicle"], "target": data.get("target"),
                               "at": _round([np.interp(t, lg["t"], lg["n"]),
                                             np.interp(t, lg["t"], lg["e"])], 2),
                               "target_ne": [data.get("target_north_m"),
                                             data.get("target_east_m")]})
        elif e.get("kind") == "orbit_started":
            orbits.append({"time_s": float(e["time_s"]), "vehicle": e.get("vehicle"),
                           "target": data.get("target"), "radius_m": data.get("radius_m"),
                           "center": [data.get("center_north_m"), data.get("center_east_m")]})
    mdata = _mission_data(mission)
    if mdata is not None and kind == "fly":
        # JSBSim flew its own aircraft, not the mission's airframe: no limits to draw
        for v in mdata["vehicles"].values():
            for k in ("max_bank_deg", "min_speed_mps", "max_speed_mps", "speed_mps"):
                v.pop(k)
            v["airframe"] = f"JSBSim {summary.get('aircraft', '?')}"
    colors = {vid: _PALETTE[k % len(_PALETTE)] for k, vid in enumerate(ids)}
    title = summary.get("mission") or (mission.name if mission is not None else d.name)
    return {"format": "aerospline.viewer/1", "kind": kind, "title": str(title),
            "time": {"start_s": round(t0, 3), "end_s": round(t1, 3)},
            "bounds": _round(bounds, 2), "vehicles": ids, "colors": colors,
            "summary": _scalar_summary(summary), "mission": mdata,
            "geo": _geo_fit(mission, bounds), "logs": log_data, "legs": legs,
            "events": events, "detections": detections, "orbits": orbits,
            "team": _team(logs, t0, t1)}


def _asset(name: str) -> str:
    return resources.files("aerospline.io.viewer").joinpath("assets", name).read_text(
        encoding="utf-8")


def build_viewer(run_dir) -> str:
    """The HTML page of a run folder (one self-contained file; the same folder, the same text).

    Raises InputError when the folder holds no flown log or a file in it is malformed.
    """
    data = viewer_data(run_dir)
    text = json.dumps(data, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    text = text.replace("</", "<\\/").replace("<!--", "<\\u0021--")
    page = _asset("viewer.html")
    page = page.replace("{{TITLE}}", html.escape(data["title"]))
    page = page.replace("{{STYLE}}", _asset("viewer.css"))
    page = page.replace("{{SCRIPT}}", _asset("viewer.js"))
    return page.replace("{{DATA}}", text)
