"""Curvature smoothing of planner paths: bounded roll rate before the spline fit (Sec. 3, 6.1).

Dubins legs and lattice shortcuts join straights and arcs with a step in curvature, which asks
for an infinite roll rate (p = V^3 cos^2(phi) dkappa/ds / g, docs/background.md notation). A spline
fitted tightly to such a path overshoots in bank and roll rate. This kernel rebuilds the path
from its curvature profile with every step turned into an S-shaped ramp (two passes of a box
filter: piecewise-quadratic curvature) whose slope keeps the roll rate, and whose curvature
bounds the roll acceleration and so the aileron, within a budget, then bends the result back
onto the anchor points (sub-goals, the goal, and a pin every 200 m against drift) with a
correction whose slope vanishes at every anchor, so the heading stays continuous there. The
heading change of every turn is kept.
"""

from __future__ import annotations

import math

import numpy as np

from aerospline.errors import InputError
from aerospline.units import G_MPS2


def max_curvature_rate(speed_mps: float, roll_rate_radps: float, bank_rad: float) -> float:
    """dkappa/ds (1/m^2) at which a turn entry at bank ``bank_rad`` needs ``roll_rate_radps``.

    From p = V^3 cos^2(phi) kappa_s / g at constant speed.
    """
    return G_MPS2 * roll_rate_radps / (speed_mps**3 * math.cos(bank_rad) ** 2)


def _resample(points: np.ndarray, anchors: list[int], step_m: float):
    """Uniform arc-length samples with every anchor landing on a sample."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    bounds = sorted(set([0] + list(anchors) + [points.shape[0] - 1]))
    s_parts, idx = [np.zeros(1)], [0]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        length = cum[b] - cum[a]
        n = max(1, int(math.ceil(length / step_m)))
        s_parts.append(cum[a] + length * np.arange(1, n + 1) / n)
        idx.append(idx[-1] + n)
    s = np.concatenate(s_parts)
    out = np.column_stack([np.interp(s, cum, points[:, 0]), np.interp(s, cum, points[:, 1])])
    anchor_rows = {b: r for b, r in zip(bounds, idx, strict=True)}
    return out, s, anchor_rows


#: Spacing of the extra anchors that keep the rebuilt path on the original one, m.
ANCHOR_SPACING_M = 200.0


def smooth_curvature(points_ne_m, max_curvature_rate_per_m2: float, *, anchors=(),
                     step_m: float = 2.0, start_heading_rad: float | None = None,
                     anchor_spacing_m: float = ANCHOR_SPACING_M,
                     max_curvature_per_m: float | None = None):
    """A path with the curvature steps of ``points_ne_m`` turned into ramps of bounded slope.

    Parameters
    ----------
    points_ne_m : (n, 2)
        Dense planner path (north_m, east_m), consecutive points distinct.
    max_curvature_rate_per_m2 : float
        Largest |dkappa/ds| allowed, 1/m^2 (see :func:`max_curvature_rate`).
    anchors : sequence of int
        Indices of points the result must pass through exactly (sub-goals); the first and last
        points always are.
    step_m : float
        Spacing of the result, m.
    start_heading_rad : float, optional
        Initial heading (the start pose's); default: the first segment's.
    max_curvature_per_m : float, optional
        The planning curvature 1 / r_plan. The ramp length is sized for a full reversal
        (-kappa to +kappa) of this curvature; a sharper kink in the input (a road vertex) is
        rounded over the same ramp instead of stretching every ramp of the path.
    anchor_spacing_m : float
        The rebuilt path is also pinned to the original every this many metres, so that the
        small heading errors of the rebuild cannot add up to a drift across a long leg.

    Returns
    -------
    points (m, 2), anchor_rows (dict: input index -> row of the result)
    """
    q = np.asarray(points_ne_m, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2 or q.shape[0] < 2 or not np.all(np.isfinite(q)):
        raise InputError(f"points_ne_m: must be (n >= 2, 2) finite, got shape {q.shape}")
    if not (math.isfinite(max_curvature_rate_per_m2) and max_curvature_rate_per_m2 > 0):
        raise InputError(f"max_curvature_rate_per_m2: must be > 0, got "
                         f"{max_curvature_rate_per_m2!r}")
    pts, s, rows = _resample(q, [int(a) for a in anchors], step_m)
    n = pts.shape[0]
    if n < 4:
        return pts, rows
    h = np.diff(s)
    d = np.diff(pts, axis=0)
    psi = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    if start_heading_rad is not None:
        psi0 = psi[0] + (((start_heading_rad - psi[0]) + np.pi) % (2 * np.pi) - np.pi)
    else:
        psi0 = psi[0]
    # curvature per segment: heading change from the previous segment (the first from psi0)
    dpsi = np.diff(np.concatenate([[psi0], psi]))
    kappa = dpsi / h
    jump = np.abs(np.diff(kappa)).max() if kappa.size > 1 else 0.0
    if max_curvature_per_m is not None:
        jump = min(jump, 2.0 * max_curvature_per_m)
    ramp_m = jump / max_curvature_rate_per_m2
    w = int(math.ceil(ramp_m / step_m))
    if w >= 2:
        # two passes of a box filter of width w: a step becomes an S-shaped ramp over 2w
        # samples whose slope (roll rate) peaks at jump / (w h) and whose second derivative
        # (roll acceleration, hence aileron, Eq. 1) is bounded too; integrals are kept
        # the path continues its end curvatures beyond its ends. At the start that is the
        # second segment's: the first one's heading change is measured from the start heading
        # over a whole segment while an arc turns only half a segment's worth before its first
        # chord, so it reads half the curvature (a route started in a turn began at 84 % of it)
        k_start = kappa[1]
        for _ in range(2):
            pad = np.concatenate([np.full(w, k_start), kappa, np.full(w, kappa[-1])])
            c = np.cumsum(np.concatenate([[0.0], pad]))
            smooth = (c[w:] - c[:-w]) / w
            off = w // 2
            kappa = smooth[w - off: w - off + kappa.size]
    psi_s = psi0 + np.cumsum(kappa * h)
    steps = np.column_stack([np.cos(psi_s), np.sin(psi_s)]) * h[:, None]
    out = np.vstack([pts[:1], pts[0] + np.cumsum(steps, axis=0)])
    # bend back onto the anchors with a smoothstep blend (zero slope at every anchor)
    every = max(1, int(round(anchor_spacing_m / step_m)))
    # regular pins, but none closer than half a spacing to an anchor: the blend's curvature
    # grows as 1 / (pin interval)^2, so a pin just before a sub-goal would kink the path
    fixed = np.array(sorted(set(rows.values())))
    regular = [r for r in range(0, n, every)
               if np.min(np.abs(fixed - r)) >= every // 2]
    pins = sorted(set(fixed.tolist()) | set(regular))
    err = {r: pts[r] - out[r] for r in pins}
    corr = np.zeros_like(out)
    for ra, rb in zip(pins[:-1], pins[1:], strict=True):
        sig = (s[ra:rb + 1] - s[ra]) / max(s[rb] - s[ra], 1e-12)
        blend = sig * sig * (3.0 - 2.0 * sig)
        corr[ra:rb + 1] = err[ra] + (err[rb] - err[ra]) * blend[:, None]
    out = out + corr
    # the anchor correction stretches steps by a fraction of a percent: resample so that
    # consecutive points stay at most step_m apart, anchors on samples
    pins_in = sorted(rows.values())
    final, _, rows2 = _resample(out, pins_in, step_m)
    return final, {k: rows2[r] for k, r in rows.items()}
