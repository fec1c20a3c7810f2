"""The plan directory ``aerospline.plan/1`` (docs/plan-format.md): read it, and write it.

``DIR/plan.json`` is the index; ``DIR/mission.yaml`` the mission the plan was made for;
``DIR/<vehicle>/trajectory.json`` an ``aerospline.trajectory/1`` file with the extra keys
``sub_goal_pieces`` (for each sub-goal, the index of the piece that ENDS at it) and
``vehicle_id``; ``DIR/<vehicle>/path.csv`` the dense planner path. Positions are in the
mission's local frame (x north, y east, m); all errors name the file and the field.

:func:`read_plan_dir` returns a :class:`Plan` whose vehicles are the mission layer's
:class:`~aerospline.mission.plan.VehiclePlan` (the sub-goals are marks on the trajectory);
:func:`write_plan_dir` writes one. Each vehicle's airframe is the mission file's when
``mission.yaml`` names the vehicle, else the parameters stored in ``plan.json``, else the
preset of that name. :func:`write_separation` writes ``DIR/separation.json``, the plan's
separation resolution (the one the mission manager makes before its first dispatch) with the
timing each vehicle flies; :func:`read_separation` reads it back for ``aerospline simulate``.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from aerospline.errors import InputError
from aerospline.io import limits
from aerospline.io.path_csv import read_path_csv, write_path_csv
from aerospline.io.run_dir import inside, write_json
from aerospline.io.trajectory_json import trajectory_from_dict, trajectory_to_dict
from aerospline.mission.plan import SubGoalVisit, VehiclePlan
from aerospline.model.airframe import Airframe, airframe_preset
from aerospline.spline.trajectory import Mark, Trajectory

__all__ = ["FORMAT", "Plan", "RecordedSeparation", "VehiclePlan", "plan_from_mission_plan",
           "plan_with_resolution", "read_plan_dir", "read_separation", "write_plan_dir",
           "write_separation"]

FORMAT = "aerospline.plan/1"
INDEX = "plan.json"
MISSION = "mission.yaml"
#: The plan's separation check and resolution (written by :func:`write_separation`).
SEPARATION = "separation.json"
SEPARATION_FORMAT = "aerospline.separation/1"
#: Largest distance between a sub-goal and the end of the piece said to end at it, m.
SUB_GOAL_TOL_M = 25.0
#: Relative tolerance of plan.json's ``length_m`` / ``duration_s`` against its trajectory.
STATED_REL_TOL = 1e-6
#: Most sub-goals of one vehicle (one per target location at most).
MAX_SUB_GOALS = limits.MAX_TARGETS * limits.MAX_LOCATIONS
_DIGEST_RE = re.compile(r"sha256:[0-9a-f]{64}")


@dataclass(frozen=True)
class Plan:
    """A plan directory in memory.

    ``vehicles`` keeps plan.json's order; ``mission_text`` is mission.yaml's text (None when
    absent); ``root`` is where it was read from (None when built in memory).
    """

    mission_name: str
    target: str | None
    vehicles: dict[str, VehiclePlan]
    planning_seconds: float = 0.0
    mission_text: str | None = None
    root: Path | None = None
    extra: dict = field(default_factory=dict)

    @property
    def vehicle_ids(self) -> tuple[str, ...]:
        return tuple(self.vehicles)

    def trajectories(self) -> list[Trajectory]:
        """Trajectories in vehicle order."""
        return [v.trajectory for v in self.vehicles.values()]

    def sub_goal_pieces(self) -> list[tuple[int, ...]]:
        """Sub-goal piece indices in vehicle order (input of coordination.segments)."""
        return [v.sub_goal_pieces for v in self.vehicles.values()]

    def airframes(self) -> list[Airframe]:
        """Each vehicle's airframe, in vehicle order."""
        return [v.airframe for v in self.vehicles.values()]

    def mission(self):
        """The plan's mission (:class:`aerospline.mission.spec.Mission`), or None."""
        if self.mission_text is None:
            return None
        from aerospline.io.mission_file import load_mission

        where = str(self.root / MISSION) if self.root is not None else MISSION
        try:
            return load_mission(self.mission_text)
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None


