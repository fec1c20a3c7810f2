"""Target reports of the on-board companion: the sensor's looks and draws, the resend until the
ground's ack under loss (a fake link), a restart from the state file, the ground's checks and
de-duplication, and the mission logic acting on reports instead of its own looks."""

from __future__ import annotations

import json
import random
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from aerospline.app.fleet.sensing import (  # noqa: E402
    GIVE_UP_WALL_S,
    MAX_SENDS,
    RESEND_WALL_S,
    OnboardSensor,
    SensorSetup,
    detection_draw,
)
from aerospline.io.mavlink import report_kind, target_report_message  # noqa: E402

MISSION = Path(__file__).resolve().parents[1] / "data" / "missions" / "small_search.yaml"
TRUTH = (910.0, 880.0)


def _setup(p: float = 1.0, seed: int = 0, vehicle: int = 0) -> SensorSetup:
    return SensorSetup(seed, vehicle, 150.0, p, (TRUTH, None),
                       ((((800.0, -800.0),), ((900.0, 900.0),)), (((-300.0, 1000.0),),)))


class _Wall:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _pass(sensor: OnboardSensor, t0: float, n: int = 60) -> None:
    """Fly east through the target's footprint, one position each 0.1 s (one pass)."""
    for k in range(n):
        sensor.position(t0 + 0.1 * k, TRUTH[0], TRUTH[1] - 300.0 + 10.0 * k)


def test_one_report_per_pass_with_the_look_position_and_nearest_location(tmp_path):
    sent = []
    s = OnboardSensor(_setup(), tmp_path / "r.json", (1.0, 0, "uav1"), send=sent.append,
                      wall=_Wall())
    _pass(s, 10.0)
    (rid,) = s.sense()
    (msg,) = sent
    assert report_kind(msg) == "detected" and msg.report_id == rid and msg.target == 0
    assert msg.location == 1 and msg.vehicle == 0  # (900, 900) is nearer than (800, -800)
    # the look is at the footprint entry: 150 m west of the target
    assert msg.mission_time == pytest.approx(10.0 + 0.1 * 15) and msg.east == 73000
    assert s.counts["looks"] == 1
    _pass(s, 20.0)  # a second pass: a second look, a second report
    assert len(s.sense()) == 1 and s.counts["looks"] == 2


def test_detection_draws_are_seeded_per_vehicle_and_look():
    d = [[detection_draw(7, i, 0, n) for n in range(200)] for i in range(2)]
    assert d[0] == [detection_draw(7, 0, 0, n) for n in range(200)]  # reproducible
    assert d[0] != d[1] and d[0] != [detection_draw(8, 0, 0, n) for n in range(200)]
    assert 0.4 < np.mean(np.array(d) < 0.5) < 0.6


def test_the_draw_decides_a_look(tmp_path):
    seed = next(s for s in range(100) if detection_draw(s, 0, 0, 0) >= 0.5
                and detection_draw(s, 0, 0, 1) < 0.5)
    s = OnboardSensor(_setup(p=0.5, seed=seed), tmp_path / "r.json", (1.0, seed, "uav1"),
                      send=lambda m: None, wall=_Wall())
    _pass(s, 10.0)
    assert s.sense() == []  # the first look misses
    _pass(s, 20.0)
    assert len(s.sense()) == 1  # the second sees it


def test_reports_survive_30_percent_loss_each_way_and_sends_are_bounded(tmp_path):
    """A fake link: each report and each ack is dropped with probability 0.3; the ground
    acknowledges every copy and keeps each report id once."""
    rnd = random.Random(3)
    wall = _Wall()
    up, heard, acks = [], {}, []
    s = OnboardSensor(_setup(), tmp_path / "r.json", (1.0, 0, "uav1"),
                      send=lambda m: up.append(m) if rnd.random() >= 0.3 else None, wall=wall)
    for k in range(30):  # 30 passes, 30 reports
        _pass(s, 10.0 + 10 * k)
        s.sense()
    assert s.pending == 30
    for _ in range(int(GIVE_UP_WALL_S / 0.05)):
        for m in up:
            heard.setdefault(m.report_id, m)
            if rnd.random() >= 0.3:
                acks.append(m.report_id)
        up.clear()
        for rid in acks:
            s.ack(rid)
        acks.clear()
        wall.t += 0.05
        s.service()
    assert sorted(heard) == list(range(1, 31)) and s.pending == 0
    assert s.counts["reports_acked"] == 30 and s.counts["reports_given_up"] == 0
    assert 30 < s.counts["report_sends"] <= 30 * MAX_SENDS


