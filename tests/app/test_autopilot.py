"""``aerospline autopilot`` as a process on loopback, commanded over signed MAVLink 2."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from aerospline.app.fleet.autopilot import (  # noqa: E402
    CUSTOM_MODE_GUIDED,
    CUSTOM_MODE_LOITER,
    GuidedAircraft,
    PlanarModel,
    bank_from_quaternion,
    quaternion_from_euler,
)
from aerospline.app.fleet.clock import MissionClock  # noqa: E402
from aerospline.io.mavlink import Link  # noqa: E402
from aerospline.io.mavlink import generated as mavlink  # noqa: E402
from aerospline.io.mission_file import default_mission  # noqa: E402
from aerospline.model import airframe_preset  # noqa: E402
from tests.app._fleet import Client, Program, free_port, read_track, wait_for, write_key  # noqa: E402

K = 10.0  # time scale of these tests


def test_quaternion_roll_round_trip():
    for roll in (-0.5, 0.0, 0.3):
        for yaw in (-2.0, 1.0):
            assert bank_from_quaternion(quaternion_from_euler(roll, 0.1, yaw)) == \
                pytest.approx(roll, abs=1e-12)


def test_model_loiters_on_a_circle_after_the_guided_timeout():
    af = airframe_preset("rascal")
    a = GuidedAircraft(af, PlanarModel(af, np.array([0.0, 0.0, 0.7, 0.0, 0.0]), 22.0))
    a.set_bank_target(math.radians(10))
    for _ in range(int(0.9 / a.dt_s)):
        a.step()
    assert not a.loitering
    for _ in range(int(0.2 / a.dt_s)):
        a.step()
    assert a.loitering
    assert a.loiter_radius_m >= 1.5 * af.min_turn_radius_m
    d = [np.hypot(*(a.pos_ne_m - a.loiter_center_ne_m))]
    for _ in range(int(120 / a.dt_s)):
        a.step()
        d.append(np.hypot(*(a.pos_ne_m - a.loiter_center_ne_m)))
    assert np.max(np.abs(np.array(d) - a.loiter_radius_m)) < 5.0


@pytest.fixture
def autopilot(tmp_path):
    """A running autopilot (uav1 of the default mission, calm air) and a client as its
    companion; both ended after the test."""
    port, client_port, gcs_port = free_port(), free_port(), free_port()
    key_file = write_key(tmp_path)
    epoch = time.time() + 4.0 / K  # mission time 0 shortly after the start
    mission = tmp_path / "calm.yaml"
    from aerospline.io.mission_file import default_mission_text

    mission.write_text(default_mission_text().replace(
        "wind: {speed_mps: 6, from_deg: 45, gust_mps: 1.5}",
        "wind: {speed_mps: 0, from_deg: 45, gust_mps: 0}"))
    prog = Program(["autopilot", str(mission), "--vehicle", "uav1",
                    "--listen", f"udp:127.0.0.1:{port}",
                    "--companion", f"udp:127.0.0.1:{client_port}",
                    "--gcs", f"udp:127.0.0.1:{gcs_port}", "--time-scale", str(K),
                    "--epoch", repr(epoch), "--key-file", str(key_file), "-o", str(tmp_path),
                    "--duration", "600"], cwd=tmp_path)
    clock = MissionClock(epoch, K)
    client = Client(clock, ("127.0.0.1", port))
    client.link.close()
    client.link = Link("client", local=("127.0.0.1", client_port), key=client.link.key,
                       peers=[("127.0.0.1", port)], system_id=255, component_id=191)
    try:
        seen = wait_for(client, "HEARTBEAT", max_wall_s=60.0)
        assert any(m.get_type() == "HEARTBEAT" for m in seen), prog.stop()
        yield prog, client, tmp_path, gcs_port
    finally:
        client.close()
        rc = prog.stop()
        assert rc in (0, -15), prog.stderr


def _bank_sender(bank_rad):
    q = quaternion_from_euler(bank_rad)

    def send(link, t):
        link.send(mavlink.MAVLink_set_attitude_target_message(
            int(t * 1000) & 0xFFFFFFFF, 1, 1, 0b00000111, q, 0.0, 0.0, 0.0, 0.5))
    return send


def _last(msgs, kind):
    sel = [m for m in msgs if m.get_type() == kind]
    assert sel, f"no {kind} received"
    return sel[-1]


def test_bank_tracking_speed_change_and_loiter(autopilot):
    prog, client, out, _ = autopilot
    # bank tracking: 20 deg right, then 15 deg left, each held for 8 mission s
    for bank_deg in (20.0, -15.0):
        msgs = client.pump(8.0, send=_bank_sender(math.radians(bank_deg)))
        att = [m for m in msgs if m.get_type() == "ATTITUDE"]
        more = client.pump(1e9, send=_bank_sender(math.radians(bank_deg)), max_wall_s=5,
                           until=lambda ms: any(m.get_type() == "HEARTBEAT" for m in ms))
        hb = _last(more, "HEARTBEAT")
        assert hb.type == mavlink.MAV_TYPE_FIXED_WING and hb.custom_mode == CUSTOM_MODE_GUIDED
        tail = [math.degrees(m.roll) for m in att if m.time_boot_ms / 1000 >
                att[-1].time_boot_ms / 1000 - 3.0]
        assert len(tail) >= 10
        assert np.max(np.abs(np.array(tail) - bank_deg)) < 0.5
    # speed change: accepted in the band, denied outside; airspeed settles on the command
    for speed, expect in ((26.0, mavlink.MAV_RESULT_ACCEPTED), (40.0, mavlink.MAV_RESULT_DENIED)):
        client.link.send(mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 0, speed, -1, 0, 0, 0, 0))
        msgs = client.pump(1e9, send=_bank_sender(0.0), max_wall_s=10,
                           until=lambda ms: any(m.get_type() == "COMMAND_ACK" for m in ms))
        ack = _last(msgs, "COMMAND_ACK")
        assert ack.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and ack.result == expect
    msgs = client.pump(20.0, send=_bank_sender(0.0))
    assert _last(msgs, "VFR_HUD").airspeed == pytest.approx(26.0, abs=0.05)
    # an attacker's unsigned target is not acted on: stop sending and the aircraft loiters
    attacker = Link("attacker", key=None, peers=[client.link.peers[0]], system_id=255,
                    component_id=191)
    try:
        t_stop = client.clock.now()
        def attack(_ln, t):
            _bank_sender(-0.4)(attacker, t)

        msgs = client.pump(4.0, send=attack)
        msgs += client.pump(1e9, send=attack, max_wall_s=5, until=lambda ms: any(
            m.get_type() == "HEARTBEAT" for m in ms))
    finally:
        attacker.close()
    modes = [(m.get_type(), getattr(m, "custom_mode", None)) for m in msgs]
    assert ("HEARTBEAT", CUSTOM_MODE_LOITER) in modes
    # loiter: one full circle of radius >= 1.5 r_min, entered where the aircraft was
    msgs = client.pump(75.0, max_wall_s=40)
    pos = np.array([(m.x, m.y) for m in msgs if m.get_type() == "LOCAL_POSITION_NED"])
    track = read_track(out / "uav1_autopilot.csv")
    loiter = [r for r in track if r["mode"] == "loiter" and float(r["time_s"]) > t_stop]
    first = loiter[0]
    assert float(first["time_s"]) - t_stop < 1.0 + 1.0  # timeout 1 s + one report period
    r_min = default_mission().vehicles[0].airframe.min_turn_radius_m
    psi = math.radians(float(first["heading_deg"]))
    p0 = np.array([float(first["north_m"]), float(first["east_m"])])
    radius = 1.5 * default_mission().vehicles[0].airframe.turn_radius_at(28.0)
    center = p0 + radius * np.array([math.cos(psi + math.pi / 2), math.sin(psi + math.pi / 2)])
    d = np.hypot(*(pos - center).T)
    assert radius >= 1.5 * r_min
    assert np.max(np.abs(d - radius)) < 5.0
    ang = np.unwrap(np.arctan2(*(pos - center).T[::-1]))
    assert ang[-1] - ang[0] > 2 * math.pi  # went all the way round, clockwise
    rx = prog.stop()
    assert rx == 0
    counters = __import__("json").loads((out / "uav1_autopilot_link.json").read_text())
    c = counters["uav1:autopilot<-companion"]
    assert c["rejected"]["unsigned"] >= 30 and c["received"]["packets"] > 100


@pytest.mark.parametrize("argv, first", [
    (["--vehicle", "uav9"], "--vehicle: must be one of ['uav1', 'uav2'], got 'uav9'"),
    (["--vehicle", "uav1", "--time-scale", "0"], "--time-scale: must be in (0, 1000]"),
    (["--vehicle", "uav1", "--gcs", "udp:localhost"], "--gcs: must be udp:HOST:PORT"),
    (["--vehicle", "uav1", "--outage", "5-2"], "--outage: must be START-END"),
    (["--vehicle", "uav1", "--loss", "1.5"], "--loss: must be in [0, 1]"),
])
def test_bad_input_is_one_line_and_exit_2(argv, first, capsys, tmp_path):
    from aerospline.cli import main

    assert main(["autopilot", *argv, "-o", str(tmp_path), "--duration", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and first in err[0]


def test_planar_model_steps_eqs_1_5_with_the_roll_loop():
    # the model's scalar kernels are the array laws: roll_loop then rk4_step, step by step
    from aerospline.model.dynamics import rk4_step
    from aerospline.sim.follower import RollLoopGains, roll_loop
    from aerospline.sim.simulate import WindModel

    af = airframe_preset("rascal")
    x0 = [0.0, 0.0, 0.3, 100.0, -50.0]
    model = PlanarModel(af, x0, af.speed_mps, wind=WindModel(mean_ne_mps=(2.0, -3.0)))
    x = np.array(x0, dtype=float)
    for k in range(200):
        phi_c = 0.4 * math.sin(0.05 * k)
        da = float(roll_loop(phi_c, x[1], x[0], af, RollLoopGains()))
        x = rk4_step(x, da, model.dt_s, af, speed_mps=af.speed_mps, wind_ne_mps=(2.0, -3.0))
        st = model.step(phi_c, af.speed_mps)
    assert np.allclose([st.p_radps, st.phi_rad, st.psi_rad, *st.pos_ne_m], x, rtol=0,
                       atol=1e-9)
