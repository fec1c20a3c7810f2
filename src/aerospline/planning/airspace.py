"""The operating area and its buffered no-fly zones, seen by planners only through validity queries.

A planner never handles polygons (the OMPL split of concerns): it asks :meth:`Airspace.is_free`
whether points are valid, optionally with an extra clearance ``margin_m`` so that sampled checks
can be made conservative (points sampled ``s`` m apart and free with margin ``>= s/2`` guarantee
the whole polyline between them is free).

Zones are buffered exactly as the benchmark README specifies: ``Polygon(vertices).buffer(buffer_m)``
(round joins, 16 segments per quarter circle). A point is invalid if it lies inside **or on** a
buffered zone, or outside the area (the area's boundary itself is valid).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import shapely
from shapely.geometry import Polygon

from aerospline.errors import InputError

#: Segments per quarter circle of the buffers (shapely default, benchmark README).
QUAD_SEGS = 16


class AirspaceLike(Protocol):
    """What a planner needs from the world: validity of points (north_m, east_m)."""

    def is_free(self, points_ne, *, margin_m: float = 0.0) -> np.ndarray: ...

    @property
    def bounds_m(self) -> tuple[float, float, float, float]: ...


@dataclass(frozen=True, eq=False)
class NoFlyZone:
    """A named no-fly polygon, vertices (n, 2) in (north_m, east_m), before buffering.

    ``buffer_m`` is the zone's own safety buffer, m; None takes the airspace's. The mission's
    zones are this type too (:class:`aerospline.mission.spec.Mission`).
    """

    name: str
    vertices_ne_m: np.ndarray
    buffer_m: float | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name != ""):
            raise InputError(f"zone.name: must be a non-empty string, got {self.name!r}")
        v = np.asarray(self.vertices_ne_m, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
            raise InputError(f"zone {self.name!r}.vertices: must be >= 3 points (north_m, east_m), "
                             f"got shape {np.shape(self.vertices_ne_m)}")
        if not np.all(np.isfinite(v)):
            raise InputError(f"zone {self.name!r}.vertices: must be finite, got {v.tolist()}")
        object.__setattr__(self, "vertices_ne_m", v)
        if self.buffer_m is not None and not (np.isfinite(self.buffer_m) and self.buffer_m >= 0):
            raise InputError(f"zone {self.name!r}.buffer_m: must be a finite number >= 0, "
                             f"got {self.buffer_m!r}")


@dataclass
class Airspace:
    """An operating area (a rectangle, or a polygon inside it) with buffered no-fly zones.

    Parameters
    ----------
    bounds_m : (north_min, north_max, east_min, east_max)
        Operating area, m; points on its boundary are valid. With ``area_ne_m`` it is the
        polygon's bounding box (see :meth:`from_polygon`).
    zones : sequence of NoFlyZone
        Unbuffered no-fly polygons.
    buffer_m : float
        Safety buffer around every zone without a buffer of its own, m (>= 0).
    area_ne_m : (n, 2), optional
        Operating-area polygon (north_m, east_m); points must also lie inside it.
    """

    bounds_m: tuple[float, float, float, float]
    zones: Sequence[NoFlyZone] = ()
    buffer_m: float = 0.0
    area_ne_m: np.ndarray | None = None
    _cache: dict = field(default_factory=dict, init=False, repr=False)

    @classmethod
    def from_polygon(cls, area_ne_m, zones: Sequence[NoFlyZone] = (),
                     buffer_m: float = 0.0) -> Airspace:
        """An airspace whose operating area is the polygon ``area_ne_m`` (n >= 3, open)."""
        a = np.asarray(area_ne_m, dtype=float)
        if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 3 or not np.all(np.isfinite(a)):
            raise InputError(f"area: must be >= 3 finite points (north_m, east_m), got shape "
                             f"{a.shape}")
        poly = Polygon(a)
        if not poly.is_valid or poly.area <= 0:
            raise InputError("area: must be a simple polygon with positive area, got a "
                             "self-intersecting or degenerate one")
        n0, e0, n1, e1 = poly.bounds
        return cls((n0, n1, e0, e1), zones, buffer_m, a)

    def __post_init__(self) -> None:
        b = tuple(float(v) for v in self.bounds_m)
        if len(b) != 4 or not all(np.isfinite(b)) or not (b[0] < b[1] and b[2] < b[3]):
            raise InputError(f"area: must be (north_min < north_max, east_min < east_max), "
                             f"got {self.bounds_m!r}")
        self.bounds_m = b
        if not (np.isfinite(self.buffer_m) and self.buffer_m >= 0):
            raise InputError(f"buffer_m: must be a finite number >= 0, got {self.buffer_m!r}")
        self.zones = tuple(self.zones)
        polys = []
        for z in self.zones:
            poly = Polygon(z.vertices_ne_m)
            if not poly.is_valid or poly.area <= 0:
                raise InputError(f"zone {z.name!r}.vertices: must form a simple polygon with "
                                 f"positive area, got {z.vertices_ne_m.tolist()}")
            buf = self.buffer_m if z.buffer_m is None else z.buffer_m
            polys.append(poly.buffer(buf, quad_segs=QUAD_SEGS))
        self._buffered = polys
        self._area = None
        if self.area_ne_m is not None:
            self.area_ne_m = np.asarray(self.area_ne_m, dtype=float)
            self._area = Polygon(self.area_ne_m)

    @property
    def area_polygon(self):
        """The operating area as a shapely polygon."""
        if self._area is not None:
            return self._area
        n0, n1, e0, e1 = self.bounds_m
        return Polygon([(n0, e0), (n1, e0), (n1, e1), (n0, e1)])

    def _area_inner(self, margin_m: float):
        key = ("area", round(float(margin_m), 9))
        geom = self._cache.get(key)
        if geom is None:
            geom = self._area if margin_m == 0 else self._area.buffer(-margin_m,
                                                                      quad_segs=QUAD_SEGS)
            shapely.prepare(geom)
            self._cache[key] = geom
        return geom

    @property
    def buffered_zones(self) -> list:
        """The buffered zone polygons (shapely), in zone order."""
        return list(self._buffered)

    def _union(self, margin_m: float):
        key = round(float(margin_m), 9)
        geom = self._cache.get(key)
        if geom is None:
            parts = self._buffered if key == 0 else [
                p.buffer(key, quad_segs=QUAD_SEGS) for p in self._buffered]
            geom = shapely.union_all(parts) if parts else shapely.GeometryCollection()
            shapely.prepare(geom)
            self._cache[key] = geom
        return geom

    def is_free(self, points_ne, *, margin_m: float = 0.0) -> np.ndarray:
        """Validity of points, vectorized.

        Parameters
        ----------
        points_ne : array (n, 2) or (2,)
            Points (north_m, east_m).
        margin_m : float
            Extra clearance, m (>= 0): a point is free only if it is at least ``margin_m``
            inside the area and farther than ``margin_m`` from every buffered zone.

        Returns
        -------
        bool array (n,) (or a bool for a single point).

        >>> a = Airspace((0, 100, 0, 100), [NoFlyZone("z", [[40, 40], [60, 40], [60, 60]])], 5.0)
        >>> a.is_free([[10, 10], [55, 50], [100, 100], [101, 0]]).tolist()
        [True, False, True, False]
        >>> a.is_free(np.empty((0, 2))).shape
        (0,)
        """
        pts = np.asarray(points_ne, dtype=float)
        single = pts.ndim == 1
        pts = pts.reshape(-1, 2)
        m = float(margin_m)
        x, y = pts[:, 0], pts[:, 1]
        n0, n1, e0, e1 = self.bounds_m
        ok = (x >= n0 + m) & (x <= n1 - m) & (y >= e0 + m) & (y <= e1 - m)
        if self._area is not None and ok.any():
            idx = np.flatnonzero(ok)
            ok[idx] = shapely.intersects_xy(self._area_inner(m), x[idx], y[idx])
        if self._buffered and ok.any():
            idx = np.flatnonzero(ok)
            ok[idx] = ~shapely.intersects_xy(self._union(m), x[idx], y[idx])
        return bool(ok[0]) if single else ok

    def zone_containing(self, point_ne, *, margin_m: float = 0.0) -> str | None:
        """Name of the first buffered zone containing (or touching) ``point_ne``, else None.

        Points outside the area give ``"outside the operating area"``.
        """
        p = np.asarray(point_ne, dtype=float).reshape(2)
        n0, n1, e0, e1 = self.bounds_m
        m = float(margin_m)
        if not (n0 + m <= p[0] <= n1 - m and e0 + m <= p[1] <= e1 - m) or (
                self._area is not None
                and not shapely.intersects_xy(self._area_inner(m), p[0], p[1])):
            return "outside the operating area"
        for z, poly in zip(self.zones, self._buffered, strict=True):
            geom = poly if m == 0 else poly.buffer(m, quad_segs=QUAD_SEGS)
            if shapely.intersects_xy(geom, p[0], p[1]):
                return z.name
        return None
