"""A signed MAVLink 2 link over UDP, with per-link counters, artificial loss and outages.

One :class:`Link` owns one UDP socket bound to a local address and sends every packet to its
peers. With a mission key every outgoing packet carries MAVLink 2 signing (a 6-byte truncated
SHA-256 over the key, the packet and a 48-bit timestamp, with the link id), and every incoming
packet is checked before it is decoded:

- ``malformed``: not a whole MAVLink packet, bad checksum, or a message this dialect lacks;
- ``unsigned``: no signature (MAVLink 1 packets cannot carry one);
- ``bad_signature``: a signature that the mission key does not reproduce;
- ``replay``: a timestamp not newer than the last one accepted on the same stream (link id,
  system id, component id), or, on a stream not yet seen, more than a minute older than this
  link's clock (the rule of the MAVLink signing specification);
- ``outage``: received during an outage window of this link.

A rejected packet is counted by its reason and never returned to the caller. A link without a
key (``key=None``) sends and accepts plain packets (the telemetry stream to a ground-control
program). Artificial loss (probability ``loss`` per packet) and outage windows (mission-time
intervals during which nothing goes out or comes in) drop packets at this end; the receiver sees
them as gaps in the sequence numbers, counted as ``lost``.

Timestamps are in the units of the specification (10 microseconds since 2015-01-01 00:00 UTC),
taken from the wall clock and kept strictly increasing, so a restarted process continues past
what it sent before.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import os
import random
import secrets
import select
import socket
import struct
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from aerospline.errors import InputError
from aerospline.io.mavlink import generated as mavlink

#: Length of a mission key, bytes.
KEY_BYTES = 32
#: Name of the key file written in an output folder when none is given.
KEY_FILE_NAME = "mission.key"
#: Reasons a received packet is rejected, in the order they are checked.
REJECT_REASONS = ("malformed", "unsigned", "bad_signature", "replay", "outage")
#: Messages whose traffic a link counts apart (the target reports of docs/flying-system.md).
REPORT_MESSAGES = ("AS_TARGET_REPORT", "AS_REPORT_ACK")
_SIGNING_EPOCH_UNIX_S = 1420070400.0  # 2015-01-01 00:00:00 UTC
_NEW_STREAM_WINDOW = 6_000_000  # one minute in 10-microsecond units
_STX_V1, _STX_V2 = 0xFE, 0xFD
_IFLAG_SIGNED = 0x01
_SIG_LEN = 13
_HEADER_V2 = 10
_MAX_DATAGRAM = 65535


def signing_timestamp_now() -> int:
    """The current wall-clock time in signing units (10 us since 2015-01-01 UTC)."""
    return int((time.time() - _SIGNING_EPOCH_UNIX_S) * 100_000)


# -- keys ----------------------------------------------------------------------------------------

def load_key(path: str | os.PathLike) -> bytes:
    """The 32-byte mission key in ``path`` (64 hexadecimal digits, optional trailing newline).

    Raises
    ------
    InputError
        The file cannot be read or does not hold 64 hexadecimal digits.
    """
    try:
        text = Path(path).read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--key-file: must be a readable file of 64 hex digits, got {str(path)!r}"
                         f" ({exc.__class__.__name__})") from None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise InputError(f"--key-file: must hold {2 * KEY_BYTES} hex digits (a {KEY_BYTES}-byte "
                         f"key), got {len(text)} characters in {str(path)!r}")
    return key


def write_new_key(path: str | os.PathLike) -> bytes:
    """Write a fresh random key to ``path`` (created with mode 0600, never overwritten)."""
    key = secrets.token_bytes(KEY_BYTES)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(key.hex() + "\n")
    return key


def mission_key(key_file: str | os.PathLike | None, out_dir: str | os.PathLike) -> bytes:
    """The key of ``key_file``; without one, the key of ``out_dir``/mission.key, written fresh
    (mode 0600) when the folder has none."""
    if key_file is not None:
        return load_key(key_file)
    path = Path(out_dir) / KEY_FILE_NAME
    if path.exists():
        return load_key(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_new_key(path)


# -- addresses -----------------------------------------------------------------------------------

def parse_udp_address(text: str, field_name: str) -> tuple[str, int]:
    """``(host, port)`` of ``udp:HOST:PORT``; InputError naming ``field_name`` otherwise."""
    parts = text.split(":") if isinstance(text, str) else []
    if len(parts) == 3 and parts[0] == "udp" and parts[1] and parts[2].isdigit() and \
            0 < int(parts[2]) < 65536:
        return parts[1], int(parts[2])
    raise InputError(f"{field_name}: must be udp:HOST:PORT with a port in 1..65535, got {text!r}")


# -- counters ------------------------------------------------------------------------------------

@dataclass
class LinkCounters:
    """What one link did: packets and bytes sent and received, dropped at this end, lost on the
    way here (sequence gaps), rejected by reason."""

    name: str
    sent_packets: int = 0
    sent_bytes: int = 0
    dropped_loss: int = 0
    dropped_outage: int = 0
    received_packets: int = 0
    received_bytes: int = 0
    lost: int = 0
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REJECT_REASONS, 0))
    #: Target reports and their acks sent (not dropped) and accepted, by message name.
    reports: dict[str, dict[str, int]] = field(default_factory=lambda: {
        name: {"sent": 0, "received": 0} for name in REPORT_MESSAGES})

    def as_dict(self) -> dict:
        """Plain-JSON record (the value of one link in ``link.json``)."""
        return {"sent": {"packets": self.sent_packets, "bytes": self.sent_bytes},
                "dropped": {"loss": self.dropped_loss, "outage": self.dropped_outage},
                "received": {"packets": self.received_packets, "bytes": self.received_bytes},
                "lost": self.lost, "rejected": dict(self.rejected),
                "reports": {k: dict(v) for k, v in self.reports.items()}}


def write_link_json(path: str | os.PathLike, links: Iterable[Link | LinkCounters]) -> None:
    """Write ``{link name: counters}`` of ``links`` as JSON to ``path``."""
    out = {}
    for ln in links:
        c = ln.counters if isinstance(ln, Link) else ln
        out[c.name] = c.as_dict()
    Path(path).write_text(json.dumps(out, indent=2, sort_keys=True) + "\n", encoding="utf-8")


# -- the link ------------------------------------------------------------------------------------

def _split_packets(data: bytes) -> tuple[list[bytes], int]:
    """Whole MAVLink packets of one datagram and the count of bytes that form none."""
    out, i, junk = [], 0, 0
    n = len(data)
    while i < n:
        stx = data[i]
        if stx == _STX_V2 and i + 3 <= n:
            size = _HEADER_V2 + data[i + 1] + 2 + (_SIG_LEN if data[i + 2] & _IFLAG_SIGNED else 0)
        elif stx == _STX_V1 and i + 2 <= n:
            size = 6 + data[i + 1] + 2
        else:
            junk += n - i
            break
        if i + size > n:
            junk += n - i
            break
        out.append(data[i:i + size])
        i += size
    return out, junk


class Link:
    """One MAVLink 2 endpoint on UDP: signs what it sends, checks what it receives.

    Parameters
    ----------
    name : str
        Name of the link in the counters (``link.json``).
    local : (host, port)
        Address to bind; port 0 picks a free one (see :attr:`local_address`).
    peers : sequence of (host, port)
        Where every packet goes.
    key : bytes or None
        The 32-byte mission key; None: a plain (unsigned) link that accepts unsigned packets.
    system_id, component_id : int
        MAVLink source ids of the packets this end sends.
    link_id : int
        The signing link id (0..255) of this end.
    loss : float
        Probability in [0, 1] that a packet is dropped at this end (sending and receiving).
    outages : sequence of (start_s, end_s)
        Mission-time windows during which nothing goes out or comes in.
    clock : callable () -> float, optional
        Mission time, s; needed only with outages.
    seed : int or None
        Seed of the loss draws.
    learn_peers : bool
        Also send to the source address of every accepted packet (a server end, as an autopilot
        answers the companion that talks to it).
    receive_buffer_bytes : int, optional
        Socket receive buffer to ask for (SO_RCVBUF; the system caps it at
        ``net.core.rmem_max``): packets that come while the owner is busy wait there instead
        of being dropped. Default: the system's.
    """

    def __init__(self, name: str, *, local: tuple[str, int] = ("127.0.0.1", 0),
                 peers: Sequence[tuple[str, int]] = (), key: bytes | None,
                 system_id: int, component_id: int, link_id: int = 0, loss: float = 0.0,
                 outages: Sequence[tuple[float, float]] = (),
                 clock: Callable[[], float] | None = None, seed: int | None = None,
                 learn_peers: bool = False, receive_buffer_bytes: int | None = None) -> None:
        if key is not None and (not isinstance(key, bytes) or len(key) != KEY_BYTES):
            raise InputError(f"key: must be {KEY_BYTES} bytes, got "
                             f"{len(key) if isinstance(key, bytes) else type(key).__name__}")
        if not (isinstance(loss, (int, float)) and 0.0 <= loss <= 1.0):
            raise InputError(f"loss: must be a number in [0, 1], got {loss!r}")
        for a, b in outages:
            if not (math.isfinite(a) and math.isfinite(b) and a < b):
                raise InputError(f"outage: must be START<END mission seconds, got {a}-{b}")
        if outages and clock is None:
            raise InputError("clock: must be given with outage windows, got None")
        for fld, v, hi in (("system_id", system_id, 255), ("component_id", component_id, 255),
                           ("link_id", link_id, 255)):
            if not (isinstance(v, int) and 0 <= v <= hi):
                raise InputError(f"{fld}: must be an integer in [0, {hi}], got {v!r}")
        self.counters = LinkCounters(name)
        self.key = key
        self.loss = float(loss)
        self.outages = tuple((float(a), float(b)) for a, b in outages)
        self.clock = clock
        self.learn_peers = learn_peers
        self.peers: list[tuple[str, int]] = [(h, int(p)) for h, p in peers]
        self._rng = random.Random(seed)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if receive_buffer_bytes is not None:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, int(receive_buffer_bytes))
        try:
            self._sock.bind(local)
        except OSError as exc:
            self._sock.close()
            raise InputError(f"{name}: must bind a free UDP address, got "
                             f"{local[0]}:{local[1]} ({exc.strerror})") from None
        self._sock.setblocking(False)
        # the sender: signs with the key; the parser: never given the key, this class checks
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.link_id = link_id
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = signing_timestamp_now()
        self._stream_ts: dict[tuple[int, int, int], int] = {}
        self._last_seq: dict[tuple[int, int], int] = {}

    # -- plumbing ---------------------------------------------------------------------------
    @property
    def local_address(self) -> tuple[str, int]:
        """The bound ``(host, port)``."""
        return self._sock.getsockname()

    def fileno(self) -> int:
        return self._sock.fileno()

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _in_outage(self) -> bool:
        if not self.outages:
            return False
        t = self.clock()
        return any(a <= t < b for a, b in self.outages)

    # -- sending ----------------------------------------------------------------------------
    def pack(self, msg) -> bytes:
        """The wire bytes of ``msg`` (signed with the key), advancing the sequence number."""
        if self.key is not None:
            self.mav.signing.timestamp = max(self.mav.signing.timestamp,
                                             signing_timestamp_now())
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def send(self, msg) -> int:
        """Pack ``msg`` and send it to every peer; returns the number of peers it went to.

        A packet dropped by the artificial loss or an outage is counted and not sent; a peer
        that refuses (nothing listens there yet) is ignored, as UDP does.
        """
        n = self.send_bytes(self.pack(msg))
        name = msg.get_type()
        if n and name in REPORT_MESSAGES:
            self.counters.reports[name]["sent"] += 1
        return n

    def send_bytes(self, buf: bytes) -> int:
        """Send already packed bytes (e.g. a capture) to every peer, through loss and outages."""
        if self._in_outage():
            self.counters.dropped_outage += 1
            return 0
        if self.loss and self._rng.random() < self.loss:
            self.counters.dropped_loss += 1
            return 0
        n = 0
        for peer in self.peers:
            try:
                self._sock.sendto(buf, peer)
            except OSError:  # ECONNREFUSED from an earlier datagram, buffer full: UDP semantics
                continue
            n += 1
            self.counters.sent_packets += 1
            self.counters.sent_bytes += len(buf)
        return n

    # -- receiving --------------------------------------------------------------------------
    def poll(self, timeout_s: float = 0.0, max_datagrams: int = 1000) -> list:
        """Every accepted message waiting on the socket (waiting up to ``timeout_s`` for the
        first), at most ``max_datagrams`` datagrams read. Each message has the sender's address
        as ``msg.source_address``."""
        out = []
        if timeout_s > 0:
            ready, _, _ = select.select([self._sock], [], [], timeout_s)
            if not ready:
                return out
        for _ in range(max_datagrams):
            try:
                data, addr = self._sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ECONNREFUSED reported for an earlier send
                continue
            out.extend(self.accept_datagram(data, addr))
        return out

    def accept_datagram(self, data: bytes, addr=None) -> list:
        """Check and decode the packets of one datagram; the accepted messages."""
        packets, junk = _split_packets(data)
        c = self.counters
        if junk:
            c.rejected["malformed"] += 1
        out = []
        for pkt in packets:
            reason = self._check(pkt)
            if reason is None:
                try:
                    msg = self._parser.decode(bytearray(pkt))
                except Exception:  # noqa: BLE001 - pymavlink raises MAVError, struct.error, ...
                    msg = None
                if msg is None or msg.get_type() == "BAD_DATA":
                    reason = "malformed"
            if reason is None and self._in_outage():
                reason = "outage"
            if reason is None and self.loss and self._rng.random() < self.loss:
                c.dropped_loss += 1
                continue
            if reason is not None:
                c.rejected[reason] += 1
                continue
            self._accept_stream(pkt)
            self._count_seq(msg)
            c.received_packets += 1
            c.received_bytes += len(pkt)
            msg.source_address = addr
            if msg.get_type() in REPORT_MESSAGES:
                c.reports[msg.get_type()]["received"] += 1
            if self.learn_peers and addr is not None and addr not in self.peers:
                self.peers.append(addr)
            out.append(msg)
        return out

    def _check(self, pkt: bytes) -> str | None:
        """Why ``pkt`` is refused (None: it may be decoded)."""
        if self.key is None:
            return None
        if pkt[0] != _STX_V2 or not pkt[2] & _IFLAG_SIGNED:
            return "unsigned"
        sig = pkt[-6:]
        expect = hashlib.sha256(self.key + pkt[:-6]).digest()[:6]
        if not hmac.compare_digest(sig, expect):
            return "bad_signature"
        link_id = pkt[-_SIG_LEN]
        tlow, thigh = struct.unpack("<IH", pkt[-12:-6])
        ts = tlow + (thigh << 32)
        stream = (link_id, pkt[5], pkt[6])
        last = self._stream_ts.get(stream)
        if last is not None:
            if ts <= last:
                return "replay"
        elif ts + _NEW_STREAM_WINDOW < signing_timestamp_now():
            return "replay"
        return None

    def _accept_stream(self, pkt: bytes) -> None:
        if self.key is None:
            return
        tlow, thigh = struct.unpack("<IH", pkt[-12:-6])
        self._stream_ts[(pkt[-_SIG_LEN], pkt[5], pkt[6])] = tlow + (thigh << 32)

    def _count_seq(self, msg) -> None:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        seq = msg.get_seq()
        last = self._last_seq.get(src)
        if last is not None:
            gap = (seq - last - 1) % 256
            if gap < 128:  # a larger "gap" is a reordered or duplicated packet, not a loss
                self.counters.lost += gap
        self._last_seq[src] = seq
