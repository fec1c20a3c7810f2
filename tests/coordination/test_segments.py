"""Tests of the equal-duration segment table (Sec. 2, 6.3, Fig. 1, footnote b)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aerospline.coordination.segments import MIN_SEGMENT_S, cut_times, segment_table
from aerospline.errors import InputError
from aerospline.model import airframe_preset
from aerospline.sim.simulate import SimConfig, simulate_team
from aerospline.spline import Trajectory, clamped_uniform_knots
from tests._plan_fixture import two_vehicle_plan
from tests.sim._paths import line_piece


@pytest.fixture(scope="module")
def plan():
    """The two-Rascal fixture plan (fitted legs, two sub-goals each)."""
    return two_vehicle_plan()


@pytest.fixture(scope="module")
def table(plan):
    """Its segment table, merging within 2 m (the fixture's parts need 1.1 and 2.0 m)."""
    return segment_table(plan.trajectories(), plan.sub_goal_pieces(), merge_tolerance_m=2.0)


def straight(lengths_m, speed_mps, psi=0.0, start=(0.0, 0.0)):
    """A straight trajectory made of consecutive line pieces of the given lengths."""
    pieces, p = [], np.asarray(start, float)
    for length in lengths_m:
        pieces.append(line_piece(p, psi, length))
        p = p + length * np.array([math.cos(psi), math.sin(psi)])
    return Trajectory.of(pieces, speed_mps)


def test_cut_times_defer_short_cuts():
    """A sub-goal less than 10 s after the last cut is deferred to the next one (footnote b)."""
    b, d = cut_times([[30.0, 35.0, 70.0], [50.0, 90.0]], [120.0, 100.0])
    assert b.tolist() == [0.0, 30.0, 50.0, 70.0, 90.0, 100.0, 120.0]
    assert d == (35.0,)


def test_cut_times_vehicle_end_cannot_move():
    """A vehicle's end drops a deferrable cut less than 10 s before it instead of moving."""
    b, d = cut_times([[40.0, 95.0]], [100.0, 200.0])
    assert b.tolist() == [0.0, 40.0, 100.0, 200.0]
    assert d == (95.0,)


def test_cut_times_last_vehicle_flies_alone():
    """After the second-last vehicle ends, the last one's sub-goals make no cuts (Sec. 6.3)."""
    b, d = cut_times([[20.0], [60.0, 150.0, 180.0]], [50.0, 200.0])
    assert b.tolist() == [0.0, 20.0, 50.0, 200.0]
    assert d == ()


def test_cut_times_two_close_ends_leave_a_reported_short_segment():
    """Two vehicle ends 4 s apart cannot be deferred: the short segment is kept."""
    b, _ = cut_times([[], [], []], [100.0, 104.0, 300.0])
    assert np.diff(b).min() == pytest.approx(4.0)


def test_fixture_table_counts_and_errors(table, plan):
    """Fixture: 4 segments, shortest >= 10 s, merged to one piece each, errors reported."""
    assert table.n_segments == 4
    assert table.shortest_s >= MIN_SEGMENT_S
    assert table.short_segments == ()
    assert table.n_merged >= 1
    assert np.all(table.pieces_per_segment[table.pieces_per_segment > 0] == 1)
    assert 0.0 < table.subdivision_error_m < 0.1
    assert table.max_deviation_m <= 2.0
    knots = clamped_uniform_knots(4, 12)
    for veh in table.pieces:
        for seg in veh:
            for p in seg:
                assert p.n_control == 12
                np.testing.assert_array_equal(p.knots, knots)


def test_without_splits_the_default_merge_tolerance_keeps_pieces(plan):
    """one_piece=False, at the default 1 m: the fixture's multi-piece parts stay several pieces."""
    t = segment_table(plan.trajectories(), plan.sub_goal_pieces(), one_piece=False)
    assert t.max_deviation_m <= 1.0
    assert t.pieces_per_segment.max() > 1
    assert t.split_s == ()


def test_table_holds_one_piece_per_vehicle_per_segment(plan):
    """Where a merge fails the segment is split in time until each vehicle holds one piece;
    every sub-goal cut is still a boundary and no segment is shorter than 10 s."""
    base = segment_table(plan.trajectories(), plan.sub_goal_pieces(), one_piece=False)
    t = segment_table(plan.trajectories(), plan.sub_goal_pieces(),
                      airframes=airframe_preset("rascal"))
    active = t.pieces_per_segment[t.pieces_per_segment > 0]
    assert np.all(active == 1)
    assert len(t.split_s) >= 1
    assert t.n_segments == base.n_segments + len(t.split_s)
    for b in base.boundaries_s:
        assert np.min(np.abs(t.boundaries_s - b)) < 1e-6
    assert t.shortest_s >= MIN_SEGMENT_S
    assert t.max_deviation_m <= 1.0
    for veh, tr in zip(t.trajectories(), plan.trajectories(), strict=True):
        assert veh.length_m == pytest.approx(tr.length_m, rel=1e-3)
        j_new, j_old = _junction_jumps(veh), _junction_jumps(tr)
        assert j_new[:, 0].max() < 1e-6
        assert j_new[:, 1].max() <= j_old[:, 1].max() + 1e-6
        assert j_new[:, 2].max() <= j_old[:, 2].max() + 1e-6


def test_without_merging_deviation_is_the_subdivision_error(plan):
    """merge=False keeps several fitted pieces per segment and stays within 5 cm of the path."""
    t = segment_table(plan.trajectories(), plan.sub_goal_pieces(), merge=False, one_piece=False)
    assert t.n_merged == 0
    assert t.pieces_per_segment.max() > 1
    assert t.max_deviation_m < 0.05
    for veh, tr in zip(t.trajectories(), plan.trajectories(), strict=True):
        assert veh.length_m == pytest.approx(tr.length_m, abs=0.05)


def _junction_jumps(traj):
    """Position, heading and curvature jumps at every junction of a trajectory."""
    out = []
    for a, b in zip(traj.pieces, traj.pieces[1:], strict=False):
        da = a.derivatives([a.tau_max], 2)[0]
        db = b.derivatives([b.tau_min], 2)[0]
        ha, hb = math.atan2(da[1][1], da[1][0]), math.atan2(db[1][1], db[1][0])
        ka, kb = ((d[1][0] * d[2][1] - d[1][1] * d[2][0]) / np.hypot(*d[1]) ** 3
                  for d in (da, db))
        out.append((np.hypot(*(da[0] - db[0])), abs(math.remainder(ha - hb, 2 * math.pi)),
                    abs(ka - kb)))
    return np.array(out).reshape(-1, 3)


def test_cuts_add_no_junction_jumps(table, plan):
    """SMOOTH cuts and merges are C2: no jump beyond the fitted legs' own at sub-goals."""
    for new, old in zip(table.trajectories(), plan.trajectories(), strict=True):
        j_new, j_old = _junction_jumps(new), _junction_jumps(old)
        assert j_new[:, 0].max() < 1e-6
        assert j_new[:, 1].max() <= j_old[:, 1].max() + 1e-6
        assert j_new[:, 2].max() <= j_old[:, 2].max() + 1e-6


def test_free_vehicles_report_time_and_position(table, plan):
    """Every vehicle is reported free at its end time and end point, earliest first."""
    ends = {i: tr for i, tr in enumerate(plan.trajectories())}
    assert [f.vehicle for f in table.free] == [1, 0]
    for f in table.free:
        tr = ends[f.vehicle]
        assert f.time_s == pytest.approx(tr.duration_s, rel=1e-9)
        np.testing.assert_allclose(f.pos_ne_m, tr.pieces[-1].end_ne_m, atol=1e-6)
    assert table.vehicle_segments.tolist() == [4, 3]


def test_table_flies_in_the_simulator(table):
    """The table's trajectories and maps drive simulate_team (maps match the lengths)."""
    rascal = airframe_preset("rascal")
    maps = table.coordination_maps(min_speed_mps=rascal.min_speed_mps,
                                   max_speed_mps=rascal.max_speed_mps)
    np.testing.assert_allclose(maps.desired_speed_mps[0, :4], 22.0, rtol=1e-3)
    res = simulate_team(table.trajectories(), rascal, maps=maps,
                        config=SimConfig(max_duration_s=20.0))
    assert res.metrics.cross_track_max_m < 1.0


def test_bad_input_names_the_field():
    """Mismatched sub-goal lists and bad piece indices raise InputError naming the field."""
    a = straight([500.0, 500.0], 22.0)
    with pytest.raises(InputError, match="sub_goal_pieces: must hold one list"):
        segment_table([a], [[0], [1]])
    with pytest.raises(InputError, match=r"sub_goal_pieces\[0\]"):
        segment_table([a], [[5]])
    with pytest.raises(InputError, match="trajectories"):
        segment_table([], [])


@settings(deadline=None, max_examples=15)
@given(st.lists(st.tuples(st.lists(st.floats(150.0, 900.0), min_size=1, max_size=4),
                          st.floats(17.0, 28.0)), min_size=2, max_size=3),
       st.randoms(use_true_random=False))
def test_segments_equal_duration_and_keep_length(vehicles, rnd):
    """Durations equal across active vehicles, >= 10 s except forced ones, length kept."""
    trajs, sgp = [], []
    for i, (lengths, v) in enumerate(vehicles):
        trajs.append(straight(lengths, v, start=(0.0, 300.0 * i)))
        m = len(lengths)
        sgp.append(sorted(rnd.sample(range(m - 1), rnd.randint(0, m - 1))) if m > 1 else [])
    t = segment_table(trajs, sgp, merge=False)
    ends = sorted(tr.duration_s for tr in trajs)
    durs = t.durations_s
    assert t.boundaries_s[0] == 0.0 and t.boundaries_s[-1] == pytest.approx(ends[-1])
    for k in t.short_segments:  # only between two vehicle ends (forced cuts)
        lo, hi = t.boundaries_s[k], t.boundaries_s[k + 1]
        assert any(abs(hi - e) < 1e-6 for e in ends)
        assert lo == 0.0 or any(abs(lo - e) < 1e-6 for e in ends)
    for i, (veh, tr) in enumerate(zip(t.pieces, trajs, strict=True)):
        for k, seg in enumerate(veh):
            dur = sum(p.length_m for p in seg) / tr.speed_mps
            assert dur == pytest.approx(durs[k], abs=2e-3), (i, k)
        assert sum(p.length_m for seg in veh for p in seg) == pytest.approx(tr.length_m,
                                                                           abs=1e-3)
        assert t.free[[f.vehicle for f in t.free].index(i)].time_s == pytest.approx(
            tr.duration_s)


def test_wind_aware_timing_on_a_straight():
    """Headwind H along a straight: t = L / (V - H) (wind triangle, closed form)."""
    from aerospline.coordination.segments import nominal_timing

    tr = straight([1000.0], 22.0)  # flies north
    s, t = nominal_timing(tr, (-6.0, 0.0))
    assert t[-1] == pytest.approx(1000.0 / 16.0, rel=1e-9)
    s, t = nominal_timing(tr, (0.0, 6.0))  # crosswind
    assert t[-1] == pytest.approx(1000.0 / math.sqrt(22.0**2 - 36.0), rel=1e-9)


def test_wind_aware_timing_slows_where_a_tailwind_turn_needs_it():
    """Given phi_max, the ground speed on a curve is held to sqrt(g tan(0.8 phi_max) kappa^-1):
    a 142.5 m circle in 7.5 m/s takes longer than the wind triangle alone says, by the time
    lost where V + w.T exceeds that (closed form on a fine grid); a straight is unchanged."""
    from aerospline.coordination.segments import TURN_BANK_FRACTION, nominal_timing
    from aerospline.model import airframe_preset
    from aerospline.spline.fit import fit_path

    phi = airframe_preset("rascal").max_bank_rad
    r, v, w = 142.5, 22.0, np.array([7.5, 0.0])
    th = np.linspace(0.0, 2 * math.pi, 721)
    pts = np.column_stack([r * np.sin(th), r * (1 - np.cos(th))])  # clockwise from north
    tr = fit_path(pts, 0.05, speed_mps=v).trajectory
    _, t_free = nominal_timing(tr, w)
    _, t_cap = nominal_timing(tr, w, max_bank_rad=phi)
    # the reference: wind triangle on the ideal circle, capped ground speed, fine quadrature
    a = np.linspace(0.0, 2 * math.pi, 200001)
    along, cross = w[0] * np.cos(a), -w[0] * np.sin(a)
    vg = along + np.sqrt(v * v - cross * cross)
    cap = math.sqrt(9.80665 * math.tan(TURN_BANK_FRACTION * phi) * r)
    ref_free = np.trapezoid(r / vg, a)
    ref_cap = np.trapezoid(r / np.minimum(vg, cap), a)
    assert ref_cap > ref_free + 1.0
    assert t_free[-1] == pytest.approx(ref_free, rel=2e-3)
    assert t_cap[-1] == pytest.approx(ref_cap, rel=2e-3)
    line = straight([1000.0], 22.0)
    assert nominal_timing(line, w, max_bank_rad=phi)[1][-1] == pytest.approx(
        nominal_timing(line, w)[1][-1], rel=1e-12)


def test_wind_aware_table_and_fine_maps(plan):
    """With wind the table's cuts follow the wind-aware times; 5 s maps keep the lengths."""
    w = (-5.0, -5.0)
    t = segment_table(plan.trajectories(), plan.sub_goal_pieces(), wind_ne_mps=w)
    assert t.boundaries_s[-1] == pytest.approx(t.timing[0][1][-1])
    maps = t.coordination_maps()
    assert maps.segment_durations_s.max() <= 5.0 + 1e-9
    ends = t.map_segment_ends()
    np.testing.assert_allclose(maps.segment_start_s[ends + 1], t.boundaries_s[1:])
    np.testing.assert_allclose(maps.total_length_m, [tr.length_m for tr in t.trajectories()])


def test_cut_near_a_piece_start_leaves_no_gap_at_its_end():
    """A cut just inside a curved piece keeps the piece's far end on the next piece (regression:
    the cut part's length error used to trigger a second, sliver cut at its end)."""
    from aerospline.coordination.segments import _Slicer
    from aerospline.spline.subdivision import SubdivisionMode
    from tests.sim._paths import hairpin

    tr = hairpin(22.0)
    for j, (p0, p1) in enumerate(zip(tr.piece_start_m[:-1], tr.piece_start_m[1:], strict=True)):
        if j == len(tr.pieces) - 1:
            break
        slicer = _Slicer(tr, SubdivisionMode.SMOOTH, 22.0)
        parts, s_a, s_b = slicer.part_span(p0 + 0.3 * (p1 - p0), tr.piece_start_m[j + 2])
        assert len(parts) == 2
        assert np.hypot(*(parts[0].end_ne_m - parts[1].start_ne_m)) < 1e-9
        assert s_b == pytest.approx(tr.piece_start_m[j + 2])


def _tight_team(seed: int):
    """Two Rascals on S-turns at 1.0-1.15 times the least turn radius, fitted per leg (two
    sub-goals each): merges of such parts often bank harder than the parts."""
    from tests._plan_fixture import fit_legs, turn_path

    rascal = airframe_preset("rascal")
    rng = np.random.default_rng(seed)
    trajs, sgps = [], []
    for k in range(2):
        moves = [("S", rng.uniform(150, 400))]
        for _ in range(3):
            moves.append(("T", rng.uniform(1.0, 1.15) * rascal.min_turn_radius_m,
                          rng.choice([-1, 1]) * rng.uniform(0.5, 2.5)))
            moves.append(("S", rng.uniform(20, 300)))
        pts = turn_path((0.0, 500.0 * k), 0.0, moves)
        split = sorted(rng.choice(np.arange(20, len(pts) - 20), 2, replace=False))
        tr, sg, _ = fit_legs(pts, split, 22.0, tolerance_m=float(rng.uniform(0.5, 2.0)))
        trajs.append(tr)
        sgps.append(sg)
    return trajs, sgps, float(rng.uniform(1.0, 2.0)), rascal


@pytest.mark.parametrize("seed", [8, 11])
def test_merged_pieces_pass_the_feasibility_check(seed):
    """Where a vehicle's parts of a segment are flyable (check_feasibility: bank, roll rate,
    aileron), the piece the merge puts in their place is flyable too: a merge that banks
    harder than its parts and fails the check is refused (these seeds hold such a merge)."""
    from aerospline.spline.feasibility import check_feasibility

    trajs, sgps, tol, rascal = _tight_team(seed)
    kw = dict(airframes=rascal, merge_tolerance_m=tol, one_piece=False, measure=False)
    parts = segment_table(trajs, sgps, merge=False, **kw)
    merged = segment_table(trajs, sgps, **kw)
    np.testing.assert_allclose(merged.boundaries_s, parts.boundaries_s)

    def flyable(pieces):
        return all(check_feasibility(p, rascal, speed_mps=22.0).feasible for p in pieces)

    checked = 0
    for i in range(2):
        for k, seg in enumerate(parts.pieces[i]):
            if len(seg) > 1 and flyable(seg):
                checked += 1
                assert flyable(merged.pieces[i][k]), (i, k)
    assert checked >= 1
