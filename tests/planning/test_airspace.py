"""Tests of the Airspace validity queries against shapely directly."""

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from aerospline.errors import InputError
from aerospline.planning.airspace import Airspace, NoFlyZone

SQUARE = [[400, 400], [600, 400], [600, 600], [400, 600]]
TRI = [[100, 700], [300, 700], [200, 900]]


@pytest.fixture
def airspace():
    """A 1 km area with a square and a triangle, buffered by 20 m."""
    return Airspace((0, 1000, 0, 1000), [NoFlyZone("square", SQUARE), NoFlyZone("tri", TRI)],
                    20.0)


def test_is_free_matches_shapely(airspace):
    """is_free equals 'inside the area and not intersecting any Polygon(v).buffer(b)'."""
    rng = np.random.default_rng(0)
    pts = rng.uniform(-50, 1050, (5000, 2))
    zones = [Polygon(SQUARE).buffer(20.0), Polygon(TRI).buffer(20.0)]
    inside = (pts >= 0).all(1) & (pts <= 1000).all(1)
    hit = np.zeros(len(pts), bool)
    for z in zones:
        hit |= shapely.intersects_xy(z, pts[:, 0], pts[:, 1])
    assert np.array_equal(airspace.is_free(pts), inside & ~hit)


def test_boundary_rules(airspace):
    """The area boundary is free; the buffered zone boundary is not."""
    assert airspace.is_free([0.0, 0.0]) and airspace.is_free([1000.0, 500.0])
    assert not airspace.is_free([380.0, 500.0])  # exactly on the 20 m buffer edge
    assert airspace.is_free([379.9, 500.0])


def test_margin_is_conservative(airspace):
    """Points free with margin m are farther than m (less arc tolerance) from every zone."""
    rng = np.random.default_rng(2)
    pts = rng.uniform(0, 1000, (3000, 2))
    free = airspace.is_free(pts, margin_m=5.0)
    union = shapely.union_all(airspace.buffered_zones)
    d = shapely.distance(union, shapely.points(pts[free]))
    assert d.min() >= 5.0 * np.cos(np.pi / 64) - 1e-9
    assert not airspace.is_free([2.0, 500.0], margin_m=5.0)


def test_zone_containing_names_the_zone(airspace):
    """zone_containing names the zone or the area, None when free."""
    assert airspace.zone_containing([500, 500]) == "square"
    assert airspace.zone_containing([200, 790]) == "tri"
    assert airspace.zone_containing([-1, 5]) == "outside the operating area"
    assert airspace.zone_containing([50, 50]) is None


def test_empty_input_and_no_zones():
    """An empty point array gives an empty answer; no zones means only the area counts."""
    a = Airspace((0, 10, 0, 10))
    assert a.is_free(np.empty((0, 2))).shape == (0,)
    assert a.is_free([[5, 5], [11, 5]]).tolist() == [True, False]


def test_bad_input():
    """Degenerate areas, zones and buffers raise InputError naming the field."""
    with pytest.raises(InputError, match="area"):
        Airspace((10, 0, 0, 10))
    with pytest.raises(InputError, match="buffer_m"):
        Airspace((0, 10, 0, 10), [], -1.0)
    with pytest.raises(InputError, match="vertices"):
        NoFlyZone("bad", [[0, 0], [1, 1]])
    with pytest.raises(InputError, match="bowtie"):
        Airspace((0, 10, 0, 10), [NoFlyZone("bowtie", [[0, 0], [5, 5], [5, 0], [0, 5]])])
