"""Helpers of the flying-system tests: start a program, talk to it, always stop it."""

from __future__ import annotations

import csv
import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from aerospline.app.fleet.clock import MissionClock
from aerospline.io.mavlink import Link

KEY = bytes.fromhex("5a" * 32)
GROUND_SYSID = 255
_MAIN = "import sys; from aerospline.cli import main; sys.exit(main(sys.argv[1:]))"


def free_port() -> int:
    """A UDP port on 127.0.0.1 that nothing holds now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_base(n_vehicles: int) -> int:
    """A random base port whose whole fleet layout (docs/flying-system.md) is free now."""
    from aerospline.app.fleet.supervisor import check_ports_free
    from aerospline.errors import InputError

    rng = random.Random(os.getpid() ^ int(time.time()))
    for _ in range(50):
        base = rng.randrange(20000, 60000, 100)
        try:
            check_ports_free(base, n_vehicles)
            return base
        except InputError:
            continue
    raise RuntimeError("no free port range")


def write_key(folder: Path) -> Path:
    path = folder / "test.key"
    path.write_text(KEY.hex() + "\n")
    os.chmod(path, 0o600)
    return path


class Program:
    """An ``aerospline`` subprocess in its own session; :meth:`stop` ends it (SIGTERM, then
    SIGKILL after ``grace_s``) and returns its exit code."""

    def __init__(self, args: list[str], *, cwd: Path) -> None:
        self.args = args
        self.proc = subprocess.Popen([sys.executable, "-c", _MAIN, *args],
                                     cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     start_new_session=True)

    def wait(self, timeout_s: float) -> int:
        """Wait for the program to end by itself (at most ``timeout_s``), then :meth:`stop`."""
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            pass
        return self.stop()

    def stop(self, grace_s: float = 10.0) -> int:
        if self.proc.stdout.closed:  # already stopped
            return self.proc.returncode
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(grace_s)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self.stdout, self.stderr = (p.read().decode() for p in (self.proc.stdout,
                                                                self.proc.stderr))
        self.proc.stdout.close()
        self.proc.stderr.close()
        return self.proc.returncode


class Client:
    """A signed test endpoint with the mission clock; every loop bounded in count and time."""

    def __init__(self, clock: MissionClock, peer: tuple[str, int], *, key: bytes = KEY,
                 system_id: int = GROUND_SYSID, component_id: int = 191) -> None:
        self.clock = clock
        self.link = Link("client", key=key, peers=[peer], system_id=system_id,
                         component_id=component_id)
        self.received: list = []

    def close(self) -> None:
        self.link.close()

    def pump(self, mission_s: float, *, send=None, rate_hz: float = 10.0,
             max_wall_s: float = 30.0, until=None) -> list:
        """Receive for ``mission_s`` mission seconds (at most ``max_wall_s`` wall seconds),
        calling ``send(link, t)`` at ``rate_hz`` of mission time; stop early when
        ``until(msgs)`` is true. Returns the messages received in this call."""
        got: list = []
        t_end = self.clock.now() + mission_s
        wall_end = time.monotonic() + max_wall_s
        period_wall = 1.0 / rate_hz / self.clock.time_scale
        next_send = time.monotonic()
        max_sends = int(mission_s * rate_hz) + 2
        sends = 0
        while self.clock.now() < t_end and time.monotonic() < wall_end:
            if send is not None and time.monotonic() >= next_send and sends < max_sends:
                send(self.link, self.clock.now())
                sends += 1
                next_send += period_wall
            got.extend(self.link.poll(min(period_wall, 0.02)))
            if until is not None and until(got):
                break
        self.received.extend(got)
        return got


def wait_for(client: Client, kind: str, *, max_wall_s: float = 30.0) -> list:
    """Pump until a message of ``kind`` arrives (bounded); the messages seen."""
    return client.pump(1e9, max_wall_s=max_wall_s,
                       until=lambda ms: any(m.get_type() == kind for m in ms))


def read_track(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [dict(r) for r in csv.DictReader(f)]
