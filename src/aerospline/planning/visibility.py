"""Obstacle-aware straight-line distances for the high-level graph G_H (Sec. 4).

The transition costs of the team planner need, for every pair of starts, goals and sub-goals,
how far apart they are around the no-fly zones. A visibility graph gives that exactly for a
point vehicle: its nodes are the query points and the corners of slightly enlarged zone
polygons, its edges the segments that stay inside the area and outside every zone, and
Floyd-Warshall gives all-pairs shortest distances and the polyline of each. Heading and turn
radius are added later by the low-level planner, which flies the chosen legs.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import Polygon

from aerospline.planning.airspace import Airspace

#: Corners are put this far outside the buffered zones, m, so that paths along them are free.
CORNER_CLEARANCE_M = 5.0


class VisibilityGraph:
    """All-pairs shortest distances around the buffered zones between query points.

    Parameters
    ----------
    airspace : Airspace
        Area and buffered zones.
    points_ne_m : (k, 2)
        Query points (north_m, east_m); they must be free.
    clearance_m : float
        Distance kept from the buffered zones by the corner nodes, m.
    """

    def __init__(self, airspace: Airspace, points_ne_m, *,
                 clearance_m: float = CORNER_CLEARANCE_M) -> None:
        q = np.asarray(points_ne_m, dtype=float).reshape(-1, 2)
        self.n_query = q.shape[0]
        corners = []
        blocked = []
        for zone, poly in zip(airspace.zones, airspace.buffered_zones, strict=True):
            # Corner nodes: the raw polygon grown by buffer + clearance with 2 segments per
            # quarter circle. Those chords lie inside the round offset by at most
            # r (1 - cos(pi / 8)), so the radius is enlarged by 1 / cos(pi / 8) to keep them
            # outside; growing the raw polygon (not the 16-segment buffer) keeps few nodes.
            buf = airspace.buffer_m if zone.buffer_m is None else zone.buffer_m
            grown = Polygon(zone.vertices_ne_m).buffer(
                (buf + clearance_m) / math.cos(math.pi / 8), quad_segs=2)
            corners.append(np.asarray(grown.exterior.coords)[:-1])
            blocked.append(poly)
        c = np.vstack(corners) if corners else np.empty((0, 2))
        if c.size:
            c = c[airspace.is_free(c)]
        self.nodes_ne_m = np.vstack([q, c])
        n = self.nodes_ne_m.shape[0]
        dist = np.full((n, n), np.inf)
        np.fill_diagonal(dist, 0.0)
        iu, ju = np.triu_indices(n, 1)
        a, b = self.nodes_ne_m[iu], self.nodes_ne_m[ju]
        seg = np.hypot(*(b - a).T)
        visible = np.ones(iu.size, dtype=bool)
        if blocked or airspace.area_ne_m is not None:
            lines = shapely.linestrings(np.stack([a, b], axis=1))
            if blocked:
                union = shapely.union_all(blocked)
                shapely.prepare(union)
                visible &= ~shapely.intersects(union, lines)
            if airspace.area_ne_m is not None:
                area = airspace.area_polygon.buffer(1e-6)
                shapely.prepare(area)
                visible &= shapely.contains(area, lines)
        dist[iu[visible], ju[visible]] = seg[visible]
        dist[ju[visible], iu[visible]] = seg[visible]
        nxt = np.where(np.isfinite(dist), np.arange(n)[None, :], -1)
        for k in range(n):  # Floyd-Warshall, vectorized over (i, j)
            via = dist[:, k:k + 1] + dist[k:k + 1, :]
            better = via < dist
            dist = np.where(better, via, dist)
            nxt = np.where(better, nxt[:, k:k + 1], nxt)
        self._dist = dist
        self._next = nxt

    def distance(self) -> np.ndarray:
        """Shortest distances (k, k) between the query points, m (inf if disconnected)."""
        k = self.n_query
        return self._dist[:k, :k].copy()

    def path(self, i: int, j: int) -> np.ndarray:
        """The shortest polyline (m, 2) from query point i to query point j."""
        if not np.isfinite(self._dist[i, j]):
            return np.empty((0, 2))
        out = [i]
        while out[-1] != j:
            out.append(int(self._next[out[-1], j]))
        return self.nodes_ne_m[out]
