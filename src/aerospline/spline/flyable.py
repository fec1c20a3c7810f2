"""Fit a path until the airframe can fly it (Sec. 6.1, 6.2): the trajectory core's guarantee.

:func:`~aerospline.spline.fit.fit_path` meets a position tolerance; it does not bound the
curvature and its derivatives, so a fit of a flyable path can still ask for more bank, roll rate
or aileron than the airframe has (least squares wave between knots; a piece that reaches as far
as its tolerance allows ends where its derivatives are at their worst). :func:`fit_feasible`
closes the loop with :func:`~aerospline.spline.feasibility.check_feasibility`: it tries a short
sequence of fits and returns the first one the airframe can fly.
"""

from __future__ import annotations

import warnings

from aerospline.errors import FidelityWarning
from aerospline.spline.feasibility import check_feasibility
from aerospline.spline.fit import fit_path

__all__ = ["FIT_TOLERANCE_ESCALATION", "FIT_TOLERANCE_M", "fit_feasible"]

#: Position tolerance of the fitted trajectories, m.
FIT_TOLERANCE_M = 2.0
#: Other tolerances tried, in order, when a fit breaks the airframe's limits: a looser fit
#: smooths what is left of the planner's curvature steps, a tighter one moves the junctions
#: (the 4th derivative of a quartic, and so the aileron, steps at every knot).
FIT_TOLERANCE_ESCALATION = (1.0, 3.0, 5.0, 0.5, 8.0, 12.0)


def fit_feasible(points_ne_m, airframe, breaks=(), tolerance_m: float = FIT_TOLERANCE_M):
    """Fit a path, changing the fit until ``airframe`` can fly it (Sec. 6.1); breaks are point
    indices where pieces must end (sub-goals).

    The fast fit for smooth paths (every piece end takes the path's own heading and curvature,
    farthest reach) at ``tolerance_m`` and then each of :data:`FIT_TOLERANCE_ESCALATION`, then
    the careful one for paths with curvature steps left (free ends, look-ahead over break
    points) at the same tolerances. Returns the first
    (FitResult, FeasibilityReport) that is feasible, else the first one tried (its report says
    why it is not; callers decide). Sub-goal points stay exact: the pieces break there.
    """
    first = None
    tolerances = (tolerance_m,) + tuple(t for t in FIT_TOLERANCE_ESCALATION if t != tolerance_m)
    # the fast fit at every tolerance first (a quarter of the careful one's cost)
    for smooth_path in (True, False):
        for tol in tolerances:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FidelityWarning)
                fit = fit_path(points_ne_m, tol, speed_mps=airframe.speed_mps, breaks=breaks,
                               lookahead=not smooth_path, end_frames=smooth_path)
            rep = check_feasibility(fit.trajectory, airframe)
            if rep.feasible:
                return fit, rep
            first = first or (fit, rep)
    return first
