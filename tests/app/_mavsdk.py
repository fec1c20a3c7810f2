"""Helpers of the MAVSDK tests: record what a real MAVSDK client reads, match it to the track.

A position read through MAVSDK's Telemetry plugin carries no time stamp, and the time it is
read is not the time it was sent: on a loaded machine delivery takes over a wall second at
times. So every GLOBAL_POSITION_INT is recorded as well through MAVSDK's MavlinkDirect plugin,
with its own ``time_boot_ms`` (the autopilot's mission time in ms). Each Telemetry position is
joined to the stamped message it came from (identical latitude and longitude, in the message's
1e-7 deg units), and that message is matched to the flown track at its stamp: no window of
read times, no delay bound to choose.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from aerospline.io.geodesy import geodetic_to_ne
from tests.app._fleet import read_track

ON_TRACK_M = 2.0  # a stamped position against the track row of its stamp (1e-7 deg is 1 cm)


class PositionRecorder:
    """Telemetry positions and stamped GLOBAL_POSITION_INT of one MAVSDK system, each with
    the mission time it was read at."""

    def __init__(self, system, clock) -> None:
        from mavsdk.plugins.mavlink_direct.mavlink_direct import MavlinkDirect
        from mavsdk.plugins.telemetry.telemetry import Telemetry

        self.clock = clock
        self.positions: list[tuple] = []  # (read_s, lat_deg, lon_deg, relative_alt_m)
        self.stamped: list[tuple] = []  # (read_s, fields of GLOBAL_POSITION_INT)
        # the stamped stream first: every Telemetry position comes after its message
        self.direct = MavlinkDirect(system)
        self._h_direct = self.direct.subscribe_message(
            "GLOBAL_POSITION_INT",
            lambda m, _ud: self.stamped.append((clock.now(), json.loads(m.fields_json))))
        self.telemetry = Telemetry(system)
        self._h_tel = self.telemetry.subscribe_position(
            lambda p, _ud: self.positions.append((clock.now(), p.latitude_deg, p.longitude_deg,
                                                  p.relative_altitude_m)))

    def close(self) -> None:
        self.telemetry.unsubscribe_position(self._h_tel)
        time.sleep(0.2)  # the stamped stream last, so it holds every position read
        self.direct.unsubscribe_message(self._h_direct)


def epoch_of(gcs_port: int, *, max_wall_s: float) -> float:
    """The mission epoch (``--epoch``) on the command line of an autopilot sending to
    ``gcs_port``: the mission clock the test reads times on."""
    tag = f"udp:127.0.0.1:{gcs_port}"
    deadline = time.monotonic() + max_wall_s
    while time.monotonic() < deadline:
        for d in Path("/proc").iterdir():
            if not d.name.isdigit():
                continue
            try:
                args = (d / "cmdline").read_bytes().decode(errors="replace").split("\0")
            except OSError:
                continue
            if "autopilot" in args and tag in args and "--epoch" in args:
                return float(args[args.index("--epoch") + 1])
        time.sleep(0.1)
    raise AssertionError(f"no autopilot sending to {tag}")


def check_on_track(rec: PositionRecorder, track_csv: Path, mission) -> np.ndarray:
    """Assert that every position ``rec`` read lies on the flown track at the time stamp of
    its message, and that no message is from the future; the delivery delays (read time minus
    stamp, mission s) of the Telemetry positions."""
    track = read_track(track_csv)
    t_tr = np.array([float(r["time_s"]) for r in track])
    p_tr = np.array([(float(r["north_m"]), float(r["east_m"])) for r in track])
    read = np.array([s[0] for s in rec.stamped])
    f = rec.stamped
    stamp = np.array([m["time_boot_ms"] for _, m in f]) / 1000.0
    lat = np.array([m["lat"] for _, m in f], dtype=np.int64)
    lon = np.array([m["lon"] for _, m in f], dtype=np.int64)
    assert np.all(stamp <= read + 1e-3), "a message stamped after it was read"
    ne = geodetic_to_ne(lat * 1e-7, lon * 1e-7, mission.origin, altitude_m=mission.altitude_m)
    assert np.ptp(ne[:, 0]) + np.ptp(ne[:, 1]) > 50.0  # the aircraft moved meanwhile
    row = np.clip(np.searchsorted(t_tr, stamp), 1, len(t_tr) - 1)
    row = np.where(np.abs(t_tr[row - 1] - stamp) < np.abs(t_tr[row] - stamp), row - 1, row)
    assert np.all(np.abs(t_tr[row] - stamp) < 1e-3), "a stamp with no track row"
    err = np.hypot(*(p_tr[row] - ne).T)
    assert np.max(err) < ON_TRACK_M, np.max(err)
    assert all(abs(m["relative_alt"] / 1000.0 - mission.altitude_m) < 0.01 for _, m in f)
    # each Telemetry position is one of the stamped messages, read after it was sent
    by_pos = {}
    for s, a, o in zip(stamp, lat, lon, strict=True):
        by_pos.setdefault((int(a), int(o)), s)
    delays = []
    for t_read, lat_deg, lon_deg, alt_m in rec.positions:
        key = (round(lat_deg * 1e7), round(lon_deg * 1e7))
        assert key in by_pos, (t_read, lat_deg, lon_deg)
        assert by_pos[key] <= t_read + 1e-3
        delays.append(t_read - by_pos[key])
        assert abs(alt_m - mission.altitude_m) < 0.01
    return np.array(delays)
