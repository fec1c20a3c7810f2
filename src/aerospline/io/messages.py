"""Compact binary messages for one trajectory piece on the aircraft link (Sec. 1, Sec. 6.3).

The paper's point: a trajectory encoded as a few spline control points costs far less
bandwidth than the dense path it replaces. One piece — a clamped uniform quartic with 12
control points, the fixed shape of Sec. 6.2.1 — goes in one fixed-size message of
:data:`MESSAGE_SIZE_BYTES` = 122 bytes, little-endian, no padding:

======  =========  ==============================================================
offset  format     field
======  =========  ==============================================================
0       ``2s``     magic ``b"AS"``
2       ``B``      version, :data:`VERSION` = 1
3       ``B``      flags, reserved, must be 0
4       ``H``      vehicle id, 0..65535
6       ``I``      segment index, 0..2**32-1
10      ``d``      start time, s (mission time, in [0, 1e7])
18      ``f``      speed, m/s (an airspeed in [1, 300]; float32)
22      ``24i``    control points (north, east) x 12, int32 centimetres from the mission
                   origin (the local frame's origin), |value| <= 2**31 - 1, each the
                   nearest centimetre (ties to even)
118     ``I``      CRC-32 (``zlib.crc32``) of bytes 0..117
======  =========  ==============================================================

Quantisation to 1 cm moves every control point by at most 0.5 cm per axis; a B-spline is a
convex combination of its control points, so the curve moves by at most 0.71 cm.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

import numpy as np

from aerospline.errors import InputError
from aerospline.io import limits
from aerospline.spline import SplinePiece, clamped_uniform_knots

MAGIC = b"AS"
VERSION = 1
DEGREE = 4
N_CONTROL = 12
_BODY = struct.Struct("<2sBBHIdf24i")
_CRC = struct.Struct("<I")
#: Size of one piece message, bytes.
MESSAGE_SIZE_BYTES = _BODY.size + _CRC.size
#: Largest |coordinate| in centimetres (INT32_MIN is left out so the range is symmetric).
COORD_LIMIT_CM = 2**31 - 1
#: Resolution of a control-point coordinate, m.
RESOLUTION_M = 0.01
_CM_PER_M = 100.0
_F32_MAX = float(np.finfo(np.float32).max)
_F32_TINY = float(np.finfo(np.float32).tiny)


@dataclass(frozen=True)
class PieceMessage:
    """One decoded piece message: who flies it, when it starts, how fast, and the piece."""

    vehicle_id: int
    segment_index: int
    start_time_s: float
    speed_mps: float
    piece: SplinePiece


#: Ranges both ends of the link enforce (:mod:`aerospline.io.limits`).
_START = limits.RANGES["time_s"]
_SPEED = limits.RANGES["airspeed_mps"]
#: Largest |coordinate| a mission can contain, cm (the input policy's bound).
_MISSION_LIMIT_CM = int(round(limits.COORD_LIMIT_M * _CM_PER_M))


def _check_cm(cm: np.ndarray, metres: np.ndarray) -> None:
    bad = np.abs(cm) > min(COORD_LIMIT_CM, _MISSION_LIMIT_CM)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise InputError(f"control_points[{row}, {col}]: must be within +-"
                         f"{limits.COORD_LIMIT_M:g} m of the mission origin "
                         f"({_MISSION_LIMIT_CM} cm; int32 allows +-{COORD_LIMIT_CM} cm), got "
                         f"{float(metres[row, col])!r} m")


def _check_int(value, field: str, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or \
            not 0 <= value <= hi:
        raise InputError(f"{field}: must be an integer in [0, {hi}], got {value!r}")
    return int(value)


def encode_piece(piece: SplinePiece, *, vehicle_id: int, segment_index: int,
                 start_time_s: float, speed_mps: float) -> bytes:
    """The fixed-size message of one 12-point quartic piece (layout in the module docstring).

    Parameters
    ----------
    piece : SplinePiece
        Degree 4, 12 control points on the clamped uniform knots (Sec. 6.2.1), in the local
        frame of the mission origin, m.
    vehicle_id : int in [0, 65535]
    segment_index : int in [0, 2**32 - 1]
    start_time_s : float
        Mission time at which the piece starts, s (finite, >= 0).
    speed_mps : float
        Speed along the piece, m/s (finite, > 0; sent as float32).

    Returns
    -------
    bytes of length :data:`MESSAGE_SIZE_BYTES`.

    Raises
    ------
    InputError
        Another shape or knot vector, a coordinate beyond the int32 centimetre range, or a
        field out of range; the message names the field.
    """
    if not isinstance(piece, SplinePiece):
        raise InputError(f"piece: must be a SplinePiece, got {type(piece).__name__}")
    if piece.degree != DEGREE or piece.n_control != N_CONTROL:
        raise InputError(f"piece: must be degree {DEGREE} with {N_CONTROL} control points for "
                         f"this message format, got degree {piece.degree} with "
                         f"{piece.n_control}")
    if not np.array_equal(piece.knots, clamped_uniform_knots(DEGREE, N_CONTROL)):
        raise InputError(f"piece.knots: must be the clamped uniform knots "
                         f"{clamped_uniform_knots(DEGREE, N_CONTROL).tolist()}, "
                         f"got {piece.knots.tolist()}")
    vid = _check_int(vehicle_id, "vehicle_id", 0xFFFF)
    seg = _check_int(segment_index, "segment_index", 0xFFFFFFFF)
    start = limits.check_number(start_time_s, "start_time_s", _START)
    if not _F32_TINY <= limits.check_number(speed_mps, "speed_mps") <= _F32_MAX:
        raise InputError(f"speed_mps: must be a normal float32, {_SPEED.must()[5:]}, got "
                         f"{speed_mps!r}")
    limits.check_number(speed_mps, "speed_mps", _SPEED)
    cm = np.rint(piece.control_points_ne_m * _CM_PER_M)
    _check_cm(cm, piece.control_points_ne_m)
    body = _BODY.pack(MAGIC, VERSION, 0, vid, seg, start, float(speed_mps),
                      *cm.astype(np.int64).ravel().tolist())
    return body + _CRC.pack(zlib.crc32(body))


def decode_piece(data) -> PieceMessage:
    """Parse and check one piece message; rebuild the piece on the clamped uniform knots.

    Checks, in order: the length, the magic, the version, the CRC-32, the reserved flags, then
    each value (start time finite and >= 0, speed finite and > 0, no coordinate at INT32_MIN).
    Each failure raises :class:`InputError` naming what is wrong.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise InputError(f"data: must be bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) != MESSAGE_SIZE_BYTES:
        raise InputError(f"data: must be {MESSAGE_SIZE_BYTES} bytes long, got {len(data)}")
    fields = _BODY.unpack_from(data)
    magic, version, flags, vid, seg, start, speed = fields[:7]
    if magic != MAGIC:
        raise InputError(f"magic: must be {MAGIC!r}, got {magic!r}")
    if version != VERSION:
        raise InputError(f"version: must be {VERSION}, got {version}")
    (crc,) = _CRC.unpack_from(data, _BODY.size)
    actual = zlib.crc32(data[:_BODY.size])
    if crc != actual:
        raise InputError(f"crc32: must match the message body ({actual:#010x}), got {crc:#010x}")
    if flags != 0:
        raise InputError(f"flags: must be 0 (reserved), got {flags}")
    # the encoder's rules, and what no mission can contain
    start = limits.check_number(start, "start_time_s", _START)
    speed = limits.check_number(speed, "speed_mps", _SPEED)
    cm = np.array(fields[7:], dtype=np.int64).reshape(N_CONTROL, 2)
    _check_cm(cm, cm / _CM_PER_M)
    piece = SplinePiece._trusted(DEGREE, clamped_uniform_knots(DEGREE, N_CONTROL),
                                 cm / _CM_PER_M)
    return PieceMessage(int(vid), int(seg), float(start), float(speed), piece)
