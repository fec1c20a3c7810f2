"""``aerospline autopilot [MISSION] --vehicle ID``: one simulated aircraft as a MAVLink autopilot.

The aircraft of vehicle ID of the mission (default: the embedded one) flies the Eqs. 1-5 model
(``--aircraft model``) or JSBSim's 6-DOF model of its airframe (``--aircraft jsbsim``, the
backend of ``aerospline fly``) in the mission's wind and gusts from its start position and
heading, at the mission's altitude, and behaves towards its
companion computer as a fixed-wing autopilot in GUIDED mode (docs/flying-system.md): it accepts
SET_ATTITUDE_TARGET (bank) and MAV_CMD_DO_CHANGE_SPEED (airspeed) on its signed link
(``--listen``), loiters where it is without a fresh target for 1 mission second, and sends
HEARTBEAT, GLOBAL_POSITION_INT, LOCAL_POSITION_NED, ATTITUDE and VFR_HUD to the companion and,
plain, to ``--gcs`` (a ground-control program).

Mission time = ``--time-scale`` x (wall time - ``--epoch``). Writes to ``-o DIR``:
``<vehicle>_autopilot.csv`` (the flown state at every position report) and
``<vehicle>_autopilot_link.json`` (the counters of its links); ``mission.key`` there when no
``--key-file`` is given. Runs until ``--duration`` mission seconds or SIGTERM / Ctrl-C; exit 0.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from aerospline.cli import _options
from aerospline.cli._options import DEFAULT_BASE_PORT
from aerospline.errors import InputError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "autopilot", help="one simulated aircraft as a fixed-wing MAVLink autopilot (GUIDED)",
        description="Fly one vehicle of the mission in the planar model as a fixed-wing "
                    "autopilot in guided mode: bank and airspeed targets over signed MAVLink 2, "
                    "loiter after 1 mission second without a target, telemetry to a "
                    "companion and to a ground-control program.")
    add_mission_vehicle(p)
    p.add_argument("--sysid", type=_options.count(1, 254), default=None, metavar="N",
                   help="MAVLink system id (default: 1 + the vehicle's index in the mission)")
    p.add_argument("--listen", default=None, metavar="udp:HOST:PORT",
                   help=f"signed companion link, bound here (default udp:127.0.0.1:"
                        f"{DEFAULT_BASE_PORT} + 10 x vehicle index)")
    p.add_argument("--companion", default=None, metavar="udp:HOST:PORT",
                   help="send telemetry there from the start (default: to whoever sends a "
                        "validly signed message)")
    _options.add_gcs(p, help="plain telemetry for a ground-control program (default "
                             "udp:127.0.0.1:14550, QGroundControl's)")
    _options.add_clock(p, epoch_help="wall-clock UNIX time of mission time 0 (default: now)")
    p.add_argument("--key-file", default=None, metavar="FILE",
                   help="32-byte mission key, 64 hex digits (default: OUTPUT/mission.key, "
                        "written fresh with mode 0600 when missing)")
    _options.add_output(p, "autopilot")
    _options.add_seed(p, help="seed of the gusts (default 0)")
    _options.add_duration(p, help="stop at this mission time, s (default: run until stopped)")
    _options.add_link_faults(
        p, loss_range="probability",
        loss_help="artificial packet loss on the companion link, in [0, 1]",
        outage_sep="-", outage_help="companion link outage window, mission s (repeatable)")
    _options.add_aircraft_kind(
        p, help="flight model: the planar Eqs. 1-5 model (default) or JSBSim's 6-DOF model of "
                "the vehicle's airframe (as aerospline fly)")
    _options.add_results(p, json_help="print the summary as one JSON object")
    p.set_defaults(func=run)


def add_mission_vehicle(p) -> None:
    """The optional MISSION and the required ``--vehicle ID`` of a program that flies one
    vehicle of a mission (read back by :func:`mission_vehicle`)."""
    _options.add_mission(p)
    p.add_argument("--vehicle", required=True, metavar="ID", help="vehicle id in the mission")


def mission_vehicle(args):
    """The mission of ``args.mission`` (default: embedded), its vehicle ids and the index of
    ``args.vehicle`` among them (InputError naming --vehicle when it is not one)."""
    from aerospline.io.mission_file import default_mission, load_mission

    mission = default_mission() if args.mission is None else load_mission(args.mission)
    ids = [v.id for v in mission.vehicles]
    if args.vehicle not in ids:
        raise InputError(f"--vehicle: must be one of {ids}, got {args.vehicle!r}")
    return mission, ids, ids.index(args.vehicle)


def build_setup(args):
    """Check the arguments and load the mission: an AutopilotSetup."""
    from aerospline.app.fleet.autopilot import AircraftKind, AutopilotSetup
    from aerospline.app.fleet.clock import MissionClock
    from aerospline.io.mavlink import mission_key, parse_udp_address

    mission, ids, index = mission_vehicle(args)
    vehicle = mission.vehicles[index]
    if mission.origin is None:
        raise InputError("MISSION.origin: must be given (the autopilot reports WGS-84 "
                         "positions), got none")
    sysid = index + 1 if args.sysid is None else args.sysid
    scale, seed, duration, loss = args.time_scale, args.seed, args.duration, args.loss
    epoch = time.time() if args.epoch is None else args.epoch
    listen = (("127.0.0.1", DEFAULT_BASE_PORT + 10 * index) if args.listen is None
              else parse_udp_address(args.listen, "--listen"))
    companion = None if args.companion is None else parse_udp_address(args.companion,
                                                                      "--companion")
    gcs = None if args.no_gcs else parse_udp_address(args.gcs, "--gcs")
    outages = tuple(args.outage)
    out = Path(args.output)
    key = mission_key(args.key_file, out)
    return AutopilotSetup(
        vehicle_id=vehicle.id, system_id=int(sysid), airframe=vehicle.airframe,
        start_ne_m=(float(vehicle.start_ne_m[0]), float(vehicle.start_ne_m[1])),
        start_heading_rad=float(vehicle.start_heading_rad), altitude_m=float(mission.altitude_m),
        origin=mission.origin,
        wind=mission.wind.simulator_wind(),
        clock=MissionClock(float(epoch), float(scale)), key=key, listen=listen,
        companion=companion, gcs=gcs, out_dir=out, seed=int(seed), duration_s=duration,
        loss=float(loss), outages=outages, aircraft=AircraftKind(args.aircraft))


def run(args) -> int:
    from aerospline.app.fleet.autopilot import AutopilotProgram, install_signal_handlers

    setup = build_setup(args)
    program = AutopilotProgram(setup)
    install_signal_handlers(program)
    print(f"aerospline autopilot: {setup.vehicle_id} (system {setup.system_id}) on "
          f"udp:{setup.listen[0]}:{program.companion.local_address[1]}", file=sys.stderr,
          flush=True)
    summary = program.run()
    if args.json:
        print(json.dumps(summary))
    return 0
