"""``aerospline fit``: summary, JSON output, files, exit codes."""

import json

import numpy as np
import pytest

from aerospline.cli import COMMANDS, main
from aerospline.io.path_csv import write_path_csv
from aerospline.io.trajectory_json import read_trajectory


@pytest.fixture(scope="module")
def small_csv(tmp_path_factory):
    """A short L-shaped path with a 100 m turn, as CSV."""
    a = np.linspace(0.0, 300.0, 16)
    ang = np.linspace(0.0, np.pi / 2, 9)[1:]
    arc = np.stack([300.0 + 100.0 * np.sin(ang), 100.0 - 100.0 * np.cos(ang)], axis=1)
    leg = np.stack([np.full(15, 400.0), 100.0 + np.linspace(20.0, 300.0, 15)], axis=1)
    pts = np.concatenate([np.stack([a, np.zeros_like(a)], axis=1), arc, leg])
    f = tmp_path_factory.mktemp("fit") / "l.csv"
    write_path_csv(pts, f)
    return f


def test_fit_is_a_command():
    """fit is registered in COMMANDS."""
    assert "fit" in COMMANDS


def test_default_example_summary(capsys):
    """With no PATH the packaged example path is fitted within 2 m; exit 0."""
    assert main(["fit"]) == 0
    out = capsys.readouterr().out
    assert "example path" in out and "pieces:" in out and "tolerance 2 m: met" in out
    assert "fit time:" in out and "RMS" in out


def test_output_file_and_json(small_csv, tmp_path, capsys):
    """-o writes a trajectory JSON that reads back; --json prints the same document."""
    out_file = tmp_path / "t.json"
    assert main(["fit", str(small_csv), "-o", str(out_file), "--json", "--tolerance", "1",
                 "--speed", "25"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["format"] == "aerospline.trajectory/1" and doc["speed_mps"] == 25.0
    assert doc["max_deviation_m"] <= 1.0
    traj = read_trajectory(out_file)
    assert len(traj.pieces) == len(doc["pieces"])
    np.testing.assert_allclose(traj.pieces[0].control_points_ne_m[0], [0.0, 0.0])


def test_pieces_one_is_the_paper_fit(small_csv, capsys):
    """--pieces 1 gives a single piece and exits 0 even when the tolerance is not met."""
    assert main(["fit", str(small_csv), "--pieces", "1", "--tolerance", "0.01",
                 "--control-points", "8", "--degree", "3"]) == 0
    out = capsys.readouterr().out
    assert "pieces:    1 x 8 control points, degree 3" in out and "NOT met" in out


def test_unreachable_tolerance_exits_1(small_csv, capsys):
    """A tolerance no segment can meet is a negative verdict: exit 1 with a warning line."""
    assert main(["fit", str(small_csv), "--tolerance", "0.01"]) == 1
    captured = capsys.readouterr()
    assert "NOT met" in captured.out and "warning: tolerance_m" in captured.err


@pytest.mark.parametrize("argv,message", [
    (["fit", "/no/such/path.csv"], "no such file"),
    (["fit", "--tolerance", "0"], "--tolerance: must be in [0.01, 10000] m"),
    (["fit", "--pieces", "0"], "pieces"),
    (["fit", "--control-points", "3"], "n_control"),
])
def test_bad_input_exits_2(argv, message, capsys):
    """Bad input is one error line on stderr and exit 2, never a traceback."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1
