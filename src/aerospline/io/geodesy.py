"""WGS-84 <-> the mission's local north/east frame (pymap3d, geodetic <-> NED).

The local frame is the NED tangent plane at the mission origin raised to the planning altitude:
the reference point is ``(origin.lat, origin.lon, origin.height_m + altitude_m)`` and every mission
position lies at that same ellipsoidal height. North and east are the NED components; the down
component (the Earth's curvature drop, about 1.3 m at 4 km) is dropped going out and solved for
coming back, so the round trip is exact to well below a millimetre.

Degrees appear here because this is the I/O edge; the domain keeps :class:`GeoOrigin` in radians.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d

from aerospline.errors import InputError
from aerospline.mission.spec import GeoOrigin

__all__ = ["PointToGeodetic", "geodetic_to_ne", "ne_to_geodetic", "origin_from_deg",
           "origin_to_deg"]


def origin_from_deg(lat_deg: float, lon_deg: float, height_m: float = 0.0) -> GeoOrigin:
    """The :class:`GeoOrigin` at ``lat_deg``, ``lon_deg`` (WGS-84) and ellipsoidal ``height_m``.

    >>> round(origin_from_deg(35.76, -120.80).lat_rad, 6)
    0.62413
    """
    return GeoOrigin(math.radians(lat_deg), math.radians(lon_deg), float(height_m))


def origin_to_deg(origin: GeoOrigin) -> tuple[float, float]:
    """``(lat_deg, lon_deg)`` of ``origin``."""
    return math.degrees(origin.lat_rad), math.degrees(origin.lon_rad)


def _ref(origin: GeoOrigin, altitude_m: float) -> tuple[float, float, float]:
    lat0, lon0 = origin_to_deg(origin)
    return lat0, lon0, origin.height_m + float(altitude_m)


def geodetic_to_ne(lat_deg, lon_deg, origin: GeoOrigin, *, altitude_m: float = 0.0) -> np.ndarray:
    """Local (north_m, east_m) of WGS-84 points at the planning altitude.

    Parameters
    ----------
    lat_deg, lon_deg : float or array
        Geodetic latitude and longitude, degrees (broadcast together).
    origin : GeoOrigin
        Anchor of the local frame.
    altitude_m : float
        Planning altitude above the origin, m; the points are taken at this height too.

    Returns
    -------
    ndarray, shape ``broadcast(lat, lon).shape + (2,)``
        Columns north_m, east_m.

    Examples
    --------
    >>> o = origin_from_deg(35.76, -120.80)
    >>> geodetic_to_ne(35.76, -120.80, o).tolist()
    [0.0, 0.0]
    >>> geodetic_to_ne([35.76, 35.77], [-120.80, -120.80], o).round(1).tolist()
    [[0.0, 0.0], [1109.5, 0.0]]
    """
    lat = np.asarray(lat_deg, dtype=float)
    lon = np.asarray(lon_deg, dtype=float)
    lat, lon = np.broadcast_arrays(lat, lon)
    if not (np.all(np.isfinite(lat)) and np.all(np.isfinite(lon))):
        raise InputError(f"lat_deg/lon_deg: must be finite, got {lat.tolist()}, {lon.tolist()}")
    if lat.size == 0:
        return np.zeros(lat.shape + (2,))
    lat0, lon0, h0 = _ref(origin, altitude_m)
    n, e, _ = pymap3d.geodetic2ned(lat, lon, np.full(lat.shape, h0), lat0, lon0, h0, deg=True)
    return np.stack([np.asarray(n, dtype=float), np.asarray(e, dtype=float)], axis=-1) + 0.0


def ne_to_geodetic(pos_ne_m, origin: GeoOrigin, *, altitude_m: float = 0.0,
                   iterations: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """WGS-84 ``(lat_deg, lon_deg)`` of local points, the inverse of :func:`geodetic_to_ne`.

    Parameters
    ----------
    pos_ne_m : array (..., 2)
        Local positions (north_m, east_m).
    origin : GeoOrigin
        Anchor of the local frame.
    altitude_m : float
        Planning altitude above the origin, m.
    iterations : int
        Fixed-point steps that solve for the NED down component putting each point at the
        planning height (each step cuts the height error by about (distance / R)^2).

    Returns
    -------
    lat_deg, lon_deg : ndarray, shape ``pos_ne_m.shape[:-1]``

    Examples
    --------
    >>> o = origin_from_deg(35.76, -120.80)
    >>> lat, lon = ne_to_geodetic([[0.0, 0.0]], o)
    >>> round(float(lat[0]), 9), round(float(lon[0]), 9)
    (35.76, -120.8)
    """
    p = np.asarray(pos_ne_m, dtype=float)
    if p.shape[-1:] != (2,):
        raise InputError(f"pos_ne_m: must have shape (..., 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"pos_ne_m: must be finite, got {p.tolist()}")
    if p.size == 0:
        return np.zeros(p.shape[:-1]), np.zeros(p.shape[:-1])
    lat0, lon0, h0 = _ref(origin, altitude_m)
    n, e = p[..., 0], p[..., 1]
    d = np.zeros(n.shape)
    for _ in range(max(1, iterations)):
        lat, lon, h = pymap3d.ned2geodetic(n, e, d, lat0, lon0, h0, deg=True)
        # raising the point by dh means moving it up (down decreases) by about dh
        d = d + (np.asarray(h) - h0)
    lat, lon, _ = pymap3d.ned2geodetic(n, e, d, lat0, lon0, h0, deg=True)
    return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)


# WGS-84
_A_M = 6378137.0
_F = 1.0 / 298.257223563
_E2 = _F * (2.0 - _F)


class PointToGeodetic:
    """:func:`ne_to_geodetic` for one point at a time, in plain floats: for a loop that reports
    positions many times a second (the autopilot's GLOBAL_POSITION_INT), where pymap3d's array
    code costs milliseconds per call.

    The same solution: the local point is taken in the NED frame at the raised origin, the
    down component solved for by the same fixed-point steps so the point lies at the planning
    height; NED -> ECEF is the rotation of the tangent frame, ECEF -> geodetic Bowring's
    iteration (run until the latitude changes by less than 1e-13 rad, about 1 um). Agrees with
    :func:`ne_to_geodetic` to well below a millimetre (tests).

    >>> o = origin_from_deg(35.76, -120.80)
    >>> lat, lon = PointToGeodetic(o)(0.0, 0.0)
    >>> round(lat, 9), round(lon, 9)
    (35.76, -120.8)
    """

    def __init__(self, origin: GeoOrigin, *, altitude_m: float = 0.0,
                 iterations: int = 3) -> None:
        lat0, lon0 = origin.lat_rad, origin.lon_rad
        self.h0_m = origin.height_m + float(altitude_m)
        self.iterations = max(1, int(iterations))
        sl, cl, so, co = math.sin(lat0), math.cos(lat0), math.sin(lon0), math.cos(lon0)
        n0 = _A_M / math.sqrt(1.0 - _E2 * sl * sl)
        self._x0 = ((n0 + self.h0_m) * cl * co, (n0 + self.h0_m) * cl * so,
                    (n0 * (1.0 - _E2) + self.h0_m) * sl)
        self._rot = (sl, cl, so, co)

    def _geodetic(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        sl, cl, so, co = self._rot
        x = self._x0[0] - sl * co * n - so * e - cl * co * d
        y = self._x0[1] - sl * so * n + co * e - cl * so * d
        z = self._x0[2] + cl * n - sl * d
        lon = math.atan2(y, x)
        p = math.hypot(x, y)
        lat = math.atan2(z, p * (1.0 - _E2))
        h = 0.0
        for _ in range(10):
            s = math.sin(lat)
            nn = _A_M / math.sqrt(1.0 - _E2 * s * s)
            h = p / math.cos(lat) - nn
            new = math.atan2(z, p * (1.0 - _E2 * nn / (nn + h)))
            done = abs(new - lat) < 1e-13
            lat = new
            if done:
                break
        s = math.sin(lat)
        h = p / math.cos(lat) - _A_M / math.sqrt(1.0 - _E2 * s * s)
        return lat, lon, h

    def __call__(self, north_m: float, east_m: float) -> tuple[float, float]:
        """``(lat_deg, lon_deg)`` of the local point (``north_m``, ``east_m``)."""
        n, e = float(north_m), float(east_m)
        if not (math.isfinite(n) and math.isfinite(e)):
            raise InputError(f"pos_ne_m: must be finite, got {[n, e]}")
        d = 0.0
        for _ in range(self.iterations):
            _lat, _lon, h = self._geodetic(n, e, d)
            d += h - self.h0_m
        lat, lon, _h = self._geodetic(n, e, d)
        return math.degrees(lat), math.degrees(lon)
