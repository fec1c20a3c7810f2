"""The signed UDP link: signing, rejection by reason, replay, counters, loss and outages."""

from __future__ import annotations

import json
import os
import stat
import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from aerospline.errors import InputError  # noqa: E402
from aerospline.io.mavlink import (  # noqa: E402
    Link,
    coordination_message,
    load_key,
    mission_key,
    parse_udp_address,
    piece_from_message,
    piece_message,
    write_link_json,
)
from aerospline.spline import SplinePiece, clamped_uniform_knots  # noqa: E402

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def _drain(link: Link, expect: int, *, timeout_s: float = 2.0) -> list:
    """Poll until ``expect`` packets were received or rejected (bounded in time)."""
    out = []
    deadline = time.monotonic() + timeout_s
    c = link.counters
    while time.monotonic() < deadline:
        out.extend(link.poll(0.05))
        if c.received_packets + sum(c.rejected.values()) + c.dropped_loss >= expect:
            break
    return out


@pytest.fixture
def pair():
    rx = Link("rx", key=KEY, system_id=1, component_id=191)
    tx = Link("tx", key=KEY, system_id=2, component_id=191, peers=[rx.local_address])
    yield tx, rx
    tx.close()
    rx.close()


def _coord(t=1.0):
    return coordination_message(vehicle=1, phase=0, mission_time_s=t, xi_s=t, xi_rate=1.0)


def test_signed_messages_accepted_and_counted(pair):
    tx, rx = pair
    for k in range(5):
        tx.send(_coord(float(k)))
    got = _drain(rx, 5)
    assert [m.mission_time for m in got] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert rx.counters.received_packets == 5
    assert rx.counters.received_bytes == tx.counters.sent_bytes
    assert sum(rx.counters.rejected.values()) == 0 and rx.counters.lost == 0


def test_unsigned_wrong_key_and_replayed_are_rejected_by_reason(pair):
    tx, rx = pair
    plain = Link("plain", key=None, system_id=2, component_id=191, peers=[rx.local_address])
    wrong = Link("wrong", key=OTHER_KEY, system_id=2, component_id=191,
                 peers=[rx.local_address])
    try:
        good = tx.pack(_coord(7.0))
        tx.send_bytes(good)
        assert [m.mission_time for m in _drain(rx, 1)] == [7.0]
        for _ in range(3):
            plain.send(_coord(99.0))
        for _ in range(2):
            wrong.send(_coord(98.0))
        for _ in range(4):
            tx.send_bytes(good)  # a capture of a signed message, replayed
        forged = bytearray(tx.pack(_coord(8.0)))
        forged[12] ^= 0x01  # a payload byte changed after signing
        tx.send_bytes(bytes(forged))
        got = _drain(rx, 11)
        assert got == []  # none of them is acted on
        assert rx.counters.rejected == {"malformed": 0, "unsigned": 3, "bad_signature": 3,
                                        "replay": 4, "outage": 0}
        assert rx.counters.received_packets == 1
        tx.send(_coord(9.0))  # the genuine sender goes on
        assert [m.mission_time for m in _drain(rx, 12)] == [9.0]
    finally:
        plain.close()
        wrong.close()


def test_old_timestamp_on_a_new_stream_is_a_replay():
    rx = Link("rx", key=KEY, system_id=1, component_id=191)
    tx = Link("tx", key=KEY, system_id=5, component_id=191, peers=[rx.local_address])
    try:
        tx.mav.signing.timestamp = 1  # more than a minute ago (2015)
        buf = bytes(_coord().pack(tx.mav))
        tx.send_bytes(buf)
        assert _drain(rx, 1) == []
        assert rx.counters.rejected["replay"] == 1
    finally:
        tx.close()
        rx.close()


