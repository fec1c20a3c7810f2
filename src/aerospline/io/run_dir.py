"""Output folders of the commands (docs/output-folders.md), and the run folder of ``run``.

Three rules hold for every folder a command writes (``plan``, ``run``, ``simulate``, ``fly``):

* **Named files stay inside.** A file whose name comes from the input (a vehicle id) is placed
  with :func:`inside`, which refuses a name that would resolve outside the folder (``..``,
  an absolute path, a link pointing out) or that is not a plain name (``.``, control
  characters). The same check guards what a plan folder's files name when it is read.
* **Whole or absent.** :func:`staged_output` hands out a fresh hidden folder beside the target
  (``.<name>.<random>.partial``); when everything is written it replaces the target by it in two
  renames, and when the command fails it removes it. A failed command leaves no folder that
  looks like a result, and writing again into a folder leaves no file of the previous result
  (e.g. the folder of a vehicle the new plan no longer has).
* **Only our own folders are replaced.** The target must be new, empty, or a folder this
  command wrote before (it holds the command's index file, e.g. ``plan.json``); ``-o ''``, a
  file, the current folder and the folders above it are refused before any work is done.

The run folder (:func:`write_run_dir`): ``summary.json``, ``events.jsonl``,
``trajectories/<vehicle>_p<phase>.json``, ``messages/<vehicle>_p<phase>.bin``,
``<vehicle>.csv`` (:func:`write_track_csv`), the figures (drawn by a function the caller
passes in: io does not draw) and the geographic exports of :mod:`aerospline.io.export`.

The simulation folder of ``simulate`` (:func:`simulation_summary`, :func:`write_simulation_logs`)
and the flight folder of ``fly`` (:func:`flight_summary`, :func:`write_flight_tracks`) use the
run summary's names where a figure means the same (``cross_track_rms_m``,
``cross_track_max_m``, ``coordination_error_max_s``, ``arrival_spread_max_s``,
``realtime_factor``, ``wall_time_s``, ``vehicles``), and like it end with ``success``, the
verdict behind the command's exit code (0 when True, 1 when False): for ``run`` every present
target confirmed, for ``simulate`` every vehicle at the end of its trajectory, for ``fly``
every vehicle within the cross-track targets.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import secrets
import shutil
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

import numpy as np

from aerospline.errors import InputError

__all__ = [
    "FLIGHT_INDEX",
    "RUN_LOG_COLUMNS",
    "SIMULATION_INDEX",
    "SIMULATION_LOG_COLUMNS",
    "SUMMARY",
    "check_output_file",
    "check_output_folder",
    "flight_summary",
    "inside",
    "simulation_summary",
    "staged_output",
    "summary_dict",
    "write_file_whole",
    "write_flight_tracks",
    "write_json",
    "write_run_dir",
    "write_run_files",
    "write_simulation_logs",
    "write_track_csv",
]

#: The index file of a run folder.
SUMMARY = "summary.json"
#: Columns of a run folder's ``<vehicle>.csv`` (degrees at this edge).
RUN_LOG_COLUMNS = ("time_s", "north_m", "east_m", "heading_deg", "bank_deg", "speed_mps",
                   "speed_command_mps", "cross_track_m", "phase")
#: The index file of a simulation folder (``simulate``).
SIMULATION_INDEX = "simulate.json"
#: Columns of a simulation folder's ``<vehicle>.csv`` (degrees at this edge).
SIMULATION_LOG_COLUMNS = ("time_s", "north_m", "east_m", "heading_deg", "bank_deg",
                          "roll_rate_dps", "speed_command_mps", "speed_mps", "cross_track_m",
                          "xi_s", "neighbours_heard")
#: The index file of a flight folder (``fly``).
FLIGHT_INDEX = "fly.json"
_PARTIAL = ".partial"


# -- where files go ----------------------------------------------------------------------------

def inside(root, relative: str, *, field: str = "file name") -> Path:
    """``root / relative``, refused unless it names a file or folder strictly inside ``root``.

    ``relative`` may hold ``/`` between plain names; each name must not be empty, ``.`` or
    ``..`` and must hold no control character, and the resolved path (links followed) must lie
    below the resolved ``root``.

    >>> inside("out", "uav1/trajectory.json").as_posix()
    'out/uav1/trajectory.json'
    >>> inside("out", "../x", field="vehicle id")
    Traceback (most recent call last):
    ...
    aerospline.errors.InputError: vehicle id: must name a file inside out, got '../x'
    """
    root = Path(root)
    bad = not isinstance(relative, str) or not relative
    if not bad:
        parts = relative.split("/")
        bad = (os.path.isabs(relative) or "\\" in relative
               or any(p in ("", ".", "..") or any(ord(c) < 32 or ord(c) == 127 for c in p)
                      for p in parts))
    if not bad:
        path = root.joinpath(*parts)
        real_root = Path(os.path.realpath(root))
        real = Path(os.path.realpath(path))
        bad = real == real_root or not real.is_relative_to(real_root)
    if bad:
        raise InputError(f"{field}: must name a file inside {root}, got {relative!r}")
    return path


def check_output_folder(text, *, index: str, option: str = "-o", replace: bool = True) -> Path:
    """The target folder of a command's output, checked before any work is done.

    Parameters
    ----------
    text : str or path
        The ``-o`` value.
    index : str
        The file that marks a folder written by this command (``plan.json``, ...): only such a
        folder, an empty one or a new one may be replaced.
    option : str
        The option named in errors.
    replace : bool
        The folder will be replaced (:func:`staged_output`). False for a folder a command adds
        to (a campaign's, which resumes): only the name and "not a file" are checked.

    Raises
    ------
    InputError
        For an empty name, a NUL character and an existing file; when replacing also for the
        current folder or one above it, and a folder holding files this command did not write.
    """
    raw = os.fspath(text) if text is not None else ""
    if not raw.strip() or "\0" in raw:
        raise InputError(f"{option}: must be a folder name, got {raw!r}")
    target = Path(raw)
    if not replace:
        if target.exists() and not target.is_dir():
            raise InputError(f"{option}: must be a folder, got {raw!r}, which is a file")
        return target
    real = Path(os.path.realpath(target))
    cwd = Path(os.path.realpath(os.getcwd()))
    if cwd.is_relative_to(real):
        raise InputError(f"{option}: must not be the current folder or one that holds it "
                         f"(the folder is replaced), got {raw!r}")
    if target.exists() or target.is_symlink():
        if not target.is_dir() or target.is_symlink():
            raise InputError(f"{option}: must be a folder, got {raw!r}, which is a file or "
                             f"a link")
        if any(target.iterdir()) and not (target / index).is_file():
            raise InputError(f"{option}: must be a new or empty folder, or one this command "
                             f"wrote (holding {index}), got {raw!r} holding other files")
    return target


def check_output_file(text, *, option: str = "-o") -> Path:
    """The target file of a command's single output (``fit -o TRAJ.json``), checked first.

    Refuses an empty name, a NUL character and an existing folder, naming ``option``.
    """
    raw = os.fspath(text) if text is not None else ""
    if not raw.strip() or "\0" in raw:
        raise InputError(f"{option}: must be a file name, got {raw!r}")
    target = Path(raw)
    if target.is_dir():
        raise InputError(f"{option}: must be a file name, got {raw!r}, which is a folder")
    return target


def write_file_whole(path, text: str) -> Path:
    """Write ``text`` to ``path`` whole or not at all: a hidden file beside it, then a rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}{_PARTIAL}")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


