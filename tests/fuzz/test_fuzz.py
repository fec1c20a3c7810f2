"""Fuzz suite: every reader and command answers broken input by the contract.

The contract: a reader either returns or raises :class:`~aerospline.errors.InputError` with one
line ``<field>: ...`` (never another exception); a command exits 2 with exactly one stderr line
that names the field, prints no traceback and writes no file outside its output folder; the
link decoder accepts exactly what the encoder would send.

Profiles (:func:`fuzz_settings`): the default is a fixed, derandomized profile for CI;
``AEROSPLINE_FUZZ_EXAMPLES=N`` runs N examples per test and weight with fresh randomness (31 N
inputs in all; docs/input-limits.md gives the 100,000-input command)::

    AEROSPLINE_FUZZ_EXAMPLES=1300 .venv/bin/python -m pytest tests/fuzz -q -p no:cacheprovider
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from aerospline.cli import main
from aerospline.errors import InputError
from aerospline.io import limits
from aerospline.io import messages as msg
from aerospline.io.mission_file import load_mission
from aerospline.io.path_csv import parse_path_csv
from aerospline.io.scenario import scenario_from_dict
from aerospline.io.top_instance import parse_top_instance
from aerospline.io.trajectory_json import loads_trajectory, trajectory_from_dict
from tests.fuzz import strategies as S

#: Overflow and invalid-value warnings are failures here: a number no reader should let through.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")
FIELD_LINE = r"^[^\n]+: [^\n]+$"
#: Counter of generated inputs (the long run reports it).
COUNT = {"inputs": 0}


def fuzz_settings(weight: int = 1):
    """The fuzz profile: fixed and fast by default, ``AEROSPLINE_FUZZ_EXAMPLES`` for more."""
    n = os.environ.get("AEROSPLINE_FUZZ_EXAMPLES")
    common = dict(deadline=None, database=None,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                         HealthCheck.filter_too_much])
    if n:
        return settings(max_examples=int(n) * weight, derandomize=False, **common)
    return settings(max_examples=30 * weight, derandomize=True, **common)


def refused_or_ok(fn, *args, **kwargs):
    """Call a reader; only InputError with one line naming a field is an allowed failure."""
    COUNT["inputs"] += 1
    try:
        return fn(*args, **kwargs)
    except InputError as exc:
        text = str(exc)
        assert "\n" not in text, text
        assert ": " in text and len(text.split(": ", 1)[0]) > 0, text
        assert "Traceback" not in text
        assert len(text) < 2000, text[:200]
        return None


def run_cli(argv, root: Path, out: Path):
    """``main(argv)`` in-process inside ``root``: (exit code, stderr lines, files outside out)."""
    before = {p for p in root.rglob("*")}
    err = io.StringIO()
    outbuf = io.StringIO()
    cwd = os.getcwd()
    os.chdir(root)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(outbuf):
            code = main([str(a) for a in argv])
    finally:
        os.chdir(cwd)
    after = {p for p in root.rglob("*")}
    outside = [p for p in after - before if out not in p.parents and p != out]
    return code, err.getvalue().strip().splitlines(), outside


def assert_refused(code, lines, outside, field_hint=None):
    assert code == 2, lines
    assert len(lines) == 1, lines
    assert "Traceback" not in lines[0]
    assert ": error: " in lines[0] and ": " in lines[0].split(": error: ", 1)[1], lines[0]
    if field_hint:
        assert field_hint in lines[0], lines[0]
    assert not outside, outside


# -- the valid strategies really are valid ------------------------------------------------------

@fuzz_settings()
@given(doc=S.valid_mission())
def test_valid_missions_load(doc):
    """The mission strategy draws missions the reader accepts."""
    COUNT["inputs"] += 1
    load_mission(doc)


@fuzz_settings()
@given(doc=S.valid_trajectory())
def test_valid_trajectories_load(doc):
    """The trajectory strategy's documents load and survive a text round trip."""
    COUNT["inputs"] += 1
    trajectory_from_dict(doc)
    loads_trajectory(json.dumps(doc))


# -- readers on broken documents ----------------------------------------------------------------

@fuzz_settings(weight=3)
@given(doc=S.broken(S.valid_mission(), json_only=False))
def test_mission_reader_on_broken_missions(doc):
    """Broken missions load or are refused with one line naming a field."""
    refused_or_ok(load_mission, doc)


