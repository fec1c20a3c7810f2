"""The mission manager's event log (Sec. 2): one :class:`Event` per thing that happens.

An event is ``{time_s, vehicle, kind, data}``: mission time in s, the vehicle id it concerns (None
for team-wide events), an :class:`EventKind` and a plain-JSON ``data`` mapping (SI units, names
carry them). :func:`event_line` writes one JSON line of ``events.jsonl``.

Kinds and their ``data`` keys:

==================  ========================================================================
planned             the team's first plan: ``target``, ``sub_goals`` (this vehicle's, in order),
                    ``planning_s``, ``length_m``, ``duration_s``
segment_started     ``phase``, ``segment`` (index in the phase's table), ``duration_s``
detected            ``target``, ``target_north_m``, ``target_east_m``, ``range_m``, ``look``
orbit_started       ``target``, ``radius_m``, ``center_north_m``, ``center_east_m``,
                    ``orbit_s``, ``entry_s`` (time from the switch to the circle); logged when
                    the vehicle reaches the circle
confirmed           ``target``, ``orbit_s``
retasked            ``target`` (or None: home), ``trigger`` (the event kind that caused it),
                    ``from`` ("current" / "future_point" / "terminal_point"),
                    ``sub_goals``, ``planning_s`` (measured), ``switch_s``, ``budget_s``
                    (remaining), ``look_ahead_s``, ``late`` (planning took longer than the
                    look-ahead)
freed               ``reason`` ("route_complete" / "orbit_complete" / "idle")
target_abandoned    ``target``, ``covered`` (the location ids), ``unreachable`` (left out by
                    the planner for lack of budget)
finished            ``north_m``, ``east_m``, ``reason`` ("home", "end_of_plan",
                    "nothing_to_do", "mission_time_limit")
vehicle_lost        ``north_m``, ``east_m``, ``released`` (its sub-goals not yet covered)
orbit_handed_over   the vehicle lost was on its way to, or on, a confirmation orbit: this
                    vehicle (the searching one nearest to the target) flies it instead;
                    ``target``, ``lost`` (the lost vehicle's id); logged at the switch
separation_loss     ``pair`` (two vehicle ids), ``start_s``, ``end_s`` (the interval closer than
                    the mission's horizontal separation at less than its vertical one),
                    ``time_s`` and ``distance_m`` (the least distance in it); logged at
                    ``start_s`` with vehicle None (docs/separation.md)
separation_resolved before a dispatch whose plans conflict at nominal timing: ``actions`` (each
                    ``kind`` speed / altitude / route / unresolved, ``vehicle``, ``pair``,
                    ``delay_s`` (of a speed profile), ``altitude_change_m``, ``cost_s``,
                    ``cost_m``), ``cost_s``, ``cost_m``, ``required_m`` (D),
                    ``least_before_m``, ``least_after_m``, ``resolved``; vehicle None
==================  ========================================================================
"""

from __future__ import annotations

import enum
import json
import math
from dataclasses import dataclass, field

__all__ = ["Event", "EventKind", "event_line"]


class EventKind(enum.Enum):
    """What happened (the ``kind`` of an event line)."""

    PLANNED = "planned"
    SEGMENT_STARTED = "segment_started"
    DETECTED = "detected"
    ORBIT_STARTED = "orbit_started"
    CONFIRMED = "confirmed"
    RETASKED = "retasked"
    FREED = "freed"
    TARGET_ABANDONED = "target_abandoned"
    FINISHED = "finished"
    VEHICLE_LOST = "vehicle_lost"
    SEPARATION_LOSS = "separation_loss"
    SEPARATION_RESOLVED = "separation_resolved"
    ORBIT_HANDED_OVER = "orbit_handed_over"


@dataclass(frozen=True)
class Event:
    """One log entry: mission time (s), vehicle id (None: the team), kind, plain-JSON data."""

    time_s: float
    vehicle: str | None
    kind: EventKind
    data: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """``{time_s, vehicle, kind, data}`` with the kind as its string value."""
        return {"time_s": round(float(self.time_s), 3), "vehicle": self.vehicle,
                "kind": self.kind.value, "data": _plain(self.data)}


def _plain(x):
    """JSON-safe copy: numpy scalars to floats, NaN/inf to None, tuples to lists."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, enum.Enum):
        return x.value
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        x = x.item()
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    return x


def event_line(event: Event) -> str:
    """One line of ``events.jsonl`` (no trailing newline)."""
    return json.dumps(event.as_dict(), separators=(",", ":"))