@contextlib.contextmanager
def staged_output(text, *, index: str, option: str = "-o") -> Iterator[Path]:
    """Write a command's output folder whole or not at all.

    Yields a new hidden folder beside the target; when the ``with`` block ends normally the
    folder replaces the target (any previous content of the target is removed), when it raises
    the folder (and any parent folder created for it) is removed and the target is untouched.
    The target is checked by :func:`check_output_folder` first.
    """
    target = check_output_folder(text, index=index, option=option)
    parent = target.parent
    created = []
    p = parent
    while not p.exists():
        created.append(p)
        p = p.parent
    parent.mkdir(parents=True, exist_ok=True)
    stage = _fresh(parent, target.name, _PARTIAL)
    try:
        yield stage
        check_output_folder(text, index=index, option=option)  # still ours to replace
        _replace(stage, target)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        for d in created:  # innermost first
            with contextlib.suppress(OSError):
                d.rmdir()
        raise


def _fresh(parent: Path, name: str, suffix: str) -> Path:
    """A new folder ``parent/.<name>.<random><suffix>`` (the umask applies, unlike mkdtemp)."""
    for _ in range(100):
        path = parent / f".{name}.{secrets.token_hex(4)}{suffix}"
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise OSError(f"{parent}: could not create a staging folder")  # pragma: no cover


def _replace(stage: Path, target: Path) -> None:
    """Put ``stage`` at ``target``; a previous ``target`` is moved aside, then removed."""
    if not target.exists():
        os.rename(stage, target)
        return
    aside = _fresh(target.parent, target.name, ".old")
    aside.rmdir()
    os.rename(target, aside)
    try:
        os.rename(stage, target)
    except BaseException:
        os.rename(aside, target)
        raise
    shutil.rmtree(aside, ignore_errors=True)