@fuzz_settings(weight=2)
@given(doc=S.broken(S.valid_mission()))
def test_mission_reader_on_broken_mission_text(doc):
    """The same through JSON text (the file path of the reader)."""
    refused_or_ok(load_mission, json.dumps(doc))


@fuzz_settings(weight=3)
@given(doc=S.broken(S.valid_trajectory(), json_only=False))
def test_trajectory_reader_on_broken_trajectories(doc):
    """Broken trajectories load or are refused; a loaded one honours the policy's bounds."""
    traj = refused_or_ok(trajectory_from_dict, doc)
    if traj is not None:
        assert limits.RANGES["airspeed_mps"].contains(traj.speed_mps)
        assert len(traj.pieces) <= limits.MAX_PIECES
        for p in traj.pieces:
            assert np.all(np.abs(p.control_points_ne_m) <= limits.COORD_LIMIT_M)
            assert p.length_m > 0


@fuzz_settings(weight=2)
@given(doc=S.broken(S.valid_scenario(), json_only=False))
def test_scenario_reader_on_broken_scenarios(doc):
    """Broken scenarios load or are refused; a loaded one has a bounded radius."""
    sc = refused_or_ok(scenario_from_dict, doc)
    if sc is not None:
        n0, n1, e0, e1 = sc.airspace.bounds_m
        assert sc.turning_radius_m <= max(n1 - n0, e1 - e0)


@fuzz_settings(weight=2)
@given(text=S.broken_text(S.valid_path_csv()))
def test_path_csv_reader_on_broken_text(text):
    """Broken CSV text: points within the coordinate bound, or one line naming the line."""
    pts = refused_or_ok(parse_path_csv, text)
    if pts is not None:
        assert np.all(np.abs(pts) <= limits.COORD_LIMIT_M)


@fuzz_settings(weight=2)
@given(text=S.broken_text(S.valid_top()))
def test_top_reader_on_broken_text(text):
    """Broken TOP instances: bounded sizes, or one line naming the line and field."""
    inst = refused_or_ok(parse_top_instance, text)
    if inst is not None:
        assert inst.points.shape[0] <= limits.MAX_TOP_POINTS
        assert inst.n_vehicles <= limits.MAX_TOP_VEHICLES


# -- the link decoder against the encoder -------------------------------------------------------

def _reseal(b: bytearray) -> bytes:
    struct.pack_into("<I", b, msg.MESSAGE_SIZE_BYTES - 4, zlib.crc32(bytes(b[:-4])))
    return bytes(b)


@fuzz_settings(weight=8)
@given(good=S.valid_message(), data=st.data())
def test_decoder_accepts_exactly_what_the_encoder_sends(good, data):
    """Mutated messages (bytes, fields, CRC resealed or not): whatever decodes re-encodes to the
    same bytes, so decode never accepts what encode refuses."""
    b = bytearray(good)
    kind = data.draw(st.sampled_from(["byte", "speed", "start", "coord", "length"]))
    if kind == "byte":
        for _ in range(data.draw(st.integers(1, 4))):
            b[data.draw(st.integers(0, len(b) - 1))] = data.draw(st.integers(0, 255))
    elif kind == "speed":
        struct.pack_into("<I", b, 18, data.draw(st.integers(0, 2**32 - 1)))
    elif kind == "start":
        struct.pack_into("<Q", b, 10, data.draw(st.integers(0, 2**64 - 1)))
    elif kind == "coord":
        struct.pack_into("<i", b, 22 + 4 * data.draw(st.integers(0, 23)),
                         data.draw(st.integers(-2**31, 2**31 - 1)))
    else:
        b = b[:data.draw(st.integers(0, len(b)))] + bytearray(data.draw(st.binary(max_size=4)))
    raw = _reseal(b) if len(b) == msg.MESSAGE_SIZE_BYTES and data.draw(st.booleans()) \
        else bytes(b)
    m = refused_or_ok(msg.decode_piece, raw)
    if m is not None:
        again = msg.encode_piece(m.piece, vehicle_id=m.vehicle_id,
                                 segment_index=m.segment_index, start_time_s=m.start_time_s,
                                 speed_mps=m.speed_mps)
        assert again == raw


# -- commands in-process ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz-cli")