# -- reading -----------------------------------------------------------------------------------
def _number(d: Mapping, key: str, where: str, rng: str | None, *,
            optional: bool = False) -> float | None:
    """``d[key]`` under the input policy's range ``rng`` (io/limits.py); None when optional."""
    v = d.get(key)
    if v is None and optional:
        return None
    return limits.check_number(v, f"{where}.{key}", rng)


def _point(d, where: str) -> np.ndarray:
    if not isinstance(d, Mapping):
        raise InputError(f"{where}: must be an object with north_m and east_m, got "
                         f"{limits.got(d)}")
    return np.array([_number(d, "north_m", where, "coordinate_m"),
                     _number(d, "east_m", where, "coordinate_m")])


def _json_object(text: str, where: str) -> dict:
    d = limits.load_json_text(text, where)
    if not isinstance(d, dict):
        raise InputError(f"{where}: must hold a JSON object, got {type(d).__name__}")
    return d


def _load_json(path: Path, kind: str = "plan") -> dict:
    return _json_object(limits.read_text(path, str(path), kind), str(path))


def digest(data: bytes) -> str:
    """``sha256:<hex>`` of ``data``: how plan.json's ``files`` records each file."""
    return "sha256:" + hashlib.sha256(data).hexdigest()


#: Size class (limits.MAX_BYTES) of each kind of file a plan folder holds.
def _kind(rel: str) -> str:
    if rel == MISSION:
        return "mission"
    return "path" if rel.endswith(".csv") else "trajectory"


def _verified_files(root: Path, index: Path, d: Mapping) -> dict[str, str]:
    """plan.json's ``files``: every file it lists present, inside the folder and unchanged.

    Returns relative name -> text. The plan's files belong together only as written: a file
    deleted, edited or copied in from another plan (another mission's mission.yaml) is refused
    naming it.
    """
    files = d.get("files")
    if not isinstance(files, Mapping) or not files:
        raise InputError(f"{index}: files: must list every file of the plan with its SHA-256 "
                         f"digest (written by aerospline plan), got {limits.got(files)}")
    limits.check_count(len(files), f"{index}: files", 2 * limits.MAX_VEHICLES + 2, lo=1,
                       what="files")
    texts = {}
    for rel, want in files.items():
        field = f"{index}: files.{rel}"
        path = inside(root, rel, field=field)
        if not (isinstance(want, str) and _DIGEST_RE.fullmatch(want)):
            raise InputError(f"{field}: must be 'sha256:' and 64 hex digits, got "
                             f"{limits.got(want)}")
        if not path.is_file():
            raise InputError(f"{field}: must be present (plan.json lists it), got no such "
                             f"file")
        text = limits.read_text(path, str(path), _kind(rel))
        have = digest(text.encode("utf-8"))
        if have != want:
            raise InputError(f"{path}: must be the file plan.json lists ({want[:19]}...), got "
                             f"a different file ({have[:19]}...): edited, or copied from "
                             f"another plan")
        texts[rel] = text
    if MISSION not in files and (root / MISSION).exists():
        raise InputError(f"{root / MISSION}: must be listed in plan.json's files (this plan "
                         f"was made without a mission file), got an unlisted file")
    if SEPARATION not in files and (root / SEPARATION).exists():
        raise InputError(f"{root / SEPARATION}: must be listed in plan.json's files (this plan "
                         f"recorded no separation resolution), got an unlisted file")
    return texts


def _listed(texts: Mapping[str, str], rel: str, field: str) -> str:
    if rel not in texts:
        raise InputError(f"{field}: must be a file listed in plan.json's files, got "
                         f"{limits.got(rel)}")
    return texts[rel]


_AIRFRAME_KEYS = ("speed_mps", "min_speed_mps", "max_speed_mps", "max_bank_deg",
                  "max_roll_rate_dps", "roll_time_constant_s", "roll_control_derivative")


