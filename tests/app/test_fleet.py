"""``aerospline fleet``: the ground station, companions and autopilots as separate processes.

One short mission (tests/data/missions/small_search.yaml, 2 aircraft, about 370 mission s) at
K = 10: once clean with an attacker on the companions' ports (and forged target reports on the
ground's), once with 30 % loss on every link and a companion killed with SIGKILL, both times
with T1's detection and confirmation coming from the companions' reports; then Ctrl-C and
SIGKILL of the supervisor itself, and bad input. (At K = 20 the 2-core CI machine cannot keep
the re-plans ahead of their switches: the look-ahead grows with the measured planning and
dispatch time, and runs there miss targets; docs/flying-system.md.) Every run is checked for
orphans: no process left with the run's ports on its command line, and every port of the layout
free again.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("pymavlink")

from aerospline.app.fleet.supervisor import check_ports_free, ports  # noqa: E402
from aerospline.io.mavlink import (  # noqa: E402
    Link,
    piece_message,
    signing_timestamp_now,
    target_report_message,
)
from aerospline.io.mavlink import generated as mavlink  # noqa: E402
from aerospline.spline import SplinePiece, clamped_uniform_knots  # noqa: E402
from tests.app._fleet import KEY, Program, free_base, write_key  # noqa: E402

MISSION = Path(__file__).resolve().parents[1] / "data" / "missions" / "small_search.yaml"
K = 10
STARTUP_S = 10.0
N_VEHICLES = 2


def _processes_of(base: int) -> list[int]:
    """Pids of the aircraft programs of the layout at ``base``: command lines naming a port
    of it (autopilot and companion of every vehicle)."""
    tags = [f"udp:127.0.0.1:{p}" for i in range(N_VEHICLES) for p in ports(base, i).values()]
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if "--vehicle" in cmd and any(t in cmd for t in tags):
            out.append(int(d.name))
    return out


def _assert_no_orphans(base: int) -> None:
    deadline = time.monotonic() + 10
    while _processes_of(base) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _processes_of(base) == []
    check_ports_free(base, N_VEHICLES)  # raises when a port is still held


def _fleet(tmp_path: Path, name: str, *extra: str) -> tuple[Program, int, Path]:
    base = free_base(N_VEHICLES)
    out = tmp_path / name
    prog = Program(["fleet", str(MISSION), "-o", str(out), "--time-scale", str(K),
                    "--base-port", str(base), "--no-gcs", "--seed", "0", "--startup",
                    str(STARTUP_S), "--key-file", str(write_key(tmp_path)), "--json", *extra],
                   cwd=tmp_path)
    return prog, base, out


def _bound(port: int) -> bool:
    """Something holds UDP ``port`` (read from /proc/net/udp: a test bind could take the port
    from the program about to bind it)."""
    with open("/proc/net/udp") as f:
        next(f)
        return any(int(line.split()[1].split(":")[1], 16) == port for line in f)


def _attack(base: int, delay_s: float, counts: dict) -> None:
    """Without the key, ``delay_s`` after uav1's companion is up (its ground port bound; the
    supervisor loads the planner before it starts the children), inject into uav1's companion:
    unsigned and wrongly signed pieces of a newer phase (which would replace its plan), and
    'captured' ground packets replayed (the ground's stream, an old timestamp); into the
    ground's port of uav1's companion: unsigned and wrongly signed target reports of T1 (a
    detection at mission time 5 s, far from T1, report id 4242); bounded: 3 of each, then it
    stops."""
    target = ("127.0.0.1", ports(base, 0)["companion_ground"])
    wall_end = time.monotonic() + 180.0
    while not _bound(target[1]) and time.monotonic() < wall_end:
        time.sleep(0.1)
    time.sleep(delay_s)
    ground = ("127.0.0.1", ports(base, 0)["ground_companion"])
    report = target_report_message(vehicle=0, target=0, location=0, kind="detected",
                                   mission_time_s=5.0, pos_ne_m=(-1000.0, -1000.0),
                                   report_id=4242)
    knots = clamped_uniform_knots(4, 12)
    cp = [[1000.0 + 50 * k, 1000.0] for k in range(12)]
    msg = piece_message(SplinePiece(4, knots, __import__("numpy").array(cp)), vehicle=0,
                        phase=200, segment_index=0, start_time_s=0.0, speed_mps=20.0,
                        last=True)
    plain = Link("attacker-plain", peers=[target], key=None, system_id=255, component_id=190)
    wrong = Link("attacker-wrong", peers=[target], key=bytes(32), system_id=255,
                 component_id=190, link_id=10)
    replay = Link("attacker-replay", peers=[target], key=KEY, system_id=255, component_id=190,
                  link_id=10)
    plain_r = Link("forger-plain", peers=[ground], key=None, system_id=1, component_id=191)
    wrong_r = Link("forger-wrong", peers=[ground], key=bytes(32), system_id=1,
                   component_id=191, link_id=3)
    try:
        for _ in range(3):
            plain_r.send(report)
            wrong_r.send(report)
            plain.send(msg)
            wrong.send(msg)
            replay.mav.signing.timestamp = signing_timestamp_now() - 100 * 1_000_000  # 100 s old
            replay.send_bytes(bytes(msg.pack(replay.mav)))
            time.sleep(0.05)
        counts["sent"] = 9
        counts["reports_sent"] = 6
    finally:
        for ln in (plain, wrong, replay, plain_r, wrong_r):
            ln.close()


def _sensed_on_board(out: Path) -> dict:
    """The detection and confirmation events of the run: each must come from a companion's
    report (origin, report id) heard after its time; {(kind, target): event data}."""
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    found = {}
    for e in events:
        if e["kind"] in ("detected", "confirmed"):
            d = e["data"]
            assert d.get("origin") == "onboard" and isinstance(d.get("report_id"), int), e
            assert d["received_s"] >= e["time_s"] - 1e-6, e
            found[(e["kind"], d["target"])] = dict(d, time_s=e["time_s"], vehicle=e["vehicle"])
    return found


def _summary(prog: Program) -> dict:
    assert prog.proc.returncode in (0, 1), prog.stderr[-3000:]
    return json.loads(prog.stdout)


@pytest.fixture(scope="module")
def reference():
    """``aerospline run``'s result for the same mission and seed (the in-process fleet)."""
    from aerospline.io.mission_file import load_mission
    from aerospline.mission.manager import run_mission

    return run_mission(load_mission(MISSION), seed=0)


def test_fleet_flies_the_mission_as_run_does_and_rejects_an_attacker(tmp_path, reference):
    prog, base, out = _fleet(tmp_path, "clean")
    counts = {}
    attacker = threading.Thread(target=_attack, args=(base, STARTUP_S + 2.5, counts),
                                daemon=True)
    attacker.start()
    code = prog.wait(240)
    attacker.join(10)
    s = _summary(prog)
    assert code == 0 and s["success"]
    ref = {t.target: t.status.value for t in reference.targets}
    assert {t["target"]: t["status"] for t in s["targets"]} == ref
    assert s["cross_track_rms_m"] is not None and s["arrival_spread_max_s"] is not None
    # coordinated as run: the arrival spread within two of the ground's 0.1 s rows of run's
    # (7.7 s before the companion flew run's law and the last piece its map's speed)
    assert s["arrival_spread_max_s"] <= reference.metrics["arrival_spread_max_s"] + 0.2 + 1e-9
    print(f"\nfleet: cross-track rms {s['cross_track_rms_m']:.2f} m (run "
          f"{reference.metrics['cross_track_rms_m']:.2f}), arrival spread "
          f"{s['arrival_spread_max_s']:.2f} s (run {reference.metrics['arrival_spread_max_s']:.2f})"
          f", wire {s['link_bytes']} B against dense {s['dense_bytes']} B; dispatches "
          f"{s['fleet']['dispatches']}; companion late ticks "
          f"{[c['late_ticks'] for c in s['fleet']['companions'].values()]}")
    # the run folder of aerospline run, plus link.json
    for name in ("summary.json", "events.jsonl", "uav1.csv", "uav2.csv", "link.json",
                 "viewer.html"):
        assert (out / name).is_file(), name
    assert list((out / "trajectories").glob("uav1_p*.json"))
    wire = (out / "messages" / "uav1_p00.bin").read_bytes()
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    sent = parser.parse_buffer(wire)  # signed MAVLink 2 pieces, as sent
    assert sent and all(m.get_type() == "AS_TRAJECTORY_PIECE" for m in sent)
    assert wire[0] == 0xFD and wire[2] & mavlink.MAVLINK_IFLAG_SIGNED
    assert s["link_bytes"] < s["dense_bytes"] / 10
    # the first orders left before mission time 0 (the planner was loaded before the clock ran)
    assert s["fleet"]["dispatches"][0]["lead_s"] >= 0.0
    # no telemetry lost at the ground while it planned (its receive buffers hold it)
    links = json.loads((out / "link.json").read_text())
    assert links["ground<-uav1:autopilot"]["lost"] == 0
    assert links["ground<-uav2:autopilot"]["lost"] == 0
    # the attacker: every packet rejected by reason, never acted on
    assert counts.get("sent") == 9
    link = json.loads((out / "link.json").read_text())
    rej = link["uav1:companion<-ground"]["rejected"]
    assert rej["unsigned"] >= 3 and rej["bad_signature"] >= 3 and rej["replay"] >= 3, rej
    onboard = json.loads((out / "processes" / "uav1_onboard.json").read_text())
    assert onboard["phase"] < 200 and onboard["pieces_stale"] == 0
    # T1 detected and confirmed on the companions' reports, the forged report never acted on
    sensed = _sensed_on_board(out)
    assert {k for k, _ in sensed} >= {"detected", "confirmed"} and ("detected", "T1") in sensed
    det = sensed[("detected", "T1")]
    assert det["report_id"] != 4242 and det["time_s"] > 5.0 and det["range_m"] <= 150.0
    assert counts.get("reports_sent") == 6
    rej = link["ground<->uav1:companion"]["rejected"]
    assert rej["unsigned"] >= 3 and rej["bad_signature"] >= 3, rej
    g = s["ground"]["counts"]
    assert g["reports_heard"] >= 2 and g["reports_invalid"] == 0
    heard = sum(v["reports"]["AS_TARGET_REPORT"]["received"] for k, v in link.items()
                if k.startswith("ground<->"))
    assert heard >= g["reports_heard"]
    assert sum(json.loads((out / "processes" / f"{v}_onboard.json").read_text())["reports"]
               for v in ("uav1", "uav2")) >= g["reports_heard"]
    _assert_no_orphans(base)


def test_fleet_survives_loss_and_a_killed_companion(tmp_path, reference):
    prog, base, out = _fleet(tmp_path, "faults", "--loss", "0.3", "--kill", "uav2@260")
    code = prog.wait(300)
    s = _summary(prog)
    f = s["fleet"]
    print(f"\nfaults: {json.dumps(f['restarts'])}; cross-track rms {s['cross_track_rms_m']}, "
          f"arrival spread {s['arrival_spread_max_s']}; ground {f['ground']}")
    assert code == 0 and s["success"]
    ref = {t.target: t.status.value for t in reference.targets}
    assert {t["target"]: t["status"] for t in s["targets"]} == ref
    assert f["lost"] == {}  # a restarted companion is not a lost aircraft
    (gap,) = f["restarts"]
    assert gap["vehicle"] == "uav2" and gap["autopilot_loitered"]
    assert gap["gap_mission_s"] is not None and gap["gap_mission_s"] > 0
    assert gap["pieces_requested_s"] is not None  # the new companion asked the ground
    link = json.loads((out / "link.json").read_text())
    assert link["ground<->uav2:companion"]["dropped"]["loss"] > 0
    assert f["ground"]["pieces_resent"] > 0
    # the reports got through the loss: T1 detected and confirmed on them
    sensed = _sensed_on_board(out)
    assert ("detected", "T1") in sensed and ("confirmed", "T1") in sensed
    _assert_no_orphans(base)


@pytest.mark.parametrize("how", ["sigint", "sigkill"])
def test_no_orphans_when_the_supervisor_is_interrupted_or_killed(tmp_path, how):
    prog, base, _out = _fleet(tmp_path, how)
    deadline = time.monotonic() + 60
    while len(_processes_of(base)) < 2 * N_VEHICLES and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    assert len(_processes_of(base)) >= 2 * N_VEHICLES
    if how == "sigint":
        prog.proc.send_signal(signal.SIGINT)
        prog.proc.wait(30)
        assert prog.proc.returncode == 130
    else:
        prog.proc.send_signal(signal.SIGKILL)
        prog.proc.wait(30)
    prog.stop()
    _assert_no_orphans(base)


@pytest.mark.parametrize(("args", "field"), [
    (["--time-scale", "0"], "--time-scale"),
    (["--kill", "uav9@10"], "--kill"),
    (["--kill", "uav1@soon"], "--kill"),
    (["--loss", "2"], "--loss"),
    (["--base-port", "80"], "--base-port"),
    (["--gcs", "tcp:1.2.3.4"], "--gcs"),
    (["--outage", "50-80"], "--outage"),
    (["--outage", "80:50"], "--outage"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, field):
    prog = Program(["fleet", str(MISSION), "-o", str(tmp_path / "o"), *args], cwd=tmp_path)
    code = prog.wait(60)
    assert code == 2
    lines = prog.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], prog.stderr
    assert not (tmp_path / "o").exists()


def test_outage_windows_reach_every_link_of_the_fleet(tmp_path):
    """``--outage START:END`` on fleet: the ground's links and every child's (argv)."""
    import argparse

    from aerospline.app.fleet.clock import MissionClock
    from aerospline.app.fleet.supervisor import Supervisor
    from aerospline.cli import fleet as cli_fleet

    parser = argparse.ArgumentParser()
    cli_fleet.register(parser.add_subparsers())
    args = parser.parse_args(["fleet", str(MISSION), "--outage", "100:140", "--outage",
                              "200.5:210", "--key-file", str(write_key(tmp_path))])
    setup = cli_fleet.build_setup(args, tmp_path)
    assert setup.outages == ((100.0, 140.0), (200.5, 210.0))
    sup = Supervisor(setup, clock=MissionClock(0.0, K))
    for kind in ("autopilot", "onboard"):
        argv = sup.argv(kind, 0, "uav1")
        got = [argv[k + 1] for k, a in enumerate(argv) if a == "--outage"]
        assert got == ["100.0-140.0", "200.5-210.0"]


def test_team_link_drops_with_the_mission_network_loss(tmp_path):
    """The companion's team link loses packets with the mission's network loss on top of
    ``--loss``; its other links only with ``--loss``."""
    from aerospline.app.fleet.clock import MissionClock
    from aerospline.app.fleet.onboard import OnboardProgram, OnboardSetup
    from aerospline.io.mission_file import load_mission

    mission = load_mission(MISSION)
    v = mission.vehicles[0]
    setup = OnboardSetup(
        vehicle_id=v.id, vehicle_index=0, n_vehicles=2, system_id=1, airframe=v.airframe,
        wind_mean_ne_mps=(0.0, 0.0), network_rate_hz=5.0, clock=MissionClock(0.0, K),
        key=KEY, autopilot=("127.0.0.1", 9), ground_listen=("127.0.0.1", 0), ground=None,
        coord_listen=("127.0.0.1", 0), coord_peers=(), out_dir=tmp_path, loss=0.2,
        network_loss=0.5)
    prog = OnboardProgram(setup)
    try:
        assert prog.coord_link.loss == pytest.approx(1 - 0.8 * 0.5)
        assert prog.ground_link.loss == prog.ap_link.loss == pytest.approx(0.2)
        # the fleet's companions get the mission's network loss
        import argparse

        from aerospline.cli import onboard as cli_onboard

        parser = argparse.ArgumentParser()
        cli_onboard.register(parser.add_subparsers())
        args = parser.parse_args(["onboard", str(MISSION), "--vehicle", v.id, "--key-file",
                                  str(write_key(tmp_path)), "-o", str(tmp_path)])
        assert cli_onboard.build_setup(args).network_loss == mission.network.packet_loss > 0
    finally:
        prog.close()
