"""Path CSV files (x_north_m,y_east_m): round trip, the packaged example, bad files by name."""

from pathlib import Path

import numpy as np
import pytest

from aerospline.errors import InputError
from aerospline.io.path_csv import (
    format_path_csv,
    parse_path_csv,
    read_example_path,
    read_path_csv,
    write_path_csv,
)

BAD = Path(__file__).resolve().parents[1] / "data" / "bad"


def test_round_trip_is_lossless(tmp_path):
    """write then read gives back the same floats bit for bit."""
    pts = np.random.default_rng(3).normal(0, 1e4, (50, 2))
    f = tmp_path / "p.csv"
    write_path_csv(pts, f)
    assert f.read_text().splitlines()[0] == "x_north_m,y_east_m"
    np.testing.assert_array_equal(read_path_csv(f), pts)


def test_columns_by_header_extra_ignored():
    """Columns are found by name; order is free, extra columns, blanks and comments ignored."""
    text = "# a comment\ny_east_m, t_s ,x_north_m\n\n5,0,1\n6,1,2\n"
    np.testing.assert_array_equal(parse_path_csv(text), [[1.0, 5.0], [2.0, 6.0]])


def test_example_path_shipped():
    """The packaged example path reads as 400-odd points over about 8 km."""
    p = read_example_path()
    assert p.shape[1] == 2 and 400 <= p.shape[0] <= 430
    assert 7500 < np.hypot(*np.diff(p, axis=0).T).sum() < 8500


@pytest.mark.parametrize("name,message", [
    ("path_wrong_header.csv", "line 1: header must name columns x_north_m,y_east_m"),
    ("path_not_a_number.csv", "line 3, column y_east_m: must be a number, got 'abc'"),
    ("path_nan.csv", "line 4, column x_north_m: must be finite, got 'nan'"),
    ("path_missing_value.csv", "line 3, column y_east_m: must be a number, got nothing"),
    ("path_one_point.csv", "must hold at least two points, got 1"),
])
def test_bad_files_name_line_and_column(name, message):
    """Each broken file in tests/data/bad raises InputError naming line and column."""
    with pytest.raises(InputError) as exc:
        read_path_csv(BAD / name)
    assert message in str(exc.value) and name in str(exc.value)


def test_missing_and_empty_files(tmp_path):
    """A missing file and an empty file are InputErrors, not OSErrors."""
    with pytest.raises(InputError, match="no such file"):
        read_path_csv(tmp_path / "nope.csv")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(InputError, match="empty file"):
        read_path_csv(tmp_path / "empty.csv")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match="UTF-8"):
        read_path_csv(tmp_path / "bin.csv")


def test_format_rejects_bad_shape():
    """format_path_csv names points_ne_m on a wrong shape."""
    with pytest.raises(InputError, match="points_ne_m"):
        format_path_csv(np.zeros((3, 3)))