_AIRFRAME_RANGES = ("airspeed_mps", "airspeed_mps", "airspeed_mps", "bank_deg",
                    "roll_rate_dps", "roll_time_constant_s")


def _airframe_to_dict(af: Airframe) -> dict:
    return {"speed_mps": af.speed_mps, "min_speed_mps": af.min_speed_mps,
            "max_speed_mps": af.max_speed_mps, "max_bank_deg": math.degrees(af.max_bank_rad),
            "max_roll_rate_dps": math.degrees(af.max_roll_rate_radps),
            "roll_time_constant_s": af.roll_time_constant_s,
            "roll_control_derivative": af.roll_control_derivative}


def _airframe(name: str, params, mission, vid: str, where: str) -> Airframe:
    """The vehicle's airframe: the mission's, else plan.json's parameters, else the preset."""
    if mission is not None and vid in mission.vehicle_ids:
        return mission.vehicle(vid).airframe
    if params is not None:
        if not isinstance(params, Mapping) or set(params) - set(_AIRFRAME_KEYS):
            raise InputError(f"{where}.airframe_parameters: must be an object with keys "
                             f"{list(_AIRFRAME_KEYS)}, got {params!r}")
        w = f"{where}.airframe_parameters"
        num = {k: _number(params, k, w, rng) for k, rng in zip(
            _AIRFRAME_KEYS[:-1], _AIRFRAME_RANGES, strict=True)}
        lda = _number(params, "roll_control_derivative", w, "roll_control_derivative",
                      optional=True)
        try:
            return Airframe(name, num["speed_mps"], num["min_speed_mps"], num["max_speed_mps"],
                            math.radians(num["max_bank_deg"]),
                            math.radians(num["max_roll_rate_dps"]),
                            num["roll_time_constant_s"], lda)
        except InputError as exc:
            raise InputError(f"{where}.{exc}") from None
    try:
        return airframe_preset(name)
    except InputError as exc:
        raise InputError(f"{where}.{exc}") from None


