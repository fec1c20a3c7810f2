"""When the ILS stops: a time limit, an iteration limit and a no-improvement limit in one object.

The compiled search loop never reads a clock: it gets the numbers (how many iterations to
run, how many without a better score end it) and returns how many it ran. The workers that
drive it ask :meth:`StoppingCriterion.reason` after each compiled call.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from aerospline.errors import InputError

#: Default ILS iteration budget of each worker; about 3 s on the largest Chao instances.
DEFAULT_ITERATIONS = 5000

#: No-improvement count that never ends a search (``no_improvement_iterations=None``).
NO_STALL = 2**62


class StopReason(enum.Enum):
    """Why a search stopped."""

    ITERATIONS = "iteration limit"
    NO_IMPROVEMENT = "no-improvement limit"
    TIME = "time limit"


@dataclass
class StoppingCriterion:
    """When each ILS worker stops: the first of three limits reached.

    Parameters
    ----------
    time_limit_s
        Wall-clock limit of the search, s (finite, > 0), counted from :meth:`start`.
    max_iterations
        ILS iterations of each worker (>= 0); None: :data:`DEFAULT_ITERATIONS`.
    no_improvement_iterations
        If given (>= 1), a worker also stops once its best score has not risen for this
        many iterations.
    clock
        The clock of the time limit, s (``time.perf_counter``; tests pass their own).

    The iteration and no-improvement limits are deterministic; a search they end gives the
    same result for a seed on any machine, one the time limit ends does not.
    """

    time_limit_s: float = 5.0
    max_iterations: int | None = None
    no_improvement_iterations: int | None = None
    clock: Callable[[], float] = field(default=time.perf_counter, repr=False)
    _t0_s: float | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        t = self.time_limit_s
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not (
                math.isfinite(t) and t > 0.0):
            raise InputError(f"time_limit_s: must be finite and > 0, got {t}")
        it = self.max_iterations
        if it is not None and not (int(it) == it >= 0):
            raise InputError(f"max_iterations: must be an integer >= 0, got {it}")
        st = self.no_improvement_iterations
        if st is not None and not (int(st) == st >= 1):
            raise InputError(f"stall_iterations: must be an integer >= 1, got {st}")

    @property
    def iterations(self) -> int:
        """The iteration limit of each worker."""
        return DEFAULT_ITERATIONS if self.max_iterations is None else int(self.max_iterations)

    @property
    def stall(self) -> int:
        """The no-improvement limit as a number for the compiled loop (:data:`NO_STALL` if
        none)."""
        st = self.no_improvement_iterations
        return NO_STALL if st is None else int(st)

    def start(self) -> None:
        """Start the time limit's clock."""
        self._t0_s = self.clock()

    def elapsed_s(self) -> float:
        """Seconds since :meth:`start`."""
        if self._t0_s is None:
            raise RuntimeError("StoppingCriterion.start() was not called")
        return self.clock() - self._t0_s

    def remaining_s(self) -> float:
        """Seconds left of the time limit (negative once it has passed)."""
        return self.time_limit_s - self.elapsed_s()

    def time_up(self, *, share: float = 1.0) -> bool:
        """True once ``share`` of the time limit has passed."""
        return self.elapsed_s() >= share * self.time_limit_s

    def reason(self, *, iterations: int, since_improvement: int,
               share: float = 1.0) -> StopReason | None:
        """Why a worker that has run ``iterations`` iterations, the last ``since_improvement``
        of them without a better score, stops now (None: it goes on). ``share`` of the time
        limit is the worker's part (the rest is kept for the final route packing)."""
        if iterations >= self.iterations:
            return StopReason.ITERATIONS
        if since_improvement >= self.stall:
            return StopReason.NO_IMPROVEMENT
        if self.time_up(share=share):
            return StopReason.TIME
        return None

    def done(self, *, iterations: int, since_improvement: int, share: float = 1.0) -> bool:
        """True when :meth:`reason` gives one."""
        return self.reason(iterations=iterations, since_improvement=since_improvement,
                           share=share) is not None
