"""The airframe: constant speed and altitude with roll dynamics (Sec. 3, Eqs. 1-5)."""

from aerospline.model.airframe import PRESETS, Airframe, airframe_preset
from aerospline.model.dynamics import STATE_NAMES, dynamics, rk4_step, simulate

__all__ = [
    "PRESETS",
    "STATE_NAMES",
    "Airframe",
    "airframe_preset",
    "dynamics",
    "rk4_step",
    "simulate",
]
