"""The inter-vehicle network that carries coordination states (Sec. 5; docs/background.md §2.3-2.4).

Each vehicle broadcasts (i, xi_i, t_stamp) at a fixed rate (default 5 Hz). Every directed link
j -> i that the topology allows at that instant delivers the packet with probability 1 - p
(independent draws from a seeded ``numpy.random.Generator``). A receiver extrapolates the latest
packet from j as ``xi_hat_j = xi_j + (t - t_stamp)`` (xi runs at about real time) and forgets it
after ``stale_limit_s``. The consensus law sees only :class:`NeighbourEstimates`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from aerospline.errors import InputError


@runtime_checkable
class NeighbourEstimates(Protocol):
    """What the consensus law needs from a network: the latest neighbour estimates."""

    def broadcast(self, time_s: float, xi_s: np.ndarray, positions_ne_m: np.ndarray,
                  active: np.ndarray) -> None:
        """Offer every active vehicle's xi at ``time_s`` (the network decides what is sent)."""

    def estimates(self, time_s: float) -> np.ndarray:
        """(n, n) array: receiver i's estimate of xi_j at ``time_s``, s; NaN where unheard."""


@runtime_checkable
class Topology(Protocol):
    """Which directed links exist at a time: ``adjacency(t, pos)[i, j]`` = i can hear j."""

    def adjacency(self, time_s: float, positions_ne_m: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class FullTopology:
    """Every vehicle hears every other one."""

    def adjacency(self, time_s: float, positions_ne_m: np.ndarray) -> np.ndarray:
        n = positions_ne_m.shape[0]
        return ~np.eye(n, dtype=bool)


@dataclass(frozen=True)
class RangeTopology:
    """Links exist between vehicles closer than ``range_m`` (symmetric)."""

    range_m: float

    def __post_init__(self) -> None:
        if not self.range_m > 0:
            raise InputError(f"range_m: must be > 0, got {self.range_m!r}")

    def adjacency(self, time_s: float, positions_ne_m: np.ndarray) -> np.ndarray:
        p = np.asarray(positions_ne_m, dtype=float)
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
        return (d <= self.range_m) & ~np.eye(p.shape[0], dtype=bool)


class ScheduleTopology:
    """Piecewise-constant topology: ``adjacencies[k]`` holds from ``times_s[k]`` on.

    With ``period_s`` the schedule repeats (e.g. two graphs alternating every 5 s).

    >>> a = np.array([[0, 1], [1, 0]], bool); z = np.zeros((2, 2), bool)
    >>> topo = ScheduleTopology([0.0, 5.0], [a, z], period_s=10.0)
    >>> bool(topo.adjacency(12.0, np.zeros((2, 2)))[0, 1])
    True
    """

    def __init__(self, times_s: Sequence[float], adjacencies: Sequence, *,
                 period_s: float | None = None) -> None:
        t = np.asarray(times_s, dtype=float)
        if t.ndim != 1 or t.size == 0 or t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise InputError(f"times_s: must start at 0 and increase strictly, got {t.tolist()}")
        if len(adjacencies) != t.size:
            raise InputError(f"adjacencies: must hold one matrix per time ({t.size}), "
                             f"got {len(adjacencies)}")
        mats = [np.asarray(a, dtype=bool) for a in adjacencies]
        n = mats[0].shape[0]
        for k, a in enumerate(mats):
            if a.shape != (n, n):
                raise InputError(f"adjacencies[{k}]: must be ({n}, {n}), got {a.shape}")
        if period_s is not None and not period_s > t[-1]:
            raise InputError(f"period_s: must exceed the last time {t[-1]}, got {period_s!r}")
        self.times_s = t
        self.adjacencies = [a & ~np.eye(n, dtype=bool) for a in mats]
        self.period_s = period_s

    def adjacency(self, time_s: float, positions_ne_m: np.ndarray) -> np.ndarray:
        t = time_s % self.period_s if self.period_s is not None else time_s
        k = int(np.searchsorted(self.times_s, t, side="right")) - 1
        return self.adjacencies[max(k, 0)]


class PerfectNetwork:
    """Instantaneous, loss-free, full exchange: estimates are the neighbours' current xi."""

    def __init__(self, n_vehicles: int) -> None:
        self._xi = np.full(n_vehicles, np.nan)

    def broadcast(self, time_s, xi_s, positions_ne_m, active) -> None:
        self._xi = np.where(active, xi_s, np.nan)

    def estimates(self, time_s: float) -> np.ndarray:
        n = self._xi.size
        est = np.broadcast_to(self._xi, (n, n)).copy()
        np.fill_diagonal(est, np.nan)
        return est


class LossyNetwork:
    """Periodic broadcasts over a (time-varying) topology with per-link packet drops.

    Parameters
    ----------
    n_vehicles : int
    rate_hz : float
        Broadcast rate, Hz (> 0); default 5 Hz.
    drop_probability : float
        Probability that a packet is lost on a link, in [0, 1].
    topology : Topology, optional
        Which links exist; full by default.
    stale_limit_s : float
        A neighbour unheard for longer is dropped from the estimates, s (> 0).
    rng : numpy.random.Generator or int, optional
        Source of the drops (a seed is accepted).

    Attributes ``sent`` and ``delivered`` count packets per directed link (n, n).
    """

    def __init__(self, n_vehicles: int, *, rate_hz: float = 5.0, drop_probability: float = 0.0,
                 topology: Topology | None = None, stale_limit_s: float = 2.0,
                 rng: np.random.Generator | int | None = None) -> None:
        if not (isinstance(n_vehicles, (int, np.integer)) and n_vehicles >= 1):
            raise InputError(f"n_vehicles: must be an integer >= 1, got {n_vehicles!r}")
        if not rate_hz > 0:
            raise InputError(f"rate_hz: must be > 0, got {rate_hz!r}")
        if not 0.0 <= drop_probability <= 1.0:
            raise InputError(f"drop_probability: must be in [0, 1], got {drop_probability!r}")
        if not stale_limit_s > 0:
            raise InputError(f"stale_limit_s: must be > 0, got {stale_limit_s!r}")
        self.n = int(n_vehicles)
        self.period_s = 1.0 / rate_hz
        self.drop_probability = float(drop_probability)
        self.topology = topology if topology is not None else FullTopology()
        self.stale_limit_s = float(stale_limit_s)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self._xi = np.full((self.n, self.n), np.nan)  # [receiver, sender]
        self._stamp = np.full((self.n, self.n), -np.inf)
        self._next_send_s = -np.inf
        self.sent = np.zeros((self.n, self.n), dtype=np.int64)
        self.delivered = np.zeros((self.n, self.n), dtype=np.int64)

    def broadcast(self, time_s: float, xi_s, positions_ne_m, active) -> None:
        # Small tolerance so that a tick grid of exactly 1/rate does not skip sends by round-off.
        if time_s + 1e-9 < self._next_send_s:
            return
        nxt = self._next_send_s + self.period_s
        self._next_send_s = nxt if time_s < nxt else time_s + self.period_s
        active = np.asarray(active, dtype=bool)
        links = self.topology.adjacency(time_s, np.asarray(positions_ne_m, dtype=float))
        links = links & active[None, :] & active[:, None]
        ok = links & (self.rng.random((self.n, self.n)) >= self.drop_probability)
        self.sent += links
        self.delivered += ok
        xi = np.broadcast_to(np.asarray(xi_s, dtype=float), (self.n, self.n))
        self._xi = np.where(ok, xi, self._xi)
        self._stamp = np.where(ok, time_s, self._stamp)

    def estimates(self, time_s: float) -> np.ndarray:
        age = time_s - self._stamp
        fresh = age <= self.stale_limit_s
        return np.where(fresh, self._xi + age, np.nan)
