"""A real MAVSDK client on the ground-control port sees the aircraft and its flown position."""

from __future__ import annotations

import time

import numpy as np
import pytest

mavsdk = pytest.importorskip("mavsdk")
pytest.importorskip("pymavlink")

from aerospline.app.fleet.clock import MissionClock  # noqa: E402
from aerospline.io.geodesy import geodetic_to_ne  # noqa: E402
from aerospline.io.mission_file import default_mission  # noqa: E402
from tests.app._fleet import Program, free_port, read_track, write_key  # noqa: E402

K = 5.0


def test_mavsdk_sees_the_fixed_wing_and_its_flown_position(tmp_path):
    from mavsdk.plugins.telemetry.telemetry import Telemetry

    gcs_port, port = free_port(), free_port()
    epoch = time.time() + 1.0
    prog = Program(["autopilot", "--vehicle", "uav2", "--listen", f"udp:127.0.0.1:{port}",
                    "--gcs", f"udp:127.0.0.1:{gcs_port}", "--time-scale", str(K),
                    "--epoch", repr(epoch), "--key-file", str(write_key(tmp_path)),
                    "-o", str(tmp_path), "--duration", "300"], cwd=tmp_path)
    clock = MissionClock(epoch, K)
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    got = []
    try:
        assert sdk.add_any_connection(f"udpin://127.0.0.1:{gcs_port}") == \
            mavsdk.ConnectionResult.SUCCESS
        system = sdk.first_autopilot(timeout_s=60.0)
        assert system is not None
        assert system.get_system_id() == 2  # uav2: the second vehicle of the mission
        assert system.vehicle_type() == mavsdk.Vehicle.FIXED_WING
        telemetry = Telemetry(system)
        handle = telemetry.subscribe_position(
            lambda p, _ud: got.append((clock.now(), p.latitude_deg, p.longitude_deg,
                                       p.relative_altitude_m)))
        deadline = time.monotonic() + 20.0
        while len(got) < 40 and time.monotonic() < deadline:
            time.sleep(0.05)
        telemetry.unsubscribe_position(handle)
    finally:
        sdk.destroy()
        rc = prog.stop()
    assert rc == 0, prog.stderr
    assert len(got) >= 40
    mission = default_mission()
    track = read_track(tmp_path / "uav2_autopilot.csv")
    t_tr = np.array([float(r["time_s"]) for r in track])
    p_tr = np.array([(float(r["north_m"]), float(r["east_m"])) for r in track])
    seen = np.array([g[0] for g in got])
    ne = geodetic_to_ne(np.array([g[1] for g in got]), np.array([g[2] for g in got]),
                        mission.origin, altitude_m=mission.altitude_m)
    assert np.ptp(ne[:, 0]) + np.ptp(ne[:, 1]) > 50.0  # the aircraft moved meanwhile
    for t, p in zip(seen, ne, strict=True):
        # sent at most 5 mission s (1 wall s at K = 5) before it was read: delivery through
        # mavsdk_server on a loaded 2-core machine takes that long at times
        near = (t_tr >= t - 5.0) & (t_tr <= t + 0.2)
        assert near.any()
        assert np.min(np.hypot(*(p_tr[near] - p).T)) < 2.0
    assert all(abs(g[3] - mission.altitude_m) < 0.01 for g in got)