def _vehicle(root: Path, vid: str, d, where: str, mission,
             texts: Mapping[str, str]) -> VehiclePlan:
    if not isinstance(d, Mapping):
        raise InputError(f"{where}: must be an object, got {limits.got(d)}")
    name = limits.check_label(d.get("airframe", "rascal"), f"{where}.airframe")
    airframe = _airframe(name, d.get("airframe_parameters"), mission, vid, where)
    speed = _number(d, "speed_mps", where, "airspeed_mps")
    budget = _number(d, "time_budget_s", where, "budget_s", optional=True)
    raw_sg = d.get("sub_goals", [])
    if not isinstance(raw_sg, list):
        raise InputError(f"{where}.sub_goals: must be a list, got {limits.got(raw_sg)}")
    limits.check_count(len(raw_sg), f"{where}.sub_goals", MAX_SUB_GOALS, what="sub-goals")
    visits = []
    for k, sg in enumerate(raw_sg):
        w = f"{where}.sub_goals[{k}]"
        pos = _point(sg, w)
        sid = limits.check_label(sg.get("id", f"sg{k}"), f"{w}.id")
        target = sg.get("target")
        if target is not None:
            limits.check_id(target, f"{w}.target")
        loc = sg.get("location")
        if loc is not None:
            loc = limits.check_int(loc, f"{w}.location", 1, limits.MAX_LOCATIONS)
        visits.append(SubGoalVisit(target, None if loc is None else loc - 1, pos,
                                   _number(sg, "arrival_s", w, "time_s"), sid))
    goal = d.get("goal")
    goal_ne = None if goal is None else _point(goal, f"{where}.goal")
    rel = d.get("trajectory", f"{vid}/trajectory.json")
    if not isinstance(rel, str):
        raise InputError(f"{where}.trajectory: must be a relative file name, got "
                         f"{limits.got(rel)}")
    tpath = inside(root, rel, field=f"{where}.trajectory")
    td = _json_object(_listed(texts, rel, f"{where}.trajectory"), str(tpath))
    try:
        traj = trajectory_from_dict(td)
    except InputError as exc:
        raise InputError(f"{tpath}: {exc}") from None
    if abs(traj.speed_mps - speed) > 1e-6 * speed:
        raise InputError(f"{tpath}: speed_mps must equal plan.json's {speed} m/s, got "
                         f"{traj.speed_mps}")
    for key, have, unit in (("length_m", traj.length_m, "m"),
                            ("duration_s", traj.duration_s, "s")):
        stated = _number(d, key, where, "time_s" if unit == "s" else None,
                         optional=True)
        if stated is not None and abs(stated - have) > STATED_REL_TOL * max(have, 1.0):
            raise InputError(f"{where}.{key}: must equal the trajectory's {have:.6g} {unit} "
                             f"({rel}), got {stated:g}")
    idx = td.get("sub_goal_pieces", [])
    m = len(traj.pieces)
    if not (isinstance(idx, list) and all(isinstance(j, int) and not isinstance(j, bool)
                                          for j in idx)):
        raise InputError(f"{tpath}: sub_goal_pieces must be a list of piece indices, got "
                         f"{limits.got(idx)}")
    if any(not 0 <= j < m for j in idx) or any(b <= a for a, b in zip(idx, idx[1:], strict=False)):
        raise InputError(f"{tpath}: sub_goal_pieces must increase within [0, {m - 1}], "
                         f"got {limits.got(idx)}")
    if len(idx) != len(visits):
        raise InputError(f"{tpath}: sub_goal_pieces must hold one index per sub-goal "
                         f"({len(visits)}), got {len(idx)}")
    for k, (j, sg) in enumerate(zip(idx, visits, strict=True)):
        gap = float(np.hypot(*(traj.pieces[j].end_ne_m - sg.pos_ne_m)))
        if gap > SUB_GOAL_TOL_M:
            raise InputError(f"{tpath}: sub_goal_pieces[{k}] = {j} must end at sub-goal "
                             f"{sg.id!r} (within {SUB_GOAL_TOL_M:g} m), got {gap:.1f} m away")
    vid_in_file = td.get("vehicle_id", vid)
    if vid_in_file != vid:
        raise InputError(f"{tpath}: vehicle_id must be {vid!r} (plan.json's vehicle), got "
                         f"{limits.got(vid_in_file)}")
    path = None
    prel = d.get("path", f"{vid}/path.csv")
    if prel is not None:
        if not isinstance(prel, str):
            raise InputError(f"{where}.path: must be a relative file name or null, got "
                             f"{limits.got(prel)}")
        ppath = inside(root, prel, field=f"{where}.path")
        _listed(texts, prel, f"{where}.path")
        try:
            path = read_path_csv(ppath)
        except InputError as exc:
            raise InputError(f"{ppath}: {exc}") from None
    traj = traj.with_marks(Mark(j, v) for j, v in zip(idx, visits, strict=True))
    return VehiclePlan(vid, airframe, traj, budget if budget is not None else math.inf,
                       goal_ne, path)


_KNOWN = {"format", "mission", "target", "planning_seconds", "vehicles", "files"}


