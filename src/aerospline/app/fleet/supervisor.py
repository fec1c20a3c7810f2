"""``aerospline fleet``: the ground station plus, per aircraft, an autopilot and a companion.

The supervisor starts every aircraft's two programs as separate processes on this machine
(``aerospline autopilot|onboard ...`` run by this Python, loopback UDP, each in its own
process group and with the parent-death signal set, so none outlives the supervisor), runs the
ground station in its own process (:class:`~aerospline.app.fleet.ground.LinkFleet` under
:func:`aerospline.mission.manager.run_mission`), watches the children while the mission runs,
kills a companion with SIGKILL at a mission time on request (``--kill VEHICLE@T``) and starts it
again at once, and ends every child when the mission ends, on Ctrl-C, SIGTERM or an error.

Ports, for base P and vehicle index i (n vehicles):

========================  ==============================================
P + 10 i                  autopilot of vehicle i: companion link (signed)
P + 10 i + 1              companion of vehicle i: ground link
P + 10 i + 2              companion of vehicle i: team link
P + 10 i + 3              ground station: link to companion i
P + 10 i + 4              ground station: telemetry of autopilot i
P + 10 n                  ground station: team link (coordination states)
========================  ==============================================
"""

from __future__ import annotations

import atexit
import contextlib
import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from aerospline.app.fleet.clock import MissionClock
from aerospline.errors import InputError

HOST = "127.0.0.1"
_MAIN = "import sys; from aerospline.cli import main; sys.exit(main(sys.argv[1:]))"


@dataclass(frozen=True)
class FleetSetup:
    """Everything ``aerospline fleet`` needs, already checked."""

    mission: object
    mission_path: str | None
    out_dir: Path
    key_file: Path
    time_scale: float = 20.0
    seed: int = 0
    base_port: int = 14600
    gcs: tuple[str, int] | None = ("127.0.0.1", 14550)
    loss: float = 0.0
    kills: tuple[tuple[str, float], ...] = ()
    aircraft: str = "model"
    startup_s: float = 12.0
    dt_s: float = 0.1
    outages: tuple[tuple[float, float], ...] = ()  # of every link, mission s


def ports(base: int, i: int) -> dict:
    """The default ports of vehicle ``i`` (module docs)."""
    b = base + 10 * i
    return {"autopilot": b, "companion_ground": b + 1, "companion_team": b + 2,
            "ground_companion": b + 3, "ground_autopilot": b + 4}


def check_ports_free(base: int, n: int) -> None:
    """InputError naming ``--base-port`` when a port of the layout is taken."""
    wanted = [p for i in range(n) for p in ports(base, i).values()] + [base + 10 * n]
    for p in wanted:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind((HOST, p))
        except OSError:
            raise InputError(f"--base-port: must leave UDP ports {base}..{base + 10 * n} on "
                             f"{HOST} free, got {p} in use") from None
        finally:
            s.close()


