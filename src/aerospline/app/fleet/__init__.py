"""The flying system's programs (docs/flying-system.md): the simulated autopilot and, on top of
the MAVLink link of :mod:`aerospline.io.mavlink`, the on-board companion."""
