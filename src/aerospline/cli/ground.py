"""``aerospline ground [MISSION]``: the ground station alone, against companions elsewhere.

Runs the mission logic of ``aerospline run`` over :class:`aerospline.app.fleet.ground.LinkFleet`:
plans, sends each aircraft's companion its pieces over signed MAVLink 2, listens to every
autopilot's telemetry and the companions' coordination states, re-tasks to the mission's end,
and writes the folder of ``aerospline run`` plus ``link.json`` (the ground's links). The
aircraft's programs (``aerospline autopilot``, ``aerospline onboard``) run elsewhere with the same
``--epoch``, ``--time-scale`` and key; addresses default to the layout of docs/flying-system.md
on 127.0.0.1 and are given per vehicle otherwise (``--companion uav1=udp:10.0.0.2:14601``).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from aerospline.cli import _options
from aerospline.errors import InputError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "ground", help="the ground station: plan, send the pieces, re-task over MAVLink",
        description="The mission logic of 'run' over the signed link to companions and "
                    "autopilots running elsewhere.")
    _options.add_mission(p)
    _options.add_output(p, "ground")
    _options.add_clock(p, epoch_first=True,
                       epoch_help="wall-clock UNIX time of mission time 0 (default: 10 s from "
                                  "now, printed)")
    p.add_argument("--key-file", required=True, metavar="FILE",
                   help="32-byte mission key shared with the aircraft, 64 hex digits")
    _options.add_base_port(p, help="port layout of the defaults")
    p.add_argument("--host", default="127.0.0.1", metavar="HOST",
                   help="the address the ground binds (default 127.0.0.1)")
    p.add_argument("--companion", action="append", default=[], metavar="ID=udp:HOST:PORT",
                   help="a companion's ground link (repeatable; default 127.0.0.1:P + 10 i + 1)")
    p.add_argument("--autopilot", action="append", default=[], metavar="ID=udp:HOST:PORT",
                   help="an autopilot's companion port (repeatable; default 127.0.0.1:P + 10 i)")
    _options.add_seed(p)
    _options.add_link_faults(p, loss_range="link_loss",
                             loss_help="artificial packet loss on the ground's links, in [0, 1)")
    _options.add_results(p, json_help="print summary.json")
    p.set_defaults(func=run)


def _per_vehicle(items, ids, option):
    from aerospline.io.mavlink import parse_udp_address

    out = {}
    for text in items:
        vid, eq, addr = text.partition("=")
        if not eq or vid not in ids:
            raise InputError(f"{option}: must be ID=udp:HOST:PORT with ID one of {list(ids)}, "
                             f"got {text!r}")
        out[vid] = parse_udp_address(addr, option)
    return out


def run(args) -> int:
    from aerospline.app.fleet.clock import MissionClock
    from aerospline.app.fleet.ground import (
        LinkFleet,
        VehicleLinks,
        default_vehicle_links,
        fly,
        write_ground_outputs,
    )
    from aerospline.cli.plan import mission_for_output
    from aerospline.io.mavlink import load_key
    from aerospline.io.run_dir import SUMMARY, staged_output

    mission, _text = mission_for_output(args, SUMMARY)
    ids = [v.id for v in mission.vehicles]
    scale, seed, loss = args.time_scale, args.seed, args.loss
    epoch = time.time() + 10.0 if args.epoch is None else args.epoch
    base = _options.port_block(args.base_port, 10 * len(ids) + 5)
    key = load_key(args.key_file)
    comp = _per_vehicle(args.companion, ids, "--companion")
    ap = _per_vehicle(args.autopilot, ids, "--autopilot")
    layout = default_vehicle_links(len(ids), base)
    vehicles = {}
    for i, vid in enumerate(ids):
        d = layout[i]
        vehicles[vid] = VehicleLinks(comp.get(vid, d.companion), ap.get(vid, d.autopilot),
                                     (args.host, d.ground_companion[1]),
                                     (args.host, d.ground_autopilot[1]))
    clock = MissionClock(float(epoch), float(scale))
    print(f"aerospline ground: epoch {clock.epoch_unix_s:.3f} (give it to every aircraft "
          f"program), K = {scale:g}; team port udp:{args.host}:{base + 10 * len(ids)}",
          file=sys.stderr, flush=True)
    fleet = LinkFleet(mission, clock=clock, key=key, vehicles=vehicles,
                      team_listen=(args.host, base + 10 * len(ids)), loss=float(loss),
                      seed=int(seed))
    try:
        result = fly(mission, fleet, seed=int(seed), dt_s=fleet.dt)
    except KeyboardInterrupt:
        print("aerospline ground: interrupted", file=sys.stderr)
        return 130
    finally:
        fleet.close()
    with staged_output(args.output, index=SUMMARY) as stage:
        s = write_ground_outputs(result, fleet, stage)
        (stage / SUMMARY).write_text(json.dumps(s, indent=1) + "\n")
    if args.json:
        print(json.dumps(s, indent=1))
    else:
        from aerospline.cli.run import _table

        print(_table(s, Path(args.output)))
    return 0 if s["success"] else 1