# -- index files and CSV tracks ---------------------------------------------------------------

def write_json(path, doc) -> Path:
    """Write ``doc`` as indented JSON (one space) with a final newline; returns ``path``. The
    index files of every output folder are written this way."""
    path = Path(path)
    path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return path


def write_track_csv(path, columns: Mapping[str, np.ndarray], *, decimals: int = 4) -> Path:
    """Write equal-length columns as a CSV with a header row; returns ``path``.

    Float columns are written with ``decimals`` decimals, integer and boolean columns as
    integers, any other column (names) as text. Units are the caller's (degrees at this edge).
    """
    names = list(columns)
    cells = []
    n = None
    for name in names:
        col = np.asarray(columns[name])
        if n is None:
            n = col.shape[0]
        elif col.shape[0] != n:
            raise ValueError(f"{name}: column must have {n} rows, got {col.shape[0]}")
        if col.dtype.kind in "iub":
            cells.append([str(int(v)) for v in col])
        elif col.dtype.kind == "f":
            cells.append([f"{v:.{decimals}f}" for v in col.tolist()])
        else:
            cells.append([str(v) for v in col])
    path = Path(path)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        w.writerows(zip(*cells, strict=True))
    return path


# -- the run folder ----------------------------------------------------------------------------

def _num(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def summary_dict(result) -> dict:
    """summary.json: the flat row plus per-target, per-vehicle and per-replan detail."""
    row = result.row()
    targets = [{"target": t.target, "status": t.status.value, "present": t.present,
                "detected_s": _num(t.detected_s), "confirmed_s": _num(t.confirmed_s),
                "vehicle": t.vehicle, "covered": [list(c) for c in t.covered]}
               for t in result.targets]
    vehicles = {}
    for vid, tr in result.tracks.items():
        lk = result.link[vid]
        vehicles[vid] = {"distance_m": tr.distance_m,
                         "flight_time_s": float(tr.time_s[-1]) if tr.time_s.size else 0.0,
                         "budget_s": result.mission.vehicle(vid).time_budget_s,
                         "lost_at_s": result.lost.get(vid),
                         "link_messages": lk.messages, "link_bytes": lk.bytes,
                         "dense_points": lk.dense_points, "dense_bytes": lk.dense_bytes}
    replans = [{"time_s": r.time_s, "switch_s": r.switch_s, "trigger": r.trigger.value,
                "target": r.target, "vehicles": list(r.vehicles), "planning_s": r.planning_s,
                "look_ahead_s": r.latency_budget_s,
                "search_stopped_at_limit": r.search_stopped_at_limit} for r in result.replans]
    orbits = [{"vehicle": o.vehicle, "target": o.target, "radius_m": o.radius_m,
               "start_s": _num(o.start_s), "end_s": _num(o.end_s), "feasible": o.feasible}
              for o in result.orbits]
    return {"mission": result.mission.name, **row, "targets": targets, "vehicles": vehicles,
            "replans_detail": replans, "orbits": orbits, "phases": result.metrics.get("phases")}


def write_run_files(result, out: Path, *,
                    figures: Callable[[object, Path], list[Path]] | None = None) -> list[Path]:
    """Everything of a run folder except ``summary.json`` and the exports; the paths written.

    ``figures(result, out)`` draws the figures (``aerospline.viz.mission.write_mission_figures``)
    and returns their paths; None draws none.
    """
    from aerospline.io.trajectory_json import write_trajectory
    from aerospline.mission.events import event_line

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "trajectories").mkdir(exist_ok=True)
    (out / "messages").mkdir(exist_ok=True)
    paths = []
    for leg in result.legs:
        stem = f"{leg.vehicle}_p{leg.phase:02d}"
        p = inside(out, f"trajectories/{stem}.json", field="vehicle id")
        write_trajectory(leg.trajectory, p, vehicle=leg.vehicle, phase=leg.phase,
                         kind=leg.kind.value, target=leg.target, start_s=leg.start_s,
                         end_s=leg.end_s, flown_length_m=leg.flown_length_m,
                         sub_goals=list(leg.sub_goal_ids),
                         segment_start_s=list(leg.segment_start_s))
        q = inside(out, f"messages/{stem}.bin", field="vehicle id")
        q.write_bytes(b"".join(leg.messages))
        paths += [p, q]
    ev = out / "events.jsonl"
    ev.write_text("".join(event_line(e) + "\n" for e in result.events))
    paths.append(ev)
    for vid, tr in result.tracks.items():
        p = inside(out, f"{vid}.csv", field="vehicle id")
        cols = (tr.time_s, tr.pos_ne_m[:, 0], tr.pos_ne_m[:, 1],
                np.degrees(tr.heading_rad) % 360.0, np.degrees(tr.bank_rad),
                tr.speed_mps, tr.speed_command_mps, tr.cross_track_m,
                np.asarray(tr.phase).astype(int))
        paths.append(write_track_csv(p, dict(zip(RUN_LOG_COLUMNS, cols, strict=True)),
                                     decimals=3))
    if figures is not None:
        paths += figures(result, out)
    return paths


