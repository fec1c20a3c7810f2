"""A small stand-in for ``aerospline plan`` in tests: fitted legs written as a plan directory.

Paths are straight legs joined by arcs (heading continuous), each vehicle's route is split at
its sub-goals and every leg is fitted with ``fit_path``, so pieces end exactly at sub-goals.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aerospline.io.plan_dir import Plan, write_plan_dir
from aerospline.mission.plan import SubGoalVisit, VehiclePlan
from aerospline.model import airframe_preset
from aerospline.spline import Mark, Trajectory
from aerospline.spline.fit import fit_path


def _mission_text(name: str, altitude_m: int, corners_m: tuple[int, int], wind: str,
                  network: str, vehicles: list[tuple[str, str, int]]) -> str:
    """A mission file: a square area from corner (lo, lo) to (hi, hi), the vehicles (id,
    airframe, start east m) side by side heading north with 900 s each, and one target T1 at
    1200 m north."""
    lo, hi = corners_m
    area = "".join(f"  - {{north_m: {n}, east_m: {e}}}\n"
                   for n, e in ((lo, lo), (lo, hi), (hi, hi), (hi, lo)))
    fleet = "".join(f"  - id: {vid}\n    airframe: {af}\n    start: {{north_m: 0, east_m: {e}, "
                    f"heading_deg: 0}}\n    time_budget_s: 900\n" for vid, af, e in vehicles)
    return (f"format: aerospline.mission/1\nname: {name}\naltitude_m: {altitude_m}\narea:\n"
            f"{area}wind: {wind}\nnetwork: {network}\nvehicles:\n{fleet}targets:\n"
            f"  - id: T1\n    locations:\n      - {{north_m: 1200, east_m: 0}}\n")


MISSION_TEXT = _mission_text(
    "fixture-two-uav", 100, (-3000, 3000), "{speed_mps: 5, from_deg: 45, gust_mps: 0.5}",
    "{rate_hz: 5, packet_loss: 0.1, range_m: null}",
    [("uav1", "rascal", 0), ("uav2", "rascal", 400)])


def turn_path(start_ne_m, psi0_rad: float, moves, step_m: float = 5.0) -> np.ndarray:
    """Polyline of straights ("S", length) and arcs ("T", radius, signed angle; + right)."""
    p = np.asarray(start_ne_m, float)
    psi = psi0_rad
    pts = [p.copy()]
    for mv in moves:
        if mv[0] == "S":
            n = max(1, int(np.ceil(mv[1] / step_m)))
            for _ in range(n):
                p = p + mv[1] / n * np.array([np.cos(psi), np.sin(psi)])
                pts.append(p.copy())
        else:
            radius, ang = mv[1], mv[2]
            n = max(2, int(np.ceil(abs(ang) * radius / step_m)))
            for _ in range(n):
                d = ang / n
                chord = 2 * radius * np.sin(abs(d) / 2)
                psi_mid = psi + d / 2
                p = p + chord * np.array([np.cos(psi_mid), np.sin(psi_mid)])
                psi += d
                pts.append(p.copy())
    return np.array(pts)


def fit_legs(points_ne_m, split_rows, speed_mps: float, *, tolerance_m: float = 1.0
             ) -> tuple[Trajectory, tuple[int, ...], np.ndarray]:
    """Fit each leg between split rows; returns the trajectory, sub-goal piece indices, and the
    sub-goal points (the split rows)."""
    rows = [0, *split_rows, len(points_ne_m) - 1]
    pieces, ends = [], []
    for a, b in zip(rows, rows[1:], strict=False):
        r = fit_path(points_ne_m[a:b + 1], tolerance_m, speed_mps=speed_mps)
        pieces.extend(r.trajectory.pieces)
        ends.append(len(pieces) - 1)
    return Trajectory.of(pieces, speed_mps), tuple(ends[:-1]), points_ne_m[list(split_rows)]


def _vehicle_plan(vid: str, airframe, pts, split_rows, speed_mps: float) -> VehiclePlan:
    """The fitted legs of ``pts`` split at ``split_rows``, one visit of target T1 (location k
    for the k-th split) where each leg ends, a 900 s budget."""
    traj, sgp, sg_pts = fit_legs(pts, split_rows, speed_mps)
    ends = traj.piece_start_m[[j + 1 for j in sgp]] / speed_mps
    marks = [Mark(j, SubGoalVisit("T1", k, sg_pts[k], float(ends[k])))
             for k, j in enumerate(sgp)]
    return VehiclePlan(vid, airframe, traj.with_marks(marks), 900.0, None, pts)


def two_vehicle_plan(*, scale: float = 1.0) -> Plan:
    """Two Rascals on racetrack-like routes with two sub-goals each (about 3.3 and 3.0 km)."""
    specs = {
        "uav1": ((0.0, 0.0), 0.0, [("S", 1200 * scale), ("T", 250, np.pi / 2),
                                   ("S", 400 * scale), ("T", 250, np.pi / 2),
                                   ("S", 1000 * scale)], 22.0),
        "uav2": ((0.0, 400.0), 0.0, [("S", 900 * scale), ("T", 220, -np.pi / 2),
                                     ("S", 500 * scale), ("T", 220, -np.pi / 2),
                                     ("S", 900 * scale)], 21.0),
    }
    vehicles = {}
    for vid, (start, psi0, moves, v) in specs.items():
        pts = turn_path(start, psi0, moves)
        n = len(pts)
        vehicles[vid] = _vehicle_plan(vid, airframe_preset("rascal"), pts,
                                      [int(n * 0.35), int(n * 0.7)], v)
    return Plan("fixture-two-uav", "T1", vehicles, 0.1, MISSION_TEXT)


def write_fixture_plan(path, **kw) -> Path:
    """Write :func:`two_vehicle_plan` to ``path``; returns the directory."""
    return write_plan_dir(path, two_vehicle_plan(**kw))


MIXED_MISSION_TEXT = _mission_text(
    "fixture-mixed-team", 300, (-3000, 4000), "{speed_mps: 4, from_deg: 120, gust_mps: 0.5}",
    "{rate_hz: 5, packet_loss: 0.2, range_m: null}",
    [("rascal1", "rascal", 0), ("cub1", "j3cub", 400),
     ("slow1", "{name: slow, speed_mps: 21, min_speed_mps: 16, max_speed_mps: 26,\n"
               "               max_bank_deg: 28, max_roll_rate_dps: 35, "
               "roll_time_constant_s: 0.5}", 800)])


def mixed_team_plan() -> Plan:
    """Three airframes of different speeds, bank and roll limits (the mission's vehicles): a
    Rascal (22 m/s, 30 deg, 1 s roll), a J3Cub (30 m/s, 30 deg, 0.09 s) and a slower airframe
    (21 m/s, 16-26 m/s band, 28 deg, 0.5 s). Each flies a straight, a right and a left turn at
    1.5 times its own least turn radius and a straight (one sub-goal at mid-route); route
    lengths scale with speed so the nominal durations stay close (about 90-100 s)."""
    from aerospline.io.mission_file import load_mission

    mission = load_mission(MIXED_MISSION_TEXT)
    vehicles = {}
    for k, v in enumerate(mission.vehicles):
        af = v.airframe
        r, sc = 1.5 * af.min_turn_radius_m, af.speed_mps / 22.0
        pts = turn_path((0.0, 400.0 * k), 0.0, [("S", 500 * sc), ("T", r, np.pi / 2),
                                                 ("S", 600 * sc), ("T", r, -np.pi / 2),
                                                 ("S", 500 * sc)])
        vehicles[v.id] = _vehicle_plan(v.id, af, pts, [len(pts) // 2], af.speed_mps)
    return Plan("fixture-mixed-team", "T1", vehicles, 0.1, MIXED_MISSION_TEXT)
