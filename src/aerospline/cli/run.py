"""``aerospline run [MISSION]``: the main job — search, discover, confirm and re-task (Sec. 2).

Runs :func:`aerospline.mission.manager.run_mission` on a mission file (default: the embedded
default mission) and writes in ``-o DIR`` (default ``run``):

* ``summary.json`` — what ``--json`` prints: targets (status, detection and confirmation
  times, who), distance flown, coordination and path-following figures, link bytes against the
  dense paths, re-planning latency per event, faults (the :meth:`MissionResult.row` fields plus
  per-vehicle and per-replan detail);
* ``events.jsonl`` — one ``{time_s, vehicle, kind, data}`` object per line;
* ``trajectories/<vehicle>_p<phase>.json`` — every trajectory a vehicle was sent (trajectory
  JSON of :mod:`aerospline.io.trajectory_json`, with ``phase``, ``start_s``, ``kind``, ``target``);
* ``messages/<vehicle>_p<phase>.bin`` — the same as the concatenated 122-byte link messages
  (:mod:`aerospline.io.messages`);
* ``<vehicle>.csv`` — the flown log (time, position, heading and bank in degrees, speeds,
  cross-track error, phase);
* figures ``overview.png``, ``tracks.png`` (Fig. 11), ``segments.png`` (Fig. 1),
  ``progress.png`` (Fig. 12), ``coordination.png``;
* ``mission.geojson``, ``mission.kml`` and ``<vehicle>.plan`` from
  :func:`aerospline.io.export.write_exports` (they need the mission's ``origin``; a local
  mission without one gets a note on stderr instead).

Progress goes to stderr. Exit 0 when every present target is confirmed, 1 when one is not
(a negative verdict), 2 on bad input.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run a mission: plan, fly, discover, confirm and re-task (the main job)",
        description="Plan the team for the highest-priority target, fly it coordinated in wind, "
                    "detect targets, orbit to confirm, re-task to the next target until the "
                    "list or the budgets are done. Without MISSION the embedded default.")
    p.add_argument("mission", nargs="?", default=None, metavar="MISSION",
                   help="mission file (YAML or JSON, aerospline.mission/1; default: embedded)")
    p.add_argument("-o", "--output", default="run", metavar="DIR",
                   help="output folder (default: run)")
    p.add_argument("--seed", type=int, default=0, help="seed of detections, gusts, packet loss")
    p.add_argument("--json", action="store_true", help="print summary.json instead of the table")
    p.add_argument("--no-plot", action="store_true", help="do not write the figures")
    p.set_defaults(func=run)


class _Bar:
    """A one-line progress bar on stderr (plain lines when stderr is not a terminal)."""

    def __init__(self, stream=None) -> None:
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.last = -1

    def __call__(self, fraction: float, text: str) -> None:
        pct = int(100 * max(0.0, min(1.0, fraction)))
        if self.tty:
            n = pct // 4
            self.stream.write(f"\r[{'#' * n}{'.' * (25 - n)}] {pct:3d}% {text:24s}")
            if pct >= 100:
                self.stream.write("\n")
            self.stream.flush()
        elif pct // 10 != self.last // 10 or pct == 100:
            self.stream.write(f"run: {pct:3d}% {text}\n")
        self.last = pct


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
                "look_ahead_s": r.latency_budget_s} for r in result.replans]
    orbits = [{"vehicle": o.vehicle, "target": o.target, "radius_m": o.radius_m,
               "start_s": _num(o.start_s), "end_s": _num(o.end_s), "feasible": o.feasible}
              for o in result.orbits]
    return {"mission": result.mission.name, **row, "targets": targets, "vehicles": vehicles,
            "replans_detail": replans, "orbits": orbits, "phases": result.metrics.get("phases")}


LOG_COLUMNS = ("time_s", "north_m", "east_m", "heading_deg", "bank_deg", "speed_mps",
               "speed_command_mps", "cross_track_m", "phase")


def write_outputs(result, out: Path, *, figures: bool = True) -> list[Path]:
    """Everything ``aerospline run`` writes (module docs) except the exports."""
    from aerospline.io.trajectory_json import write_trajectory
    from aerospline.mission.events import event_line

    out.mkdir(parents=True, exist_ok=True)
    (out / "trajectories").mkdir(exist_ok=True)
    (out / "messages").mkdir(exist_ok=True)
    paths = []
    for leg in result.legs:
        stem = f"{leg.vehicle}_p{leg.phase:02d}"
        p = out / "trajectories" / f"{stem}.json"
        write_trajectory(leg.trajectory, p, vehicle=leg.vehicle, phase=leg.phase,
                         kind=leg.kind.value, target=leg.target, start_s=leg.start_s,
                         end_s=leg.end_s, flown_length_m=leg.flown_length_m,
                         sub_goals=list(leg.sub_goal_ids),
                         segment_start_s=list(leg.segment_start_s))
        q = out / "messages" / f"{stem}.bin"
        q.write_bytes(b"".join(leg.messages))
        paths += [p, q]
    ev = out / "events.jsonl"
    ev.write_text("".join(event_line(e) + "\n" for e in result.events))
    paths.append(ev)
    for vid, tr in result.tracks.items():
        p = out / f"{vid}.csv"
        with open(p, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(LOG_COLUMNS)
            cols = np.column_stack([tr.time_s, tr.pos_ne_m[:, 0], tr.pos_ne_m[:, 1],
                                    np.degrees(tr.heading_rad) % 360.0, np.degrees(tr.bank_rad),
                                    tr.speed_mps, tr.speed_command_mps, tr.cross_track_m])
            for row, ph in zip(cols, tr.phase, strict=True):
                w.writerow([f"{x:.3f}" for x in row] + [int(ph)])
        paths.append(p)
    if figures:
        from aerospline.viz.mission import write_mission_figures

        paths += write_mission_figures(result, out)
    return paths


def _table(s: dict, out: Path) -> str:
    def f(x, unit="s", nd=1):
        return "-" if x is None else f"{x:.{nd}f} {unit}"

    lines = [f"mission {s['mission']}: {s['targets_confirmed']}/{s['targets_present']} present "
             f"targets confirmed in {f(s['mission_time_s'])} (seed {s['seed']})",
             f"  {'target':8s}{'status':12s}{'detected':>12s}{'confirmed':>12s}  by"]
    for t in s["targets"]:
        lines.append(f"  {t['target']:8s}{t['status']:12s}{f(t['detected_s']):>12s}"
                     f"{f(t['confirmed_s']):>12s}  {t['vehicle'] or '-'}")
    lines.append(f"  {'vehicle':8s}{'flown':>10s}{'time':>10s}{'link':>12s}{'dense':>12s}")
    for vid, v in s["vehicles"].items():
        lost = f"  lost at {v['lost_at_s']:.0f} s" if v["lost_at_s"] is not None else ""
        lines.append(f"  {vid:8s}{v['distance_m'] / 1000:>8.1f} km{v['flight_time_s']:>8.0f} s"
                     f"{v['link_bytes']:>10d} B{v['dense_bytes']:>10d} B{lost}")
    ratio = s["link_ratio"]
    lines.append(f"  link {s['link_messages']} piece messages, {s['link_bytes']} B against "
                 f"{s['dense_bytes']} B of dense 1 m waypoints"
                 + (f" ({100 * ratio:.1f} %)" if ratio else ""))
    lines.append(f"  path following: cross-track rms {f(s['cross_track_rms_m'], 'm', 2)}, max "
                 f"{f(s['cross_track_max_m'], 'm', 2)}; coordination error max "
                 f"{f(s['coordination_error_max_s'], 's', 2)}, arrival spread max "
                 f"{f(s['arrival_spread_max_s'], 's', 2)}")
    lines.append(f"  re-plans {s['replans']}: latency max {f(s['replan_max_s'], 's', 2)}, mean "
                 f"{f(s['replan_mean_s'], 's', 2)}; wall {s['wall_time_s']:.1f} s; wrote {out}")
    return "\n".join(lines)


def run(args) -> int:
    from aerospline.cli.plan import load_mission_arg
    from aerospline.io.export import write_exports
    from aerospline.io.messages import encode_piece
    from aerospline.io.viewer import write_viewer
    from aerospline.mission.manager import TargetStatus, run_mission

    mission, mission_text = load_mission_arg(args.mission)
    result = run_mission(mission, seed=args.seed, figures=not args.no_plot, progress=_Bar(),
                         encoder=encode_piece)
    out = Path(args.output)
    write_outputs(result, out, figures=not args.no_plot)
    s = summary_dict(result)
    if mission.origin is not None:
        s["exports"] = [p.name for p in write_exports(out, mission, result)]
    else:
        s["exports"] = []
        print("aerospline run: note: the mission has no origin; GeoJSON, KML and "
              "QGroundControl exports need one and were not written", file=sys.stderr)
    (out / "summary.json").write_text(json.dumps(s, indent=1) + "\n")
    write_viewer(out, mission_text=mission_text)
    if args.json:
        print(json.dumps(s, indent=1))
    else:
        print(_table(s, out))
    ok = all(t.status is TargetStatus.CONFIRMED for t in result.targets if t.present)
    return 0 if ok else 1
