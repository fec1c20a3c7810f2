"""Dubins shortest paths between poses (docs/background.md §5; Dubins 1957).

Frame (``aerospline.units``): x north, y east, heading psi clockwise from north, so the
kinematics read x' = cos psi, y' = sin psi, psi' = sigma / rho per metre of arc. A turn with
sigma = +1 increases psi, which in this frame is a **right** turn (positive bank); sigma = -1
is a left turn. Word names below are physical (R = right = psi increasing), so the
textbook's counter-clockwise "LSL" on (x, y, theta) is our ``RSR``.

The six words are those of Shkel & Lumelsky (2001); their segment lengths (t, p, q) are
the closed forms of docs/background.md §5, in units of the radius rho.

Kernels are numba-compiled scalar loops with thin numpy wrappers; they are used as the A*
heuristic (:mod:`aerospline.planning.lattice`) and for path shortcutting.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numba import njit

from aerospline.errors import InputError

TWO_PI = 2.0 * np.pi
#: Round-off accepted on p^2 and |cos| of degenerate (tangent, coincident) words.
_EPS = 1e-12


class DubinsWord(IntEnum):
    """The six Dubins words, named physically (R: psi increasing, right turn)."""

    RSR = 0
    LSL = 1
    RSL = 2
    LSR = 3
    LRL = 4
    RLR = 5


#: Turn sign of each word's three segments: +1 right (psi increasing), -1 left, 0 straight.
WORD_SIGNS = np.array(
    [[1, 0, 1], [-1, 0, -1], [1, 0, -1], [-1, 0, 1], [-1, 1, -1], [1, -1, 1]], dtype=np.int64
)


@njit(cache=True)
def _mod2pi(a):
    r = a % TWO_PI
    if r < 0.0:
        r += TWO_PI
    return r


@njit(cache=True)
def _word_tpq(word, alpha, beta, d):
    """Normalised segment lengths (t, p, q) of ``word``; t < 0 flags an infeasible word.

    Math-frame formulas (CCW "L"); our word index maps textbook LSL -> RSR etc.
    """
    sa, ca = np.sin(alpha), np.cos(alpha)
    sb, cb = np.sin(beta), np.cos(beta)
    c_ab = np.cos(alpha - beta)
    if word == 0:  # textbook LSL
        p2 = 2.0 + d * d - 2.0 * c_ab + 2.0 * d * (sa - sb)
        if p2 < -_EPS:
            return -1.0, 0.0, 0.0
        p2 = max(p2, 0.0)
        tau = np.arctan2(cb - ca, d + sa - sb)
        return _mod2pi(tau - alpha), np.sqrt(p2), _mod2pi(beta - tau)
    if word == 1:  # textbook RSR
        p2 = 2.0 + d * d - 2.0 * c_ab + 2.0 * d * (sb - sa)
        if p2 < -_EPS:
            return -1.0, 0.0, 0.0
        p2 = max(p2, 0.0)
        tau = np.arctan2(ca - cb, d - sa + sb)
        return _mod2pi(alpha - tau), np.sqrt(p2), _mod2pi(tau - beta)
    if word == 2:  # textbook LSR
        p2 = -2.0 + d * d + 2.0 * c_ab + 2.0 * d * (sa + sb)
        if p2 < -_EPS:
            return -1.0, 0.0, 0.0
        p2 = max(p2, 0.0)
        p = np.sqrt(p2)
        tau = np.arctan2(-ca - cb, d + sa + sb) - np.arctan2(-2.0, p)
        return _mod2pi(tau - alpha), p, _mod2pi(tau - beta)
    if word == 3:  # textbook RSL
        p2 = -2.0 + d * d + 2.0 * c_ab - 2.0 * d * (sa + sb)
        if p2 < -_EPS:
            return -1.0, 0.0, 0.0
        p2 = max(p2, 0.0)
        p = np.sqrt(p2)
        tau = np.arctan2(ca + cb, d - sa - sb) - np.arctan2(2.0, p)
        return _mod2pi(alpha - tau), p, _mod2pi(beta - tau)
    if word == 4:  # textbook RLR
        c = (6.0 - d * d + 2.0 * c_ab + 2.0 * d * (sa - sb)) / 8.0
        if abs(c) > 1.0 + _EPS:
            return -1.0, 0.0, 0.0
        c = min(max(c, -1.0), 1.0)
        tau = np.arctan2(ca - cb, d - sa + sb)
        p = _mod2pi(TWO_PI - np.arccos(c))
        t = _mod2pi(alpha - tau + p / 2.0)
        return t, p, _mod2pi(alpha - beta - t + p)
    # word == 5, textbook LRL
    c = (6.0 - d * d + 2.0 * c_ab + 2.0 * d * (sb - sa)) / 8.0
    if abs(c) > 1.0 + _EPS:
        return -1.0, 0.0, 0.0
    c = min(max(c, -1.0), 1.0)
    tau = np.arctan2(ca - cb, d + sa - sb)
    p = _mod2pi(TWO_PI - np.arccos(c))
    t = _mod2pi(-alpha - tau + p / 2.0)
    return t, p, _mod2pi(beta - alpha - t + p)


@njit(cache=True)
def _normalise(x0, y0, psi0, x1, y1, psi1, rho):
    dx, dy = x1 - x0, y1 - y0
    d = np.sqrt(dx * dx + dy * dy) / rho
    theta = np.arctan2(dy, dx) if d > 0.0 else 0.0
    return _mod2pi(psi0 - theta), _mod2pi(psi1 - theta), d


@njit(cache=True)
def dubins_best(x0, y0, psi0, x1, y1, psi1, rho):
    """Shortest word and its segment lengths in metres: (word, l1, l2, l3); scalar kernel."""
    alpha, beta, d = _normalise(x0, y0, psi0, x1, y1, psi1, rho)
    best_w, best = -1, np.inf
    bt, bp, bq = 0.0, 0.0, 0.0
    for w in range(6):
        t, p, q = _word_tpq(w, alpha, beta, d)
        if t < 0.0:
            continue
        total = t + p + q
        if total < best:
            best, best_w, bt, bp, bq = total, w, t, p, q
    return best_w, bt * rho, bp * rho, bq * rho


@njit(cache=True)
def dubins_length_scalar(x0, y0, psi0, x1, y1, psi1, rho):
    """Length (m) of the shortest Dubins path; scalar kernel usable from other kernels."""
    _, a, b, c = dubins_best(x0, y0, psi0, x1, y1, psi1, rho)
    return a + b + c


@njit(cache=True)
def _lengths_kernel(q0, q1, rho):
    n = q0.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = dubins_length_scalar(q0[i, 0], q0[i, 1], q0[i, 2], q1[i, 0], q1[i, 1], q1[i, 2],
                                      rho)
    return out


@njit(cache=True)
def _word_lengths_kernel(q0, q1, rho):
    n = q0.shape[0]
    out = np.full((n, 6), np.inf)
    for i in range(n):
        alpha, beta, d = _normalise(q0[i, 0], q0[i, 1], q0[i, 2], q1[i, 0], q1[i, 1], q1[i, 2],
                                    rho)
        for w in range(6):
            t, p, q = _word_tpq(w, alpha, beta, d)
            if t >= 0.0:
                out[i, w] = (t + p + q) * rho
    return out


@njit(cache=True)
def advance_pose(x, y, psi, sign, length, rho):
    """Pose after ``length`` m of a segment with turn ``sign`` (+1 right, -1 left, 0 straight)."""
    if sign == 0:
        return x + length * np.cos(psi), y + length * np.sin(psi), psi
    psi1 = psi + sign * length / rho
    x1 = x + sign * rho * (np.sin(psi1) - np.sin(psi))
    y1 = y - sign * rho * (np.cos(psi1) - np.cos(psi))
    return x1, y1, psi1


@njit(cache=True)
def sample_segments(x0, y0, psi0, signs, lengths, rho, step):
    """Poses every at most ``step`` m along consecutive segments, both ends included.

    Returns an array (n, 3) of (north_m, east_m, psi_rad) with psi unwrapped.
    """
    total = 0.0
    for k in range(lengths.shape[0]):
        total += lengths[k]
    n = int(np.ceil(total / step)) + 1 if total > 0.0 else 1
    out = np.empty((n, 3))
    ds = total / (n - 1) if n > 1 else 0.0
    seg = 0
    seg_start = 0.0
    sx, sy, spsi = x0, y0, psi0
    for i in range(n):
        s = i * ds if i < n - 1 else total
        while seg < lengths.shape[0] - 1 and s > seg_start + lengths[seg]:
            sx, sy, spsi = advance_pose(sx, sy, spsi, signs[seg], lengths[seg], rho)
            seg_start += lengths[seg]
            seg += 1
        u = min(max(s - seg_start, 0.0), lengths[seg]) if lengths.shape[0] > 0 else 0.0
        if lengths.shape[0] > 0:
            out[i, 0], out[i, 1], out[i, 2] = advance_pose(sx, sy, spsi, signs[seg], u, rho)
        else:
            out[i, 0], out[i, 1], out[i, 2] = sx, sy, spsi
    return out


@njit(cache=True)
def sample_dubins(x0, y0, psi0, x1, y1, psi1, rho, step):
    """Dense poses (n, 3) of the shortest Dubins path, spacing <= ``step`` m; scalar kernel."""
    w, a, b, c = dubins_best(x0, y0, psi0, x1, y1, psi1, rho)
    lengths = np.array([a, b, c])
    signs = WORD_SIGNS[w].copy()  # writable, as from Python: one sample_segments compile
    return sample_segments(x0, y0, psi0, signs, lengths, rho, step)




def _as_poses(q, name: str) -> np.ndarray:
    arr = np.asarray(q, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"{name}: must have shape (3,) or (n, 3) (north_m, east_m, psi_rad), "
                         f"got shape {np.shape(q)}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: must be finite, got {arr[~np.isfinite(arr).all(1)][0]}")
    return arr


def _check_rho(rho_m: float) -> float:
    if not (isinstance(rho_m, (int, float, np.floating)) and np.isfinite(rho_m) and rho_m > 0):
        raise InputError(f"rho_m: must be a finite number > 0, got {rho_m!r}")
    return float(rho_m)


def dubins_length(q0, q1, rho_m: float):
    """Length (m) of the shortest Dubins path from pose(s) ``q0`` to pose(s) ``q1``.

    Parameters
    ----------
    q0, q1 : array (3,) or (n, 3)
        Poses (north_m, east_m, psi_rad); broadcast against each other.
    rho_m : float
        Turning radius, m (> 0).

    Returns
    -------
    float or array (n,)
        Path length, m.

    >>> round(float(dubins_length([0, 0, 0], [100, 0, 0], 50.0)), 9)
    100.0
    >>> round(float(dubins_length([0, 0, 0], [0, 0, 0], 50.0)), 9)
    0.0
    """
    scalar = np.ndim(q0) == 1 and np.ndim(q1) == 1
    a, b = np.broadcast_arrays(_as_poses(q0, "q0"), _as_poses(q1, "q1"))
    out = _lengths_kernel(np.ascontiguousarray(a), np.ascontiguousarray(b), _check_rho(rho_m))
    return float(out[0]) if scalar else out


def dubins_word_lengths(q0, q1, rho_m: float) -> np.ndarray:
    """Lengths (n, 6) in m of every word (indexed by :class:`DubinsWord`), inf where infeasible."""
    a, b = np.broadcast_arrays(_as_poses(q0, "q0"), _as_poses(q1, "q1"))
    return _word_lengths_kernel(np.ascontiguousarray(a), np.ascontiguousarray(b),
                                _check_rho(rho_m))


@dataclass(frozen=True)
class DubinsPath:
    """One Dubins path: start pose, word, segment lengths (m) and radius (m)."""

    start: tuple[float, float, float]
    word: DubinsWord
    segment_lengths_m: tuple[float, float, float]
    rho_m: float

    @property
    def length_m(self) -> float:
        """Total length, m."""
        return float(sum(self.segment_lengths_m))

    @property
    def signs(self) -> np.ndarray:
        """Turn sign of each segment (+1 right, -1 left, 0 straight)."""
        return WORD_SIGNS[int(self.word)]

    def sample(self, step_m: float = 1.0) -> np.ndarray:
        """Poses (n, 3) (north_m, east_m, psi_rad) at most ``step_m`` apart, ends included."""
        if not step_m > 0:
            raise InputError(f"step_m: must be > 0, got {step_m!r}")
        x0, y0, p0 = self.start
        return sample_segments(x0, y0, p0, self.signs, np.array(self.segment_lengths_m),
                               self.rho_m, float(step_m))


def dubins_path(q0, q1, rho_m: float) -> DubinsPath:
    """The shortest Dubins path from pose ``q0`` to pose ``q1`` (both (3,))."""
    a = _as_poses(q0, "q0")[0]
    b = _as_poses(q1, "q1")[0]
    w, l1, l2, l3 = dubins_best(a[0], a[1], a[2], b[0], b[1], b[2], _check_rho(rho_m))
    return DubinsPath((float(a[0]), float(a[1]), float(a[2])), DubinsWord(int(w)),
                      (float(l1), float(l2), float(l3)), float(rho_m))
