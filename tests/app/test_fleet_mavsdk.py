"""A real MAVSDK client on the ground-control port of ``aerospline fleet`` sees every aircraft.

The fleet flies tests/data/missions/small_search.yaml (2 aircraft) at K = 20 with ``--gcs`` on a
free port of 127.0.0.1. A MAVSDK ground station there must see each aircraft as its own system
(vehicle i is system i + 1, a fixed wing) and read positions on that aircraft's flown track
(``processes/<vehicle>_autopilot.csv``, a row at every position report). Positions are matched
by the time stamp of the message they came from (``time_boot_ms`` of GLOBAL_POSITION_INT is the
mission time in ms), never by the time they were read: delivery through MAVSDK may take over a
wall second on a loaded machine. See tests/app/_mavsdk.py.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

mavsdk = pytest.importorskip("mavsdk")
pytest.importorskip("pymavlink")

from aerospline.app.fleet.clock import MissionClock  # noqa: E402
from aerospline.io.mission_file import load_mission  # noqa: E402
from tests.app._fleet import Program, free_base, free_port, write_key  # noqa: E402
from tests.app._mavsdk import PositionRecorder, check_on_track, epoch_of  # noqa: E402

MISSION = Path(__file__).resolve().parents[1] / "data" / "missions" / "small_search.yaml"
K = 20.0
STARTUP_S = 8.0


def test_mavsdk_sees_every_aircraft_of_the_fleet_on_its_flown_track(tmp_path):
    mission = load_mission(MISSION)
    n = len(mission.vehicles)
    gcs_port = free_port()
    out = tmp_path / "fleet"
    prog = Program(["fleet", str(MISSION), "-o", str(out), "--time-scale", str(K),
                    "--base-port", str(free_base(n)), "--gcs", f"udp:127.0.0.1:{gcs_port}",
                    "--seed", "0", "--startup", str(STARTUP_S), "--key-file",
                    str(write_key(tmp_path)), "--json"], cwd=tmp_path)
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    recorders: dict[int, PositionRecorder] = {}
    try:
        assert sdk.add_any_connection(f"udpin://127.0.0.1:{gcs_port}") == \
            mavsdk.ConnectionResult.SUCCESS
        epoch = epoch_of(gcs_port, max_wall_s=30.0)
        clock = MissionClock(epoch, K)
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            systems = [s for s in sdk.get_systems() if s.has_autopilot()]
            if len(systems) >= n:
                break
            time.sleep(0.1)
        for s in systems:
            recorders[s.get_system_id()] = PositionRecorder(s, clock)
        deadline = time.monotonic() + 15.0
        while (time.monotonic() < deadline
               and min((len(r.positions) for r in recorders.values()), default=0) < 40):
            time.sleep(0.05)
        for r in recorders.values():
            r.close()
        # the type once heartbeats came (a system is discovered on its first message, which
        # may be a position report sent before the first 1 Hz heartbeat)
        types = {s.get_system_id(): s.vehicle_type() for s in systems}
    finally:
        sdk.destroy()
    code = prog.wait(120)
    assert code in (0, 1), prog.stderr[-3000:]  # 1: the mission's goal not met, still flown
    assert prog.stdout.strip(), prog.stderr[-3000:]  # the summary (--json)
    print(f"\nfleet exit {code}, success {json.loads(prog.stdout)['success']}")
    # every aircraft its own system: vehicle i is system i + 1, a fixed wing
    assert sorted(recorders) == list(range(1, n + 1))
    assert all(t == mavsdk.Vehicle.FIXED_WING for t in types.values()), types
    for i, v in enumerate(mission.vehicles):
        r = recorders[i + 1]
        assert len(r.positions) >= 40, (v.id, len(r.positions))
        delays = check_on_track(r, out / "processes" / f"{v.id}_autopilot.csv", mission)
        print(f"\n{v.id} (system {i + 1}): {len(r.positions)} positions read, "
              f"{len(r.stamped)} stamped; delivery delay median {np.median(delays):.2f}, "
              f"max {np.max(delays):.2f} mission s (K = {K:g})")