def read_plan_dir(path) -> Plan:
    """Read a plan directory (docs/plan-format.md); InputError naming the file and field.

    Every quantity plan.json carries goes through the input policy (io/limits.py), and the
    files must be the ones plan.json's ``files`` lists, unchanged (SHA-256).

    >>> read_plan_dir("/nonexistent")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    aerospline.errors.InputError: /nonexistent: must be a plan directory holding plan.json, ...
    """
    root = Path(path)
    if not root.is_dir():
        raise InputError(f"{path}: must be a plan directory holding {INDEX}, got no such "
                         f"directory")
    index = root / INDEX
    if not index.is_file():
        raise InputError(f"{path}: must be a plan directory holding {INDEX}, got none")
    d = _load_json(index)
    if d.get("format") != FORMAT:
        raise InputError(f"{index}: format must be {FORMAT!r}, got {limits.got(d.get('format'))}")
    vehicles = d.get("vehicles")
    if not isinstance(vehicles, dict) or not vehicles:
        raise InputError(f"{index}: vehicles must be a non-empty object, got "
                         f"{limits.got(vehicles)}")
    limits.check_count(len(vehicles), f"{index}: vehicles", limits.MAX_VEHICLES, lo=1,
                       what="vehicles")
    for vid in vehicles:
        limits.check_id(vid, f"{index}: vehicles.{vid}")
    name = limits.check_label(d.get("mission", root.name), f"{index}: mission")
    target = d.get("target")
    if target is not None:
        limits.check_id(target, f"{index}: target")
    secs = d.get("planning_seconds")
    secs = 0.0 if secs is None else limits.check_number(secs, f"{index}: planning_seconds",
                                                        "time_s")
    texts = _verified_files(root, index, d)
    text = texts.get(MISSION)
    mpath = root / MISSION
    mission = _mission(text, mpath)
    if mission is not None and mission.name != name:
        raise InputError(f"{index}: mission must be {mission.name!r} (the name in "
                         f"{MISSION}), got {name!r}")
    out = {}
    for vid, vd in vehicles.items():
        out[vid] = _vehicle(root, vid, vd, f"{index}: vehicles.{vid}", mission, texts)
    return Plan(name, target, out, secs, text, root,
                {k: v for k, v in d.items() if k not in _KNOWN})


def _mission(text: str | None, where: Path):
    if text is None:
        return None
    from aerospline.io.mission_file import load_mission

    try:
        return load_mission(text)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


# -- writing -----------------------------------------------------------------------------------
def write_plan_dir(path, plan: Plan, *, separation=None, wind_ne_mps=None) -> Path:
    """Write ``plan`` as a plan directory at ``path`` (created); returns the directory.

    ``separation``: the plan's separation resolution, written as separation.json by
    :func:`write_separation` (with ``wind_ne_mps``) and listed in plan.json's ``files`` like
    every other file. plan.png is not written here (io does not draw; viz does).
    """
    root = Path(path)
    root.mkdir(parents=True, exist_ok=True)
    index = {"format": FORMAT, "mission": plan.mission_name, "target": plan.target,
             "planning_seconds": plan.planning_seconds, "vehicles": {}}
    files: dict[str, str] = {}
    for vid, vp in plan.vehicles.items():
        inside(root, vid, field="vehicle id").mkdir(exist_ok=True)
        tfile, pfile = f"{vid}/trajectory.json", f"{vid}/path.csv"
        td = trajectory_to_dict(vp.trajectory, sub_goal_pieces=[int(j) for j in
                                                                vp.sub_goal_pieces],
                                vehicle_id=vid)
        (root / tfile).write_text(json.dumps(td, indent=1) + "\n", encoding="utf-8")
        files[tfile] = digest((root / tfile).read_bytes())
        if vp.path_ne_m is not None:
            write_path_csv(vp.path_ne_m, root / pfile)
            files[pfile] = digest((root / pfile).read_bytes())
        index["vehicles"][vid] = {
            "airframe": vp.airframe.name,
            "airframe_parameters": _airframe_to_dict(vp.airframe),
            "speed_mps": vp.speed_mps,
            "time_budget_s": vp.time_budget_s if math.isfinite(vp.time_budget_s) else None,
            "sub_goals": [_visit_dict(s, a) for s, a in zip(vp.visits, vp.arrival_s,
                                                              strict=True)],
            "goal": None if vp.goal_ne_m is None else {"north_m": float(vp.goal_ne_m[0]),
                                                       "east_m": float(vp.goal_ne_m[1])},
            "length_m": vp.length_m,
            "duration_s": vp.duration_s,
            "trajectory": tfile,
            "path": pfile if vp.path_ne_m is not None else None,
        }
    index.update({k: v for k, v in plan.extra.items() if k not in _KNOWN})
    if plan.mission_text is not None:
        (root / MISSION).write_text(plan.mission_text, encoding="utf-8")
        files[MISSION] = digest((root / MISSION).read_bytes())
    if separation is not None:
        sep = write_separation(root, separation, wind_ne_mps=wind_ne_mps)
        files[SEPARATION] = digest(sep.read_bytes())
    index["files"] = files
    write_json(root / INDEX, index)
    return root