def test_loss_is_counted_at_the_sender_and_seen_as_gaps():
    rx = Link("rx", key=KEY, system_id=1, component_id=191)
    tx = Link("tx", key=KEY, system_id=2, component_id=191, peers=[rx.local_address], loss=0.5,
              seed=3)
    try:
        n = 200
        went = []
        for k in range(n):
            went.append(tx.send(_coord(float(k))) == 1)
            if k % 50 == 49:
                _drain(rx, 0, timeout_s=0.01)
        _drain(rx, sum(went))
        c = rx.counters
        assert 60 < tx.counters.dropped_loss < 140
        assert tx.counters.sent_packets == sum(went) == c.received_packets
        last = max(k for k in range(n) if went[k])
        first = min(k for k in range(n) if went[k])
        assert c.lost == sum(1 for k in range(first, last) if not went[k])
    finally:
        tx.close()
        rx.close()


def test_outage_window_drops_both_ways():
    t = [0.0]
    rx = Link("rx", key=KEY, system_id=1, component_id=191, outages=[(10.0, 20.0)],
              clock=lambda: t[0])
    tx = Link("tx", key=KEY, system_id=2, component_id=191, peers=[rx.local_address])
    try:
        tx.send(_coord(1.0))
        assert len(_drain(rx, 1)) == 1
        t[0] = 15.0
        tx.send(_coord(2.0))
        assert _drain(rx, 2) == []
        assert rx.counters.rejected["outage"] == 1
        rx.peers = [tx.local_address]
        assert rx.send(_coord(3.0)) == 0 and rx.counters.dropped_outage == 1
        t[0] = 20.0
        tx.send(_coord(4.0))
        assert [m.mission_time for m in _drain(rx, 3)] == [4.0]
    finally:
        tx.close()
        rx.close()


def test_piece_round_trip_over_the_link(pair):
    tx, rx = pair
    s = np.linspace(0.0, 1100.0, 12)
    ctrl = np.round(np.c_[2000.0 + 0.4 * s, -1500.0 + 0.9 * s], 2)
    piece = SplinePiece(4, clamped_uniform_knots(4, 12), ctrl)
    tx.send(piece_message(piece, vehicle=1, phase=2, segment_index=5, start_time_s=120.5,
                          speed_mps=22.0, leg_kind="orbit", last=True))
    (msg,) = _drain(rx, 1)
    wp = piece_from_message(msg)
    assert (wp.vehicle, wp.phase, wp.segment_index, wp.leg_kind, wp.last) == \
        (1, 2, 5, "orbit", True)
    assert wp.start_time_s == 120.5 and wp.speed_mps == 22.0
    np.testing.assert_allclose(wp.piece.control_points_ne_m, ctrl, atol=0.005)
    with pytest.raises(InputError, match="^leg_kind"):
        piece_message(piece, vehicle=1, phase=2, segment_index=5, start_time_s=1.0,
                      speed_mps=22.0, leg_kind="loiter")
    with pytest.raises(InputError, match="^speed_mps"):
        piece_message(piece, vehicle=1, phase=2, segment_index=5, start_time_s=1.0,
                      speed_mps=-1.0)


def test_key_file_fresh_0600_and_reused(tmp_path):
    key = mission_key(None, tmp_path / "out")
    path = tmp_path / "out" / "mission.key"
    assert len(key) == 32 and stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert mission_key(None, tmp_path / "out") == key
    assert mission_key(path, tmp_path / "elsewhere") == key
    bad = tmp_path / "bad.key"
    bad.write_text("abcd\n")
    with pytest.raises(InputError, match="^--key-file: must hold 64 hex digits"):
        load_key(bad)


def test_udp_address_and_link_json(tmp_path, pair):
    assert parse_udp_address("udp:127.0.0.1:14550", "--gcs") == ("127.0.0.1", 14550)
    for bad in ("tcp:1.2.3.4:5", "udp:127.0.0.1", "udp:127.0.0.1:0", "udp::5"):
        with pytest.raises(InputError, match="^--gcs: must be udp:HOST:PORT"):
            parse_udp_address(bad, "--gcs")
    tx, rx = pair
    tx.send(_coord())
    _drain(rx, 1)
    write_link_json(tmp_path / "link.json", [tx, rx])
    d = json.loads((tmp_path / "link.json").read_text())
    assert d["tx"]["sent"]["packets"] == 1 and d["rx"]["received"]["packets"] == 1
    assert set(d["rx"]["rejected"]) == {"malformed", "unsigned", "bad_signature", "replay",
                                        "outage"}
