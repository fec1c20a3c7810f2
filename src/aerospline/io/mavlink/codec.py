"""Our dialect's messages <-> aerospline values (layout in ``aerospline.xml``).

A trajectory piece travels in the compact form of :mod:`aerospline.io.messages`: the 12 control
points of a clamped uniform quartic as int32 centimetres from the mission origin, with the start
time (mission s), the speed (m/s), the vehicle, the phase and the segment index. The values are
checked by :func:`aerospline.io.messages.encode_piece` before they are sent, so a piece that the
file format refuses is refused here too, with the same message.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from aerospline.errors import InputError
from aerospline.io import messages
from aerospline.io.mavlink import generated as mavlink
from aerospline.spline import SplinePiece, clamped_uniform_knots

#: Leg kinds by name (the values of the mission manager's LegKind) and their wire codes.
LEG_KINDS = {"search": mavlink.AS_LEG_KIND_SEARCH, "orbit": mavlink.AS_LEG_KIND_ORBIT,
             "home": mavlink.AS_LEG_KIND_HOME}
_LEG_NAMES = {v: k for k, v in LEG_KINDS.items()}
#: Report kinds by name and their wire codes.
REPORT_KINDS = {"detected": mavlink.AS_REPORT_KIND_DETECTED,
                "confirmed": mavlink.AS_REPORT_KIND_CONFIRMED}
_REPORT_NAMES = {v: k for k, v in REPORT_KINDS.items()}
_CP = struct.Struct("<24i")
_CP_OFFSET = 22  # control points in the 122-byte message of aerospline.io.messages


@dataclass(frozen=True)
class WirePiece:
    """One trajectory piece as received: who flies it, in which phase, from when, how fast."""

    vehicle: int
    phase: int
    segment_index: int
    start_time_s: float
    speed_mps: float
    leg_kind: str
    last: bool
    piece: SplinePiece
    confirm_target: int | None = None  # the target whose confirmation ends at the piece's end


def _kind_name(kind) -> str:
    return getattr(kind, "value", kind)


def piece_message(piece: SplinePiece, *, vehicle: int, phase: int, segment_index: int,
                  start_time_s: float, speed_mps: float, leg_kind="search", last: bool = False,
                  confirm_target: int | None = None):
    """The AS_TRAJECTORY_PIECE message of one 12-point quartic piece.

    ``leg_kind`` is ``"search"``, ``"orbit"``, ``"home"`` or an enum with those values; the other
    arguments are those of :func:`aerospline.io.messages.encode_piece` (which checks them) plus
    the phase (0..65535) and ``confirm_target``, the index of the target whose confirmation
    orbit ends at the end of this piece (None: none; sent as 1 + index in the extension field,
    so a piece without one has the bytes it always had). Send it with
    :meth:`aerospline.io.mavlink.Link.send`.
    """
    name = _kind_name(leg_kind)
    if name not in LEG_KINDS:
        raise InputError(f"leg_kind: must be one of {sorted(LEG_KINDS)}, got {leg_kind!r}")
    if isinstance(phase, bool) or not isinstance(phase, (int, np.integer)) or \
            not 0 <= phase <= 0xFFFF:
        raise InputError(f"phase: must be an integer in [0, 65535], got {phase!r}")
    if confirm_target is not None and not (
            isinstance(confirm_target, (int, np.integer)) and not isinstance(confirm_target, bool)
            and 0 <= confirm_target < 0xFFFF):
        raise InputError(f"confirm_target: must be None or an integer in [0, 65534], got "
                         f"{confirm_target!r}")
    buf = messages.encode_piece(piece, vehicle_id=vehicle, segment_index=segment_index,
                                start_time_s=start_time_s, speed_mps=speed_mps)
    cps = list(_CP.unpack_from(buf, _CP_OFFSET))
    return mavlink.MAVLink_as_trajectory_piece_message(
        float(start_time_s), float(speed_mps), int(segment_index), cps, int(vehicle), int(phase),
        LEG_KINDS[name], mavlink.AS_PIECE_FLAGS_LAST if last else 0,
        0 if confirm_target is None else int(confirm_target) + 1)


def piece_from_message(msg) -> WirePiece:
    """Check an AS_TRAJECTORY_PIECE and rebuild its piece; InputError naming a bad field."""
    if msg.get_type() != "AS_TRAJECTORY_PIECE":
        raise InputError(f"message: must be AS_TRAJECTORY_PIECE, got {msg.get_type()}")
    if not (math.isfinite(msg.start_time) and msg.start_time >= 0):
        raise InputError(f"start_time: must be a finite number >= 0, got {msg.start_time!r}")
    if not (math.isfinite(msg.speed) and msg.speed > 0):
        raise InputError(f"speed: must be a finite number > 0, got {msg.speed!r}")
    if msg.leg_kind not in _LEG_NAMES:
        raise InputError(f"leg_kind: must be one of {sorted(_LEG_NAMES)}, got {msg.leg_kind}")
    cm = np.asarray(msg.control_points, dtype=np.int64).reshape(messages.N_CONTROL, 2)
    if np.any(np.abs(cm) > messages.COORD_LIMIT_CM):
        raise InputError(f"control_points: must be within +-{messages.COORD_LIMIT_CM} cm, got "
                         f"{int(np.abs(cm).max())}")
    piece = SplinePiece(messages.DEGREE,
                        clamped_uniform_knots(messages.DEGREE, messages.N_CONTROL),
                        cm / 100.0)
    ct = int(getattr(msg, "confirm_target", 0) or 0)
    return WirePiece(int(msg.vehicle), int(msg.phase), int(msg.segment_index),
                     float(msg.start_time), float(msg.speed), _LEG_NAMES[msg.leg_kind],
                     bool(msg.flags & mavlink.AS_PIECE_FLAGS_LAST), piece,
                     ct - 1 if ct else None)


def coordination_message(*, vehicle: int, phase: int, mission_time_s: float, xi_s: float,
                         xi_rate: float):
    """The AS_COORDINATION_STATE of a vehicle: xi (s) and its rate at a mission time (s)."""
    return mavlink.MAVLink_as_coordination_state_message(
        float(mission_time_s), float(xi_s), float(xi_rate), int(vehicle), int(phase))


def target_report_message(*, vehicle: int, target: int, location: int, kind: str,
                          mission_time_s: float, pos_ne_m, report_id: int):
    """The AS_TARGET_REPORT of a detection or confirmation (``kind`` "detected"/"confirmed")."""
    if kind not in REPORT_KINDS:
        raise InputError(f"kind: must be one of {sorted(REPORT_KINDS)}, got {kind!r}")
    n, e = (int(round(float(v) * 100.0)) for v in pos_ne_m)
    return mavlink.MAVLink_as_target_report_message(
        float(mission_time_s), n, e, int(vehicle), int(target), int(location), int(report_id),
        REPORT_KINDS[kind])


def report_kind(msg) -> str:
    """``"detected"`` or ``"confirmed"`` of an AS_TARGET_REPORT."""
    try:
        return _REPORT_NAMES[msg.kind]
    except KeyError:
        raise InputError(f"kind: must be one of {sorted(_REPORT_NAMES)}, got {msg.kind}") from None
