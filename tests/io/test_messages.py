"""Compact binary piece messages (aerospline.io.messages)."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from aerospline.errors import InputError
from aerospline.io import messages as msg
from aerospline.spline import SplinePiece, clamped_uniform_knots

FIELDS = dict(vehicle_id=3, segment_index=17, start_time_s=120.25, speed_mps=22.0)


def fixed_piece() -> SplinePiece:
    """A fixed 12-point piece: 1.1 km east-north-east with a gentle S, 2 km from the origin."""
    s = np.linspace(0.0, 1100.0, 12)
    ctrl = np.c_[2000.0 + 0.4 * s + 60.0 * np.sin(s / 180.0), -1500.0 + 0.9 * s]
    return SplinePiece(4, clamped_uniform_knots(), np.round(ctrl, 3))


def closed_form(piece: SplinePiece, *, vehicle_id, segment_index, start_time_s, speed_mps):
    """The 122 bytes of the layout table in aerospline.io.messages, packed field by field here
    (not with the encoder's struct): magic, version 1, flags 0, vehicle id (u16), segment index
    (u32), start time (f64), speed (f32), 24 int32 centimetres, CRC-32 of the 118 bytes."""
    body = b"AS" + bytes([1, 0])
    body += struct.pack("<H", vehicle_id) + struct.pack("<I", segment_index)
    body += struct.pack("<d", start_time_s) + struct.pack("<f", speed_mps)
    for v in piece.control_points_ne_m.reshape(-1):
        body += struct.pack("<i", round(float(v) * 100.0))  # nearest cm, ties to even
    assert len(body) == 118
    return body + struct.pack("<I", zlib.crc32(body))


def reseal(data: bytes, offset: int, fmt: str, value) -> bytes:
    """``data`` with one field overwritten and the CRC recomputed (so only that field is bad)."""
    b = bytearray(data)
    struct.pack_into("<" + fmt, b, offset, value)
    struct.pack_into("<I", b, msg.MESSAGE_SIZE_BYTES - 4, zlib.crc32(bytes(b[:-4])))
    return bytes(b)


@pytest.fixture(scope="module")
def good() -> bytes:
    """The fixed piece encoded."""
    return msg.encode_piece(fixed_piece(), **FIELDS)


def test_size_is_fixed(good):
    """A message is 122 bytes, whatever the piece."""
    assert msg.MESSAGE_SIZE_BYTES == 122 and len(good) == 122


def test_matches_the_documented_layout(good):
    """The encoding is byte-for-byte the layout table, packed independently of the encoder."""
    assert good == closed_form(fixed_piece(), **FIELDS)
    other = dict(vehicle_id=65535, segment_index=2**32 - 1, start_time_s=1e7, speed_mps=1.0)
    piece = SplinePiece(4, clamped_uniform_knots(), -fixed_piece().control_points_ne_m)
    assert msg.encode_piece(piece, **other) == closed_form(piece, **other)


def test_round_trip_within_a_centimetre(good):
    """Decoding gives back the fields, and the curve within 1 cm everywhere (scipy BSpline)."""
    m = msg.decode_piece(good)
    assert (m.vehicle_id, m.segment_index, m.start_time_s, m.speed_mps) == (3, 17, 120.25, 22.0)
    orig = fixed_piece()
    tau = np.linspace(0, 8, 4001)
    a = BSpline(orig.knots, orig.control_points_ne_m, 4)(tau)
    b = BSpline(m.piece.knots, m.piece.control_points_ne_m, 4)(tau)
    assert np.hypot(*(a - b).T).max() <= 0.01
    np.testing.assert_array_equal(m.piece.knots, clamped_uniform_knots())


@settings(deadline=None, max_examples=30)
@given(ctrl=st.lists(st.floats(-2e5, 2e5), min_size=24, max_size=24),
       vid=st.integers(0, 65535), seg=st.integers(0, 2**32 - 1),
       start=st.floats(0, 1e7), speed=st.floats(1.0, 300.0))
def test_round_trip_property(ctrl, vid, seg, start, speed):
    """Any in-range piece round-trips: control points within 0.5 cm per axis, fields exact."""
    piece = SplinePiece(4, clamped_uniform_knots(), np.reshape(ctrl, (12, 2)))
    m = msg.decode_piece(msg.encode_piece(piece, vehicle_id=vid, segment_index=seg,
                                          start_time_s=start, speed_mps=speed))
    assert np.abs(m.piece.control_points_ne_m - piece.control_points_ne_m).max() <= 0.005 + 1e-9
    assert (m.vehicle_id, m.segment_index, m.start_time_s) == (vid, seg, start)
    assert m.speed_mps == pytest.approx(speed, rel=1e-7)


def test_dense_path_costs_far_more(good):
    """The same piece sampled every 5 m as float32 pairs is over 5x the message."""
    piece = fixed_piece()
    n = int(np.ceil(piece.length_m / 5.0)) + 1
    assert n * 2 * 4 > 5 * len(good)


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d[:-1], "data"),
    (lambda d: d + b"\0", "data"),
    (lambda d: b"XS" + d[2:], "magic"),
    (lambda d: reseal(d, 2, "B", 2), "version"),
    (lambda d: d[:40] + bytes([d[40] ^ 0x01]) + d[41:], "crc32"),
    (lambda d: d[:-4] + bytes(4), "crc32"),
    (lambda d: reseal(d, 3, "B", 1), "flags"),
    (lambda d: reseal(d, 10, "d", float("nan")), "start_time_s"),
    (lambda d: reseal(d, 10, "d", -1.0), "start_time_s"),
    (lambda d: reseal(d, 18, "f", float("nan")), "speed_mps"),
    (lambda d: reseal(d, 18, "f", float("inf")), "speed_mps"),
    (lambda d: reseal(d, 18, "f", 0.0), "speed_mps"),
    (lambda d: reseal(d, 18, "f", -22.0), "speed_mps"),
    (lambda d: reseal(d, 22 + 4 * 5, "i", -(2**31)), r"control_points\[2, 1\]"),
])
def test_corruption_is_rejected(good, mutate, field):
    """Each corruption raises InputError naming the bad field."""
    with pytest.raises(InputError, match=field):
        msg.decode_piece(mutate(good))


def test_decode_rejects_non_bytes():
    """A str is not a message."""
    with pytest.raises(InputError, match="data"):
        msg.decode_piece("AS" * 61)


@pytest.mark.parametrize("kwargs, field", [
    (dict(vehicle_id=70000), "vehicle_id"),
    (dict(vehicle_id=-1), "vehicle_id"),
    (dict(segment_index=2**32), "segment_index"),
    (dict(segment_index=1.5), "segment_index"),
    (dict(start_time_s=float("inf")), "start_time_s"),
    (dict(speed_mps=0.0), "speed_mps"),
    (dict(speed_mps=float("nan")), "speed_mps"),
    (dict(speed_mps=1e39), "speed_mps"),  # beyond float32
])
def test_encode_rejects_bad_fields(kwargs, field):
    """Out-of-range header fields raise InputError naming the field."""
    with pytest.raises(InputError, match=field):
        msg.encode_piece(fixed_piece(), **{**FIELDS, **kwargs})


def test_encode_rejects_other_shapes_and_far_points():
    """Only 12-point quartics on the clamped uniform knots, within the int32 cm range."""
    cubic = SplinePiece(3, clamped_uniform_knots(3, 12), np.zeros((12, 2)))
    with pytest.raises(InputError, match="degree 4 with 12"):
        msg.encode_piece(cubic, **FIELDS)
    eight = SplinePiece(4, clamped_uniform_knots(4, 8), np.zeros((8, 2)))
    with pytest.raises(InputError, match="degree 4 with 12"):
        msg.encode_piece(eight, **FIELDS)
    knots = clamped_uniform_knots() * 0.5
    with pytest.raises(InputError, match="piece.knots"):
        msg.encode_piece(SplinePiece(4, knots, np.zeros((12, 2))), **FIELDS)
    far = np.zeros((12, 2))
    far[4, 0] = 2.2e7  # 22 000 km
    with pytest.raises(InputError, match=r"control_points\[4, 0\]"):
        msg.encode_piece(SplinePiece(4, clamped_uniform_knots(), far), **FIELDS)