def plan_with_resolution(plan: Plan, res) -> Plan:
    """``plan`` with a separation resolution applied (docs/plan-format.md): a re-routed
    vehicle's trajectory replaced by its detour (the sub-goals stay marked on it), and the
    resolution's summary (the ``separation_resolved`` data, delays and altitudes) in
    plan.json's ``separation``. ``res``: a
    :class:`~aerospline.mission.separation.DispatchResolution`, or None (unchanged)."""
    if res is None:
        return plan
    vehicles = {vid: (replace(vp, trajectory=res.paths[vid])
                      if vid in res.paths and res.paths[vid] is not vp.trajectory else vp)
                for vid, vp in plan.vehicles.items()}
    summary = {**res.event_data(), "delays_s": res.delays_s,
               "altitudes_m": dict(res.altitudes_m), "file": SEPARATION}
    return replace(plan, vehicles=vehicles, extra={**plan.extra, "separation": summary})


def write_separation(path, res, *, wind_ne_mps=None) -> Path:
    """Write a separation resolution as ``path/separation.json`` (docs/plan-format.md): what
    :func:`aerospline.mission.separation.resolve_dispatch` decided (actions, costs, least
    distance per pair before and after, altitudes, speed-profile delays) and the timing each
    vehicle flies (time since its start at arc length; null: its nominal timing), for the mean
    wind ``wind_ne_mps`` (m/s, default calm) that timing was computed in. Returns the file."""
    def arrays(tm):
        if tm is None:
            return None
        s_m, t_s = (np.asarray(a, dtype=float) for a in tm)
        return {"s_m": s_m.tolist(), "t_s": t_s.tolist()}

    wind = (0.0, 0.0) if wind_ne_mps is None else tuple(float(w) + 0.0 for w in wind_ne_mps)
    doc = {"format": SEPARATION_FORMAT, **res.to_dict(), "wind_ne_mps": list(wind),
           "timing": {vid: arrays(tm) for vid, tm in res.timing.items()}}
    out = Path(path) / SEPARATION
    write_json(out, doc)
    return out


@dataclass(frozen=True)
class RecordedSeparation:
    """A plan's separation resolution as read from separation.json (:func:`read_separation`).

    ``timing``: per vehicle (s_m, t_s) arrays, or None for its nominal timing;
    ``wind_ne_mps``: the mean wind that timing was computed in; ``data``: the
    ``separation_resolved`` data (actions, cost_s, cost_m, required_m, least_before_m,
    least_after_m, resolved)."""

    timing: dict[str, tuple | None]
    altitudes_m: dict[str, float]
    delays_s: dict[str, float]
    wind_ne_mps: tuple[float, float]
    data: dict

    def event_data(self) -> dict:
        return dict(self.data)


_EVENT_KEYS = ("actions", "cost_s", "cost_m", "required_m", "least_before_m", "least_after_m",
               "resolved")


