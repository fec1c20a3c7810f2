"""The trajectory core: clamped uniform quartic B-splines (Sec. 6, App. A-D)."""

from aerospline.spline.arclength import ArcLengthMode
from aerospline.spline.knots import DEFAULT_CONTROL_POINTS, DEFAULT_DEGREE, clamped_uniform_knots
from aerospline.spline.trajectory import Mark, SplinePiece, Trajectory

__all__ = [
    "DEFAULT_CONTROL_POINTS",
    "DEFAULT_DEGREE",
    "ArcLengthMode",
    "Mark",
    "SplinePiece",
    "Trajectory",
    "clamped_uniform_knots",
]
