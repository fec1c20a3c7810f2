"""``aerospline run [MISSION]``: the main job — search, discover, confirm and re-task (Sec. 2).

Runs :func:`aerospline.mission.manager.run_mission` on a mission file (default: the embedded
default mission) and writes in ``-o DIR`` (default ``run``), through
:mod:`aerospline.io.run_dir` (whole or not at all: a failed run leaves no folder, a run into a
previous run's folder replaces it):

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

import json
import math
import sys
from pathlib import Path

from aerospline import warmup
from aerospline.cli import _options


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run a mission: plan, fly, discover, confirm and re-task (the main job)",
        description="Plan the team for the highest-priority target, fly it coordinated in wind, "
                    "detect targets, orbit to confirm, re-task to the next target until the "
                    "list or the budgets are done. Without MISSION the embedded default.")
    _options.add_mission(p, help="mission file (YAML or JSON, aerospline.mission/1; default: "
                                 "embedded)")
    _options.add_output(p, "run", help="output folder (default: run)")
    _options.add_seed(p, help="seed of detections, gusts, packet loss", metavar=None)
    _options.add_results(p, json_help="print summary.json instead of the table")
    p.add_argument("--no-plot", action="store_true", help="do not write the figures")
    p.set_defaults(func=run)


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
    if s.get("min_separation_m") is not None:
        pairs = {k[len("min_separation_"):-2].replace("_", "-"): v for k, v in s.items()
                 if k.startswith("min_separation_") and k != "min_separation_m"}
        least = min(pairs, key=lambda k: pairs[k] if pairs[k] is not None else math.inf)
        lines.append(f"  separation: least {f(s['min_separation_m'], 'm', 1)} ({least}), "
                     f"{s['separation_losses']} loss(es) below the mission's minimum"
                     + (f"; {s['separation_resolutions']} conflict(s) resolved before dispatch "
                        f"(+{s['separation_cost_s']:.1f} s)" if s.get("separation_resolutions")
                        else "")
                     + (f", {s['separation_unresolved']} unresolved"
                        if s.get("separation_unresolved") else ""))
    lines.append(f"  re-plans {s['replans']}: latency max {f(s['replan_max_s'], 's', 2)}, mean "
                 f"{f(s['replan_mean_s'], 's', 2)}"
                 + (f" (the team search stopped at its time limit in {s['replans_search_stopped']})"
                    if s.get("replans_search_stopped") else "")
                 + f"; wall {s['wall_time_s']:.1f} s; wrote {out}")
    return "\n".join(lines)


def run(args) -> int:
    from aerospline.cli._progress import ProgressBar
    from aerospline.cli.plan import mission_for_output
    from aerospline.io.messages import encode_piece
    from aerospline.io.run_dir import SUMMARY, staged_output, write_run_dir
    from aerospline.io.viewer import write_viewer
    from aerospline.mission.manager import run_mission

    mission, mission_text = mission_for_output(args, SUMMARY)
    warmup.compile_ahead("run")  # the first run on a machine: two groups compile side by side
    result = run_mission(mission, seed=args.seed, figures=not args.no_plot,
                         progress=ProgressBar("run"), encoder=encode_piece)
    figures = None
    if not args.no_plot:
        from aerospline.viz.mission import write_mission_figures as figures
    with staged_output(args.output, index=SUMMARY) as stage:
        s = write_run_dir(result, stage, figures=figures)
        write_viewer(stage, mission_text=mission_text)
    out = Path(args.output)
    if mission.origin is None:
        print("aerospline run: note: the mission has no origin; GeoJSON, KML and "
              "QGroundControl exports need one and were not written", file=sys.stderr)
    if args.json:
        print(json.dumps(s, indent=1))
    else:
        print(_table(s, out))
    return 0 if s["success"] else 1
