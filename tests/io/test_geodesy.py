"""WGS-84 <-> local north/east (aerospline.io.geodesy)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aerospline.errors import InputError
from aerospline.io.geodesy import geodetic_to_ne, ne_to_geodetic, origin_from_deg, origin_to_deg

A_M = 6378137.0  # WGS-84 semi-major axis
F = 1 / 298.257223563
E2 = F * (2 - F)

ORIGIN = origin_from_deg(35.76, -120.80)


def radii_m(lat_deg: float) -> tuple[float, float]:
    """Meridian (M) and prime-vertical (N) radii of curvature of WGS-84, closed form."""
    s2 = math.sin(math.radians(lat_deg)) ** 2
    n = A_M / math.sqrt(1 - E2 * s2)
    m = A_M * (1 - E2) / (1 - E2 * s2) ** 1.5
    return m, n


def test_origin_maps_to_zero():
    """The origin itself is (0, 0) in the local frame, at any planning altitude."""
    for alt in (0.0, 120.0, 3000.0):
        assert np.allclose(geodetic_to_ne(35.76, -120.80, ORIGIN, altitude_m=alt), 0, atol=1e-9)


def test_origin_degrees_round_trip():
    """origin_to_deg inverts origin_from_deg."""
    assert origin_to_deg(ORIGIN) == pytest.approx((35.76, -120.80), abs=1e-12)


@pytest.mark.parametrize("lat0", [0.0, 35.76, -60.0])
def test_small_offsets_match_radii_of_curvature(lat0):
    """100 m offsets agree with M dphi, N cos(phi) dlambda to 0.1 mm (closed-form reference)."""
    # along a parallel the point also drifts poleward by tan(phi) e^2 / (2 N): the parallel's
    # curvature seen in the tangent plane, 1.4 mm at 60 deg for e = 100 m
    origin = origin_from_deg(lat0, 10.0)
    m, n = radii_m(lat0)
    dlat = math.degrees(100.0 / m)
    dlon = math.degrees(100.0 / (n * math.cos(math.radians(lat0))))
    ne = geodetic_to_ne([lat0 + dlat, lat0], [10.0, 10.0 + dlon], origin)
    drift_m = math.tan(math.radians(lat0)) * 100.0**2 / (2 * n)
    assert ne[0] == pytest.approx([100.0, 0.0], abs=1e-4)
    assert ne[1] == pytest.approx([drift_m, 100.0], abs=1e-4)


def test_altitude_scales_distances_like_the_radius():
    """At altitude h an east offset grows by (N + h) / N (the plane is raised with the points)."""
    _, n = radii_m(35.76)
    e0 = geodetic_to_ne(35.76, -120.79, ORIGIN, altitude_m=0.0)[1]
    e1 = geodetic_to_ne(35.76, -120.79, ORIGIN, altitude_m=5000.0)[1]
    assert e1 / e0 == pytest.approx((n + 5000.0) / n, rel=1e-6)


def test_vectorized_shapes():
    """Arrays of any shape map to shape + (2,) and back."""
    lat = np.full((3, 4), 35.77)
    lon = np.linspace(-120.81, -120.79, 12).reshape(3, 4)
    ne = geodetic_to_ne(lat, lon, ORIGIN, altitude_m=120.0)
    assert ne.shape == (3, 4, 2)
    lat2, lon2 = ne_to_geodetic(ne, ORIGIN, altitude_m=120.0)
    assert lat2.shape == (3, 4) and np.allclose(lat2, lat, atol=1e-10)
    assert np.allclose(lon2, lon, atol=1e-10)


def test_empty_input():
    """Empty input gives empty output, not a pymap3d error."""
    assert geodetic_to_ne([], [], ORIGIN).shape == (0, 2)
    lat, lon = ne_to_geodetic(np.zeros((0, 2)), ORIGIN)
    assert lat.shape == (0,) and lon.shape == (0,)


def test_north_and_east_directions():
    """Moving north increases north_m; moving east increases east_m (x north, y east)."""
    ne = geodetic_to_ne([35.77, 35.76], [-120.80, -120.79], ORIGIN)
    assert ne[0, 0] > 1000 and abs(ne[0, 1]) < 1e-6
    assert ne[1, 1] > 800 and abs(ne[1, 0]) < 0.1


def test_non_finite_is_input_error():
    """NaN positions are an InputError naming the field, never a numpy traceback."""
    with pytest.raises(InputError, match="lat_deg"):
        geodetic_to_ne(float("nan"), -120.8, ORIGIN)
    with pytest.raises(InputError, match="pos_ne_m"):
        ne_to_geodetic([[np.inf, 0.0]], ORIGIN)
    with pytest.raises(InputError, match="pos_ne_m"):
        ne_to_geodetic([1.0, 2.0, 3.0], ORIGIN)


@settings(deadline=None, max_examples=40)
@given(
    n=st.floats(-20_000, 20_000), e=st.floats(-20_000, 20_000),
    alt=st.floats(0, 3000), lat0=st.floats(-70, 70), lon0=st.floats(-179, 179),
)
def test_round_trip_local_geodetic_local(n, e, alt, lat0, lon0):
    """ne -> geodetic -> ne returns the point within 1e-6 m (20 km box, any altitude)."""
    origin = origin_from_deg(lat0, lon0)
    lat, lon = ne_to_geodetic([[n, e]], origin, altitude_m=alt)
    back = geodetic_to_ne(lat, lon, origin, altitude_m=alt)
    assert np.allclose(back, [[n, e]], atol=1e-6)


@settings(deadline=None, max_examples=40)
@given(dlat=st.floats(-0.1, 0.1), dlon=st.floats(-0.1, 0.1), alt=st.floats(0, 3000))
def test_round_trip_geodetic_local_geodetic(dlat, dlon, alt):
    """geodetic -> ne -> geodetic returns the point within 1e-10 degrees."""
    lat, lon = 35.76 + dlat, -120.80 + dlon
    ne = geodetic_to_ne(lat, lon, ORIGIN, altitude_m=alt)
    lat2, lon2 = ne_to_geodetic(ne, ORIGIN, altitude_m=alt)
    assert float(lat2) == pytest.approx(lat, abs=1e-10)
    assert float(lon2) == pytest.approx(lon, abs=1e-10)


def test_point_to_geodetic_agrees_with_the_array_conversion():
    # the autopilot's per-report conversion: the same points to well below a millimetre
    # (1e-9 deg is 0.1 mm), from the origin out to 20 km, at two planning altitudes
    from aerospline.io.geodesy import PointToGeodetic

    o = origin_from_deg(35.76, -120.80, 50.0)
    rng = np.random.default_rng(3)
    pts = np.vstack([[0.0, 0.0], rng.uniform(-20000.0, 20000.0, (200, 2))])
    for alt in (0.0, 120.0):
        lat, lon = ne_to_geodetic(pts, o, altitude_m=alt)
        one = PointToGeodetic(o, altitude_m=alt)
        got = np.array([one(n, e) for n, e in pts])
        assert np.max(np.abs(got[:, 0] - lat)) < 1e-9
        assert np.max(np.abs(got[:, 1] - lon)) < 1e-9
        # and back: the local frame again to a millimetre
        back = geodetic_to_ne(got[:, 0], got[:, 1], o, altitude_m=alt)
        assert np.max(np.abs(back - pts)) < 1e-3
