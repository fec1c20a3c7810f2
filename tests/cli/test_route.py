"""Tests of ``aerospline route``."""

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from aerospline.cli import route
from aerospline.errors import InputError

DATA = Path(__file__).resolve().parents[1] / "data"
NFZ = DATA / "scenarios" / "nfz-10km.json"


def _run(argv):
    parser = argparse.ArgumentParser()
    route.register(parser.add_subparsers())
    args = parser.parse_args(["route", *argv])
    return args.func(args)


def test_json_output(capsys):
    """--json prints length, seconds and a path with points at most 5 m apart, end to end."""
    assert _run([str(NFZ), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"length_m", "seconds", "path"}
    pts = np.array(out["path"])
    assert np.hypot(*np.diff(pts, axis=0).T).max() <= 5.0 + 1e-9
    assert np.allclose(pts[0], [1000, 1000]) and np.allclose(pts[-1], [9000, 9000])
    assert out["seconds"] == pytest.approx(out["length_m"] / 22.0, abs=1e-2)
    assert out["length_m"] <= 12150.0


def test_text_output(capsys):
    """Plain output states the length and flight time."""
    assert _run([str(NFZ)]) == 0
    text = capsys.readouterr().out
    assert "length" in text and "flight time" in text


def test_bad_file_is_an_input_error():
    """A broken scenario raises InputError naming the field (main maps it to exit 2)."""
    with pytest.raises(InputError, match="turning_radius_m"):
        _run([str(DATA / "bad" / "scenario_no_radius.json")])


def test_route_is_a_registered_command():
    """'route' is listed in the dispatcher's COMMANDS."""
    from aerospline.cli import COMMANDS

    assert "route" in COMMANDS


def test_main_exit_codes(capsys):
    """Through main(): 0 on success, 2 with a one-line message on a bad file."""
    from aerospline.cli import main

    assert main(["route", str(NFZ)]) == 0
    assert main(["route", str(DATA / "bad" / "scenario_bad_heading.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "start.heading_deg" in err[0]