def test_an_unacknowledged_report_is_given_up_after_its_bounds(tmp_path):
    wall = _Wall()
    sent = []
    s = OnboardSensor(_setup(), tmp_path / "r.json", (1.0, 0, "uav1"), send=sent.append,
                      wall=wall)
    _pass(s, 10.0)
    s.sense()
    for _ in range(10 * MAX_SENDS):
        wall.t += RESEND_WALL_S
        s.service()
    assert len(sent) == MAX_SENDS and s.pending == 0 and s.counts["reports_given_up"] == 1


def test_a_restarted_companion_resends_what_was_not_acked_and_never_reports_twice(tmp_path):
    path = tmp_path / "uav1_reports.json"
    key = (1234.5, 0, "uav1")
    first = []
    a = OnboardSensor(_setup(), path, key, send=first.append, wall=_Wall())
    for k in range(20):  # inside the footprint from t = 11.5 s on, and still inside at 12.9 s
        a.position(10.0 + 0.1 * k, TRUTH[0], TRUTH[1] - 300.0 + 10.0 * k)
    (rid,) = a.sense()
    a.confirm(0, 3, 12.9, TRUTH)
    a.ack(first[-1].report_id)  # the confirmation acknowledged, the detection not: SIGKILL now
    del a
    again = []
    b = OnboardSensor(_setup(), path, key, send=again.append, wall=_Wall())
    assert b.pending == 1 and b.counts["reports_restored"] == 1
    b.service()
    assert [m.report_id for m in again] == [rid]  # the lost report goes out again, same id
    # the same pass goes on after the restart: no new look; the confirmation is not repeated
    for k in range(20, 60):
        b.position(10.0 + 0.1 * k, TRUTH[0], TRUTH[1] - 300.0 + 10.0 * k)
    assert b.sense() == [] and b.counts["looks"] == 0
    assert b.confirm(0, 3, 15.0, TRUTH) is None
    _pass(b, 30.0)  # a new pass: a new report with a new id
    (rid2,) = b.sense()
    assert rid2 not in (rid, first[-1].report_id)
    # another mission's state is not taken over
    c = OnboardSensor(_setup(), path, (99.0, 0, "uav1"), send=lambda m: None, wall=_Wall())
    assert c.pending == 0 and c.next_id == 1
    assert json.loads(path.read_text())["mission"] == [1234.5, 0, "uav1"]  # until it changes


def _link_fleet():
    import time

    from aerospline.app.fleet.clock import MissionClock
    from aerospline.app.fleet.ground import LinkFleet, VehicleLinks
    from aerospline.io.mission_file import load_mission
    from tests.app._fleet import KEY, free_port

    mission = load_mission(MISSION)
    links = {v.id: VehicleLinks(("127.0.0.1", free_port()), ("127.0.0.1", free_port()))
             for v in mission.vehicles}
    return LinkFleet(mission, clock=MissionClock(time.time(), 10.0), key=KEY, vehicles=links)


