"""The AS_TRAJECTORY_PIECE frame on the wire, checked against the MAVLink 2 specification.

The expected bytes are built here from the closed form of the specification, not from our
encoder: the message definition is read from the dialect XML (field types, names, wire order),
the payload is packed with :mod:`struct`, the checksum is CRC-16/MCRF4XX (X.25) written below
with the message's CRC_EXTRA computed from the same XML, and the signature is the first 6 bytes
of SHA-256 over key + header + payload + checksum + link id + timestamp (:mod:`hashlib`).
Our encoder (``piece_message`` + ``Link.pack``) must produce exactly those bytes, and the
pymavlink-generated parser (with the key, so it checks the signature) must decode them.
"""

from __future__ import annotations

import hashlib
import struct
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from aerospline.io.mavlink import Link, piece_message
from aerospline.io.mavlink import generated as mavlink
from aerospline.io.mavlink.generate import XML_PATH
from aerospline.spline import SplinePiece, clamped_uniform_knots

KEY = bytes(range(32))
SYSTEM_ID, COMPONENT_ID, LINK_ID = 7, 191, 3
#: A signing timestamp (10 us units) later than any wall clock this test meets, so the link
#: keeps it instead of taking the current time.
TIMESTAMP = 2**47 - 1000

# base type -> (struct code, size in bytes) of the MAVLink XML types
_TYPES = {"double": ("d", 8), "float": ("f", 4), "uint64_t": ("Q", 8), "int64_t": ("q", 8),
          "uint32_t": ("I", 4), "int32_t": ("i", 4), "uint16_t": ("H", 2), "int16_t": ("h", 2),
          "uint8_t": ("B", 1), "int8_t": ("b", 1), "char": ("c", 1)}


