"""The companion's coordination law, in process: the same law as ``aerospline run``'s team
simulator (its gains, the damping of the own xi rate, the turn speed cap), so the fleet's
arrival spread is the simulator's."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from aerospline.app.fleet.clock import MissionClock  # noqa: E402
from aerospline.app.fleet.onboard import OnboardProgram, OnboardSetup  # noqa: E402
from aerospline.coordination.consensus import TEAM_GAINS  # noqa: E402
from aerospline.coordination.segments import TURN_BANK_FRACTION  # noqa: E402
from aerospline.io.mavlink import WirePiece  # noqa: E402
from aerospline.io.mavlink import generated as mavlink  # noqa: E402
from aerospline.io.mission_file import default_mission  # noqa: E402
from aerospline.spline import SplinePiece, clamped_uniform_knots  # noqa: E402
from aerospline.units import G_MPS2  # noqa: E402
from tests.app._fleet import KEY  # noqa: E402

RADIUS_M = 100.0


def _program(tmp_path, *, wind=(0.0, 0.0)):
    af = default_mission().vehicles[0].airframe
    setup = OnboardSetup(
        vehicle_id="uav2", vehicle_index=1, n_vehicles=2, system_id=2, airframe=af,
        wind_mean_ne_mps=wind, network_rate_hz=5.0, clock=MissionClock(0.0, 1.0), key=KEY,
        autopilot=("127.0.0.1", 9), ground_listen=("127.0.0.1", 0), ground=None,
        coord_listen=("127.0.0.1", 0), coord_peers=(), out_dir=tmp_path)
    return OnboardProgram(setup), af


def _fly_plan(prog, speed):
    """Straight 600 m north, then a right arc of RADIUS_M (two pieces, one phase)."""
    knots = clamped_uniform_knots(4, 12)
    straight = np.c_[np.linspace(0.0, 600.0, 12), np.zeros(12)]
    ang = np.linspace(0.0, math.pi / 2, 12)
    arc = np.c_[600.0 + RADIUS_M * np.sin(ang), RADIUS_M * (1.0 - np.cos(ang))]
    pieces = [SplinePiece(4, knots, straight), SplinePiece(4, knots, arc)]
    t1 = pieces[0].length_m / speed
    for k, (pc, t0) in enumerate(zip(pieces, (0.0, t1), strict=True)):
        prog.plan.add(WirePiece(1, 0, k, t0, speed, "search", k == 1, pc))
    prog.plan.retask(phase=0, from_time_s=math.inf, first=0)


def _telemetry(prog, t, north, speed):
    prog.telemetry["LOCAL_POSITION_NED"] = mavlink.MAVLink_local_position_ned_message(
        int(t * 1000), north, 0.0, -120.0, speed, 0.0, 0.0)
    prog.telemetry["ATTITUDE"] = mavlink.MAVLink_attitude_message(
        int(t * 1000), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    prog.telemetry_time_s = t


def test_companion_flies_the_team_gains_of_run(tmp_path):
    prog, _af = _program(tmp_path)
    try:
        assert prog.setup.consensus_gains == TEAM_GAINS
    finally:
        prog.close()


def test_own_xi_rate_is_damped_as_in_the_simulator(tmp_path):
    # a follower that hears nobody flies u = chi - c (r - 1): r, its own xi rate between two
    # coordination ticks, is 1.5 here (the virtual target moved 1.5 x the nominal speed)
    prog, af = _program(tmp_path)
    try:
        v = af.speed_mps
        _fly_plan(prog, v)
        _telemetry(prog, 0.0, 0.0, v)
        prog.tick(0.0, 0.2, coordinate=True)
        assert prog.u == pytest.approx(1.0)  # first tick on the path: rate 1
        prog.ell_m = 1.5 * v * 0.2  # the target moved 1.5 x nominal in 0.2 s
        _telemetry(prog, 0.2, prog.ell_m, v)
        prog.tick(0.2, 0.2, coordinate=True)
        # chi stays 1 (nobody heard: no disagreement), so u = 1 - c (1.5 - 1)
        assert prog.u == pytest.approx(1.0 - TEAM_GAINS.rate_damping * 0.5, abs=1e-6)
    finally:
        prog.close()


def test_catching_up_never_asks_for_more_than_the_turn_ahead_allows(tmp_path):
    # 40 s behind a neighbour, 60 m before a turn of radius 100 m (within the 3 s the speed
    # loop lags): the consensus wants top speed, the turn cap (as in the simulator) keeps the
    # commanded speed one the turn can be flown at within 0.8 x the bank limit
    prog, af = _program(tmp_path)
    try:
        v = af.speed_mps
        _fly_plan(prog, v)
        prog.ell_m = 540.0
        t = 540.0 / v
        prog.neighbours[0] = (t + 40.0, t)
        _telemetry(prog, t, 540.0, v)
        prog.tick(t, 0.2, coordinate=True)
        v_turn = math.sqrt(G_MPS2 * math.tan(TURN_BANK_FRACTION * af.max_bank_rad) * RADIUS_M)
        assert v_turn < af.max_speed_mps - 1.0
        assert prog.u > 2.0  # far behind: the law asks for much more than nominal
        assert prog.speed_cmd_mps <= v_turn * 1.01
    finally:
        prog.close()
