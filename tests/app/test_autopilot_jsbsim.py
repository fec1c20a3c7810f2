"""``aerospline autopilot --aircraft jsbsim``: the guided-mode autopilot flying JSBSim.

The same guided-mode logic as the planar model (GuidedAircraft) flies JSBSim's 6-DOF model
through the backend of ``aerospline fly`` (sim.jsbsim_backend.JSBSimFlight): bank and speed
targets are held, the altitude too, and the position moves at the airspeed plus the wind.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from aerospline.app.fleet.autopilot import (
    CUSTOM_MODE_GUIDED,
    CUSTOM_MODE_LOITER,
    AircraftKind,
    GuidedAircraft,
    make_aircraft_model,
    quaternion_from_euler,
)
from aerospline.app.fleet.clock import MissionClock
from aerospline.io.mavlink import Link
from aerospline.io.mavlink import generated as mavlink
from aerospline.io.mission_file import default_mission, default_mission_text
from aerospline.sim.jsbsim_backend import JSBSimFlight
from aerospline.sim.simulate import WindModel
from tests.app._fleet import Client, Program, free_port, read_track, write_key

WIND_NE_MPS = (-3.0, 4.0)  # blowing to the south-east, no gusts: the displacement is exact


def _fly(a: GuidedAircraft, seconds: float, *, bank_rad: float | None) -> list:
    """Step ``a`` for ``seconds`` with a fresh bank target every step; the states seen."""
    out = []
    for _ in range(int(round(seconds / a.dt_s))):
        if bank_rad is not None:
            a.set_bank_target(bank_rad)
        a.step()
        out.append(a.pose)
    return out


def test_guided_logic_flies_jsbsim_holds_bank_altitude_and_moves_with_the_wind():
    """In process: JSBSim under the guided-mode logic holds 0 and then 20 deg of commanded
    bank, keeps the mission altitude, and its ground velocity is the air velocity along the
    heading plus the wind; a commanded speed inside the band is reached; without targets it
    loiters."""
    v = default_mission().vehicles[0]
    af = v.airframe
    model = make_aircraft_model(AircraftKind.JSBSIM, af, start_ne_m=(0.0, 0.0),
                                heading_rad=0.5, altitude_m=150.0,
                                wind=WindModel(WIND_NE_MPS, 0.0))
    assert isinstance(model, JSBSimFlight)
    a = GuidedAircraft(af, model)
    try:
        _fly(a, 20.0, bank_rad=0.0)  # capture: the loops settle from their trim guesses
        level = _fly(a, 10.0, bank_rad=0.0)
        pos = np.array([s.pos_ne_m for s in level])
        t = np.array([s.time_s for s in level])
        # displacement over 10 s = integral of (air velocity along heading + wind)
        air = np.array([s.airspeed_mps * np.array([math.cos(s.psi_rad), math.sin(s.psi_rad)])
                        for s in level])
        predicted = np.sum(air[:-1], axis=0) * a.dt_s + np.array(WIND_NE_MPS) * (t[-1] - t[0])
        np.testing.assert_allclose(pos[-1] - pos[0], predicted, atol=3.0)  # sideslip, 10 s
        assert np.max(np.abs([s.phi_rad for s in level])) < math.radians(1.0)
        turn = _fly(a, 15.0, bank_rad=math.radians(20.0))
        tail = np.degrees([s.phi_rad for s in turn[-int(5.0 / a.dt_s):]])
        assert np.max(np.abs(tail - 20.0)) < 1.0
        heading_rate = np.diff(np.unwrap([s.psi_rad for s in turn[-int(5.0 / a.dt_s):]]))
        assert np.all(heading_rate > 0)  # turning right
        alt = np.array([s.altitude_m for s in level + turn])
        assert np.max(np.abs(alt - 150.0)) < 5.0  # climbs to nothing
        # 30 deg asked: the airframe's bank limit is the target (and JSBSim's envelope)
        after = _fly(a, 10.0, bank_rad=math.radians(60.0))
        assert max(abs(s.phi_rad) for s in after) <= af.max_bank_rad + math.radians(0.1)
        assert a.set_airspeed(af.max_speed_mps - 2.0)
        fast = _fly(a, 40.0, bank_rad=0.0)  # the J3Cub's speed loop swings with the phugoid
        v_tail = [s.airspeed_mps for s in fast[-int(20.0 / a.dt_s):]]
        assert np.mean(v_tail) == pytest.approx(af.max_speed_mps - 2.0, abs=1.0)
        assert af.min_speed_mps <= min(v_tail) <= max(v_tail) <= af.max_speed_mps
        assert not a.loitering
        _fly(a, 1.5, bank_rad=None)
        assert a.loitering
    finally:
        a.close()


def _bank_sender(bank_rad):
    q = quaternion_from_euler(bank_rad)

    def send(link, t):
        link.send(mavlink.MAVLink_set_attitude_target_message(
            int(t * 1000) & 0xFFFFFFFF, 1, 1, 0b00000111, q, 0.0, 0.0, 0.0, 0.5))
    return send


def test_autopilot_process_flies_jsbsim_over_mavlink(tmp_path):
    """The ``aerospline autopilot --aircraft jsbsim`` process over signed MAVLink: GUIDED while
    bank targets come, ATTITUDE roll holds the commanded 15 deg, GLOBAL_POSITION_INT keeps the
    mission altitude, LOCAL_POSITION_NED moves at the reported ground speed, and after the
    guided timeout the heartbeat reports LOITER."""
    k = 10.0
    port, client_port = free_port(), free_port()
    key_file = write_key(tmp_path)
    mission = tmp_path / "wind.yaml"
    mission.write_text(default_mission_text().replace(
        "wind: {speed_mps: 6, from_deg: 45, gust_mps: 1.5}",
        "wind: {speed_mps: 5, from_deg: 45, gust_mps: 0}"))
    epoch = time.time() + 6.0 / k
    prog = Program(["autopilot", str(mission), "--vehicle", "uav1", "--aircraft", "jsbsim",
                    "--listen", f"udp:127.0.0.1:{port}", "--companion",
                    f"udp:127.0.0.1:{client_port}", "--no-gcs", "--time-scale", str(k),
                    "--epoch", repr(epoch), "--key-file", str(key_file), "-o", str(tmp_path),
                    "--duration", "200", "--json"], cwd=tmp_path)
    client = Client(MissionClock(epoch, k), ("127.0.0.1", port))
    client.link.close()
    client.link = Link("client", local=("127.0.0.1", client_port), key=client.link.key,
                       peers=[("127.0.0.1", port)], system_id=255, component_id=191)
    try:
        client.pump(1e9, max_wall_s=40.0, until=lambda ms: any(
            m.get_type() == "HEARTBEAT" for m in ms))
        client.pump(25.0, send=_bank_sender(0.0), max_wall_s=15.0)  # capture
        msgs = client.pump(30.0, send=_bank_sender(math.radians(15.0)), max_wall_s=15.0)
        att = [m for m in msgs if m.get_type() == "ATTITUDE"]
        assert len(att) > 100
        t_last = att[-1].time_boot_ms / 1000
        tail = [math.degrees(m.roll) for m in att if m.time_boot_ms / 1000 > t_last - 8.0]
        assert np.max(np.abs(np.array(tail) - 15.0)) < 1.0
        hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
        assert hb and hb[-1].type == mavlink.MAV_TYPE_FIXED_WING
        assert hb[-1].custom_mode == CUSTOM_MODE_GUIDED
        gpi = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
        alt_m = np.array([m.relative_alt / 1000 for m in gpi])
        assert np.max(np.abs(alt_m - default_mission().altitude_m)) < 5.0
        assert np.ptp(alt_m) > 0.01 and np.ptp([m.pitch for m in att]) > 1e-3  # 6-DOF, not
        # the planar model's constant altitude and zero pitch
        loc = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
        t = np.array([m.time_boot_ms / 1000 for m in loc])
        pos = np.array([(m.x, m.y) for m in loc])
        vel = np.array([(m.vx, m.vy) for m in loc])
        moved = np.sum((vel[:-1] + vel[1:]) / 2 * np.diff(t)[:, None], axis=0)
        np.testing.assert_allclose(pos[-1] - pos[0], moved, atol=5.0)
        speed = np.hypot(*vel.T)
        hud = [m for m in msgs if m.get_type() == "VFR_HUD"]
        v_air = np.mean([m.airspeed for m in hud])
        assert v_air == pytest.approx(default_mission().vehicles[0].airframe.speed_mps, abs=1.5)
        assert np.all(np.abs(speed - v_air) <= 5.0 + 1.0)  # airspeed +- the 5 m/s wind
        assert np.ptp(speed) > 5.0  # the circle goes up- and downwind
        more = client.pump(6.0, max_wall_s=10.0)  # no targets: guided timeout
        modes = [m.custom_mode for m in more if m.get_type() == "HEARTBEAT"]
        assert CUSTOM_MODE_LOITER in modes
    finally:
        client.close()
        rc = prog.stop()
    assert rc == 0, prog.stderr
    summary = json.loads(prog.stdout.strip().splitlines()[-1])
    assert summary["aircraft"] == "jsbsim" and summary["targets_received"] > 400
    track = read_track(tmp_path / "uav1_autopilot.csv")
    assert {r["mode"] for r in track} == {"guided", "loiter"}