@fuzz_settings()
@given(doc=S.broken(S.valid_mission()))
def test_plan_command_on_refused_missions(root, doc):
    """``plan`` on a mission the reader refuses: exit 2, one line with the reader's field, no
    file outside -o (and none inside either)."""
    src = root / "m.json"
    src.write_text(json.dumps(doc))
    try:
        load_mission(src)
    except InputError as exc:
        message = str(exc)
    else:
        assume(False)
    COUNT["inputs"] += 1
    out = root / "out" / "plan"
    code, lines, outside = run_cli(["plan", src, "-o", out, "--no-plot"], root, out)
    assert_refused(code, lines, outside, message[:80])
    assert not out.exists()


@fuzz_settings()
@given(doc=S.broken(S.valid_trajectory()))
def test_check_command_on_broken_trajectories(root, doc):
    """``check``: a verdict (0 or 1) for a trajectory the reader takes, else exit 2, one line."""
    src = root / "t.json"
    src.write_text(json.dumps(doc))
    try:
        trajectory_from_dict(doc)
        ok = True
    except InputError:
        ok = False
    COUNT["inputs"] += 1
    code, lines, outside = run_cli(["check", src], root, root / "none")
    if ok:
        assert code in (0, 1) and not lines
    else:
        assert_refused(code, lines, outside)


@fuzz_settings()
@given(doc=S.broken(S.valid_scenario()))
def test_route_command_on_refused_scenarios(root, doc):
    """``route`` on a scenario the reader refuses: exit 2, one line naming the field."""
    try:
        scenario_from_dict(doc)
    except InputError:
        pass
    else:
        assume(False)
    COUNT["inputs"] += 1
    src = root / "s.json"
    src.write_text(json.dumps(doc))
    code, lines, outside = run_cli(["route", src], root, root / "none")
    assert_refused(code, lines, outside)


OPTION_VALUES = ["0", "-1", "1e308", "-1e308", "1e-308", "1e-9", "nan", "inf", "abc", "",
                 "10" + "0" * 400, "5@1e308", "1e308@5", "@", "1000", "2"]


@fuzz_settings()
@given(cmd=st.sampled_from([
    ("fit", ["--tolerance", "--speed", "--control-points", "--pieces", "--degree"]),
    ("check", ["--speed"]),
    ("top", ["--time-limit", "--iterations", "--stall", "--workers", "--seed"]),
    ("simulate", ["--duration", "--gust", "--wind", "--min-segment", "--packet-loss"]),
    ("plan", ["--time-limit", "--target", "--seed"]),
]), data=st.data())
def test_options_out_of_range(root, cmd, data):
    """Hostile option values are refused by the option's type before any work: exit 2, one
    line naming the option."""
    name, options = cmd
    opt = data.draw(st.sampled_from(options))
    value = data.draw(st.sampled_from(OPTION_VALUES))
    parser = __import__("aerospline.cli", fromlist=["build_parser"]).build_parser()
    sub = parser._subparsers._group_actions[0].choices[name]
    action = next(a for a in sub._actions if opt in a.option_strings)
    try:
        action.type(value)
    except Exception:  # noqa: BLE001 - argparse turns any type error into a usage error
        refused_value = True
    else:
        refused_value = False
    assume(refused_value)
    COUNT["inputs"] += 1
    args = {"fit": [], "check": ["t.json"], "top": ["i.txt"], "simulate": [], "plan": []}[name]
    out = root / "o"
    code, lines, outside = run_cli([name, *args, opt, value, "-o", out] if name in (
        "simulate", "plan") else [name, *args, opt, value], root, out)
    assert_refused(code, lines, outside, opt)


FLYING_OPTIONS = {
    "campaign": (["--runs", "2"], ["--runs", "--lose-vehicle", "--lose-window", "--seed",
                                   "--workers", "--planner-time-limit"]),
    "autopilot": (["--vehicle", "uav1"], ["--sysid", "--time-scale", "--epoch", "--seed",
                                          "--duration", "--loss", "--outage"]),
    "onboard": (["--vehicle", "uav1"], ["--base-port", "--time-scale", "--epoch", "--tick-rate",
                                        "--duration", "--loss", "--outage", "--seed"]),
    "ground": (["--key-file", "k.key"], ["--epoch", "--time-scale", "--base-port", "--seed",
                                         "--loss"]),
    "fleet": ([], ["--time-scale", "--seed", "--base-port", "--loss", "--startup"]),
}
FLYING_VALUES = OPTION_VALUES + ["0-1e308", "5-2", "1:1e308", "-1:2", "65536", "1023", "255",
                                 "0.96", "1e10", "4294967296"]