def write_run_dir(result, out, *,
                  figures: Callable[[object, Path], list[Path]] | None = None) -> dict:
    """Write the whole run folder of ``aerospline run`` into ``out``; returns the summary.

    The summary (:func:`summary_dict` plus ``exports``, the names of the geographic exports,
    empty when the mission has no origin) is also written as ``summary.json``, last.
    """
    from aerospline.io.export import write_exports

    out = Path(out)
    write_run_files(result, out, figures=figures)
    s = summary_dict(result)
    mission = result.mission
    s["exports"] = ([p.name for p in write_exports(out, mission, result)]
                    if mission.origin is not None else [])
    write_json(out / SUMMARY, s)
    return s


# -- the simulation folder (``simulate``) -----------------------------------------------------

def write_simulation_logs(res, names, out: Path) -> list[Path]:
    """One CSV per vehicle of a :class:`~aerospline.sim.simulate.SimResult` (rows while it is
    active; :data:`SIMULATION_LOG_COLUMNS`, degrees at this edge); the paths written."""
    paths = []
    for i, name in enumerate(names):
        act = res.active[:, i]
        cols = (res.time_s[act], res.pos_ne_m[act, i, 0], res.pos_ne_m[act, i, 1],
                np.degrees(res.heading_rad[act, i]) % 360.0, np.degrees(res.bank_rad[act, i]),
                np.degrees(res.roll_rate_radps[act, i]), res.speed_command_mps[act, i],
                res.speed_mps[act, i], res.cross_track_m[act, i], res.xi_s[act, i],
                np.asarray(res.neighbours[act, i]).astype(int))
        p = inside(out, f"{name}.csv", field="vehicle id")
        paths.append(write_track_csv(p, dict(zip(SIMULATION_LOG_COLUMNS, cols, strict=True)),
                                     decimals=4))
    return paths


def _simulated_vehicles(res, names, airframes, table) -> dict:
    m = res.metrics
    out = {}
    for i, name in enumerate(names):
        cap = m.capture_time_s[i]
        sel = res.active[:, i] & (res.time_s >= cap if np.isfinite(cap) else False)
        y = res.cross_track_m[sel, i]
        fin = res.finish_time_s[i]
        act = res.active[:, i]
        out[name] = {
            "cross_track_rms_m": float(np.sqrt(np.mean(y * y))) if y.size else None,
            "cross_track_max_m": float(np.max(np.abs(y))) if y.size else None,
            "capture_time_s": float(cap) if np.isfinite(cap) else None,
            "saturation_s": float(m.saturation_s[i]),
            "planned_duration_s": float(table.timing[i][1][-1]),
            "finish_time_s": float(fin) if np.isfinite(fin) else None,
            "finish_north_m": float(res.finish_pos_ne_m[i, 0]) if np.isfinite(fin) else None,
            "finish_east_m": float(res.finish_pos_ne_m[i, 1]) if np.isfinite(fin) else None,
            "segments": int(table.vehicle_segments[i]),
            "speed_command_min_mps": float(np.min(res.speed_command_mps[act, i])),
            "speed_command_max_mps": float(np.max(res.speed_command_mps[act, i])),
            "speed_min_mps": float(np.min(res.speed_mps[act, i])),
            "speed_max_mps": float(np.max(res.speed_mps[act, i])),
            "bank_max_deg": float(np.degrees(np.max(np.abs(res.bank_rad[act, i])))),
            "airframe": airframes[i].name,
            "airframe_max_bank_deg": math.degrees(airframes[i].max_bank_rad),
            "airframe_speed_band_mps": [airframes[i].min_speed_mps, airframes[i].max_speed_mps],
        }
    return out


