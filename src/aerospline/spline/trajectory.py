"""The trajectory types: a spline piece (Eq. 14) and a trajectory of consecutive pieces."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from aerospline.errors import InputError
from aerospline.spline import arclength as _arc
from aerospline.spline import basis as _basis
from aerospline.spline.knots import check_knots


class SplinePiece:
    """One clamped B-spline curve r(tau) = sum_m N_{m,d}(tau) p_m (Eq. 14) in the local frame.

    Parameters
    ----------
    degree : int
        Polynomial degree d (4 in the paper).
    knots : array (M + d + 2,)
        Clamped, non-decreasing knot vector.
    control_points_ne_m : array (M + 1, 2)
        Control points (north, east), m.

    The public constructor checks its input; :meth:`_trusted` skips the checks for kernels that
    already hold valid data.
    """

    __slots__ = ("degree", "knots", "control_points_ne_m", "__dict__")

    def __init__(self, degree: int, knots, control_points_ne_m) -> None:
        if not (isinstance(degree, (int, np.integer)) and degree >= 1):
            raise InputError(f"degree: must be an integer >= 1, got {degree!r}")
        p = np.asarray(control_points_ne_m, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2:
            raise InputError(f"control_points: must be an (n, 2) array, got shape {p.shape}")
        if not np.all(np.isfinite(p)):
            raise InputError("control_points: must be finite, got NaN or inf")
        t = check_knots(knots, int(degree), p.shape[0])
        self.degree = int(degree)
        self.knots = t
        self.control_points_ne_m = p

    @classmethod
    def _trusted(cls, degree: int, knots: np.ndarray, control_points_ne_m: np.ndarray):
        obj = cls.__new__(cls)
        obj.degree = degree
        obj.knots = knots
        obj.control_points_ne_m = control_points_ne_m
        return obj

    # -- tables, computed once ------------------------------------------------------------
    @cached_property
    def _pp(self) -> tuple[np.ndarray, np.ndarray]:
        return _basis.curve_coefficients(self.control_points_ne_m, self.knots, self.degree)

    @cached_property
    def _arc_table(self) -> np.ndarray:
        """The piece's fine arc-length table (:func:`arclength.fine_table`), packed."""
        c, b = self._pp
        return _arc.fine_table(c, b)

    @cached_property
    def _inverse_table(self) -> np.ndarray:
        """Hermite nodes of tau(s) for :meth:`param_at_length` (built on the first query)."""
        c, b = self._pp
        return _arc.inverse_table(c, b, self._arc_table)

    @cached_property
    def length_table(self) -> _arc.LengthTable:
        """Arc-length table in the default (accurate) mode: the boundaries of the fine table."""
        return _arc.fine_length_table(self._arc_table)

    @property
    def tau_max(self) -> float:
        return float(self.knots[-1])

    @property
    def tau_min(self) -> float:
        return float(self.knots[0])

    @property
    def n_control(self) -> int:
        return self.control_points_ne_m.shape[0]

    @property
    def length_m(self) -> float:
        """Arc length of the piece, m."""
        return _arc.fine_total_m(self._arc_table)

    @property
    def start_ne_m(self) -> np.ndarray:
        return self.control_points_ne_m[0]

    @property
    def end_ne_m(self) -> np.ndarray:
        return self.control_points_ne_m[-1]

    # -- evaluation ---------------------------------------------------------------------------
    def position(self, tau) -> np.ndarray:
        """Positions (n, 2), m, at parameters ``tau``."""
        c, b = self._pp
        tau = np.ascontiguousarray(tau, dtype=float).ravel()
        out = np.empty((tau.size, 2))
        _basis._kernels.eval_pos(c, b, tau, out)
        return out

    def derivatives(self, tau, order: int = 4) -> np.ndarray:
        """Position and derivatives 1..order in tau, shape (n, order + 1, 2)."""
        c, b = self._pp
        return _basis.evaluate(c, b, tau, order)

    def length_at(self, tau) -> np.ndarray:
        """Arc length s(tau), m."""
        c, b = self._pp
        return _arc.fine_lengths_at(c, b, self._arc_table, tau)

    def param_at_length(self, length_m) -> np.ndarray:
        """Parameter tau(s) for arc lengths in m (Eq. B.3)."""
        c, b = self._pp
        # breaks writable, as in the subdivision's calls: the kernels both reach
        # (fine_param_at_length, _param_bracketed) compile once, not also for a read-only array
        b = b.copy()
        inverse = self.__dict__.get("_inverse_table")
        if inverse is None:
            if np.size(length_m) < _arc.INVERSE_TABLE_MIN_QUERIES:  # not worth the table yet
                return _arc.fine_params_at_lengths(c, b, self._arc_table, length_m)
            inverse = self._inverse_table
        return _arc.inverse_params_at_lengths(c, b, inverse, length_m)

    def position_at_length(self, length_m) -> np.ndarray:
        """Positions (n, 2) at arc lengths, m."""
        return self.position(self.param_at_length(length_m))

    def __repr__(self) -> str:
        return (f"SplinePiece(degree={self.degree}, n_control={self.n_control}, "
                f"length_m={self.length_m:.1f})")


@dataclass(frozen=True)
class Mark:
    """A label on the END of piece ``piece_end`` of a trajectory (a sub-goal, a confirmation).

    ``label`` is any hashable value the caller chooses; cuts (:meth:`Trajectory.between`) and
    joins (:meth:`Trajectory.join`) keep a mark on the end of the same stretch of path.
    """

    piece_end: int
    label: object


