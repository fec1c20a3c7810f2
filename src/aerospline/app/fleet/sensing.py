"""The companion's sensor and its target reports (``aerospline onboard``).

The sensor model is the one of ``aerospline run`` (:mod:`aerospline.mission.sensing`, Sec. 2): a
disc of the vehicle's ``footprint_radius_m`` about the aircraft, a look when a target's true
location (from the mission file) enters it (or every ``look_interval_s`` while inside), each look
a detection with the sensor's ``detection_probability``. It runs on the positions the companion's
own autopilot reports (LOCAL_POSITION_NED, stamped with mission time).

Detection draws are seeded per vehicle from the mission seed: look number n (0 first) of the
vehicle of index i at target j detects when ``numpy.random.default_rng([seed, i, j, n]).random()``
is below the detection probability. A draw depends on nothing else (not on the other vehicles,
the other targets or when the process started), so a restarted companion draws what the first
one would have drawn.

Every detection and every confirmation (the virtual target passing the end of the piece the
ground marked with the orbit's target, :class:`~aerospline.io.mavlink.WirePiece`
``confirm_target``) becomes one AS_TARGET_REPORT with a report id unique to the vehicle in this
mission. It is sent at once, signed, and again every :data:`RESEND_WALL_S` wall seconds until the
ground's AS_REPORT_ACK for its id comes: at most :data:`MAX_SENDS` times and for at most
:data:`GIVE_UP_WALL_S` wall seconds (at 30 % loss each way one send in two gets through and is
acknowledged, so 40 sends all fail with probability 0.51^40, about 2e-12).

The sensor's state (report ids used, reports not yet acknowledged, looks made per target, whether
each target was inside the footprint at the last position, confirmations reported) is written to
``<vehicle>_reports.json`` in the output folder before a report is first sent, and whenever it
changes. A companion started again in the same mission (same epoch, seed and vehicle: after a
SIGKILL) loads it: it re-sends what was not acknowledged, never reports a look or a confirmation
twice under a new id, and the ground drops a report id it has seen (an ack lost, a re-send) after
acknowledging it again.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aerospline.io.mavlink import target_report_message
from aerospline.mission.sensing import footprint_looks, inside_footprint

__all__ = ["GIVE_UP_WALL_S", "MAX_SENDS", "RESEND_WALL_S", "OnboardSensor", "SensorSetup",
           "detection_draw"]

#: Wall seconds between sends of a report not yet acknowledged.
RESEND_WALL_S = 0.25
#: Most sends of one report.
MAX_SENDS = 40
#: A report unacknowledged this many wall seconds after its first send is given up.
GIVE_UP_WALL_S = 20.0
_REPORT_ID_MAX = 0xFFFF


@dataclass(frozen=True)
class SensorSetup:
    """The vehicle's sensor and the mission's truth, as ``aerospline run`` senses them.

    Parameters
    ----------
    seed : int
        The mission seed (detection draws, module docs).
    vehicle_index : int
    footprint_radius_m : float
    detection_probability : float
    true_locations_ne_m : tuple of (float, float) or None
        Per target of the mission (None: the target is not there).
    locations_ne_m : tuple of tuple of tuple of (float, float)
        Per target, its probable locations, each as its points (one, or a traverse's); the
        report names the location nearest the aircraft.
    look_interval_s : float or None
        None: one look per pass (``aerospline run``'s default); else a look every this many
        seconds while inside.
    """

    seed: int
    vehicle_index: int
    footprint_radius_m: float
    detection_probability: float
    true_locations_ne_m: tuple
    locations_ne_m: tuple
    look_interval_s: float | None = None

    @classmethod
    def of_mission(cls, mission, vehicle_index: int, seed: int) -> SensorSetup:
        """The sensor of vehicle ``vehicle_index`` of ``mission``."""
        v = mission.vehicles[vehicle_index]
        truth = tuple(None if t.true_location_ne_m is None else
                      (float(t.true_location_ne_m[0]), float(t.true_location_ne_m[1]))
                      for t in mission.targets)
        locs = tuple(tuple(tuple((float(p[0]), float(p[1])) for p in loc.path_ne_m)
                           for loc in t.locations) for t in mission.targets)
        return cls(int(seed), int(vehicle_index), float(v.sensor.footprint_radius_m),
                   float(v.sensor.detection_probability), truth, locs)


def detection_draw(seed: int, vehicle_index: int, target_index: int, look: int) -> float:
    """The uniform draw in [0, 1) of look number ``look`` of a vehicle at a target."""
    return float(np.random.default_rng([int(seed), int(vehicle_index), int(target_index),
                                        int(look)]).random())


class OnboardSensor:
    """Sensing, reports and their resends for one companion (module docs).

    Parameters
    ----------
    setup : SensorSetup
    state_path : Path
        Where the state is kept (``<vehicle>_reports.json``).
    mission_key : tuple
        What identifies the mission run (epoch, seed, vehicle): a state file of another run is
        not loaded.
    send : callable(message) -> None
        Sends one AS_TARGET_REPORT to the ground (signed, through the link's loss).
    wall : callable () -> float
        Wall clock for the resends (monotonic seconds).
    """

    def __init__(self, setup: SensorSetup, state_path: Path, mission_key: tuple, *,
                 send: Callable[[object], None], wall: Callable[[], float] = time.monotonic
                 ) -> None:
        self.setup, self.path, self.key = setup, Path(state_path), list(mission_key)
        self.send, self.wall = send, wall
        n = len(setup.true_locations_ne_m)
        self.next_id = 1
        self.looks = [0] * n
        self.inside = [False] * n
        self.next_look_s = [0.0] * n
        self.last_time_s = -math.inf
        self.confirmed: set[tuple[int, int]] = set()  # (target, phase)
        self.outbox: dict[int, dict] = {}  # report id -> report and its sends
        self._timers: dict[int, list] = {}  # report id -> [first send wall, next send wall]
        self._buf: list[tuple[float, float, float]] = []
        self.counts = {"looks": 0, "reports": 0, "report_sends": 0, "reports_acked": 0,
                       "reports_given_up": 0, "reports_restored": 0}
        self._load()

    # -- state ------------------------------------------------------------------------------
    def _load(self) -> None:
        try:
            st = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return
        if st.get("mission") != self.key:
            return  # another mission's (or another run's) file
        self.next_id = int(st["next_id"])
        self.looks = [int(x) for x in st["looks"]]
        self.inside = [bool(x) for x in st["inside"]]
        self.next_look_s = [float(x) for x in st["next_look_s"]]
        self.last_time_s = float(st["last_time_s"])
        self.confirmed = {(int(a), int(b)) for a, b in st["confirmed"]}
        self.outbox = {int(r["id"]): r for r in st["outbox"]}
        now = self.wall()
        for rid in self.outbox:
            self._timers[rid] = [now, now]  # re-sent at once, within a fresh time bound
        self.counts["reports_restored"] = len(self.outbox)

    def _save(self) -> None:
        st = {"mission": self.key, "next_id": self.next_id, "looks": self.looks,
              "inside": self.inside, "next_look_s": self.next_look_s,
              "last_time_s": self.last_time_s if math.isfinite(self.last_time_s) else -1e300,
              "confirmed": sorted(self.confirmed), "outbox": list(self.outbox.values())}
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(json.dumps(st) + "\n", encoding="utf-8")
        os.replace(tmp, self.path)  # never half a file, even when killed here

    # -- sensing ----------------------------------------------------------------------------
    def position(self, time_s: float, north_m: float, east_m: float) -> None:
        """A position report of the autopilot (mission time, local frame)."""
        if time_s > self.last_time_s:
            self._buf.append((float(time_s), float(north_m), float(east_m)))

    def sense(self) -> list[int]:
        """Run the looks over the positions since the last call; the ids of new reports."""
        buf = [b for b in self._buf if b[0] > self.last_time_s]
        self._buf = []
        if not buf:
            return []
        s = self.setup
        arr = np.asarray(buf)
        t, pos = arr[:, 0], arr[:, 1:]
        new, changed = [], False
        for j, truth in enumerate(s.true_locations_ne_m):
            if truth is None:
                continue
            _d, inside = inside_footprint(pos, np.asarray(truth), s.footprint_radius_m)
            ks = footprint_looks(t, inside, inside_before=self.inside[j],
                                 look_interval_s=s.look_interval_s,
                                 next_look_s=self.next_look_s[j])
            for k in ks:
                n = self.looks[j]
                self.looks[j] += 1
                self.counts["looks"] += 1
                changed = True
                if s.look_interval_s is not None:
                    self.next_look_s[j] = float(t[k]) + s.look_interval_s
                if detection_draw(s.seed, s.vehicle_index, j, n) < s.detection_probability:
                    new.append(self._report("detected", j, float(t[k]), pos[k], save=False))
            if bool(inside[-1]) != self.inside[j]:
                self.inside[j] = bool(inside[-1])
                changed = True
        self.last_time_s = float(t[-1])
        if changed:
            self._save()
        for rid in new:
            self._send(rid)
        return new

    def confirm(self, target_index: int, phase: int, time_s: float, pos_ne_m) -> int | None:
        """The end of the confirmation orbit about ``target_index`` was passed in ``phase``: the
        id of the new report (None: already reported)."""
        key = (int(target_index), int(phase))
        if key in self.confirmed:
            return None
        self.confirmed.add(key)
        rid = self._report("confirmed", int(target_index), float(time_s), pos_ne_m, save=True)
        self._send(rid)
        return rid

    def _report(self, kind: str, j: int, t: float, pos, *, save: bool) -> int:
        rid = self.next_id
        self.next_id = rid % _REPORT_ID_MAX + 1
        p = np.asarray(pos, dtype=float)
        dist = [min(math.hypot(q[0] - p[0], q[1] - p[1]) for q in loc)
                for loc in self.setup.locations_ne_m[j]]
        loc = int(np.argmin(dist)) if dist else 0
        self.outbox[rid] = {"id": rid, "kind": kind, "target": j, "location": loc,
                            "time_s": t, "north_m": float(pos[0]), "east_m": float(pos[1]),
                            "sends": 0}
        now = self.wall()
        self._timers[rid] = [now, now]
        self.counts["reports"] += 1
        if save:
            self._save()  # kept before it is first sent: a kill after the send loses nothing
        return rid

    # -- the link ---------------------------------------------------------------------------
    def _send(self, rid: int) -> None:
        r = self.outbox[rid]
        self.send(target_report_message(vehicle=self.setup.vehicle_index, target=r["target"],
                                        location=r["location"], kind=r["kind"],
                                        mission_time_s=r["time_s"],
                                        pos_ne_m=(r["north_m"], r["east_m"]), report_id=rid))
        r["sends"] += 1
        self._timers[rid][1] = self.wall() + RESEND_WALL_S
        self.counts["report_sends"] += 1

    def service(self) -> None:
        """Send again what is due; give up what is past its bounds."""
        now = self.wall()
        gone = False
        for rid in list(self.outbox):
            r, (first, due) = self.outbox[rid], self._timers[rid]
            if r["sends"] >= MAX_SENDS or now - first > GIVE_UP_WALL_S:
                del self.outbox[rid], self._timers[rid]
                self.counts["reports_given_up"] += 1
                gone = True
            elif now >= due:
                self._send(rid)
        if gone:
            self._save()

    def ack(self, report_id: int) -> bool:
        """The ground's AS_REPORT_ACK; False for an id not waiting (a second ack)."""
        if self.outbox.pop(int(report_id), None) is None:
            return False
        self._timers.pop(int(report_id), None)
        self.counts["reports_acked"] += 1
        self._save()
        return True

    @property
    def pending(self) -> int:
        """Reports sent and not yet acknowledged."""
        return len(self.outbox)
