"""A seeded team mission among the nfz-10km zones in wind, shared by the planner tests and
bench/plan_bench.py."""

from __future__ import annotations

import numpy as np


def windy_nfz_mission(seed: int, n_vehicles: int = 4, n_locations: int = 20):
    """Four Rascals, 20 random locations among the five buffered zones of nfz-10km, 6 m/s wind
    from the south-west with a 1.5 m/s gust margin (bench/plan_bench.py plans these)."""
    import json
    import math
    from pathlib import Path

    import shapely
    from shapely.geometry import Polygon

    from aerospline.mission.spec import Location, Mission, NoFlyZone, Target, Vehicle, Wind
    from aerospline.model import airframe_preset

    doc = json.loads((Path(__file__).resolve().parents[1] / "data" / "scenarios"
                      / "nfz-10km.json").read_text())
    zones = [NoFlyZone(o["name"], np.asarray(o["vertices"], dtype=float),
                       float(doc["buffer_m"])) for o in doc["obstacles"]]
    blocked = shapely.union_all([Polygon(z.vertices_ne_m).buffer(z.buffer_m + 60)
                                 for z in zones])
    rng = np.random.default_rng(seed)
    locs = []
    while len(locs) < n_locations:
        p = rng.uniform(600, 9400, 2)
        if not blocked.contains(shapely.Point(p)):
            locs.append(Location.point(p))
    rascal = airframe_preset("rascal")
    vehicles = [Vehicle(f"uav{i + 1}", rascal, np.array([800.0 + 250 * i, 800.0]),
                        math.radians(45), 2400.0, np.array([800.0 + 250 * i, 800.0]))
                for i in range(n_vehicles)]
    area = np.array([[0, 0], [0, 10000], [10000, 10000], [10000, 0]], dtype=float)
    return Mission(f"windy-{seed}", area, tuple(vehicles), (Target("T", tuple(locs)),),
                   tuple(zones), Wind(6.0, math.radians(45), 1.5))

