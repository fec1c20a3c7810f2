"""Path adapter for the followers: position, tangent heading and signed curvature by arc length.

docs/background.md §1.1: a follower needs P(l), the tangent heading psi_T(l) (clockwise from north)
and the signed curvature kappa(l) = d psi_T / d l = (x'y'' - y'x'') / |r'|^3 (positive: the path
turns right). The exact values come from :meth:`Trajectory.derivatives_at_length`; for the
simulator's inner loop :class:`PathTable` samples them once on a uniform arc-length grid and
evaluates by cubic Hermite interpolation of position (with the exact tangents) and linear
interpolation of psi_T (unwrapped) and kappa, vectorized over vehicles. With a 1 m grid on turns of
radius >= 50 m the position error is far below a millimetre.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from aerospline.errors import InputError
from aerospline.spline.trajectory import Trajectory
from aerospline.units import heading_of


def path_frame(trajectory: Trajectory, length_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact P (n, 2) m, psi_T (n,) rad and signed kappa (n,) 1/m at arc lengths (clamped).

    >>> from aerospline.spline import SplinePiece, clamped_uniform_knots
    >>> cp = np.c_[np.linspace(0, 1100, 12), np.zeros(12)]
    >>> line = Trajectory.of([SplinePiece(4, clamped_uniform_knots(4, 12), cp)], 20.0)
    >>> p, psi, k = path_frame(line, [0.0, 550.0])
    >>> np.round(p, 6).tolist(), psi.tolist(), k.tolist()
    ([[0.0, 0.0], [550.0, 0.0]], [0.0, 0.0], [0.0, 0.0])
    """
    d = trajectory.derivatives_at_length(np.asarray(length_m, dtype=float), order=2)
    pos, d1, d2 = d[:, 0], d[:, 1], d[:, 2]
    speed = np.hypot(d1[:, 0], d1[:, 1])
    kappa = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed**3
    return pos, heading_of(d1), kappa


@dataclass(frozen=True)
class PathTable:
    """Sampled path frames of ``n`` trajectories on one grid step, stacked for vectorized lookup.

    Attributes
    ----------
    spacing_m : float
        Grid step h, m.
    length_m : array (n,)
        Length of each path, m.
    offset : array (n,) int
        Row of each path's first sample in the stacked arrays.
    count : array (n,) int
        Number of intervals of each path (its last interval may be shorter than h).
    pos_ne_m, psi_rad, kappa_per_m : stacked samples, shapes (N, 2), (N,), (N,)
        psi is unwrapped along each path.
    """

    spacing_m: float
    length_m: np.ndarray
    offset: np.ndarray
    count: np.ndarray
    pos_ne_m: np.ndarray
    psi_rad: np.ndarray
    kappa_per_m: np.ndarray

    @classmethod
    def from_trajectories(cls, trajectories: Sequence[Trajectory], *,
                          spacing_m: float = 1.0) -> PathTable:
        """Sample every trajectory every ``spacing_m`` metres (ends included)."""
        if not spacing_m > 0:
            raise InputError(f"spacing_m: must be > 0, got {spacing_m!r}")
        if len(trajectories) == 0:
            raise InputError("trajectories: must hold at least one trajectory, got none")
        pos, psi, kap, off, cnt, lens = [], [], [], [], [], []
        row = 0
        for tr in trajectories:
            length = tr.length_m
            m = max(1, int(np.ceil(length / spacing_m - 1e-9)))
            s = np.minimum(np.arange(m + 1) * spacing_m, length)
            p, h, k = path_frame(tr, s)
            pos.append(p)
            psi.append(np.unwrap(h))
            kap.append(k)
            off.append(row)
            cnt.append(m)
            lens.append(length)
            row += m + 1
        return cls(float(spacing_m), np.array(lens), np.array(off), np.array(cnt),
                   np.concatenate(pos), np.concatenate(psi), np.concatenate(kap))

    @property
    def n_paths(self) -> int:
        return self.length_m.size

    def evaluate(self, length_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """P (n, 2), psi_T (n,) and kappa (n,) of path i at ``length_m[i]`` (clamped to [0, L_i]).

        ``length_m`` has one entry per path.
        """
        ell = np.clip(np.asarray(length_m, dtype=float), 0.0, self.length_m)
        h = self.spacing_m
        j = np.minimum((ell / h).astype(np.int64), self.count - 1)
        s0 = j * h
        dl = np.minimum((j + 1) * h, self.length_m) - s0
        t = (ell - s0) / dl
        i0 = self.offset + j
        i1 = i0 + 1
        psi0, psi1 = self.psi_rad[i0], self.psi_rad[i1]
        psi = psi0 + t * (psi1 - psi0)
        kappa = self.kappa_per_m[i0] + t * (self.kappa_per_m[i1] - self.kappa_per_m[i0])
        # Cubic Hermite on position with unit tangents scaled by the interval length.
        t2, t3 = t * t, t * t * t
        h00 = 2 * t3 - 3 * t2 + 1
        h10 = t3 - 2 * t2 + t
        h01 = -2 * t3 + 3 * t2
        h11 = t3 - t2
        p0, p1 = self.pos_ne_m[i0], self.pos_ne_m[i1]
        m0 = np.stack([np.cos(psi0), np.sin(psi0)], axis=-1) * dl[:, None]
        m1 = np.stack([np.cos(psi1), np.sin(psi1)], axis=-1) * dl[:, None]
        pos = (h00[:, None] * p0 + h10[:, None] * m0 + h01[:, None] * p1 + h11[:, None] * m1)
        return pos, psi, kappa

    def project(self, positions_ne_m, *, path_index=None) -> np.ndarray:
        """Arc length of the closest sample of path i to ``positions_ne_m[i]``, refined, (n,) m.

        A global search over the samples (used once, to initialise l(0)); of near-equal minima
        the earliest wins. ``path_index`` selects which path each position is projected on
        (default: position i on path i).
        """
        pts = np.atleast_2d(np.asarray(positions_ne_m, dtype=float))
        idx = np.arange(pts.shape[0]) if path_index is None else np.asarray(path_index)
        out = np.empty(pts.shape[0])
        for r, (p, i) in enumerate(zip(pts, idx, strict=True)):
            a, b = self.offset[i], self.offset[i] + self.count[i] + 1
            d2 = np.sum((self.pos_ne_m[a:b] - p) ** 2, axis=1)
            # On closed or self-touching paths prefer the earliest of near-equal minima.
            j = int(np.argmax(d2 <= d2.min() + 1e-6 * (1.0 + d2.min())))
            out[r] = min(j * self.spacing_m, self.length_m[i])
        # Two Newton-like steps along the local tangent.
        sub = _Subset(self, idx)
        for _ in range(2):
            q, psi, _k = sub.evaluate(out)
            along = (pts[:, 0] - q[:, 0]) * np.cos(psi) + (pts[:, 1] - q[:, 1]) * np.sin(psi)
            out = np.clip(out + along, 0.0, self.length_m[idx])
        return out


class _Subset:
    """View of a PathTable restricted to (possibly repeated) path indices."""

    def __init__(self, table: PathTable, idx) -> None:
        idx = np.asarray(idx)
        self._t = PathTable(table.spacing_m, table.length_m[idx], table.offset[idx],
                            table.count[idx], table.pos_ne_m, table.psi_rad, table.kappa_per_m)

    def evaluate(self, length_m):
        return self._t.evaluate(length_m)
