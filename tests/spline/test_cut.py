"""Tests of Trajectory.between, join and marks (spline.cut)."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from aerospline.errors import InputError
from aerospline.spline import Mark, Trajectory
from aerospline.spline.fit import fit_path


def _turns(n_turns: int = 3) -> Trajectory:
    """A 3-piece trajectory of straights and 250 m turns, with a mark on every piece end."""
    pts = [np.c_[np.linspace(0, 800, 200), np.zeros(200)]]
    c = pts[-1][-1]
    psi = 0.0
    for k in range(n_turns):
        sgn = 1 if k % 2 == 0 else -1
        s = np.linspace(0, np.pi / 2, 80)[1:]
        ctr = c + 250 * np.array([-np.sin(psi), np.cos(psi)]) * sgn
        ang0 = np.arctan2(*(c - ctr)[::-1])
        arc = ctr + 250 * np.c_[np.cos(ang0 + sgn * s), np.sin(ang0 + sgn * s)]
        pts.append(arc)
        psi += sgn * np.pi / 2
        c = arc[-1]
        line = c + np.outer(np.linspace(0, 600, 150)[1:], [np.cos(psi), np.sin(psi)])
        pts.append(line)
        c = line[-1]
    path = np.vstack(pts)
    breaks = [len(path) // 3, 2 * len(path) // 3]
    fit = fit_path(path, tolerance_m=1.0, breaks=breaks)
    tr = fit.trajectory
    return tr.with_marks(Mark(k, f"m{k}") for k in range(len(tr.pieces)))


TRAJ = _turns()


def test_whole_pieces_are_kept_as_they_are():
    """A part from 0 to the end is the same pieces with the same marks."""
    part = TRAJ.between(0.0)
    assert all(a is b for a, b in zip(part.pieces, TRAJ.pieces, strict=True))
    assert part.marks == TRAJ.marks


@settings(max_examples=25, deadline=None)
@given(st.floats(0.02, 0.97), st.floats(0.01, 0.99))
@example(0.78125, 0.9375)  # 775 m inside the last piece: one 12-point piece missed by 0.34 m
def test_part_follows_the_original_and_keeps_its_marks(fa, fw):
    """The part lies on the original within 0.3 m (the 12-point cut of km-long pieces), is as
    long as asked, and every mark inside it stays on the end of a piece at the same place."""
    total = TRAJ.length_m
    s_a = fa * total
    s_b = s_a + max(1.0, fw * (total - s_a))
    if s_b > total:
        s_b = total
    part = TRAJ.between(s_a, s_b)
    assert abs(part.length_m - (s_b - s_a)) < 0.3
    got = part.position_at_length(np.linspace(0.0, part.length_m, 60))
    ref = TRAJ.position_at_length(np.arange(s_a - 1.0, s_b + 1.0, 0.25))
    near = np.min(np.hypot(*(got[:, None, :] - ref[None, :, :]).transpose(2, 0, 1)), axis=1)
    assert np.max(near) < 0.3
    inside = [m for m in TRAJ.marks if s_a + 0.05 < TRAJ.mark_length_m(m) <= s_b + 0.05]
    assert [m.label for m in part.marks] == [m.label for m in inside]
    for m_new, m_old in zip(part.marks, inside, strict=True):
        p_new = part.pieces[m_new.piece_end].end_ne_m
        p_old = TRAJ.pieces[m_old.piece_end].end_ne_m
        assert np.hypot(*(p_new - p_old)) < 1e-6


def test_both_ends_inside_one_piece_give_one_extraction():
    """A part inside one piece is ONE piece cut from the original (no chained cuts), meeting
    the original at both ends."""
    p0 = TRAJ.piece_start_m
    s_a, s_b = p0[1] + 100.0, p0[2] - 100.0
    part = TRAJ.between(s_a, s_b)
    assert len(part.pieces) == 1 and part.marks == ()
    ends = TRAJ.position_at_length([s_a, s_b])
    np.testing.assert_allclose(part.pieces[0].start_ne_m, ends[0], atol=1e-6)
    np.testing.assert_allclose(part.pieces[0].end_ne_m, ends[1], atol=1e-6)


def test_a_boundary_next_to_a_junction_snaps_to_it():
    """A cut 2 cm after a junction makes no sliver piece: the next piece is kept whole."""
    s_a = TRAJ.piece_start_m[1] + 0.02
    part = TRAJ.between(s_a)
    assert part.pieces[0] is TRAJ.pieces[1]


def test_join_offsets_the_marks():
    """Joining two parts keeps both parts' marks on the same pieces."""
    a = TRAJ.between(0.0, TRAJ.piece_start_m[2])
    b = TRAJ.between(TRAJ.piece_start_m[2])
    j = Trajectory.join([a, b])
    assert [m.label for m in j.marks] == [m.label for m in TRAJ.marks]
    assert [m.piece_end for m in j.marks] == [m.piece_end for m in TRAJ.marks]


def test_an_empty_part_is_refused():
    """A part shorter than the snap distance is an input error naming s_a, s_b."""
    with pytest.raises(InputError, match="s_a, s_b"):
        TRAJ.between(100.0, 100.01)
    with pytest.raises(InputError, match="s_a, s_b"):
        TRAJ.between(float("nan"))


def test_marks_must_sit_on_pieces():
    """A mark past the last piece is refused with its index."""
    with pytest.raises(InputError, match=r"marks\[0\]"):
        TRAJ.with_marks([Mark(len(TRAJ.pieces), "x")])