@fuzz_settings()
@given(name=st.sampled_from(sorted(FLYING_OPTIONS)), data=st.data())
def test_flying_system_and_campaign_options_out_of_range(root, name, data):
    """campaign, autopilot, onboard, ground and fleet: a hostile option value is refused by
    its cli/_options.py type before any program starts: exit 2, one line naming it."""
    args, options = FLYING_OPTIONS[name]
    opt = data.draw(st.sampled_from(options))
    value = data.draw(st.sampled_from(FLYING_VALUES))
    parser = __import__("aerospline.cli", fromlist=["build_parser"]).build_parser()
    sub = parser._subparsers._group_actions[0].choices[name]
    action = next(a for a in sub._actions if opt in a.option_strings)
    assert action.type is not None, f"{name} {opt}: must have a cli/_options.py type"
    try:
        action.type(value)
    except Exception:  # noqa: BLE001 - argparse turns any type error into a usage error
        refused_value = True
    else:
        refused_value = False
    assume(refused_value)
    COUNT["inputs"] += 1
    out = root / "o"
    code, lines, outside = run_cli([name, *args, opt, value, "-o", out], root, out)
    assert_refused(code, lines, outside, opt)
    assert not out.exists()


# -- plan folders: files deleted, foreign, edited, out of range -----------------------------------

@pytest.fixture(scope="module")
def plan_folder(tmp_path_factory):
    from tests._plan_fixture import write_fixture_plan

    return write_fixture_plan(tmp_path_factory.mktemp("fuzz-plan") / "plan")


def _damage_plan(draw, d: Path) -> None:
    """One to three damages to a plan folder: a listed file deleted, another mission's file
    copied in, plan.json or a trajectory broken (its digest kept or resealed)."""
    index_path = d / "plan.json"
    for _ in range(draw(st.integers(1, 3))):
        index = json.loads(index_path.read_text())
        files = sorted(index.get("files", {})) if isinstance(index.get("files"), dict) else []
        op = draw(st.sampled_from(["delete", "foreign", "index", "index", "trajectory"]))
        if op == "delete" and files:
            victim = d / draw(st.sampled_from(files))
            if victim.is_file():
                victim.unlink()
        elif op == "foreign":
            doc = draw(st.sampled_from(S.MISSIONS))
            (d / "mission.yaml").write_text(json.dumps(doc))
        elif op == "index":
            index_path.write_text(json.dumps(draw(S.broken(st.just(index)))))
        else:
            t = d / draw(st.sampled_from(["uav1", "uav2"])) / "trajectory.json"
            if not t.is_file():
                continue
            t.write_text(json.dumps(draw(S.broken(st.just(json.loads(t.read_text()))))))
            if draw(st.booleans()) and isinstance(index.get("files"), dict):
                from aerospline.io.plan_dir import digest

                rel = str(t.relative_to(d))
                index["files"][rel] = digest(t.read_bytes())
                index_path.write_text(json.dumps(index))


@fuzz_settings(weight=2)
@given(data=st.data())
def test_plan_folder_reader_on_damaged_folders(plan_folder, tmp_path_factory, data):
    """read_plan_dir on a damaged plan folder: a plan or one InputError line; and when it is
    refused, ``simulate`` exits 2 with one line and writes nothing."""
    import shutil

    from aerospline.io.plan_dir import read_plan_dir

    work = tmp_path_factory.mktemp("damaged")
    d = work / "plan"
    shutil.copytree(plan_folder, d)
    _damage_plan(data.draw, d)
    try:
        read_plan_dir(d)
        refused = False
    except InputError:
        refused = True
    refused_or_ok(read_plan_dir, d)
    if refused and data.draw(st.integers(0, 3)) == 0:  # a quarter of them through the command
        out = work / "sim"
        code, lines, outside = run_cli(["simulate", d, "-o", out, "--no-plot"], work, out)
        assert_refused(code, lines, outside)
        assert not out.exists()
    shutil.rmtree(work)


def test_zz_report_count(capsys):
    """Prints how many inputs this session generated (read by the long run)."""
    with capsys.disabled():
        print(f"\nfuzz: {COUNT['inputs']} generated inputs checked")
