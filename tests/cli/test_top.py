"""Tests of ``aerospline top``."""

import argparse
import json
import math
from pathlib import Path

import pytest

from aerospline.cli import main, top
from aerospline.errors import InputError

BAD = Path(__file__).resolve().parents[1] / "data" / "bad"

# start (0,0), end (10,0); the high-score pair sits off the axis
TINY = (
    "n 7\nm 2\ntmax 14.0\n"
    "0.0\t0.0\t0\n"
    "5.0\t4.0\t20\n"
    "5.0\t-4.0\t20\n"
    "2.0\t1.0\t1\n"
    "8.0\t1.0\t1\n"
    "5.0\t9.0\t50\n"
    "10.0\t0.0\t0\n"
)


def _run(argv):
    parser = argparse.ArgumentParser()
    top.register(parser.add_subparsers())
    args = parser.parse_args(["top", *argv])
    return args.func(args)


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.2.a.txt"
    path.write_text(TINY)
    return path


def test_json_output(tiny, capsys):
    """--json prints instance, score, routes from start to end within tmax, and seconds."""
    assert _run([str(tiny), "--json", "--time-limit", "2", "--seed", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"instance", "score", "routes", "seconds"}
    assert out["instance"] == "tiny.2.a" and len(out["routes"]) == 2
    pts = [(0, 0), (5, 4), (5, -4), (2, 1), (8, 1), (5, 9), (10, 0)]
    for r in out["routes"]:
        assert r[0] == 0 and r[-1] == 6
        length = sum(math.dist(pts[a], pts[b]) for a, b in zip(r[:-1], r[1:], strict=True))
        assert length <= 14.0
    # the 50-point node needs 2*sqrt(25+81) = 20.6 > 14: the optimum takes both 20s and both 1s
    assert out["score"] == 42.0


def test_greedy_flag_and_text_output(tiny, capsys):
    """--greedy runs the baseline; text output lists every vehicle's route and length."""
    assert _run([str(tiny), "--greedy"]) == 0
    text = capsys.readouterr().out
    assert "greedy" in text and text.count("\n  vehicle ") == 2 and "length" in text


def test_unreachable_end_gives_idle_vehicles(tmp_path, capsys):
    """tmax below the start-end distance: score 0 and empty routes, exit 0."""
    path = tmp_path / "short.2.a.txt"
    path.write_text(TINY.replace("tmax 14.0", "tmax 9.0"))
    assert _run([str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["score"] == 0.0 and out["routes"] == [[], []]


def test_bad_file_is_input_error():
    """A malformed instance raises InputError naming line and field (exit 2 in main)."""
    with pytest.raises(InputError, match=r":5: point 1 score"):
        _run([str(BAD / "top_score_not_number.txt")])


def test_bad_time_limit(tiny, capsys):
    """A non-positive or a 1e-9 s --time-limit is rejected with one line, exit 2."""
    for bad in ("0", "1e-9", "1e308"):
        assert main(["top", str(tiny), "--time-limit", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"aerospline top: error: --time-limit: must be in [0.001, 86400] s, "
                       f"got '{bad}'"]