def crc16_mcrf4xx(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX (the MAVLink "X.25" checksum): poly 0x1021 reflected (0x8408),
    init 0xFFFF, no final XOR; written bit by bit from the definition."""
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
    return crc


def test_crc_matches_the_catalogue_check_value():
    """CRC-16/MCRF4XX of b"123456789" is 0x6F91 (the CRC catalogue's check value)."""
    assert crc16_mcrf4xx(b"123456789") == 0x6F91


def message_definition(name: str) -> tuple[int, list, list]:
    """(msgid, base fields in wire order, extension fields in wire order), each field as
    (type, name, array length), from the dialect XML.

    Wire order: base fields sorted by the size of their base type, largest first, stable (the
    MAVLink serialisation rule); the extension fields follow, unsorted, and do not enter
    CRC_EXTRA.
    """
    root = ET.parse(XML_PATH).getroot()
    (msg,) = [m for m in root.iter("message") if m.get("name") == name]
    fields, ext, in_ext = [], [], False
    for f in msg:
        if f.tag == "extensions":
            in_ext = True
            continue
        if f.tag != "field":
            continue
        t = f.get("type")
        n = 0
        if "[" in t:
            t, n = t[:-1].split("[")
            n = int(n)
        (ext if in_ext else fields).append((t, f.get("name"), n))
    fields.sort(key=lambda f: -_TYPES[f[0]][1])  # sorted() is stable
    return int(msg.get("id")), fields, ext


def crc_extra(name: str, fields) -> int:
    """CRC_EXTRA of a message: CRC over "NAME " then "type name " (+ array length byte) of
    each field in wire order, folded to 8 bits."""
    crc = crc16_mcrf4xx(f"{name} ".encode())
    for t, n, length in fields:
        crc = crc16_mcrf4xx(f"{t} {n} ".encode(), crc)
        if length:
            crc = crc16_mcrf4xx(bytes([length]), crc)
    return (crc & 0xFF) ^ (crc >> 8)


def expected_frame(values: dict, *, seq: int, timestamp: int) -> bytes:
    """The signed MAVLink 2 frame of AS_TRAJECTORY_PIECE with ``values``, in closed form."""
    msgid, fields, ext = message_definition("AS_TRAJECTORY_PIECE")
    fmt = "<" + "".join(f"{length or ''}{_TYPES[t][0]}" for t, _, length in fields + ext)
    args = []
    for _, n, length in fields + ext:
        args.extend(values[n] if length else [values[n]])
    payload = struct.pack(fmt, *args)
    payload = payload.rstrip(b"\0") or b"\0"  # MAVLink 2 drops trailing zero bytes
    header = struct.pack("<BBBBBBB", 0xFD, len(payload), 0x01, 0x00, seq, SYSTEM_ID,
                         COMPONENT_ID) + msgid.to_bytes(3, "little")
    crc = crc16_mcrf4xx(header[1:] + payload + bytes([crc_extra("AS_TRAJECTORY_PIECE",
                                                                fields)]))
    body = header + payload + struct.pack("<H", crc)
    tail = bytes([LINK_ID]) + timestamp.to_bytes(6, "little")
    signature = hashlib.sha256(KEY + body + tail).digest()[:6]
    return body + tail + signature


def test_crc_extra_of_the_dialect():
    """The CRC_EXTRA computed from the XML is the one the generated module carries."""
    _, fields, ext = message_definition("AS_TRAJECTORY_PIECE")
    assert [n for _, n, _ in ext] == ["confirm_target"]
    assert crc_extra("AS_TRAJECTORY_PIECE", fields) == \
        mavlink.MAVLink_as_trajectory_piece_message.crc_extra


def _piece() -> tuple[SplinePiece, list[int]]:
    """A fixed 12-point piece on whole centimetres, and its control points in cm (N, E, ...)."""
    s = np.linspace(0.0, 1100.0, 12)
    ctrl = np.round(np.c_[2000.0 + 0.4 * s + 60.0 * np.sin(s / 180.0), -1500.0 + 0.9 * s], 2)
    cm = [int(round(v * 100)) for v in ctrl.reshape(-1)]
    return SplinePiece(4, clamped_uniform_knots(4, 12), ctrl), cm


CASES = {
    # an orbit piece that ends its trajectory: no trailing zero byte
    "last-orbit": dict(vehicle=3, phase=2, segment_index=17, start_time_s=120.25,
                       speed_mps=22.0, leg_kind="orbit", last=True),
    # a search piece, phase 0: leg kind and flags are zero and dropped from the payload
    "search": dict(vehicle=1, phase=0, segment_index=0, start_time_s=0.5, speed_mps=17.5,
                   leg_kind="search", last=False),
    # the piece that ends a confirmation orbit of target 2: the extension field on the wire
    "confirm": dict(vehicle=0, phase=4, segment_index=9, start_time_s=300.0, speed_mps=20.0,
                    leg_kind="orbit", last=False, confirm_target=2),
}
_LEG = {"search": 0, "orbit": 1, "home": 2}


@pytest.fixture
def link():
    lk = Link("frame-test", key=KEY, system_id=SYSTEM_ID, component_id=COMPONENT_ID,
              link_id=LINK_ID)
    lk.mav.signing.timestamp = TIMESTAMP
    yield lk
    lk.close()


@pytest.mark.parametrize("case", sorted(CASES))
def test_encoder_writes_the_closed_form_frame(link, case):
    """Our encoder's bytes equal the frame built from the specification, frame after frame
    (sequence number and signing timestamp advance by one)."""
    piece, cm = _piece()
    kw = CASES[case]
    values = dict(start_time=kw["start_time_s"], speed=kw["speed_mps"],
                  segment_index=kw["segment_index"], control_points=cm, vehicle=kw["vehicle"],
                  phase=kw["phase"], leg_kind=_LEG[kw["leg_kind"]], flags=int(kw["last"]),
                  confirm_target=kw.get("confirm_target", -1) + 1)
    for k in range(2):
        frame = link.pack(piece_message(piece, **kw))
        assert frame == expected_frame(values, seq=k, timestamp=TIMESTAMP + k)
    if case == "search":
        assert len(frame) < 10 + 118 + 2 + 13  # the trailing zeros were dropped


@pytest.mark.parametrize("case", sorted(CASES))
def test_pymavlink_parser_decodes_the_frame(case):
    """pymavlink's generated parser, holding the key, accepts the closed-form frame (the
    signature checks) and reads back every field; one flipped signature bit is refused."""
    piece, cm = _piece()
    kw = CASES[case]
    values = dict(start_time=kw["start_time_s"], speed=kw["speed_mps"],
                  segment_index=kw["segment_index"], control_points=cm, vehicle=kw["vehicle"],
                  phase=kw["phase"], leg_kind=_LEG[kw["leg_kind"]], flags=int(kw["last"]),
                  confirm_target=kw.get("confirm_target", -1) + 1)
    frame = expected_frame(values, seq=5, timestamp=TIMESTAMP)

    def parser():
        p = mavlink.MAVLink(None)
        p.signing.secret_key = KEY
        return p

    (msg,) = parser().parse_buffer(frame)
    assert msg.get_type() == "AS_TRAJECTORY_PIECE"
    assert msg.get_signed() and msg.get_link_id() == LINK_ID
    assert (msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq()) == \
        (SYSTEM_ID, COMPONENT_ID, 5)
    for name, v in values.items():
        assert getattr(msg, name) == (list(v) if isinstance(v, list) else v), name
    bad = bytearray(frame)
    bad[-1] ^= 0x01
    p = parser()
    with pytest.raises(mavlink.MAVError, match="Invalid signature"):
        p.parse_buffer(bytes(bad))
    assert p.signing.badsig_count == 1