def simulation_summary(res, table, *, names, airframes, wind, network, packet_loss: float,
                       follower: str, coordinate: bool, ground_speed_timing: bool) -> dict:
    """``simulate.json``: the figures of a team flight in the planar simulator.

    ``res`` is the :class:`~aerospline.sim.simulate.SimResult`, ``table`` the segment table
    it flew, ``network`` the lossy network (its packet counts), ``wind`` the simulator's
    wind. The arrival spread is taken at the table's segment ends (the sub-goal cuts), over
    every end reached by two or more vehicles; the maps' finer intervals give
    ``arrival_spread_map_intervals_max_s``.
    """
    m = res.metrics
    md = m.as_dict()
    spreads = []
    for k, col in enumerate(table.map_segment_ends()):
        a = res.segment_arrival_s[table.vehicle_segments > k, col]
        a = a[np.isfinite(a)]
        spreads.append(float(a.max() - a.min()) if a.size >= 2 else None)
    known = [x for x in spreads if x is not None]
    return {
        "cross_track_rms_m": md["cross_track_rms_m"],
        "cross_track_max_m": md["cross_track_max_m"],
        "coordination_error_max_s": md["coordination_error_max_s"],
        "arrival_spread_max_s": max(known) if known else None,
        "saturation_s": float(np.max(m.saturation_s)),
        "realtime_factor": md["realtime_factor"],
        "vehicles": _simulated_vehicles(res, names, airframes, table),
        "arrival_spread_s": spreads,
        "arrival_spread_map_intervals_max_s": md["arrival_spread_max_s"],
        "timing": "ground-speed" if ground_speed_timing else "wind-aware",
        "coordination_error_final_s": md["coordination_error_final_s"],
        "wall_time_s": md["wall_time_s"],
        "simulated_s": float(res.time_s[-1]),
        "segments": {k: v for k, v in table.summary().items() if k != "free"},
        "follower": follower,
        "coordination": coordinate,
        "wind": {"north_mps": wind.mean_ne_mps[0], "east_mps": wind.mean_ne_mps[1],
                 "gust_mps": wind.gust_std_mps},
        "packet_loss": packet_loss,
        "packets": {"sent": int(network.sent.sum()), "delivered": int(network.delivered.sum())},
        "airframes": {name: a.name for name, a in zip(names, airframes, strict=True)},
        "success": bool(np.all(np.isfinite(res.finish_time_s))),
    }


# -- the flight folder (``fly``) --------------------------------------------------------------

def write_flight_tracks(records, path) -> Path:
    """All vehicles' JSBSim samples in one CSV: vehicle, time_s, north_m, east_m, ...
    (:data:`aerospline.sim.jsbsim_backend.SAMPLE_COLUMNS`, angles in degrees here)."""
    from aerospline.sim.jsbsim_backend import SAMPLE_COLUMNS

    k = len(SAMPLE_COLUMNS)
    names = [np.full(len(rec.samples), name, dtype=object) for name, rec in records.items()]
    rows = [np.asarray(rec.samples, dtype=float).reshape(-1, k) for rec in records.values()]
    data = np.concatenate(rows) if rows else np.zeros((0, k))
    columns = {"vehicle": np.concatenate(names) if names else np.zeros(0, dtype=object)}
    for j, c in enumerate(SAMPLE_COLUMNS):
        columns[c.replace("_rad", "_deg")] = np.degrees(data[:, j]) if c.endswith("_rad") \
            else data[:, j]
    return write_track_csv(path, columns, decimals=4)


def flight_summary(report, configs, *, wind, follower: str, capture_s: float,
                   max_rms_m: float, max_cross_track_m: float) -> dict:
    """``fly.json``: the figures of a JSBSim flight (``report.summary()``), each vehicle's
    aircraft, airframe and guidance bank limit (``configs``), the wind (speed and the
    direction it blows from, degrees here) and ``within_targets`` (cross-track RMS <=
    ``max_rms_m`` and max <= ``max_cross_track_m``; ``success`` says the same)."""
    summary = report.summary()
    ok = (summary["cross_track_rms_m"] <= max_rms_m
          and summary["cross_track_max_m"] <= max_cross_track_m)
    speed = math.hypot(*wind.mean_ne_mps)
    frm = math.degrees(math.atan2(-wind.mean_ne_mps[1], -wind.mean_ne_mps[0])) % 360.0
    models = sorted({c.name for c in configs.values()})
    for name, c in configs.items():
        summary["vehicles"][name].update({
            "aircraft": c.name, "airframe": c.airframe.name,
            "guidance_max_bank_deg": math.degrees(c.bank_limit_rad)})
    summary.update({"aircraft": models[0] if len(models) == 1 else models,
                    "follower": follower,
                    "wind": {"speed_mps": speed, "from_deg": frm if speed else 0.0,
                             "gust_mps": wind.gust_std_mps},
                    "capture_s": capture_s, "within_targets": ok, "success": ok})
    return summary
