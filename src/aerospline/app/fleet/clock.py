"""Mission time: mission seconds = K x (wall seconds since the mission epoch)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from aerospline.errors import InputError


@dataclass(frozen=True)
class MissionClock:
    """The shared clock of every process of a fleet.

    Parameters
    ----------
    epoch_unix_s : float
        Wall-clock instant (UNIX time, s) at which mission time is 0.
    time_scale : float
        K, mission seconds per wall second (> 0; 1 in the field, larger in tests and demos).
    """

    epoch_unix_s: float
    time_scale: float = 1.0

    def __post_init__(self) -> None:
        if not (isinstance(self.epoch_unix_s, (int, float)) and math.isfinite(self.epoch_unix_s)):
            raise InputError(f"--epoch: must be a finite UNIX time, s, got {self.epoch_unix_s!r}")
        if not (isinstance(self.time_scale, (int, float)) and math.isfinite(self.time_scale)
                and 0 < self.time_scale <= 1000):
            raise InputError(f"--time-scale: must be a number in (0, 1000], got "
                             f"{self.time_scale!r}")

    def now(self) -> float:
        """Mission time now, s (negative before the epoch)."""
        return self.time_scale * (time.time() - self.epoch_unix_s)

    def wall_at(self, mission_s: float) -> float:
        """UNIX time at which mission time reaches ``mission_s``."""
        return self.epoch_unix_s + mission_s / self.time_scale

    def wall_seconds(self, mission_s: float) -> float:
        """Wall seconds that ``mission_s`` mission seconds last."""
        return mission_s / self.time_scale
