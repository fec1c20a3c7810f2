"""Parts of a trajectory between two arc lengths (Sec. 6.3, App. D), cut once from the original.

:func:`trajectory_between` is what :meth:`Trajectory.between` runs: the pieces that lie
wholly inside ``[s_a, s_b]`` are kept as they are; a piece that holds one boundary is cut by
:func:`~aerospline.spline.subdivision.subdivide`; a piece that holds both is replaced by ONE
extraction from the original (:func:`extract_part`; two or more, each from the original, when
one 12-point piece would miss it by more than :data:`EXTRACT_TOLERANCE_M`), never by two
chained cuts: the second cut
would cut an approximation, and its end would miss the point where the next part, cut from the
original, starts. A boundary within :data:`SNAP_M` of a junction snaps to the junction, so no
sliver piece is made.

Marks (:class:`~aerospline.spline.trajectory.Mark`) sit on piece ends; a cut keeps every mark
whose piece end lies inside the part, re-indexed, so a sub-goal stays exactly on the end of
the piece that reaches it however often its trajectory is cut.
"""

from __future__ import annotations

import math

import numpy as np

from aerospline.errors import InputError
from aerospline.spline.subdivision import SubdivisionMode, subdivide, subdivision_operator
from aerospline.spline.trajectory import Mark, SplinePiece, Trajectory

__all__ = ["EXTRACT_SAMPLES", "SNAP_M", "extract_part", "frame_at", "part_pieces",
           "trajectory_between"]

#: A boundary this close to a piece junction (m) is moved onto the junction.
SNAP_M = 0.05
#: Interior samples of one extraction, equally spaced in arc length.
EXTRACT_SAMPLES = 48
#: Largest distance, m, of an extracted part from the original: a longer part whose one
#: 12-point piece misses it by more (measured at 64 points against the original sampled every
#: 0.25 m) is extracted as two pieces, each once from the original.
EXTRACT_TOLERANCE_M = 0.25


