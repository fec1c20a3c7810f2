"""``aerospline simulate [PLAN_DIR]``: fly a plan as a coordinated team in wind.

Reads a plan directory written by ``aerospline plan`` (docs/plan-format.md); without one it
plans the embedded default mission first (``aerospline.mission.planner.plan_mission``). The
separation resolution the folder records (separation.json: the delayed timing, detours already
in the trajectories) is flown as recorded; a folder that records none, and the default mission,
are resolved here as the mission manager does before its first dispatch (docs/separation.md).
The plans are cut into the equal-duration segment table (coordination.segments, Sec. 6.3), and the
team flies it in the planar simulator (sim.simulate) with path following, the PI consensus on
coordination states over a lossy network, and wind with gusts. The schedule is wind-aware by
default (each vehicle flies its planned speed as airspeed; ground speed from the mean wind, see
coordination.segments) and the coordination maps use 5 s intervals of it.

Writes to ``-o DIR`` (default ``simulation``): ``<vehicle>.csv`` logs (time, position, heading,
bank, roll rate, commanded and actual speed, cross-track error, xi, neighbours heard; degrees at
this edge), ``simulate.json`` (the metrics) and the figures ``segments.png`` (Fig. 1),
``tracks.png`` (Fig. 11), ``progress.png`` (Fig. 12) and ``coordination.png``.

``--json`` prints the metrics: ``cross_track_rms_m``, ``cross_track_max_m`` (after capture, all
vehicles), ``coordination_error_max_s`` (max |xi_i - xi_j| once all are captured),
``arrival_spread_max_s`` (over every segment end reached by two or more vehicles),
``saturation_s`` (the largest per-vehicle time at the bank or roll-rate limit),
``realtime_factor`` (simulated / wall seconds), ``vehicles`` (the same per vehicle, with its
airframe, its largest flown bank ``bank_max_deg`` and flown speed range; every vehicle flies its
own airframe) and
``segments`` (the segment table's figures), and ``success``: True when every vehicle reaches
its end (exit 0), False when one does not (exit 1); exit 2 on bad input. The summary is built
by :func:`aerospline.io.run_dir.simulation_summary`.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from aerospline.cli import _options
from aerospline.errors import InputError
from aerospline.io.run_dir import (
    SIMULATION_INDEX,
    simulation_summary,
    write_json,
    write_simulation_logs,
)
from aerospline.io.viewer import write_viewer
from aerospline.sim.follower import FollowerKind

_FOLLOWERS = {"virtual-target": FollowerKind.VIRTUAL_TARGET, "l1": FollowerKind.L1}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate", help="fly a plan as a coordinated team in wind (planar simulator)",
        description="Cut a plan into equal-duration segments and fly it with path following "
                    "and time coordination over a lossy network, in wind with gusts. Without "
                    "PLAN_DIR the default mission is planned first.")
    p.add_argument("plan_dir", nargs="?", default=None, metavar="PLAN_DIR",
                   help="plan directory written by 'aerospline plan' (default: plan the "
                        "default mission)")
    p.add_argument("--wind", type=_options.wind, default=None, metavar="SPEED@FROM_DEG",
                   help="mean wind, m/s from a direction in degrees (default: the mission's)")
    p.add_argument("--gust", type=_options.number("gust_mps"), default=None, metavar="MPS",
                   help="gust standard deviation per component, m/s (default: the mission's)")
    p.add_argument("--packet-loss", type=_options.number("probability"), default=None, metavar="P",
                   help="probability a coordination packet is lost on a link (default: the "
                        "mission's)")
    _options.add_seed(p, help="seed of gusts and packet drops", metavar=None)
    p.add_argument("--no-coordination", action="store_true",
                   help="fly the nominal speed profiles without consensus")
    p.add_argument("--follower", default="virtual-target", choices=sorted(_FOLLOWERS),
                   help="path-following law (default virtual-target)")
    _options.add_duration(p, help="stop after this simulated time, s (default: until all finish)")
    p.add_argument("--min-segment", type=_options.number("segment_s"), default=10.0, metavar="S",
                   help="minimum segment duration, s (default 10, Sec. 2 footnote b)")
    p.add_argument("--ground-speed-timing", action="store_true",
                   help="schedule at the plan's constant ground speed instead of the default "
                        "wind-aware timing (airspeed V, ground speed from the mean wind)")
    _options.add_output(p, "simulation", help="output folder for logs, simulate.json and figures")
    _options.add_results(p, plot_help="do not write the figures",
                         json_help="print the metrics as one JSON object")
    p.set_defaults(func=run)


def _default_plan():
    """(names, trajectories, sub-goal pieces, airframes, mission) of the default mission."""
    from aerospline.io.mission_file import default_mission

    try:
        from aerospline.mission.planner import plan_mission
    except ImportError:
        raise InputError("PLAN_DIR: must be given until the default mission's planner "
                         "(aerospline.mission.planner.plan_mission) is available; run "
                         "'aerospline plan -o DIR' and pass DIR, got none") from None
    mission = default_mission()
    mp = plan_mission(mission)
    vs = [v for v in mp.vehicles if len(v.trajectory.pieces) > 0]
    return ([v.vehicle_id for v in vs], [v.trajectory for v in vs],
            [tuple(v.sub_goal_pieces) for v in vs], [v.airframe for v in vs], mission)


def load_team(plan_dir: str | None):
    """Names, trajectories, sub-goal pieces, airframes, mission (or None) of a plan, and the
    separation resolution recorded in its folder (None: none recorded, or no folder)."""
    if plan_dir is None:
        return (*_default_plan(), None)
    from aerospline.io.plan_dir import read_plan_dir, read_separation

    plan = read_plan_dir(plan_dir)
    return (list(plan.vehicle_ids), plan.trajectories(), plan.sub_goal_pieces(),
            plan.airframes(), plan.mission(), read_separation(plan))


def _wind(args, mission):
    from aerospline.cli.fly import wind_from_options

    return wind_from_options(args.wind, args.gust,
                             mission.wind if mission is not None else None)


def _network(args, mission, n: int):
    from aerospline.coordination.network import LossyNetwork, RangeTopology

    loss = args.packet_loss
    if loss is None:
        loss = mission.network.packet_loss if mission is not None else 0.0
    if not (math.isfinite(loss) and 0.0 <= loss <= 1.0):
        raise InputError(f"--packet-loss: must be a probability in [0, 1], got {loss!r}")
    rate = mission.network.rate_hz if mission is not None else 5.0
    rng_m = mission.network.range_m if mission is not None else None
    topo = RangeTopology(rng_m) if rng_m is not None else None
    return LossyNetwork(n, rate_hz=rate, drop_probability=loss, topology=topo,
                        rng=args.seed + 1000003), loss


def resolve_team_separation(names, trajs: list, sgp: list, airframes, mission, wind_ne_mps):
    """Check the plan at the timing it will be flown and resolve conflicts before the flight,
    as the mission manager does before its first dispatch
    (:func:`aerospline.mission.separation.resolve_mission_dispatch`, docs/separation.md): for a
    plan folder that records no resolution, and for the default mission planned here. A
    re-routed vehicle's trajectory and sub-goal pieces are replaced in ``trajs`` and ``sgp``;
    detours only for vehicles whose trajectory marks every sub-goal (so the sub-goals keep their
    places). Returns the DispatchResolution, or None without a mission or with fewer than two
    vehicles.
    """
    if mission is None or len(names) < 2:
        return None
    from aerospline.mission.separation import resolve_mission_dispatch

    res = resolve_mission_dispatch(
        mission, dict(zip(names, trajs, strict=True)), dict(zip(names, airframes, strict=True)),
        wind_ne_mps=wind_ne_mps,
        route_ids=[n for i, n in enumerate(names) if len(trajs[i].marks) == len(sgp[i])])
    for i, n in enumerate(names):
        if res.paths[n] is not trajs[i]:
            trajs[i] = res.paths[n]
            sgp[i] = tuple(mk.piece_end for mk in trajs[i].marks)
    return res


def recorded_timing(rec, names, trajs, airframes, wind_ne_mps):
    """The timing per vehicle of a plan's recorded resolution (io.plan_dir.read_separation),
    and whether it was flown as recorded: the recorded arrays when the flight's timing wind is
    the one they were computed in, else the recorded speed-profile delays applied to the
    nominal timing in the flight's wind (:func:`aerospline.mission.separation.delayed_timing`).
    """
    from aerospline.coordination.segments import nominal_timing
    from aerospline.mission.separation import delayed_timing, slow_factor

    wind = np.zeros(2) if wind_ne_mps is None else np.asarray(wind_ne_mps, dtype=float)
    if np.allclose(wind, rec.wind_ne_mps, rtol=0.0, atol=1e-9):
        return [rec.timing.get(n) for n in names], True
    out = []
    for n, tr, af in zip(names, trajs, airframes, strict=True):
        d = rec.delays_s.get(n, 0.0)
        out.append(delayed_timing(nominal_timing(tr, wind_ne_mps), d,
                                  slow_factor=slow_factor(af)) if d > 0 else None)
    return out, False


def flown_separation(res, names, mission, sep) -> dict:
    """``min_separation_<a>_<b>_m``, ``min_separation_m``, ``separation_losses`` over the flown
    tracks (mission.separation.track_separation) and ``separation_resolution`` (the
    ``separation_resolved`` data of the check before the flight); {} without a mission."""
    if mission is None or len(names) < 2:
        return {}
    from aerospline.mission.separation import track_separation

    pos = {n: np.where(res.active[:, i, None], res.pos_ne_m[:, i], np.nan)
           for i, n in enumerate(names)}
    ts = track_separation(res.time_s, pos, horizontal_m=mission.separation.horizontal_m,
                          vertical_m=mission.separation.vertical_m,
                          altitudes_m=None if sep is None else sep.altitudes_m)
    return {**ts.summary(), "separation_loss_events": [x.to_dict() for x in ts.losses],
            "separation_resolution": None if sep is None else sep.event_data()}


def run(args) -> int:
    from aerospline.coordination.segments import segment_table
    from aerospline.io.run_dir import check_output_folder, staged_output
    from aerospline.sim.simulate import SimConfig, simulate_team

    for name in ("duration", "min_segment"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise InputError(f"--{name.replace('_', '-')}: must be a number >= 0, got {v!r}")
    check_output_folder(args.output, index=SIMULATION_INDEX)
    names, trajs, sgp, airframes, mission, recorded = load_team(args.plan_dir)
    if not trajs:
        raise InputError("plan: must hold at least one vehicle with a trajectory, got none")
    wind = _wind(args, mission)
    _options.below_airspeed(math.hypot(*wind.mean_ne_mps), min(a.speed_mps for a in airframes))
    _options.gust_flyable(wind, {n: a for n, a in zip(names, airframes, strict=True)},
                          gust_option=args.gust)
    timing_wind = None if args.ground_speed_timing else wind.mean_ne_mps
    trajs, sgp = list(trajs), list(sgp)
    if recorded is not None:  # fly the plan as recorded: no second resolution
        sep = recorded
        timing, as_recorded = recorded_timing(recorded, names, trajs, airframes, timing_wind)
        source = "plan" if as_recorded else "plan, delays re-timed for this wind"
    else:
        sep = resolve_team_separation(names, trajs, sgp, airframes, mission, timing_wind)
        timing = None if sep is None else [sep.timing[n] for n in names]
        source = None if sep is None else (
            "resolved here (the plan folder records no resolution)" if args.plan_dir
            else "resolved here")
    table = segment_table(trajs, sgp, min_duration_s=args.min_segment, airframes=airframes,
                          wind_ne_mps=timing_wind, timing=timing)
    maps = table.coordination_maps()
    net, loss = _network(args, mission, len(trajs))
    from aerospline.coordination.consensus import TEAM_GAINS

    cfg = SimConfig(follower=_FOLLOWERS[args.follower], coordinate=not args.no_coordination,
                    seed=args.seed, max_duration_s=args.duration or None,
                    consensus_gains=TEAM_GAINS)
    res = simulate_team(table.trajectories(), airframes, maps=maps, network=net, wind=wind,
                        config=cfg)
    summary = simulation_summary(res, table, names=names, airframes=airframes, wind=wind,
                                 network=net, packet_loss=loss, follower=args.follower,
                                 coordinate=not args.no_coordination,
                                 ground_speed_timing=args.ground_speed_timing)
    summary.update(flown_separation(res, names, mission, sep))
    if source is not None:
        summary["separation_source"] = source
    vehicles = summary["vehicles"]
    out = Path(args.output)
    with staged_output(out, index=SIMULATION_INDEX) as stage:
        write_simulation_logs(res, names, stage)
        if not args.no_plot:
            from aerospline.viz.coordination import (
                plot_coordination_error,
                plot_progress,
                plot_segments,
                plot_tracks,
            )

            plot_segments(trajs, table, stage / "segments.png", sub_goal_pieces=sgp,
                          names=names)
            plot_tracks(trajs, res, stage / "tracks.png", names=names,
                        wind_ne_mps=wind.mean_ne_mps)
            plot_progress(res, stage / "progress.png", names=names)
            plot_coordination_error(res, stage / "coordination.png")
        write_json(stage / SIMULATION_INDEX, summary)
        write_viewer(stage, mission_file=args.plan_dir, default_mission=args.plan_dir is None,
                     trajectories=dict(zip(names, table.trajectories(), strict=True)),
                     segment_start_s=table.boundaries_s[:-1])
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        def f(x, unit):
            return "n/a" if x is None else f"{x:.2f} {unit}"
        print(f"{len(names)} vehicles, {table.n_segments} segments (shortest "
              f"{table.shortest_s:.1f} s), follower {args.follower}, coordination "
              f"{'on' if not args.no_coordination else 'off'}, packet loss {loss:g}")
        for name, v in vehicles.items():
            print(f"  {name:10s} cross-track rms {f(v['cross_track_rms_m'], 'm')}, max "
                  f"{f(v['cross_track_max_m'], 'm')}; finish {f(v['finish_time_s'], 's')} "
                  f"(planned {v['planned_duration_s']:.1f} s); at limits "
                  f"{v['saturation_s']:.1f} s")
        print(f"  all        cross-track rms {f(summary['cross_track_rms_m'], 'm')}, max "
              f"{f(summary['cross_track_max_m'], 'm')}; coordination error max "
              f"{f(summary['coordination_error_max_s'], 's')}; arrival spread max "
              f"{f(summary['arrival_spread_max_s'], 's')}; "
              f"x{summary['realtime_factor']:.0f} real time; "
              f"wrote {out}", file=sys.stdout)
        if summary.get("min_separation_m") is not None:
            r = summary["separation_resolution"]
            print(f"  separation: least {summary['min_separation_m']:.1f} m, "
                  f"{summary['separation_losses']} loss(es) below the mission's minimum"
                  + ("; resolved before the flight: "
                     + ", ".join(f"{a['vehicle']} {a['kind']} ({a['cost_s']:.1f} s, "
                                 f"{a['cost_m']:.1f} m)" for a in r["actions"])
                     if r and r["actions"] else "")
                  + (f" [{summary['separation_source']}]" if "separation_source" in summary
                     else ""))
    return 0 if summary["success"] else 1
