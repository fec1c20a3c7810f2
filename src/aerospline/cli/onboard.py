"""``aerospline onboard [MISSION] --vehicle ID``: the on-board companion of one aircraft.

Receives the vehicle's trajectory pieces from the ground over our signed MAVLink dialect,
flies them with the virtual-target path follower on its autopilot's telemetry, runs the PI
consensus on the coordination states it exchanges with the other companions at the mission's
network rate, and commands bank (SET_ATTITUDE_TARGET) and airspeed (MAV_CMD_DO_CHANGE_SPEED)
(docs/flying-system.md). Default ports, for the vehicle of index i and base port P = 14600:
autopilot P + 10 i, this companion's ground link P + 10 i + 1 and team link P + 10 i + 2.

Writes ``<vehicle>_onboard.json`` to ``-o DIR`` (ticks, late ticks and worst lateness, pieces,
commands, link counters, target reports) and ``<vehicle>_reports.json`` (the sensor's state,
kept for a restart). Runs until ``--duration`` mission seconds or SIGTERM / Ctrl-C.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from aerospline.cli import _options
from aerospline.cli.autopilot import add_mission_vehicle, mission_vehicle


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "onboard", help="the on-board companion of one aircraft (path following, consensus)",
        description="Fly the pieces the ground sends with the virtual-target follower and the "
                    "PI consensus, commanding the autopilot over signed MAVLink 2.")
    add_mission_vehicle(p)
    p.add_argument("--autopilot", default=None, metavar="udp:HOST:PORT",
                   help="the autopilot's companion port (default udp:127.0.0.1:P + 10 i)")
    p.add_argument("--listen", default=None, metavar="udp:HOST:PORT",
                   help="ground link, bound here (default udp:127.0.0.1:P + 10 i + 1)")
    p.add_argument("--ground", default=None, metavar="udp:HOST:PORT",
                   help="the ground station (default: whoever sends a signed message first)")
    p.add_argument("--team", default=None, metavar="udp:HOST:PORT",
                   help="team link (coordination states), bound here (default "
                        "udp:127.0.0.1:P + 10 i + 2)")
    p.add_argument("--peer", action="append", default=None, metavar="udp:HOST:PORT",
                   help="another companion's team link (repeatable; default: the other "
                        "vehicles' default team ports)")
    _options.add_base_port(p, help="first port of the default layout")
    _options.add_clock(p, epoch_help="wall-clock UNIX time of mission time 0 (default: now)")
    p.add_argument("--key-file", default=None, metavar="FILE",
                   help="32-byte mission key, 64 hex digits (default: OUTPUT/mission.key)")
    _options.add_output(p, "onboard")
    p.add_argument("--tick-rate", type=_options.number("tick_rate_hz"), default=20.0,
                   metavar="HZ",
                   help="control loop rate, mission Hz (default 20)")
    _options.add_duration(p, help="stop at this mission time, s (default: run until stopped)")
    _options.add_link_faults(p, loss_range="probability",
                             loss_help="artificial packet loss on every link, in [0, 1]",
                             outage_sep="-",
                             outage_help="outage window of every link, mission s (repeatable)")
    _options.add_seed(p, help="seed of the loss draws and, as the mission seed, of the detection "
                              "draws (the same as the ground's --seed)")
    _options.add_results(p, json_help="print the summary as one JSON object")
    p.set_defaults(func=run)


def build_setup(args):
    from aerospline.app.fleet.clock import MissionClock
    from aerospline.app.fleet.onboard import OnboardSetup
    from aerospline.app.fleet.sensing import SensorSetup
    from aerospline.io.mavlink import mission_key, parse_udp_address

    mission, ids, i = mission_vehicle(args)
    base = _options.port_block(args.base_port, 10 * len(ids) + 3)
    host = "127.0.0.1"
    ap = (host, base + 10 * i) if args.autopilot is None else \
        parse_udp_address(args.autopilot, "--autopilot")
    listen = (host, base + 10 * i + 1) if args.listen is None else \
        parse_udp_address(args.listen, "--listen")
    ground = None if args.ground is None else parse_udp_address(args.ground, "--ground")
    team = (host, base + 10 * i + 2) if args.team is None else \
        parse_udp_address(args.team, "--team")
    peers = tuple((host, base + 10 * j + 2) for j in range(len(ids)) if j != i) \
        if args.peer is None else tuple(parse_udp_address(x, "--peer") for x in args.peer)
    scale, tick, duration, loss, seed = (args.time_scale, args.tick_rate, args.duration,
                                         args.loss, args.seed)
    epoch = time.time() if args.epoch is None else args.epoch
    out = Path(args.output)
    vec = mission.wind.vector_ne_mps
    return OnboardSetup(
        vehicle_id=args.vehicle, vehicle_index=i, n_vehicles=len(ids), system_id=i + 1,
        airframe=mission.vehicles[i].airframe, wind_mean_ne_mps=(float(vec[0]), float(vec[1])),
        network_rate_hz=float(mission.network.rate_hz),
        network_loss=float(mission.network.packet_loss),
        clock=MissionClock(float(epoch), float(scale)), key=mission_key(args.key_file, out),
        autopilot=ap, ground_listen=listen, ground=ground, coord_listen=team,
        coord_peers=peers, out_dir=out, tick_hz=float(tick), duration_s=duration,
        loss=float(loss), outages=tuple(args.outage), seed=int(seed),
        sensor=SensorSetup.of_mission(mission, i, int(seed)))


def run(args) -> int:
    from aerospline.app.fleet.onboard import OnboardProgram, install_signal_handlers

    setup = build_setup(args)
    program = OnboardProgram(setup)
    install_signal_handlers(program)
    print(f"aerospline onboard: {setup.vehicle_id} ground link "
          f"udp:{setup.ground_listen[0]}:{setup.ground_listen[1]}, autopilot "
          f"udp:{setup.autopilot[0]}:{setup.autopilot[1]}", file=sys.stderr, flush=True)
    summary = program.run()
    if args.json:
        print(json.dumps(summary))
    return 0