@dataclass(frozen=True)
class Trajectory:
    """Consecutive spline pieces flown at constant speed (one ends where the next begins).

    Evaluation by arc length s (m) along the whole trajectory, or by time t = s / V (s).
    ``marks`` label piece ends (e.g. the sub-goals a route reaches), in increasing piece order.
    """

    pieces: tuple[SplinePiece, ...]
    speed_mps: float
    marks: tuple[Mark, ...] = ()

    def __post_init__(self) -> None:
        if not self.pieces:
            raise InputError("pieces: must hold at least one piece, got none")
        v = self.speed_mps
        if not (isinstance(v, (int, float, np.floating)) and np.isfinite(v) and v > 0):
            raise InputError(f"speed_mps: must be a finite number > 0, got {v!r}")
        object.__setattr__(self, "pieces", tuple(self.pieces))
        object.__setattr__(self, "speed_mps", float(v))
        marks = tuple(self.marks)
        n = len(self.pieces)
        last = -1
        for k, m in enumerate(marks):
            j = m.piece_end if isinstance(m, Mark) else None
            if not (isinstance(j, (int, np.integer)) and last <= j < n):
                raise InputError(f"marks[{k}]: must be a Mark on a piece end in "
                                 f"[{max(last, 0)}, {n - 1}] (non-decreasing), got {m!r}")
            last = int(j)
        object.__setattr__(self, "marks", marks)

    @classmethod
    def of(cls, pieces: Sequence[SplinePiece], speed_mps: float, marks=()) -> Trajectory:
        return cls(tuple(pieces), speed_mps, tuple(marks))

    @classmethod
    def join(cls, parts: Sequence[Trajectory], speed_mps: float | None = None) -> Trajectory:
        """The trajectory flying ``parts`` one after the other, their marks kept (speed: the
        first part's unless given)."""
        if not parts:
            raise InputError("parts: must hold at least one trajectory, got none")
        pieces, marks = [], []
        for tr in parts:
            marks.extend(Mark(m.piece_end + len(pieces), m.label) for m in tr.marks)
            pieces.extend(tr.pieces)
        return cls(tuple(pieces), parts[0].speed_mps if speed_mps is None else speed_mps,
                   tuple(marks))

    def between(self, s_a: float, s_b: float | None = None) -> Trajectory:
        """The part between arc lengths ``s_a`` and ``s_b`` (default: the end), m, cut once from
        the original pieces; marks inside the part are kept (:mod:`aerospline.spline.cut`)."""
        from aerospline.spline.cut import trajectory_between

        return trajectory_between(self, s_a, s_b)

    def with_marks(self, marks) -> Trajectory:
        """The same pieces and speed with ``marks`` instead."""
        return Trajectory(self.pieces, self.speed_mps, tuple(marks))

    def mark_length_m(self, mark: Mark) -> float:
        """Arc length at the end of the piece a mark sits on, m."""
        return float(self.piece_start_m[mark.piece_end + 1])

    @cached_property
    def piece_start_m(self) -> np.ndarray:
        """Arc length at the start of each piece, plus the total at the end, shape (n+1,)."""
        return np.concatenate([[0.0], np.cumsum([p.length_m for p in self.pieces])])

    @property
    def length_m(self) -> float:
        return float(self.piece_start_m[-1])

    @property
    def duration_s(self) -> float:
        return self.length_m / self.speed_mps

    def locate(self, length_m) -> tuple[np.ndarray, np.ndarray]:
        """Piece index and arc length within that piece for lengths along the trajectory."""
        s = np.clip(np.asarray(length_m, dtype=float).ravel(), 0.0, self.length_m)
        idx = np.searchsorted(self.piece_start_m, s, side="right") - 1
        idx = np.clip(idx, 0, len(self.pieces) - 1)
        return idx, s - self.piece_start_m[idx]

    def _by_piece(self, length_m, fn, width):
        idx, local = self.locate(length_m)
        out = np.empty((local.size,) + width)
        for k in np.unique(idx):
            sel = idx == k
            out[sel] = fn(self.pieces[k], local[sel])
        return out

    def position_at_length(self, length_m) -> np.ndarray:
        """Positions (n, 2), m, at arc lengths along the trajectory."""
        return self._by_piece(length_m, lambda p, s: p.position_at_length(s), (2,))

    def derivatives_at_length(self, length_m, order: int = 4) -> np.ndarray:
        """Parametric derivatives (n, order+1, 2) at arc lengths (per-piece parameter)."""
        return self._by_piece(length_m,
                              lambda p, s: p.derivatives(p.param_at_length(s), order),
                              (order + 1, 2))

    def position_at_time(self, time_s) -> np.ndarray:
        """Positions (n, 2) at times from the start, s (t = s / V)."""
        return self.position_at_length(np.asarray(time_s, dtype=float) * self.speed_mps)

    def sample(self, spacing_m: float = 5.0) -> np.ndarray:
        """Dense points (n, 2) at most ``spacing_m`` apart along the trajectory, ends included."""
        if not spacing_m > 0:
            raise InputError(f"spacing_m: must be > 0, got {spacing_m!r}")
        n = max(2, int(np.ceil(self.length_m / spacing_m)) + 1)
        return self.position_at_length(np.linspace(0.0, self.length_m, n))