def _set_pdeathsig() -> None:  # pragma: no cover - runs in the child
    """The child gets SIGKILL when the supervisor dies, however it dies (Linux)."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


@dataclass
class _Child:
    name: str
    argv: list
    proc: subprocess.Popen | None = None
    log: object | None = None
    starts: int = 0


@dataclass
class Supervisor:
    """Starts, watches and ends the aircraft's processes (see the module docs)."""

    setup: FleetSetup
    clock: MissionClock | None = None
    children: dict = field(default_factory=dict)
    kills_done: list = field(default_factory=list)
    _pending_kills: list = field(default_factory=list)
    _closed: bool = False

    def argv(self, kind: str, i: int, vid: str) -> list:
        s = self.setup
        n = len(s.mission.vehicles)
        pp = ports(s.base_port, i)
        common = ["--vehicle", vid, "--time-scale", repr(s.time_scale), "--epoch",
                  repr(self.clock.epoch_unix_s), "--key-file", str(s.key_file), "-o",
                  str(s.out_dir / "processes"), "--loss", repr(s.loss), "--seed", str(s.seed),
                  *[x for a, b in s.outages for x in ("--outage", f"{a!r}-{b!r}")]]
        mission = [] if s.mission_path is None else [s.mission_path]
        if kind == "autopilot":
            gcs = ["--no-gcs"] if s.gcs is None else ["--gcs", f"udp:{s.gcs[0]}:{s.gcs[1]}"]
            return [*mission, *common, "--listen", f"udp:{HOST}:{pp['autopilot']}",
                    "--aircraft", s.aircraft, *gcs]
        peers = [f"udp:{HOST}:{ports(s.base_port, j)['companion_team']}" for j in range(n)
                 if j != i] + [f"udp:{HOST}:{s.base_port + 10 * n}"]
        return [*mission, *common, "--autopilot", f"udp:{HOST}:{pp['autopilot']}",
                "--listen", f"udp:{HOST}:{pp['companion_ground']}",
                "--ground", f"udp:{HOST}:{pp['ground_companion']}",
                "--team", f"udp:{HOST}:{pp['companion_team']}",
                *[x for p in peers for x in ("--peer", p)]]

    def start(self) -> MissionClock:
        """Start every child; the mission epoch is ``startup_s`` wall seconds from now."""
        s = self.setup
        (s.out_dir / "processes").mkdir(parents=True, exist_ok=True)
        self.clock = MissionClock(time.time() + s.startup_s, s.time_scale)
        self._pending_kills = sorted(s.kills, key=lambda k: k[1])
        atexit.register(self.close)
        for i, v in enumerate(s.mission.vehicles):
            for kind in ("autopilot", "onboard"):
                c = _Child(f"{v.id}:{kind}", [sys.executable, "-c", _MAIN, kind,
                                             *self.argv(kind, i, v.id)])
                self.children[c.name] = c
                self._spawn(c)
        return self.clock

    def _spawn(self, c: _Child) -> None:
        if c.log is None:
            c.log = open(self.setup.out_dir / "processes" /  # noqa: SIM115
                         f"{c.name.replace(':', '_')}.log", "ab")
        c.proc = subprocess.Popen(c.argv, stdin=subprocess.DEVNULL, stdout=c.log,
                                  stderr=subprocess.STDOUT, start_new_session=True,
                                  preexec_fn=_set_pdeathsig)
        c.starts += 1

    def watch(self) -> None:
        """Called while the mission runs: kills due, children that died unasked."""
        if self._closed:
            return
        t = self.clock.now()
        while self._pending_kills and t >= self._pending_kills[0][1]:
            vid, t_kill = self._pending_kills.pop(0)
            c = self.children[f"{vid}:onboard"]
            with contextlib.suppress(ProcessLookupError):
                os.killpg(c.proc.pid, signal.SIGKILL)
            c.proc.wait(timeout=5)
            wall_kill = time.time()
            self._spawn(c)
            self.kills_done.append({"vehicle": vid, "asked_s": t_kill,
                                    "killed_s": round(self.clock.now(), 3),
                                    "killed_unix_s": wall_kill})
        for c in self.children.values():
            if c.proc.poll() is not None and c.starts < 3:
                self._spawn(c)  # died unasked: start again (at most twice)

    def close(self) -> None:
        """End every child: SIGTERM to its group, SIGKILL after 5 s."""
        if self._closed:
            return
        self._closed = True
        for c in self.children.values():
            if c.proc is not None and c.proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(c.proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + 5.0
        for c in self.children.values():
            if c.proc is None:
                continue
            try:
                c.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(c.proc.pid, signal.SIGKILL)
                c.proc.wait(timeout=5)
            if c.log is not None:
                c.log.close()
        with contextlib.suppress(Exception):
            atexit.unregister(self.close)

    def pids(self) -> list[int]:
        return [c.proc.pid for c in self.children.values() if c.proc is not None]


def restart_gaps(out_dir: Path, kills: list, clock: MissionClock, requests: list) -> list:
    """Per kill: the gap from the kill to the first guided row after the autopilot's loiter
    (mission and wall seconds), and when the ground answered the new companion."""
    out = []
    for k in kills:
        vid, t_kill = k["vehicle"], k["killed_s"]
        t_back = math.nan
        loitered = False
        path = out_dir / "processes" / f"{vid}_autopilot.csv"
        if path.is_file():
            with open(path, newline="", encoding="utf-8") as f:
                for row in csv.DictReader(f):
                    t = float(row["time_s"])
                    if t < t_kill:
                        continue
                    if row["mode"] == "loiter":
                        loitered = True
                    elif loitered:
                        t_back = t
                        break
        ans = [r for r in requests if r["vehicle"] == vid and r["wall_unix_s"] >
               k["killed_unix_s"]]
        gap = t_back - t_kill
        out.append({"vehicle": vid, "killed_s": t_kill, "autopilot_loitered": loitered,
                    "guided_again_s": None if math.isnan(t_back) else round(t_back, 2),
                    "gap_mission_s": None if math.isnan(gap) else round(gap, 2),
                    "gap_wall_s": None if math.isnan(gap) else round(gap / clock.time_scale, 2),
                    "pieces_requested_s": ans[0]["answered_mission_s"] if ans else None,
                    "request_wall_s": round(ans[0]["wall_unix_s"] - k["killed_unix_s"], 2)
                    if ans else None})
    return out


def children_reports(out_dir: Path, ids) -> dict:
    """The companions' and autopilots' own summaries (lateness, counters)."""
    rep = {}
    for vid in ids:
        p = out_dir / "processes" / f"{vid}_onboard.json"
        q = out_dir / "processes" / f"{vid}_autopilot_link.json"
        rep[vid] = {"onboard": json.loads(p.read_text()) if p.is_file() else None,
                    "autopilot_links": json.loads(q.read_text()) if q.is_file() else None}
    return rep


def run_fleet(setup: FleetSetup, *, progress=None) -> dict:
    """Fly the mission with the ground station in this process and the aircraft's programs as
    children; writes the run folder's files into ``setup.out_dir``; returns the summary."""
    from aerospline.app.fleet.ground import (
        LinkFleet,
        default_vehicle_links,
        fly,
        write_ground_outputs,
    )
    from aerospline.io.mavlink import load_key

    s = setup
    ids = [v.id for v in s.mission.vehicles]
    check_ports_free(s.base_port, len(ids))
    key = load_key(s.key_file)
    sup = Supervisor(s)
    handlers = {}

    def _term(signum, _frame):
        raise KeyboardInterrupt(f"signal {signum}")

    def _own_handlers():  # the compiler installs its own on first use: put ours back
        for sig in (signal.SIGTERM, signal.SIGINT):
            if signal.getsignal(sig) is not _term:
                handlers.setdefault(sig, signal.getsignal(sig))
                signal.signal(sig, _term)

    def idle():
        _own_handlers()
        sup.watch()

    fleet = None
    try:
        # the planner's imports and kernels before the clock runs: the first plan must be
        # ready by mission time 0 (--startup after the start), and on a loaded machine the
        # loading alone took most of that window (the first orders went out 40 mission s late)
        import aerospline.mission.planner  # noqa: F401
        from aerospline.mission.manager import warm_planner

        warm_planner()
        _own_handlers()
        clock = sup.start()
        vehicles = dict(zip(ids, default_vehicle_links(len(ids), s.base_port, HOST),
                            strict=True))
        fleet = LinkFleet(s.mission, clock=clock, key=key, vehicles=vehicles,
                          team_listen=(HOST, s.base_port + 10 * len(ids)), dt_s=s.dt_s,
                          loss=s.loss, outages=s.outages, seed=s.seed, idle=idle)
        wall0 = time.time()
        result = fly(s.mission, fleet, seed=s.seed, dt_s=s.dt_s, progress=progress)
        mission_end_s = clock.now()
        wall_s = time.time() - wall0
    finally:
        sup.close()
        if fleet is not None:
            fleet.close()
        for sig, h in handlers.items():
            with contextlib.suppress(Exception):
                signal.signal(sig, h)
    import resource

    cpu = resource.getrusage(resource.RUSAGE_CHILDREN)  # every child, all ended and waited for
    reports = children_reports(s.out_dir, ids)
    links = {}
    for r in reports.values():
        if r["autopilot_links"]:
            links.update(r["autopilot_links"])
        if r["onboard"]:
            links.update(r["onboard"]["links"])
    summary = write_ground_outputs(result, fleet, s.out_dir, more_links=links)
    gaps = restart_gaps(s.out_dir, sup.kills_done, clock, fleet.requests)
    onboard = {vid: r["onboard"] for vid, r in reports.items()}
    link_all = json.loads((s.out_dir / "link.json").read_text())
    summary["fleet"] = {
        "time_scale": s.time_scale, "base_port": s.base_port, "loss": s.loss,
        "outages": [list(w) for w in s.outages],
        "mission_end_s": round(mission_end_s, 2), "wall_s": round(wall_s, 2),
        "children_cpu_s": round(cpu.ru_utime + cpu.ru_stime, 2),
        "restarts": gaps, "ground": dict(fleet.counts), "dispatches": fleet.dispatches,
        "lost": {k: round(v, 2) for k, v in fleet.lost.items()},
        "companions": {vid: None if o is None else
                       {k: o[k] for k in ("ticks", "late_ticks", "late_max_s", "tick_hz",
                                          "pieces_accepted", "retasks", "states_heard",
                                          "reports", "report_sends", "reports_acked",
                                          "reports_given_up") if k in o}
                       for vid, o in onboard.items()},
        "rejected": {name: c.get("rejected", {}) for name, c in link_all.items()},
    }
    (s.out_dir / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary
