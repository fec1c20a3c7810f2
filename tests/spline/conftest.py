"""Fixtures of the spline tests, and the generator of the packaged example path."""

from __future__ import annotations

import numpy as np
import pytest

#: The example path's legs: ("line", length_m) or ("arc", turn_rad, radius_m); positive turns
#: right (clockwise, the heading convention of aerospline.units).
EXAMPLE_LEGS = (
    ("line", 1200.0),
    ("arc", np.pi / 2, 150.0),
    ("line", 900.0),
    ("arc", np.pi, 150.0),  # U-turn
    ("line", 700.0),
    ("arc", -np.pi / 2, 150.0),
    ("line", 1000.0),
    ("arc", -2 * np.pi / 3, 150.0),
    ("line", 1100.0),
    ("arc", np.pi / 3, 150.0),
    ("line", 800.0),
    ("arc", np.pi / 2, 150.0),
    ("line", 900.0),
)


def planner_path(legs=EXAMPLE_LEGS, spacing_m: float = 20.0, start_heading_rad: float = 0.0,
                 start_ne_m=(0.0, 0.0)) -> np.ndarray:
    """Points about ``spacing_m`` apart along straight legs joined by circular turns, (n, 2) m."""
    pos = np.asarray(start_ne_m, dtype=float)
    psi = float(start_heading_rad)
    out = [pos[None, :]]
    for leg in legs:
        if leg[0] == "line":
            length = leg[1]
            n = max(1, int(round(length / spacing_m)))
            s = np.arange(1, n + 1) * (length / n)
            pts = pos + s[:, None] * np.array([np.cos(psi), np.sin(psi)])
            out.append(pts)
            pos = pts[-1]
        else:
            turn, r = leg[1], leg[2]
            n = max(1, int(round(abs(turn) * r / spacing_m)))
            side = np.sign(turn)
            # centre of the turn: to the right (+90 deg) for a right turn
            centre = pos + side * r * np.array([np.cos(psi + np.pi / 2), np.sin(psi + np.pi / 2)])
            ang = psi + np.arange(1, n + 1) * (turn / n)
            pts = centre - side * r * np.stack([np.cos(ang + np.pi / 2),
                                                np.sin(ang + np.pi / 2)], axis=1)
            out.append(pts)
            pos = pts[-1]
            psi = psi + turn
    return np.concatenate(out)


def example_points() -> np.ndarray:
    """The packaged example path as generated (rounded to cm as in the CSV)."""
    return np.round(planner_path(), 2)


@pytest.fixture(scope="session")
def example_path() -> np.ndarray:
    """The packaged example path (400-odd points, about 8 km)."""
    return example_points()
