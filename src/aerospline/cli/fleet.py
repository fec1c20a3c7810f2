"""``aerospline fleet [MISSION]``: fly a mission as the distributed system it is.

Starts, per aircraft, an autopilot and an on-board companion as separate processes on this
machine (loopback UDP, signed MAVLink 2, ports from ``--base-port``), runs the ground station
(the mission logic of ``aerospline run`` over :class:`aerospline.app.fleet.ground.LinkFleet`),
supervises the children to the mission's end (``--kill VEHICLE@T`` kills a companion with
SIGKILL at mission time T and starts it again) and writes the folder of ``aerospline run``
(``summary.json`` with a ``fleet`` section, ``events.jsonl``, per-vehicle CSV from telemetry,
``trajectories/``, ``messages/`` as sent on the wire) plus ``link.json`` (every link's packets,
bytes, losses and rejections by reason), the mission key (``mission.key``, mode 0600, unless
``--key-file``) and ``processes/`` (the children's logs and summaries).
Ports and the set-up on separate machines: docs/flying-system.md.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from aerospline.cli import _options
from aerospline.errors import InputError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fleet", help="fly a mission with ground station, companions and autopilots as "
                      "separate processes over MAVLink",
        description="Start an autopilot and a companion per aircraft, run the ground station, "
                    "supervise to the mission's end and write the outputs of 'run' plus "
                    "link.json.")
    _options.add_mission(p)
    _options.add_output(p, "fleet")
    _options.add_clock(p, epoch_help=None, time_scale=20.0)
    _options.add_seed(p)
    _options.add_base_port(p, help="first UDP port of the layout")
    _options.add_gcs(p, help="plain telemetry of every autopilot for a ground-control program "
                             "(default QGroundControl's udp:127.0.0.1:14550)")
    _options.add_link_faults(
        p, loss_range="link_loss",
        loss_help="artificial packet loss on every link, in [0, 1) (on top of the mission's "
                  "network loss)",
        outage_sep=":", outage_help="outage window of every link (ground, companions, "
                                    "autopilots), mission s (repeatable)")
    p.add_argument("--kill", action="append", default=[], metavar="VEHICLE@T",
                   help="kill that vehicle's companion with SIGKILL at mission time T, s, and "
                        "start it again (repeatable)")
    _options.add_aircraft_kind(p, help="the aircraft model of the autopilots (default model: "
                                       "Eqs. 1-5; jsbsim: JSBSim's 6-DOF model, as aerospline "
                                       "fly)")
    p.add_argument("--key-file", default=None, metavar="FILE",
                   help="32-byte mission key, 64 hex digits (default: a fresh OUTPUT/mission.key)")
    p.add_argument("--startup", type=_options.number("startup_s"), default=12.0, metavar="S",
                   help="wall seconds from the start to mission time 0 (default 12)")
    _options.add_results(p, json_help="print summary.json")
    p.set_defaults(func=run)


def parse_kill(text: str, ids) -> tuple[str, float]:
    """``VEHICLE@T``."""
    import math

    from aerospline.io import limits

    vid, _, t = text.partition("@")
    try:
        tv = float(t)
    except ValueError:
        tv = math.nan
    rng = limits.RANGES["time_s"]
    if vid not in ids or not (math.isfinite(tv) and tv > 0 and rng.contains(tv)):
        raise InputError(f"--kill: must be VEHICLE@T with VEHICLE one of {list(ids)} and T in "
                         f"(0, {rng.hi:g}] mission s, got {limits.got(text)}")
    return vid, tv


def build_setup(args, out: Path):
    from aerospline.app.fleet.supervisor import FleetSetup
    from aerospline.cli.plan import load_mission_arg
    from aerospline.io.mavlink import KEY_FILE_NAME, mission_key, parse_udp_address

    scale, seed, loss, startup = args.time_scale, args.seed, args.loss, args.startup
    mission, _text = load_mission_arg(args.mission)
    ids = [v.id for v in mission.vehicles]
    base = _options.port_block(args.base_port, 10 * len(ids) + 5)
    if mission.origin is None:
        raise InputError("MISSION.origin: must be given (the autopilots report WGS-84 "
                         "positions), got none")
    gcs = None if args.no_gcs else parse_udp_address(args.gcs, "--gcs")
    kills = tuple(parse_kill(k, ids) for k in args.kill)
    outages = tuple(args.outage)
    if args.key_file is None:
        mission_key(None, out)
        key_file = out / KEY_FILE_NAME
    else:
        mission_key(args.key_file, out)  # checks it
        key_file = Path(args.key_file).resolve()
    return FleetSetup(mission=mission, mission_path=None if args.mission is None else
                      str(Path(args.mission).resolve()), out_dir=out.resolve(),
                      key_file=key_file.resolve(), time_scale=float(scale), seed=int(seed),
                      base_port=int(base), gcs=gcs, loss=float(loss), kills=kills,
                      aircraft=args.aircraft, startup_s=float(startup), outages=outages)


def run(args) -> int:
    from aerospline.app.fleet.supervisor import run_fleet
    from aerospline.cli.run import _table
    from aerospline.io.run_dir import SUMMARY, check_output_folder, staged_output

    check_output_folder(args.output, index=SUMMARY)
    try:
        with staged_output(args.output, index=SUMMARY) as stage:
            setup = build_setup(args, stage)
            print(f"aerospline fleet: {len(setup.mission.vehicles)} aircraft, ports "
                  f"{setup.base_port}..{setup.base_port + 10 * len(setup.mission.vehicles)}, "
                  f"K = {setup.time_scale:g}, mission time 0 in {setup.startup_s:g} s",
                  file=sys.stderr, flush=True)
            s = run_fleet(setup)
            from aerospline.cli.plan import load_mission_arg
            from aerospline.io.viewer import write_viewer

            write_viewer(stage, mission_text=load_mission_arg(args.mission)[1])
    except KeyboardInterrupt:
        print("aerospline fleet: interrupted; every child ended", file=sys.stderr)
        return 130
    out = Path(args.output)
    if args.json:
        print(json.dumps(s, indent=1))
    else:
        print(_table(s, out))
        for g in s["fleet"]["restarts"]:
            print(f"  restart of {g['vehicle']} killed at {g['killed_s']:.0f} s: guided again "
                  f"after {g['gap_mission_s']} mission s = {g['gap_wall_s']} wall s")
    return 0 if s["success"] else 1