def test_ground_acks_every_copy_keeps_a_report_once_and_drops_bad_ones():
    fleet = _link_fleet()
    try:
        ln = fleet.to_companion["uav1"]
        msg = target_report_message(vehicle=0, target=0, location=1, kind="detected",
                                    mission_time_s=42.0, pos_ne_m=(900.0, 740.0), report_id=7)
        fleet._handle(ln, msg)
        fleet._handle(ln, msg)  # our ack was lost: the companion sent it again
        (rep,) = fleet._reports_new
        assert (rep.vehicle_id, rep.report_id, rep.target_index, rep.time_s) == \
            ("uav1", 7, 0, 42.0)
        assert rep.pos_ne_m == (900.0, 740.0) and rep.kind.value == "detected"
        assert fleet.counts["report_acks_sent"] == 2 and fleet.counts["reports_duplicate"] == 1
        assert ln.counters.reports["AS_REPORT_ACK"]["sent"] == 2
        # the same id from the other vehicle is another report
        fleet._handle(fleet.to_companion["uav2"], target_report_message(
            vehicle=1, target=0, location=1, kind="confirmed", mission_time_s=50.0,
            pos_ne_m=(0, 0), report_id=7))
        assert len(fleet._reports_new) == 2
        # naming another vehicle than its link's, or an unknown target: dropped, unanswered
        for bad in (dict(vehicle=1, target=0), dict(vehicle=0, target=5)):
            fleet._handle(ln, target_report_message(location=0, kind="detected",
                                                    mission_time_s=1.0, pos_ne_m=(0, 0),
                                                    report_id=99, **bad))
        assert fleet.counts["reports_invalid"] == 2 and len(fleet._reports_new) == 2
        assert fleet.counts["report_acks_sent"] == 3
    finally:
        fleet.close()


class _ReportingFleet:
    """The simulated fleet with the companions' sensors on board: each phase's rows are flown
    by the simulator, and a sensor per vehicle (the companion's, fed with the rows' positions)
    reports; the reports of the rows of one call come with the next call (late: after the rows
    of their time, as over a link), each twice (a re-send after a lost ack). Rows returned
    past the next dispatch's start are void, so they are sensed only up to it."""

    senses_on_board = True

    def __init__(self, mission, seed: int, folder: Path, *, drop_confirms: int = 0) -> None:
        from aerospline.mission.fleet import SimulatedFleet

        self.mission, self.drop_confirms = mission, drop_confirms
        self.sim = SimulatedFleet(mission, seed)
        self.out: list = []
        self.sensors = {v.id: OnboardSensor(SensorSetup.of_mission(mission, i, seed),
                                            folder / f"{v.id}.json", (0.0, seed, v.id),
                                            send=lambda m, vid=v.id: self.out.append((vid, m)))
                        for i, v in enumerate(mission.vehicles)}
        self.orders, self.phase, self.unsensed, self.heard = None, -1, [], []

    def _sense(self, until_s: float) -> None:
        """Sense the rows held back, up to mission time ``until_s``."""
        for upd in self.unsensed:
            o = self.orders_of[id(upd)]
            t = o.start_s + upd.phase_time_s
            keep = t <= until_s + 1e-9
            for i, vid in enumerate(o.vehicle_ids):
                sensor = self.sensors[vid]
                act = upd.active[:, i] & keep
                for k in np.nonzero(act)[0]:
                    sensor.position(t[k], *upd.pos_ne_m[k, i])
                sensor.sense()
                for col, j, s_m in o.confirms:
                    hit = np.nonzero(act & (upd.length_m[:, col] >= s_m - 0.5))[0]
                    if col == i and hit.size:
                        sensor.confirm(j, self.phase_of[id(upd)], t[hit[0]],
                                       upd.pos_ne_m[hit[0], i])
        self.unsensed = []

    def dispatch(self, orders) -> None:
        self._sense(orders.start_s)
        self.sim.dispatch(orders)
        self.orders = orders
        self.phase += 1

    def advance(self, until_s: float):
        from dataclasses import replace

        from aerospline.mission.fleet import ReportKind, SensorReport

        self._sense(math_inf)
        upd = self.sim.advance(until_s)
        self.orders_of = getattr(self, "orders_of", {})
        self.phase_of = getattr(self, "phase_of", {})
        self.orders_of[id(upd)], self.phase_of[id(upd)] = self.orders, self.phase
        reports = []
        for vid, m in self.out:
            if report_kind(m) == "confirmed" and self.drop_confirms > 0:
                self.drop_confirms -= 1  # never heard (the orbit was not flown)
                continue
            rep = SensorReport(ReportKind(report_kind(m)), vid, m.target, m.location,
                               m.mission_time, (m.north / 100, m.east / 100), m.report_id,
                               until_s)
            reports += [rep, rep]  # the second copy: de-duplicated by the mission logic
            self.heard.append(rep)
        self.out = []
        self.unsensed.append(upd)
        return replace(upd, reports=tuple(reports))


math_inf = float("inf")


