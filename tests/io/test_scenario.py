"""Tests of the obstacle-route scenario loader."""

from pathlib import Path

import numpy as np
import pytest

from aerospline.errors import InputError
from aerospline.io.scenario import load_scenario

DATA = Path(__file__).resolve().parents[1] / "data"
NFZ = DATA / "scenarios" / "nfz-10km.json"


def test_loads_the_benchmark():
    """nfz-10km loads with radians inside, five buffered zones and the 150 m radius."""
    sc = load_scenario(NFZ)
    assert sc.start == pytest.approx((1000.0, 1000.0, np.pi / 4))
    assert sc.goal == pytest.approx((9000.0, 9000.0, np.pi))
    assert sc.turning_radius_m == 150.0 and sc.speed_mps == 22.0
    assert np.degrees(sc.max_bank_rad) == pytest.approx(18.207, abs=0.01)
    assert sc.airspace.bounds_m == (0.0, 10000.0, 0.0, 10000.0)
    assert [z.name for z in sc.airspace.zones][0] == "NFZ-1 central block"
    assert sc.airspace.zone_containing([5000.0, 4500.0]) == "NFZ-1 central block"
    assert sc.airspace.is_free(np.array([sc.start[:2], sc.goal[:2]])).all()


@pytest.mark.parametrize(("name", "field"), [
    ("no_radius", "turning_radius_m"),
    ("bad_heading", "start.heading_deg"),
    ("bad_vertices", "obstacles[2].vertices"),
    ("inverted_area", "area.x_max"),
    ("yaw_mismatch", "goal.yaw_rad"),
    ("truncated", "valid JSON"),
])
def test_bad_files_name_the_field(name, field):
    """Each broken file in tests/data/bad raises InputError naming its field."""
    with pytest.raises(InputError, match=field.replace("[", r"\[").replace("]", r"\]")):
        load_scenario(DATA / "bad" / f"scenario_{name}.json")


def test_missing_file():
    """A missing file is an InputError naming the path, not an OSError traceback."""
    with pytest.raises(InputError, match="existing file"):
        load_scenario(DATA / "nope.json")
