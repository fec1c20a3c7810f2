"""A real MAVSDK client on the ground-control port sees the aircraft and its flown position."""

from __future__ import annotations

import time

import numpy as np
import pytest

mavsdk = pytest.importorskip("mavsdk")
pytest.importorskip("pymavlink")

from aerospline.app.fleet.clock import MissionClock  # noqa: E402
from aerospline.io.mission_file import default_mission  # noqa: E402
from tests.app._fleet import Program, free_port, write_key  # noqa: E402
from tests.app._mavsdk import PositionRecorder, check_on_track  # noqa: E402

K = 5.0


def test_mavsdk_sees_the_fixed_wing_and_its_flown_position(tmp_path):
    gcs_port, port = free_port(), free_port()
    epoch = time.time() + 1.0
    prog = Program(["autopilot", "--vehicle", "uav2", "--listen", f"udp:127.0.0.1:{port}",
                    "--gcs", f"udp:127.0.0.1:{gcs_port}", "--time-scale", str(K),
                    "--epoch", repr(epoch), "--key-file", str(write_key(tmp_path)),
                    "-o", str(tmp_path), "--duration", "300"], cwd=tmp_path)
    clock = MissionClock(epoch, K)
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    try:
        assert sdk.add_any_connection(f"udpin://127.0.0.1:{gcs_port}") == \
            mavsdk.ConnectionResult.SUCCESS
        system = sdk.first_autopilot(timeout_s=60.0)
        assert system is not None
        assert system.get_system_id() == 2  # uav2: the second vehicle of the mission
        rec = PositionRecorder(system, clock)
        deadline = time.monotonic() + 20.0
        while len(rec.positions) < 40 and time.monotonic() < deadline:
            time.sleep(0.05)
        rec.close()
        # read once heartbeats came: a system is discovered on its first message
        assert system.vehicle_type() == mavsdk.Vehicle.FIXED_WING
    finally:
        sdk.destroy()
        rc = prog.stop()
    assert rc == 0, prog.stderr
    assert len(rec.positions) >= 40
    # matched by the stamp of each message, not by when it was read (tests/app/_mavsdk.py)
    delays = check_on_track(rec, tmp_path / "uav2_autopilot.csv", default_mission())
    print(f"\n{len(rec.positions)} positions read; delivery delay median "
          f"{np.median(delays):.2f}, max {np.max(delays):.2f} mission s (K = {K:g})")