def frame_at(traj: Trajectory, s_m: float, *, end: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """Position (2,) m, unit tangent (2,) and signed curvature 1/m of ``traj`` at arc length s.

    ``end=True`` takes the piece that ends at a junction, ``False`` the one that starts there.
    """
    idx, local = traj.locate([s_m])
    j, loc = int(idx[0]), float(local[0])
    if end and j > 0 and loc < 1e-9:
        j, loc = j - 1, traj.pieces[j - 1].length_m
    p = traj.pieces[j]
    d = p.derivatives(p.param_at_length([loc]), 2)[0]
    sp = math.hypot(*d[1])
    t = d[1] / sp
    kappa = (d[1][0] * d[2][1] - d[1][1] * d[2][0]) / sp ** 3
    return d[0], t, kappa


def extract_part(traj: Trajectory, s_a: float, s_b: float, template: SplinePiece) -> SplinePiece:
    """One piece on ``template``'s knots for ``traj`` between arc lengths s_a and s_b, m.

    The SMOOTH subdivision operator with :data:`EXTRACT_SAMPLES` interior samples equally spaced
    in arc length: position, heading and curvature of the original at both ends (so the result
    meets its neighbours C2), the interior by least squares (App. D).
    """
    op = subdivision_operator(template.knots, template.degree, SubdivisionMode.SMOOTH,
                              EXTRACT_SAMPLES)
    length = s_b - s_a
    h = length / op.u_range  # the new parameter runs proportional to arc length
    data = [traj.position_at_length(s_a + length * op.frac)]
    for s, end in ((s_a, False), (s_b, True)):
        pos, t, kappa = frame_at(traj, s, end=end)
        normal = np.array([-t[1], t[0]])  # +90 deg of the tangent in (north, east)
        data.append(np.vstack([pos, t * h, kappa * normal * h * h]))
    ctrl = op.matrix @ np.vstack(data)
    return SplinePiece._trusted(template.degree, template.knots, np.ascontiguousarray(ctrl))


def _deviation_m(traj: Trajectory, s_a: float, s_b: float, piece: SplinePiece) -> float:
    """Largest distance, m, of ``piece`` (64 points) from ``traj`` between s_a and s_b."""
    got = piece.position_at_length(np.linspace(0.0, piece.length_m, 64))
    ref = traj.position_at_length(np.arange(s_a, s_b + 0.25, 0.25))
    d = np.full(got.shape[0], np.inf)
    for k in range(0, ref.shape[0], 512):  # bounded memory for km-long parts
        r = ref[k:k + 512]
        d = np.minimum(d, np.min(np.hypot(got[:, None, 0] - r[None, :, 0],
                                          got[:, None, 1] - r[None, :, 1]), axis=1))
    return float(np.max(d))


def _extract_within(traj: Trajectory, s_a: float, s_b: float, template: SplinePiece,
                    depth: int = 0):
    """:func:`extract_part`, or a list of pieces, each extracted from the original, when one
    piece misses the original by more than :data:`EXTRACT_TOLERANCE_M` (halved, at most
    three times)."""
    one = extract_part(traj, s_a, s_b, template)
    if depth >= 3 or _deviation_m(traj, s_a, s_b, one) <= EXTRACT_TOLERANCE_M:
        return one if depth == 0 else [one]
    mid = 0.5 * (s_a + s_b)
    parts = []
    for lo, hi in ((s_a, mid), (mid, s_b)):
        got = _extract_within(traj, lo, hi, template, depth + 1)
        parts.extend(got if isinstance(got, list) else [got])
    return parts


def part_pieces(traj: Trajectory, s_a: float, s_b: float, *, cut=None, extract=None
                ) -> tuple[list[SplinePiece], float, float, dict[int, int]]:
    """The pieces of ``traj`` between arc lengths s_a and s_b, m, cut once from the original.

    Returns the pieces, the arc lengths where they really start and end (a boundary within
    :data:`SNAP_M` of a junction snaps to it), and for each original piece whose END is kept,
    its index among the returned pieces. ``cut(piece, at_m) -> (first, second)`` cuts one
    boundary (default :func:`~aerospline.spline.subdivision.subdivide`) and
    ``extract(s0_m, s1_m, piece) -> piece`` takes both out of one piece (default
    :func:`extract_part`); callers that measure their cuts pass their own.
    """
    cut = cut if cut is not None else subdivide
    if extract is None:
        def extract(s0, s1, piece):
            return _extract_within(traj, s0, s1, piece)
    starts = traj.piece_start_m
    out: list[SplinePiece] = []
    index: dict[int, int] = {}
    eff_a = eff_b = None
    for j, piece in enumerate(traj.pieces):
        p0, p1 = starts[j], starts[j + 1]
        if p1 <= s_a + SNAP_M or p0 >= s_b - SNAP_M:
            continue
        a, b = max(s_a - p0, 0.0), min(s_b - p0, p1 - p0)
        # decide on the original piece: a cut part's length differs from its nominal share by
        # the subdivision error, so testing the part again could cut a sliver off its end
        cut_start, cut_end = a > SNAP_M, b < (p1 - p0) - SNAP_M
        start, end = (p0 + a if cut_start else p0), (p0 + b if cut_end else p1)
        if cut_start and cut_end:
            cur = extract(start, end, piece)
            if isinstance(cur, list):  # extracted as several pieces (EXTRACT_TOLERANCE_M)
                out.extend(cur[:-1])
                cur = cur[-1]
        elif cut_start:
            cur = cut(piece, a)[1]
        elif cut_end:
            cur = cut(piece, b)[0]
        else:
            cur = piece
        if not cut_end:
            index[j] = len(out)
        eff_a = start if eff_a is None else eff_a
        eff_b = end
        out.append(cur)
    return out, (s_a if eff_a is None else eff_a), (s_b if eff_b is None else eff_b), index


def trajectory_between(traj: Trajectory, s_a: float, s_b: float | None = None) -> Trajectory:
    """The part of ``traj`` between arc lengths ``s_a`` and ``s_b`` (default: its end), m.

    Raises InputError when the part is empty (``s_b - s_a`` at most :data:`SNAP_M`).
    """
    total = traj.length_m
    s_b = total if s_b is None else float(s_b)
    s_a = float(s_a)
    if not (math.isfinite(s_a) and math.isfinite(s_b)):
        raise InputError(f"s_a, s_b: must be finite arc lengths, got {s_a!r}, {s_b!r}")
    s_a, s_b = max(0.0, s_a), min(total, s_b)
    if not s_b - s_a > SNAP_M:
        raise InputError(f"s_a, s_b: must bound a part longer than {SNAP_M} m of the "
                         f"{total:.2f} m trajectory, got [{s_a!r}, {s_b!r}]")
    out, _, _, index = part_pieces(traj, s_a, s_b)
    marks = tuple(Mark(index[m.piece_end], m.label) for m in traj.marks if m.piece_end in index)
    return Trajectory(tuple(out), traj.speed_mps, marks)