def test_the_mission_logic_detects_and_confirms_on_the_reports(tmp_path):
    """small_search (T1 seen on its first pass with probability 1): with the sensors on board
    the mission confirms T1 and gives up T2 as ``aerospline run`` does, every detection and
    confirmation from a report (its origin in the event), each report acted on once."""
    from aerospline.io.mission_file import load_mission
    from aerospline.mission.manager import run_mission

    mission = load_mission(MISSION)
    ref = run_mission(mission, seed=0)
    fleet = _ReportingFleet(mission, 0, tmp_path)
    res = run_mission(mission, seed=0, fleet=fleet)
    assert {t.target: t.status for t in res.targets} == {t.target: t.status for t in ref.targets}
    kinds = [e for e in res.events if e.kind.value in ("detected", "confirmed")]
    assert [(e.kind.value, e.data["target"]) for e in kinds] == \
        [("detected", "T1"), ("confirmed", "T1")]
    for e in kinds:
        assert e.data["origin"] == "onboard" and e.data["received_s"] >= e.time_s
        rep = next(r for r in fleet.heard if r.report_id == e.data["report_id"]
                   and r.vehicle_id == e.vehicle)
        assert e.time_s == pytest.approx(rep.time_s, abs=0.051)  # acted on at its own time
    assert len({(r.vehicle_id, r.report_id) for r in fleet.heard}) == len(fleet.heard)
    det, conf = kinds
    (orbit,) = res.orbits
    assert orbit.vehicle == conf.vehicle == det.vehicle and orbit.end_s == conf.time_s
    assert conf.time_s - orbit.start_s >= mission.targets[0].confirm_orbit_s - 1.0
    ref_det = next(e for e in ref.events if e.kind.value == "detected")
    assert "origin" not in ref_det.data  # aerospline run senses on the mission side


def test_an_orbit_without_a_confirmation_is_flown_again(tmp_path):
    """The first confirmation never comes (a companion restarted after its orbit's nominal end
    does not fly the orbit, so it reports none): at the end of the orbit's hold the vehicle
    orbits again, and the second orbit's confirmation counts."""
    from aerospline.io.mission_file import load_mission
    from aerospline.mission.manager import run_mission

    mission = load_mission(MISSION)
    fleet = _ReportingFleet(mission, 0, tmp_path, drop_confirms=1)
    res = run_mission(mission, seed=0, fleet=fleet)
    status = {t.target: t.status.value for t in res.targets}
    assert status["T1"] == "confirmed"
    first, second = res.orbits
    assert first.target == second.target == "T1" and first.vehicle == second.vehicle
    assert first.end_s != first.end_s  # NaN: not confirmed
    conf = next(e for e in res.events if e.kind.value == "confirmed")
    assert conf.data["origin"] == "onboard" and conf.time_s == second.end_s
    assert conf.time_s - second.start_s >= mission.targets[0].confirm_orbit_s - 1.0


def test_the_confirmation_piece_carries_its_target_on_the_wire():
    from aerospline.errors import InputError
    from aerospline.io.mavlink import Link, piece_from_message, piece_message
    from aerospline.io.mavlink import generated as mavlink
    from aerospline.spline import SplinePiece, clamped_uniform_knots

    pc = SplinePiece(4, clamped_uniform_knots(4, 12), np.c_[np.linspace(0, 110, 12),
                                                              np.zeros(12)])
    ln = Link("t", key=None, system_id=255, component_id=190)
    try:
        sizes = {}
        for ct in (None, 0, 3):
            buf = ln.pack(piece_message(pc, vehicle=0, phase=1, segment_index=2,
                                        start_time_s=5.0, speed_mps=20.0, confirm_target=ct))
            (msg,) = mavlink.MAVLink(None).parse_buffer(buf)
            assert piece_from_message(msg).confirm_target == ct
            sizes[ct] = len(buf)
        assert sizes[None] < sizes[0] == sizes[3]  # no target: the bytes pieces always had
    finally:
        ln.close()
    with pytest.raises(InputError, match="^confirm_target: must be"):
        piece_message(pc, vehicle=0, phase=1, segment_index=2, start_time_s=5.0,
                      speed_mps=20.0, confirm_target=-1)
