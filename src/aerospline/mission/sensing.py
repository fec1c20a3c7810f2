"""Sensing (Sec. 2): when a vehicle's sensor looks at a target, and whether it sees it.

A sensor is a disc of radius ``footprint_radius_m`` about the aircraft (a downward camera at
constant altitude). A look happens when the true target is inside the disc: once per pass
(on entry) by default, or every ``look_interval_s`` while inside; each look detects the
target with the sensor's ``detection_probability``. The functions here are pure: the mission
logic draws the random numbers, in time order, from its own generator.
"""

from __future__ import annotations

import numpy as np

__all__ = ["footprint_looks", "inside_footprint"]


def inside_footprint(pos_ne_m: np.ndarray, target_ne_m: np.ndarray, radius_m: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m,) from each position (m, 2) to the target, m, and whether it is inside."""
    d = np.linalg.norm(np.asarray(pos_ne_m, dtype=float) - target_ne_m, axis=1)
    return d, d <= radius_m


def footprint_looks(time_s: np.ndarray, inside: np.ndarray, *, inside_before: bool,
                    look_interval_s: float | None, next_look_s: float = 0.0) -> np.ndarray:
    """Row indices (k,) at which the sensor looks at the target.

    Parameters
    ----------
    time_s : array (m,)
        Row times, s.
    inside : bool array (m,)
        Whether the target is inside the footprint at each row.
    inside_before : bool, keyword-only
        Whether it was inside just before the first row (no new pass then).
    look_interval_s : float or None, keyword-only
        None: one look at each entry. A number: a look at entry and every this many seconds
        while inside.
    next_look_s : float, keyword-only
        Time of the next periodic look carried over from before the first row, s.

    >>> t = np.arange(6.0)
    >>> footprint_looks(t, np.array([0, 1, 1, 0, 1, 1], bool), inside_before=False,
    ...                 look_interval_s=None).tolist()
    [1, 4]
    >>> footprint_looks(t, np.ones(6, bool), inside_before=False, look_interval_s=2.0).tolist()
    [0, 2, 4]
    """
    prev = np.r_[inside_before, inside[:-1]]
    if look_interval_s is None:
        return np.nonzero(inside & ~prev)[0]
    ks = []
    nxt = next_look_s
    for k in np.nonzero(inside)[0]:
        if not prev[k]:
            nxt = time_s[k]
        if time_s[k] >= nxt - 1e-9:
            ks.append(int(k))
            nxt = time_s[k] + look_interval_s
    return np.array(ks, dtype=np.int64)
