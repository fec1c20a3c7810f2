"""``aerospline fly [PLAN_DIR | TRAJ.json ...]``: fly planned trajectories in JSBSim.

What it accepts (each positional argument is a folder or a file; default ``plan``):

- a plan folder holding ``<vehicle>/trajectory.json`` (one sub-folder per vehicle) and/or
  ``<vehicle>.trajectory.json`` files at its top level; vehicle names come from the sub-folder
  name or the file name without ``.trajectory.json``. A ``mission.yaml``/``mission.yml``/
  ``mission.json`` in the folder supplies the wind unless ``--wind`` or ``--mission`` is given;
- trajectory JSON files (``aerospline.trajectory/1``) directly; the vehicle is the file name
  without ``.json`` (and without ``.trajectory``).

Two or more vehicles fly coordinated (``--no-coordination``: each alone at its trajectory's
speed): one JSBSim executive per vehicle, stepped in lockstep, the plan cut into segments of
equal duration (at the sub-goals of a plan folder's ``plan.json``, else at the trajectories'
ends; wind-aware timing, as ``aerospline simulate``) and the consensus law setting each
airspeed command within the vehicle's own band
(:func:`aerospline.sim.jsbsim_backend.fly_team`); ``fly.json`` then reports
``arrival_spread_max_s`` as ``aerospline simulate`` defines it. Every flight is at
``--altitude``, with each vehicle's own airframe (the mission's, when the mission names the
vehicle) and the JSBSim model of that airframe (``--airframe`` and ``--aircraft`` set them for
every vehicle). Writes ``tracks.csv`` (all vehicles, degrees at this edge), ``fly.json`` and
``fly.png`` (planned against flown) to ``-o DIR``. Exit 0 when every vehicle holds the
cross-track targets after the capture window (RMS <= --max-rms, max <= --max-cross-track;
``success`` in ``fly.json``, built by :func:`aerospline.io.run_dir.flight_summary`), 1 when
one misses them, 2 on bad input.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

from aerospline.cli import _options
from aerospline.errors import InputError
from aerospline.io.run_dir import FLIGHT_INDEX
from aerospline.io.trajectory_json import read_trajectory
from aerospline.io.viewer import write_viewer
from aerospline.model.airframe import PRESETS, airframe_preset
from aerospline.sim.follower import FollowerKind
from aerospline.spline.trajectory import Trajectory

_MISSION_NAMES = ("mission.yaml", "mission.yml", "mission.json")
_SUFFIX = ".trajectory.json"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fly", help="fly planned trajectories in JSBSim (6-DOF) and report how closely",
        description="Fly every vehicle's trajectory of a plan in JSBSim with aerospline's "
                    "guidance and autopilot. PLAN_DIR holds <vehicle>/trajectory.json or "
                    "<vehicle>.trajectory.json files; trajectory JSON files may be given "
                    "directly. Exit 0 within targets, 1 outside, 2 bad input.")
    p.add_argument("inputs", nargs="*", metavar="PLAN_DIR", default=None,
                   help="plan folder(s) or trajectory JSON file(s) (default: plan)")
    p.add_argument("--aircraft", default=None, metavar="NAME",
                   help="JSBSim aircraft for every vehicle (default: per vehicle, the model of "
                        "its airframe preset, else j3cub, the model shipped with jsbsim)")
    p.add_argument("--jsbsim-root", default=None, metavar="DIR",
                   help="JSBSim root with aircraft/NAME/NAME.xml for your own model")
    p.add_argument("--airframe", default=None, choices=sorted(PRESETS),
                   help="airframe preset of every vehicle, whose bank limit the guidance uses "
                        "(default: each vehicle's airframe in the mission, else j3cub)")
    p.add_argument("--follower", default="l1", choices=[k.value for k in FollowerKind],
                   help="guidance law (default l1)")
    p.add_argument("--wind", type=_options.wind, default=None, metavar="SPEED@FROM_DEG",
                   help="constant wind, m/s from a direction in degrees (e.g. 5@270)")
    p.add_argument("--gust", type=_options.number("gust_mps"), default=None, metavar="MPS",
                   help="gust standard deviation per component, m/s (default: the mission's)")
    p.add_argument("--turbulence", type=int, default=0, metavar="0-7",
                   help="JSBSim MIL-spec turbulence severity on top (default 0)")
    p.add_argument("--mission", default=None, metavar="FILE",
                   help="mission file whose wind is used (when --wind is not given)")
    p.add_argument("--altitude", type=_options.number("altitude_m"), default=300.0, metavar="M",
                   help="flight altitude above the (flat) terrain, m (default 300)")
    _options.add_duration(p, help="stop each flight after this simulated time, s (default: path "
                                  "end)")
    p.add_argument("--capture", type=float, default=20.0, metavar="S",
                   help="capture window left out of the figures, s (default 20)")
    p.add_argument("--max-rms", type=float, default=1.0, metavar="M",
                   help="cross-track RMS target, m (default 1)")
    p.add_argument("--max-cross-track", type=float, default=3.0, metavar="M",
                   help="cross-track maximum target, m (default 3)")
    _options.add_seed(p, help="seed of the gusts", metavar=None)
    p.add_argument("--no-coordination", action="store_true",
                   help="fly each vehicle alone at its trajectory's speed (default: two or more "
                        "vehicles fly coordinated)")
    _options.add_output(p, "flight", help="output folder for tracks.csv, fly.json and fly.png "
                                          "(default flight)")
    _options.add_results(p, plot_help="do not write the figure",
                         json_help="print the figures as JSON")
    p.set_defaults(func=run)


_WIND_RE = re.compile(r"^\s*([-+0-9.eE]+)\s*@\s*([-+0-9.eE]+)\s*$")


def parse_wind(text: str) -> tuple[float, float]:
    """``"SPEED@FROM_DEG"`` -> (speed m/s, from rad); InputError naming the field otherwise."""
    m = _WIND_RE.match(text or "")
    try:
        speed, from_deg = (float(m.group(1)), float(m.group(2))) if m else (math.nan, math.nan)
    except ValueError:
        speed = from_deg = math.nan
    if not (math.isfinite(speed) and speed >= 0 and math.isfinite(from_deg)):
        raise InputError(f"--wind: must be SPEED@FROM_DEG with SPEED >= 0 m/s (e.g. 5@270), "
                         f"got {text!r}")
    return speed, math.radians(from_deg)


def _vehicle_name(path: Path) -> str:
    name = path.name
    if name.endswith(_SUFFIX):
        return name[: -len(_SUFFIX)]
    return path.stem


def collect_trajectories(inputs: list[str]) -> tuple[dict[str, Trajectory], Path | None]:
    """Vehicle -> trajectory from plan folders and files; also a mission file found in a folder.

    Raises InputError for a missing path, a folder with no trajectory, or a duplicate vehicle.
    """
    found: dict[str, Path] = {}
    planned: dict[str, Trajectory] = {}  # read (and checked) with their plan folder
    mission = None

    def add(name: str, path: Path) -> None:
        if name in found:
            raise InputError(f"{path}: vehicle {name!r} must appear once, got it also in "
                             f"{found[name]}")
        found[name] = path

    for raw in inputs:
        p = Path(raw)
        if p.is_dir() and (p / "plan.json").is_file():
            from aerospline.io.plan_dir import MISSION, read_plan_dir

            plan = read_plan_dir(p)  # its files must belong together (plan.json's digests)
            for vid, vp in plan.vehicles.items():
                add(vid, p / "plan.json")
                planned[vid] = vp.trajectory
            if mission is None and plan.mission_text is not None:
                mission = p / MISSION
        elif p.is_dir():
            files = sorted(p.glob("*/trajectory.json"))
            tops = sorted(p.glob(f"*{_SUFFIX}"))
            if not files and not tops:
                raise InputError(f"{raw}: must hold <vehicle>/trajectory.json or "
                                 f"<vehicle>{_SUFFIX} files, got none")
            for f in files:
                add(f.parent.name, f)
            for f in tops:
                add(_vehicle_name(f), f)
            for m in _MISSION_NAMES:
                if mission is None and (p / m).is_file():
                    mission = p / m
        elif p.is_file():
            add(_vehicle_name(p), p)
        else:
            raise InputError(f"{raw}: must be a plan folder or a trajectory JSON file, got no "
                             f"such file or folder")
    trajs = {}
    for name, f in found.items():
        if name in planned:
            trajs[name] = planned[name]
            continue
        try:
            trajs[name] = read_trajectory(f)
        except InputError as exc:
            raise InputError(f"{f}: {exc}") from None
    return trajs, mission


def wind_from_options(wind_text: str | None, gust_mps: float | None, mission_wind=None):
    """The simulator's wind of ``--wind`` / ``--gust`` over a mission's wind (None: calm).

    ``--wind SPEED@FROM_DEG`` replaces the mission's mean wind (and its gusts, unless
    ``--gust`` is given); ``--gust`` replaces the gust amplitude.
    """
    from aerospline.mission.spec import Wind

    if gust_mps is not None and not (math.isfinite(gust_mps) and gust_mps >= 0):
        raise InputError(f"--gust: must be a number >= 0 m/s, got {gust_mps!r}")
    if wind_text is not None:
        speed, from_rad = parse_wind(wind_text)
        base = Wind(speed, from_rad)
    else:
        base = mission_wind if mission_wind is not None else Wind()
    return base.simulator_wind(gust_mps=gust_mps)


def aircraft_per_vehicle(trajs: dict[str, Trajectory], mission, *, airframe: str | None,
                         aircraft: str | None, root_dir: str | None) -> dict:
    """Each vehicle's JSBSim aircraft configuration, flown with that vehicle's own airframe.

    The airframe: ``--airframe`` for every vehicle when given, else the mission's airframe of a
    vehicle the mission names, else the ``j3cub`` preset. The JSBSim model: ``--aircraft`` for
    every vehicle when given, else the model of the vehicle's airframe preset
    (:data:`aerospline.sim.jsbsim_backend.JSBSIM_MODELS`), else the shipped J3Cub.
    """
    from aerospline.sim.jsbsim_backend import aircraft_config, jsbsim_model_for

    out = {}
    for name in trajs:
        if airframe is not None:
            af = airframe_preset(airframe)
        elif mission is not None and name in mission.vehicle_ids:
            af = mission.vehicle(name).airframe
        else:
            af = airframe_preset("j3cub")
        model = aircraft if aircraft is not None else jsbsim_model_for(af)
        out[name] = aircraft_config(model, root_dir=root_dir, airframe=af)
    return out


def sub_goal_pieces(inputs: list[str], trajs: dict[str, Trajectory]) -> dict[str, tuple]:
    """Each vehicle's sub-goal pieces (coordination.segments.segment_table) from the plan
    folder's ``plan.json`` when ``inputs`` is one plan folder holding one, for the vehicles
    whose trajectory there is the one flown (same pieces); () otherwise (the trajectory's end
    is then its only cut)."""
    out = {k: () for k in trajs}
    if len(inputs) != 1 or not (Path(inputs[0]) / "plan.json").is_file():
        return out
    from aerospline.io.plan_dir import read_plan_dir

    plan = read_plan_dir(inputs[0])
    for vid, vp in plan.vehicles.items():
        if vid in trajs and len(vp.trajectory.pieces) == len(trajs[vid].pieces):
            out[vid] = tuple(vp.sub_goal_pieces)
    return out


def recorded_separation(inputs: list[str]):
    """The separation resolution recorded in the plan folder (io.plan_dir.read_separation)
    when ``inputs`` is one plan folder holding ``plan.json``; None otherwise."""
    if len(inputs) != 1 or not (Path(inputs[0]) / "plan.json").is_file():
        return None
    from aerospline.io.plan_dir import read_plan_dir, read_separation

    return read_separation(read_plan_dir(inputs[0]))


def run(args) -> int:
    from aerospline.io.run_dir import (
        check_output_folder,
        flight_summary,
        staged_output,
        write_flight_tracks,
        write_json,
    )
    from aerospline.sim.jsbsim_backend import fly_trajectories

    check_output_folder(args.output, index=FLIGHT_INDEX)
    inputs = args.inputs or ["plan"]
    trajs, mission_path = collect_trajectories(inputs)
    src = args.mission or mission_path
    mission = None
    if src is not None:
        from aerospline.io.mission_file import load_mission

        mission = load_mission(src)
    wind = wind_from_options(args.wind, args.gust,
                             mission.wind if mission is not None else None)
    configs = aircraft_per_vehicle(trajs, mission, airframe=args.airframe,
                                   aircraft=args.aircraft, root_dir=args.jsbsim_root)
    from aerospline.cli import _options

    airframes = {name: c.airframe for name, c in configs.items()}
    _options.below_airspeed(math.hypot(*wind.mean_ne_mps),
                            min(a.speed_mps for a in airframes.values()))
    _options.gust_flyable(wind, airframes, gust_option=args.gust)
    for name in ("capture", "max_rms", "max_cross_track", "altitude"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"--{name.replace('_', '-')}: must be a number >= 0, got {v!r}")
    kw = dict(follower=FollowerKind(args.follower), wind=wind,
              turbulence_severity=args.turbulence, seed=args.seed, altitude_m=args.altitude,
              duration_s=args.duration, capture_s=args.capture)
    sep = None
    if len(trajs) >= 2 and not args.no_coordination:
        from aerospline.coordination.segments import segment_table
        from aerospline.sim.jsbsim_backend import fly_team

        names = list(trajs)
        sgp = sub_goal_pieces(inputs, trajs)
        tl, sl = [trajs[k] for k in names], [sgp[k] for k in names]
        afs = [configs[k].airframe for k in names]
        timing = None
        sep = recorded_separation(inputs)
        if sep is not None:  # the plan's recorded resolution, flown as simulate flies it
            from aerospline.cli.simulate import recorded_timing

            timing, _as_recorded = recorded_timing(sep, names, tl, afs, wind.mean_ne_mps)
        elif mission is not None:  # the separation check before the flight, as simulate's
            from aerospline.cli.simulate import resolve_team_separation

            sep = resolve_team_separation(names, tl, sl, afs, mission, wind.mean_ne_mps)
            timing = None if sep is None else [sep.timing[n] for n in names]
        table = segment_table(tl, sl, airframes=afs, wind_ne_mps=wind.mean_ne_mps,
                              measure=False, timing=timing)
        trajs = dict(zip(names, table.trajectories(), strict=True))
        report = fly_team(trajs, table.coordination_maps(), config=configs, **kw)
    else:
        report = fly_trajectories(trajs, config=configs, **kw)
    summary = flight_summary(report, configs, wind=wind, follower=args.follower,
                             capture_s=args.capture, max_rms_m=args.max_rms,
                             max_cross_track_m=args.max_cross_track)
    if report.coordinated:
        summary["separation_resolution"] = None if sep is None else sep.event_data()
    ok = summary["within_targets"]
    speed, frm = summary["wind"]["speed_mps"], summary["wind"]["from_deg"]
    models = sorted({c.name for c in configs.values()})
    out = Path(args.output)
    with staged_output(out, index=FLIGHT_INDEX) as stage:
        write_flight_tracks(report.records, stage / "tracks.csv")
        if not args.no_plot:
            from aerospline.viz.fly import plot_flight

            plot_flight(trajs, report.records, stage / "fly.png",
                        title=f"{', '.join(models)}, {args.follower}, wind {speed:.1f} m/s")
        write_json(stage / FLIGHT_INDEX, summary)
        write_viewer(stage, mission_file=args.mission or mission_path, trajectories=trajs)
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(f"aircraft {', '.join(models)}, follower {args.follower}, wind {speed:.1f} m/s from "
              f"{frm if speed else 0.0:.0f} deg; scored after {args.capture:g} s")
        for name, v in summary["vehicles"].items():
            print(f"  {name:12s} cross-track rms {v['cross_track_rms_m']:6.2f} m  max "
                  f"{v['cross_track_max_m']:6.2f} m  bank max {v['max_bank_deg']:5.1f} deg  "
                  f"alt err {v['altitude_error_max_m']:5.2f} m  speed err "
                  f"{v['speed_error_max_mps']:5.2f} m/s  {v['flown_s']:.0f} s flown")
        print(f"  {'all':12s} cross-track rms {summary['cross_track_rms_m']:6.2f} m  max "
              f"{summary['cross_track_max_m']:6.2f} m  realtime x{summary['realtime_factor']:.0f}"
              f"  -> {'within' if ok else 'OUTSIDE'} targets (rms <= {args.max_rms:g} m, max <= "
              f"{args.max_cross_track:g} m); wrote {out}", file=sys.stdout)
        if summary["coordinated"]:
            spread = summary["arrival_spread_max_s"]
            print(f"  coordinated: arrival spread max "
                  f"{'n/a' if spread is None else f'{spread:.2f} s'} over the segment ends")
    return 0 if summary["success"] else 1