def read_separation(plan: Plan) -> RecordedSeparation | None:
    """The resolution recorded in a plan folder's separation.json, or None when the folder has
    none (a single vehicle, or written before plans recorded their resolution: no ``timing``).
    InputError naming the file and field when it does not fit the plan."""
    if plan.root is None:
        return None
    path = plan.root / SEPARATION
    if not path.is_file():
        return None
    d = _load_json(path)
    if d.get("format") != SEPARATION_FORMAT:
        raise InputError(f"{path}: format must be {SEPARATION_FORMAT!r}, got {d.get('format')!r}")
    if "timing" not in d:
        return None
    ids = set(plan.vehicle_ids)
    out = {}
    for key in ("timing", "altitudes_m", "delays_s"):
        m = d.get(key)
        if not isinstance(m, dict) or set(m) - ids:
            raise InputError(f"{path}: {key} must map the plan's vehicles "
                             f"{sorted(ids)}, got {m!r:.80}")
        out[key] = m
    timing = {}
    for vid, tm in out["timing"].items():
        if tm is None:
            timing[vid] = None
            continue
        where = f"{path}: timing.{vid}"
        if not isinstance(tm, dict):
            raise InputError(f"{where}: must be an object with s_m and t_s, got {tm!r:.80}")
        try:
            s_m, t_s = (np.asarray(tm.get(k), dtype=float) for k in ("s_m", "t_s"))
        except (TypeError, ValueError):
            raise InputError(f"{where}: s_m and t_s must be lists of numbers, got "
                             f"{tm!r:.80}") from None
        ok = (s_m.ndim == 1 and s_m.shape == t_s.shape and s_m.size >= 2
              and np.all(np.isfinite(s_m)) and np.all(np.isfinite(t_s))
              and np.all(np.diff(s_m) >= 0) and np.all(np.diff(t_s) > 0) and t_s[0] == 0.0)
        length = plan.vehicles[vid].trajectory.length_m
        if not ok or abs(s_m[-1] - length) > 1e-6 * max(1.0, length) or s_m[0] != 0.0:
            raise InputError(f"{where}: must be increasing s_m from 0 to the trajectory's "
                             f"{length:.3f} m and t_s from 0, of equal length, got "
                             f"{s_m.size} and {t_s.size} values")
        timing[vid] = (s_m, t_s)
    nums = {}
    for key in ("altitudes_m", "delays_s"):
        for vid, v in out[key].items():
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)):
                raise InputError(f"{path}: {key}.{vid} must be a finite number, got {v!r}")
        nums[key] = {vid: float(v) for vid, v in out[key].items()}
    wind = d.get("wind_ne_mps")
    if not (isinstance(wind, list) and len(wind) == 2 and all(
            isinstance(w, (int, float)) and not isinstance(w, bool) and math.isfinite(w)
            for w in wind)):
        raise InputError(f"{path}: wind_ne_mps must be [north, east] in m/s, got {wind!r}")
    missing = [k for k in _EVENT_KEYS if k not in d]
    if missing:
        raise InputError(f"{path}: must hold {', '.join(missing)}, got none")
    return RecordedSeparation(timing, nums["altitudes_m"], nums["delays_s"],
                              (float(wind[0]), float(wind[1])), {k: d[k] for k in _EVENT_KEYS})


def _visit_dict(v: SubGoalVisit, arrival_s: float) -> dict:
    out = {"id": v.id, "north_m": float(v.pos_ne_m[0]), "east_m": float(v.pos_ne_m[1]),
           "arrival_s": float(arrival_s)}
    if v.target_id is not None:
        out["target"] = v.target_id
    if v.location_index is not None:
        out["location"] = int(v.location_index) + 1
    return out


def search_limits(stats: Mapping) -> dict:
    """plan.json's ``limits``: each bounded search of the plan, its limit and whether it
    stopped there (docs/input-limits.md, "Bounded work")."""
    return {"team_search": {"limit_s": float(stats.get("search_limit_s", 0.0)),
                            "stopped_at_limit": bool(stats.get("search_stopped_at_limit",
                                                               False))}}


def plan_from_mission_plan(mission_plan, *, mission_text: str | None = None) -> Plan:
    """The plan directory view of a :class:`aerospline.mission.planner.MissionPlan`."""
    vehicles = {vp.vehicle_id: vp for vp in mission_plan.vehicles}
    extra = {
        "unassigned": list(mission_plan.unassigned_ids),
        "idle": list(mission_plan.idle_ids),
        "feasible": {vp.vehicle_id: bool(vp.diagnostics.feasibility.feasible)
                     for vp in mission_plan.vehicles
                     if vp.diagnostics.feasibility is not None},
        "limits": search_limits(mission_plan.stats),
    }
    return Plan(mission_plan.mission.name, mission_plan.target_id, vehicles,
                float(mission_plan.planning_seconds), mission_text, None, extra)
