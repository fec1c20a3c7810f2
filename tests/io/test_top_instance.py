"""Tests of the Chao-Golden-Wasil instance reader."""

from pathlib import Path

import numpy as np
import pytest

from aerospline.errors import InputError
from aerospline.io.top_instance import load_top_instance, parse_top_instance

BAD = Path(__file__).resolve().parents[1] / "data" / "bad"

TINY = "n 4\nm 2\ntmax 7.5\n0.0\t0.0\t0\n3.0\t4.0\t10\n6.0 0.0 5\n6.0\t8.0\t0\n\n"


def test_parses_header_and_points():
    """Header fields, tab- or space-separated points and a trailing blank line are read."""
    inst = parse_top_instance(TINY, name="tiny")
    assert (inst.name, inst.n_vehicles, inst.tmax) == ("tiny", 2, 7.5)
    assert inst.points.shape == (4, 2) and inst.scores.tolist() == [0.0, 10.0, 5.0, 0.0]
    assert (inst.start, inst.end) == (0, 3)


def test_distance_matrix_is_euclidean():
    """The distance matrix is Euclidean (3-4-5 triangles) and symmetric."""
    d = parse_top_instance(TINY).distance_matrix()
    assert d[0, 1] == 5.0 and d[1, 2] == 5.0 and d[0, 3] == 10.0
    assert np.array_equal(d, d.T) and np.all(np.diag(d) == 0.0)


def test_load_names_instance_after_file(tmp_path):
    """load_top_instance takes the name from the file name without .txt."""
    path = tmp_path / "p9.2.a.txt"
    path.write_text(TINY)
    assert load_top_instance(path).name == "p9.2.a"


@pytest.mark.parametrize(
    ("file", "message"),
    [
        ("top_score_not_number.txt", r"top_score_not_number:5: point 1 score: must be a number"),
        ("top_missing_points.txt", r"points: must be n = 5 lines after the header, got 3"),
        ("top_bad_header.txt", r"top_bad_header:2: m: must be a 'm <value>' line"),
    ],
)
def test_bad_files_name_line_and_field(file, message):
    """Each broken file in tests/data/bad raises InputError naming its line and field."""
    with pytest.raises(InputError, match=message):
        load_top_instance(BAD / file)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", r":1: n: must be a 'n <value>' line, got EOF"),
        ("n 2.5\n", r":1: n: must be an integer"),
        ("n 2\nm 0\n", r":2: m: must be in \[1, 64\], got 0"),
        ("n 2\nm 1\ntmax -1\n", r":3: tmax: must be >= 0"),
        ("n 2\nm 1\ntmax nan\n", r":3: tmax: must be finite"),
        ("n 2\nm 1\ntmax 1\n0 0 0\n1 1\n", r":5: point 1: must be 'x y score'"),
        ("n 2\nm 1\ntmax 1\n0 0 0\n1 1 -3\n", r":5: point 1 score: must be >= 0"),
    ],
)
def test_malformed_text(text, message):
    """Malformed headers and point lines raise InputError with line and field."""
    with pytest.raises(InputError, match=message):
        parse_top_instance(text, name="x")
