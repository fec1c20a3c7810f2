"""``aerospline onboard`` against ``aerospline autopilot``, with pieces sent by the test."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from aerospline.app.fleet.clock import MissionClock  # noqa: E402
from aerospline.io.mavlink import Link, coordination_message, piece_message  # noqa: E402
from aerospline.io.mavlink import generated as mavlink  # noqa: E402
from aerospline.io.mission_file import default_mission  # noqa: E402
from aerospline.spline import SplinePiece, Trajectory, clamped_uniform_knots  # noqa: E402
from tests.app._fleet import KEY, Program, free_port, read_track, write_key  # noqa: E402

K = 10.0
LEAD_S = 10.0  # the first piece starts this long (mission s) after the companion is up


def _pieces(start, heading):
    """Straight 440 m, a 60 deg right arc of radius 500 m, straight 440 m (12 points each)."""
    u = np.array([math.cos(heading), math.sin(heading)])
    a = np.asarray(start) + 300.0 * u
    b = a + 800.0 * u
    straight1 = a + np.linspace(0, 1, 12)[:, None] * (b - a)
    right = np.array([math.cos(heading + math.pi / 2), math.sin(heading + math.pi / 2)])
    c = b + 500.0 * right
    ang = np.linspace(0, math.radians(60), 12)
    arc = c - 500.0 * (np.cos(ang)[:, None] * right - np.sin(ang)[:, None] * u)
    h2 = heading + math.radians(60)
    u2 = np.array([math.cos(h2), math.sin(h2)])
    straight2 = arc[-1] + np.linspace(0, 440.0, 12)[:, None] * u2
    knots = clamped_uniform_knots(4, 12)
    return [SplinePiece(4, knots, np.round(p, 2)) for p in (straight1, arc, straight2)]


def test_companion_flies_the_pieces_and_coordinates(tmp_path):
    mission = default_mission()
    v = mission.vehicles[0]
    pieces = _pieces(v.start_ne_m, v.start_heading_rad)
    speed = v.airframe.speed_mps
    offsets = np.concatenate([[0.0], np.cumsum([p.length_m for p in pieces])[:-1]]) / speed
    path_s = sum(p.length_m for p in pieces) / speed
    ap_port, gl_port, team_port = free_port(), free_port(), free_port()
    ground_port, peer_port = free_port(), free_port()
    key_file = write_key(tmp_path)
    epoch = time.time() + 0.5
    common = ["--time-scale", str(K), "--epoch", repr(epoch), "--key-file", str(key_file),
              "-o", str(tmp_path), "--duration", "3000"]
    calm = tmp_path / "calm.yaml"
    from aerospline.io.mission_file import default_mission_text

    calm.write_text(default_mission_text().replace("gust_mps: 1.5", "gust_mps: 0"))
    clock = MissionClock(epoch, K)
    ground = Link("ground", local=("127.0.0.1", ground_port), key=KEY,
                  peers=[("127.0.0.1", gl_port)], system_id=255, component_id=190)
    peer = Link("uav2-team", local=("127.0.0.1", peer_port), key=KEY,
                peers=[("127.0.0.1", team_port)], system_id=2, component_id=191)
    ap = Program(["autopilot", str(calm), "--vehicle", "uav1", "--listen",
                  f"udp:127.0.0.1:{ap_port}", "--no-gcs", *common], cwd=tmp_path)
    ob = Program(["onboard", str(calm), "--vehicle", "uav1", "--autopilot",
                  f"udp:127.0.0.1:{ap_port}", "--listen", f"udp:127.0.0.1:{gl_port}",
                  "--ground", f"udp:127.0.0.1:{ground_port}", "--team",
                  f"udp:127.0.0.1:{team_port}", "--peer", f"udp:127.0.0.1:{peer_port}",
                  *common], cwd=tmp_path)
    acks, states, requests = [], [], []
    T0 = starts = None
    captured = []  # signed ground packets as sent, for the attacker's replays
    attacker = Link("attacker", key=None, peers=[("127.0.0.1", gl_port)], system_id=255,
                    component_id=190)
    forger = Link("forger", key=bytes(32), peers=[("127.0.0.1", gl_port)], system_id=255,
                  component_id=190)
    attacked = False
    try:
        wall_end = time.monotonic() + 120.0
        next_peer = 0.0
        sends = 0
        while time.monotonic() < wall_end and sends < 5000 and \
                (T0 is None or clock.now() < T0 + path_s + 45.0):
            for m in ground.poll(0.01):
                if m.get_type() == "AS_PIECES_REQUEST":
                    requests.append(m)
                    if T0 is None:  # the ground's answer: re-task, then the pieces
                        T0 = clock.now() + LEAD_S
                        starts = T0 + offsets
                        buf = ground.pack(mavlink.MAVLink_as_retask_message(
                            m.from_time, 0, 0, 1, len(pieces), m.request_id))
                        ground.send_bytes(buf)
                        captured.append(buf)
                        for k, p in enumerate(pieces):
                            buf = ground.pack(piece_message(
                                p, vehicle=0, phase=1, segment_index=k,
                                start_time_s=float(starts[k]), speed_mps=speed,
                                last=k == len(pieces) - 1))
                            ground.send_bytes(buf)
                            captured.append(buf)
                elif m.get_type() == "AS_PIECE_ACK":
                    acks.append(m)
            for m in peer.poll(0.0):
                if m.get_type() == "AS_COORDINATION_STATE":
                    states.append(m)
            t = clock.now()
            if T0 is not None and not attacked and t >= T0 + 5.0:
                # no key: unsigned and wrongly signed pieces of a newer phase (they would
                # replace the plan if accepted), then replays of the captured signed packets
                bogus = piece_message(pieces[0], vehicle=0, phase=7, segment_index=0,
                                      start_time_s=t, speed_mps=speed, last=True)
                for _ in range(3):
                    attacker.send(bogus)
                    forger.send(bogus)
                for buf in captured:
                    attacker.send_bytes(buf)
                attacked = True
            if T0 is not None and T0 + 20.0 <= t < T0 + 45.0 and t >= next_peer:
                # uav2 reports 8 s ahead of schedule
                peer.send(coordination_message(vehicle=1, phase=1, mission_time_s=t,
                                               xi_s=t + 8.0, xi_rate=1.0))
                next_peer = t + 0.2
                sends += 1
    finally:
        for ln in (ground, peer, attacker, forger):
            ln.close()
        rc_ob, rc_ap = ob.stop(), ap.stop()
    assert rc_ob == 0 and rc_ap == 0, (ob.stderr, ap.stderr)
    assert T0 is not None and clock.now() >= T0 + path_s + 45.0
    assert requests[0].from_time < T0  # asked for its pieces at start
    assert sorted(a.segment_index for a in acks) == [0, 1, 2]
    assert all(a.result == mavlink.AS_PIECE_RESULT_ACCEPTED for a in acks)
    summary = json.loads((tmp_path / "uav1_onboard.json").read_text())
    # fixed-rate loop: every tick from the first to the end ran, none skipped
    assert summary["ticks"] == round((summary["last_tick_s"] - summary["first_tick_s"]) * 20) + 1
    assert summary["last_tick_s"] >= T0 + path_s
    assert summary["late_max_s"] >= 0.0 and summary["finished"]
    # the attack was rejected, counted by reason, and not acted on
    assert attacked and summary["phase"] == 1 and summary["pieces_accepted"] == 3
    assert summary["retasks"] == 1 and summary["pieces_stale"] == 0
    rej = summary["links"]["uav1:companion<-ground"]["rejected"]
    assert rej["unsigned"] == 3 and rej["bad_signature"] == 3 and rej["replay"] == 4
    # flown: after capture the track lies on the path
    path = Trajectory.of(pieces, speed)
    from aerospline.sim.path import PathTable

    dense = PathTable.from_trajectories([path], spacing_m=0.5).pos_ne_m
    track = read_track(tmp_path / "uav1_autopilot.csv")
    t_tr = np.array([float(r["time_s"]) for r in track])
    p_tr = np.array([(float(r["north_m"]), float(r["east_m"])) for r in track])
    end = starts[-1] + pieces[-1].length_m / speed
    # coordination: the leader's commanded xi rate u = 1 - a E - c (r - 1), r its own xi rate
    # since its last state (the team gains of run, a = 0.8 /s, c = 1.5): without a neighbour
    # E = 0, and while uav2 reports 8 s ahead u rises above 1 + 0.2 x 8; its states reach the
    # team link
    from aerospline.coordination.consensus import TEAM_GAINS

    assert len(states) > 50
    pairs = [(a, b) for a, b in zip(states[:-1], states[1:], strict=True)
             if abs(b.mission_time - a.mission_time - 0.2) < 1e-6]
    alone = [(a, b) for a, b in pairs if b.mission_time < T0 + 19.0]
    assert len(alone) > 20
    for a, b in alone:
        r = (b.xi - a.xi) / (b.mission_time - a.mission_time)
        assert b.xi_rate == pytest.approx(1.0 - TEAM_GAINS.rate_damping * (r - 1.0), abs=2e-3)
    u_ahead = [s.xi_rate for s in states if T0 + 22.0 < s.mission_time < T0 + 44.0]
    assert u_ahead and min(u_ahead) > 1.0 + 0.2 * 8.0 - 0.05
    assert all(s.vehicle == 0 and s.phase == 1 for s in states)
    xi = np.array([s.xi for s in states])
    assert np.all(np.diff(xi) >= -1e-3) and T0 - 1e-3 <= xi[0] and xi[-1] <= end + 1.0
    on = (t_tr > T0) & (t_tr < end - 5.0) & np.array([r["mode"] == "guided" for r in track])
    xtrack = np.array([np.min(np.hypot(*(dense - p).T)) for p in p_tr[on]])
    captured = np.flatnonzero(xtrack < 5.0)
    assert captured.size and t_tr[on][captured[0]] < starts[2]  # captured on the way
    t_on = t_tr[on]
    after = xtrack[t_on > t_on[captured[0]] + 10.0]  # settled: 10 s after the capture
    assert after.size > 100
    print(f"cross-track 10 s after capture: rms {np.sqrt(np.mean(after**2)):.2f} m, "
          f"max {after.max():.2f} m; late ticks {summary['late_ticks']}, "
          f"worst {summary['late_max_s']:.3f} s")
    assert np.sqrt(np.mean(after**2)) < 3.0 and after.max() < 8.0
    # after the path: the companion stops commanding and the autopilot loiters
    assert track[-1]["mode"] == "loiter"


def _long_pieces(start, heading, n=5):
    """n straight 800 m pieces turning 20 deg right at each joint (12 points each)."""
    out, p0, h = [], np.asarray(start, dtype=float) + 300.0 * np.array(
        [math.cos(heading), math.sin(heading)]), heading
    knots = clamped_uniform_knots(4, 12)
    for _ in range(n):
        u = np.array([math.cos(h), math.sin(h)])
        pts = p0 + np.linspace(0.0, 800.0, 12)[:, None] * u
        out.append(SplinePiece(4, knots, np.round(pts, 2)))
        p0, h = pts[-1], h + math.radians(20)
    return out


def test_killed_companion_restarts_recovers_its_pieces_and_rejoins(tmp_path):
    import signal

    mission = default_mission()
    v = mission.vehicles[0]
    pieces = _long_pieces(v.start_ne_m, v.start_heading_rad)
    speed = v.airframe.speed_mps
    offsets = np.concatenate([[0.0], np.cumsum([p.length_m for p in pieces])[:-1]]) / speed
    path_s = sum(p.length_m for p in pieces) / speed
    ap_port, gl_port, ground_port = free_port(), free_port(), free_port()
    key_file = write_key(tmp_path)
    epoch = time.time() + 0.5
    common = ["--time-scale", str(K), "--epoch", repr(epoch), "--key-file", str(key_file),
              "-o", str(tmp_path), "--duration", "3000"]
    clock = MissionClock(epoch, K)
    ground = Link("ground", local=("127.0.0.1", ground_port), key=KEY,
                  peers=[("127.0.0.1", gl_port)], system_id=255, component_id=190)
    ap = Program(["autopilot", "--vehicle", "uav1", "--listen", f"udp:127.0.0.1:{ap_port}",
                  "--no-gcs", *common], cwd=tmp_path)
    onboard_args = ["onboard", "--vehicle", "uav1", "--autopilot", f"udp:127.0.0.1:{ap_port}",
                    "--listen", f"udp:127.0.0.1:{gl_port}", "--ground",
                    f"udp:127.0.0.1:{ground_port}", "--team", f"udp:127.0.0.1:{free_port()}",
                    "--peer", f"udp:127.0.0.1:{free_port()}", *common]
    obs = [Program(onboard_args, cwd=tmp_path)]
    T0 = None
    answers = []  # (mission time, from_time, pieces sent)
    kill_t = None
    try:
        wall_end = time.monotonic() + 150.0
        while time.monotonic() < wall_end and (T0 is None or clock.now() < T0 + path_s + 60):
            for m in ground.poll(0.01):
                if m.get_type() != "AS_PIECES_REQUEST":
                    continue
                if T0 is None:
                    T0 = clock.now() + LEAD_S
                if answers and answers[-1][3] == m.request_id:
                    continue  # answered already (the request repeats until the answer lands)
                starts = T0 + offsets
                keep = [k for k in range(len(pieces))  # pieces that end after from_time
                        if starts[k] + pieces[k].length_m / speed > m.from_time]
                ground.send(mavlink.MAVLink_as_retask_message(
                    m.from_time, keep[0], 0, 1, len(keep), m.request_id))
                for k in keep:
                    ground.send(piece_message(pieces[k], vehicle=0, phase=1, segment_index=k,
                                              start_time_s=float(starts[k]), speed_mps=speed,
                                              last=k == len(pieces) - 1))
                answers.append((clock.now(), m.from_time, len(keep), m.request_id))
            if T0 is not None and kill_t is None and clock.now() >= T0 + 50.0:
                obs[0].proc.send_signal(signal.SIGKILL)  # the supervisor's job: restart it
                obs[0].proc.wait(10)
                kill_t = clock.now()
                obs.append(Program(onboard_args, cwd=tmp_path))
    finally:
        ground.close()
        rcs = [ob.stop() for ob in obs] + [ap.stop()]
    assert rcs[0] == -signal.SIGKILL and rcs[1:] == [0, 0], obs[-1].stderr
    assert kill_t is not None and len(answers) == 2
    assert answers[1][1] >= kill_t and answers[1][2] < len(pieces)  # from now on, fewer pieces
    track = read_track(tmp_path / "uav1_autopilot.csv")
    t_tr = np.array([float(r["time_s"]) for r in track])
    mode = np.array([r["mode"] for r in track])
    # the autopilot loitered while no companion commanded it, then the new one took over
    gap = np.flatnonzero((t_tr > kill_t) & (mode == "loiter"))
    assert gap.size
    assert t_tr[gap[0]] - kill_t < 1.0 + 0.2  # guided timeout (1 s) + one report period
    back = np.flatnonzero((t_tr > t_tr[gap[0]]) & (mode == "guided"))
    assert back.size
    t_back = t_tr[back[0]]
    print(f"restart gap: {t_back - kill_t:.1f} mission s, "
          f"{(t_back - kill_t) / K:.1f} wall s (kill to the first new target)")
    # rejoined: on the path again before its end
    from aerospline.sim.path import PathTable

    dense = PathTable.from_trajectories([Trajectory.of(pieces, speed)], spacing_m=0.5).pos_ne_m
    p_tr = np.array([(float(r["north_m"]), float(r["east_m"])) for r in track])
    late = (t_tr > t_back) & (mode == "guided")
    xtrack = np.array([np.min(np.hypot(*(dense - p).T)) for p in p_tr[late]])
    on = np.convolve(xtrack < 5.0, np.ones(50), "valid") == 50  # 5 s within 5 m
    assert on.any()
    summary = json.loads((tmp_path / "uav1_onboard.json").read_text())
    assert summary["pieces_accepted"] == answers[1][2] and summary["retasks"] == 1


def test_a_phase_sent_ahead_is_flown_from_its_start_time(tmp_path):
    """Pieces of a later phase, sent before their start time, do not cut the path flown now:
    the companion keeps the current phase until the new one's start time, and takes up the
    new one only with its first piece held."""
    from aerospline.app.fleet.onboard import OnboardProgram, OnboardSetup

    mission = default_mission()
    v = mission.vehicles[0]
    setup = OnboardSetup(
        vehicle_id=v.id, vehicle_index=0, n_vehicles=2, system_id=1, airframe=v.airframe,
        wind_mean_ne_mps=(0.0, 0.0), network_rate_hz=5.0, clock=MissionClock(0.0, K),
        key=KEY, autopilot=("127.0.0.1", 9), ground_listen=("127.0.0.1", 0), ground=None,
        coord_listen=("127.0.0.1", 0), coord_peers=(), out_dir=tmp_path)
    prog = OnboardProgram(setup)
    pieces = _pieces(v.start_ne_m, v.start_heading_rad)
    gl = prog.ground_link

    def send(phase, t0_s, ks):
        prog.handle(mavlink.MAVLink_as_retask_message(0.0, 0, 0, phase, len(pieces), 0), gl,
                    0.0)
        for k in ks:
            prog.handle(piece_message(pieces[k], vehicle=0, phase=phase, segment_index=k,
                                      start_time_s=t0_s + 30.0 * k, speed_mps=20.0,
                                      last=k == len(pieces) - 1), gl, 0.0)

    try:
        send(0, 0.0, range(3))
        prog._promote(0.0)
        assert prog.plan.phase == 0 and prog.plan.build() and prog.plan.t0_s == 0.0
        send(1, 100.0, [1, 2])  # sent ahead, its first piece still missing
        assert prog.plan.phase == 0 and prog.next_plan.phase == 1
        prog._promote(150.0)
        assert prog.plan.phase == 0  # no first piece: the current phase goes on
        send(1, 100.0, [0, 1, 2])
        prog._promote(99.9)
        assert prog.plan.phase == 0 and len(prog.plan.pieces) == 3
        prog._promote(100.0)
        assert prog.plan.phase == 1 and prog.next_plan is None and prog.plan.t0_s == 100.0
        assert prog.counts["phases_started"] == 1
        send(0, 0.0, [0])  # an old phase's piece is stale
        assert prog.counts["pieces_stale"] == 1 and prog.plan.phase == 1
    finally:
        prog.close()
