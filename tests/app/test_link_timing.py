"""The ground and the companion at a large time scale, in process: what a ground busy
planning for wall seconds (hundreds of mission seconds at K = 20) must not turn into."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

pytest.importorskip("pymavlink")

from aerospline.app.fleet.clock import MissionClock  # noqa: E402
from aerospline.app.fleet.ground import (  # noqa: E402
    MIN_SILENCE_WALL_S,
    LinkFleet,
    default_vehicle_links,
)
from aerospline.app.fleet.onboard import OnboardProgram, OnboardSetup  # noqa: E402
from aerospline.io.mission_file import default_mission  # noqa: E402
from tests.app._fleet import KEY, free_base  # noqa: E402

K = 20.0


class StoppedClock:
    """Mission time set by the test."""

    time_scale = K

    def __init__(self, t: float) -> None:
        self.t = t

    def now(self) -> float:
        return self.t


def _ground(clock):
    mission = default_mission()
    ids = [v.id for v in mission.vehicles]
    links = dict(zip(ids, default_vehicle_links(len(ids), free_base(len(ids))), strict=True))
    fleet = LinkFleet(mission, clock=clock, key=KEY, vehicles=links)
    fleet.orders = SimpleNamespace(vehicle_ids=ids)  # only the ids are needed here
    return fleet


def test_a_slow_first_plan_does_not_lose_the_aircraft_never_asked():
    # the first plan ended at mission time 200 (10 wall s at K = 20): the autopilots have not
    # heard the ground's heartbeats yet, so they have sent it nothing; that is no loss
    clock = StoppedClock(200.0)
    fleet = _ground(clock)
    try:
        fleet.service(0.0)  # the first heartbeats go out now
        assert fleet._available() <= 200.0 and fleet.lost == {}  # noqa: SLF001
        # silent since they were asked: not yet lost (60 s, then the larger of lost_after_s
        # and MIN_SILENCE_WALL_S wall seconds: 40 mission s at K = 20)
        floor_s = max(fleet.lost_after_s, MIN_SILENCE_WALL_S * K)
        assert floor_s == 40.0
        clock.t = 200.0 + 60.0 + floor_s - 1.0
        fleet._available()  # noqa: SLF001
        assert fleet.lost == {}
        clock.t = 200.0 + 60.0 + floor_s + 0.5  # silent 60 s past the first heartbeats + 40 s
        fleet._available()  # noqa: SLF001
        assert set(fleet.lost) == {"uav1", "uav2"}
    finally:
        fleet.close()


def test_a_pause_of_the_ground_is_not_the_autopilots_silence():
    # both autopilots last heard at mission time 100; the ground then plans for 10 wall s
    # (200 mission s at K = 20) without reading its links: not a loss; silence after the pause
    # still counts, from where it stood before the pause
    clock = StoppedClock(100.0)
    fleet = _ground(clock)
    try:
        for tl in fleet.tel.values():
            tl.pos_t.append(99.0)
            tl.heard_s = 100.0
        fleet.service(0.0)
        clock.t = 300.0  # the plan ends
        fleet.service(0.0)
        assert fleet._available() <= 300.0 and fleet.lost == {}  # noqa: SLF001
        for step in range(1, 40):  # a plain service loop (no pause) for 39 s more: silent 39 s
            clock.t = 300.0 + step
            fleet.service(0.0)
        fleet._available()  # noqa: SLF001
        assert fleet.lost == {}
        clock.t = 300.0 + 41.0
        fleet.service(0.0)
        fleet._available()  # noqa: SLF001
        assert fleet.lost == {"uav1": 99.0, "uav2": 99.0}
    finally:
        fleet.close()


def test_requests_that_waited_are_answered_once():
    fleet = _ground(StoppedClock(0.0))
    try:
        # thirty requests of one companion waited while the ground planned: one answer
        answers = [fleet._fresh_request("uav1", 77) for _ in range(30)]  # noqa: SLF001
        assert answers.count(True) == 1 and answers[0]
        assert fleet._fresh_request("uav1", 78)  # a restarted companion: a new request id
        assert fleet._fresh_request("uav2", 77)  # another vehicle
    finally:
        fleet.close()


def test_companion_asks_for_its_pieces_every_resend_period_at_a_large_time_scale(tmp_path):
    af = default_mission().vehicles[0].airframe
    setup = OnboardSetup(
        vehicle_id="uav1", vehicle_index=0, n_vehicles=2, system_id=1, airframe=af,
        wind_mean_ne_mps=(0.0, 0.0), network_rate_hz=5.0, clock=MissionClock(0.0, K),
        key=KEY, autopilot=("127.0.0.1", 9), ground_listen=("127.0.0.1", 0),
        ground=("127.0.0.1", 9), coord_listen=("127.0.0.1", 0), coord_peers=(),
        out_dir=tmp_path)
    prog = OnboardProgram(setup)
    try:
        for k in range(2 * int(K)):  # 40 requests due, one a mission second: 2 wall s
            prog._request_pieces(float(k))  # noqa: SLF001
        assert prog.ground_link.counters.sent_packets == 10  # every 0.2 wall s (4 mission s)
    finally:
        prog.close()


def test_telemetry_that_comes_while_the_ground_plans_waits_for_it():
    # 3000 telemetry packets (about 9 wall s of one aircraft at K = 10) come while the ground
    # is busy: all of them are read afterwards, none dropped by a full socket buffer
    from aerospline.app.fleet.ground import RECEIVE_BUFFER_BYTES
    from aerospline.io.mavlink import Link
    from aerospline.io.mavlink import generated as mavlink

    with open("/proc/sys/net/core/rmem_max") as f:
        if int(f.read()) < RECEIVE_BUFFER_BYTES // 2:
            pytest.skip("net.core.rmem_max below the ground's receive buffer")
    fleet = _ground(StoppedClock(0.0))
    ap = Link("uav1-autopilot", key=KEY, system_id=1, component_id=1,
              peers=[fleet.to_autopilot["uav1"].local_address])
    try:
        n = 3000
        for k in range(n):
            ap.send(mavlink.MAVLink_local_position_ned_message(k * 100, float(k), 0.0, -120.0,
                                                               23.0, 0.0, 0.0))
        got = 0
        while True:
            msgs = fleet.to_autopilot["uav1"].poll(0.05, max_datagrams=1000)
            if not msgs:
                break
            got += len(msgs)
        assert got == n and fleet.to_autopilot["uav1"].counters.lost == 0
    finally:
        ap.close()
        fleet.close()


def test_the_last_piece_lasts_what_the_team_map_gives_it():
    # the companion times its last piece by length / speed (no later start time follows it):
    # the speed sent must be the map's over that piece, not the trajectory's nominal speed
    # (9 s too long on a small_search leg before)
    from pathlib import Path

    import numpy as np

    from aerospline.coordination.maps import coordination_state
    from aerospline.io.mission_file import load_mission
    from aerospline.mission.fleet import SimulatedFleet
    from aerospline.mission.manager import run_mission

    mission = load_mission(Path(__file__).resolve().parents[1] / "data" / "missions"
                           / "small_search.yaml")
    sent = []

    class Recording(SimulatedFleet):
        def dispatch(self, orders):
            sent.append(orders)
            super().dispatch(orders)

    run_mission(mission, seed=0, fleet=Recording(mission))
    ids = [v.id for v in mission.vehicles]
    links = dict(zip(ids, default_vehicle_links(len(ids), free_base(len(ids))), strict=True))
    fleet = LinkFleet(mission, clock=StoppedClock(0.0), key=KEY, vehicles=links)
    try:
        worst = 0.0
        for o in sent:
            maps = o.table.coordination_maps()
            for i in range(len(o.vehicle_ids)):
                pieces = fleet._pieces(i, o)  # noqa: SLF001
                ell = np.zeros(len(o.vehicle_ids))
                ell[i] = sum(p.length_m for p, _s, _v in pieces)
                end_s = o.start_s + float(coordination_state(maps, ell)[i])
                pc, start, speed = pieces[-1]
                assert pc.length_m / speed == pytest.approx(end_s - start, abs=1e-6)
                nominal = float(o.table.trajectories()[i].speed_mps)
                worst = max(worst, abs(pc.length_m / nominal - (end_s - start)))
        assert worst > 1.0  # the nominal speed would have been seconds off
    finally:
        fleet.close()
