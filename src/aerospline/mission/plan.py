"""The plan vocabulary (Sec. 2, 4): what a vehicle is asked to fly, and what it visits on the way.

One :class:`VehiclePlan` per aircraft — its id, airframe, trajectory, sub-goal visits, dense
planner path and the planner's diagnostics — is what the planner returns, what a plan
directory stores (``aerospline.io.plan_dir``) and what the mission manager hands to the fleet.

A sub-goal visit is a :class:`~aerospline.spline.trajectory.Mark` on the trajectory: it sits
on the end of the piece that reaches the location, so it survives every cut of the trajectory
(:meth:`~aerospline.spline.trajectory.Trajectory.between`) and every join. Ids such as
``"T1.L3"`` are made for display only (:attr:`SubGoalVisit.id`); nothing parses them back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from aerospline.model import Airframe
from aerospline.spline.trajectory import Mark, Trajectory

__all__ = ["ConfirmMark", "PlanDiagnostics", "SubGoalVisit", "VehiclePlan", "location_id"]


def location_id(target_id: str | None, location_index: int | None) -> str:
    """The display id of a target's probable location: ``"<target>.L<k>"`` (k from 1)."""
    if target_id is None or location_index is None:
        return "?"
    return f"{target_id}.L{location_index + 1}"


@dataclass(frozen=True, eq=False)
class SubGoalVisit:
    """One probable location of a target, reached at the end of a trajectory piece.

    Parameters
    ----------
    target_id : str or None
        The target the location belongs to (None when a plan file did not say).
    location_index : int or None
        Index of the location in the target's list (0-based).
    pos_ne_m : array (2,)
        Where the visit ends (a traverse: its exit), m.
    arrival_s : float
        Planned arrival, s from the start of the trajectory it was planned on.
    name : str or None
        Display id; default :func:`location_id`.
    """

    target_id: str | None
    location_index: int | None
    pos_ne_m: np.ndarray
    arrival_s: float = math.nan
    name: str | None = None

    @property
    def id(self) -> str:
        return self.name if self.name is not None else location_id(self.target_id,
                                                                    self.location_index)


@dataclass(frozen=True)
class ConfirmMark:
    """The end of a confirmation orbit around target ``target_id`` (a trajectory mark label)."""

    target_id: str


@dataclass(frozen=True, eq=False)
class PlanDiagnostics:
    """What the planner measured on one vehicle's plan (None where it was not measured)."""

    fit_max_deviation_m: float | None = None
    #: spline.feasibility.FeasibilityReport of the trajectory in the mission's wind with its
    #: gust margin (the planner fits for that wind; docs/wind.md): the exact check's verdict;
    #: ``n_certified_pieces`` pieces proven by bounds, the others sampled (``certified`` when
    #: all are proven; docs/feasible-fit.md, "In wind")
    feasibility: object | None = None
    turn_radius_m: float | None = None


@dataclass(frozen=True, eq=False)
class VehiclePlan:
    """One vehicle's plan: its trajectory with the sub-goal visits marked on it.

    Parameters
    ----------
    vehicle_id : str
    airframe : Airframe
        The airframe the trajectory was fitted and checked for.
    trajectory : Trajectory
        Flown at ``airframe.speed_mps``; its :class:`SubGoalVisit` marks are the visits.
    time_budget_s : float
        The budget the plan was made within, s (inf when unknown).
    goal_ne_m : array (2,) or None
        Where the route ends, when the vehicle has a goal.
    path_ne_m : array (m, 2) or None
        The planner's dense path (None when not kept).
    diagnostics : PlanDiagnostics
    """

    vehicle_id: str
    airframe: Airframe
    trajectory: Trajectory
    time_budget_s: float = math.inf
    goal_ne_m: np.ndarray | None = None
    path_ne_m: np.ndarray | None = None
    diagnostics: PlanDiagnostics = field(default_factory=PlanDiagnostics)

    @property
    def visit_marks(self) -> tuple[Mark, ...]:
        return tuple(m for m in self.trajectory.marks if isinstance(m.label, SubGoalVisit))

    @property
    def visits(self) -> tuple[SubGoalVisit, ...]:
        """The sub-goal visits in flying order."""
        return tuple(m.label for m in self.visit_marks)

    @property
    def sub_goal_pieces(self) -> tuple[int, ...]:
        """For each visit, the index of the piece that ends at it (coordination's input)."""
        return tuple(m.piece_end for m in self.visit_marks)

    @property
    def sub_goal_ids(self) -> tuple[str, ...]:
        return tuple(v.id for v in self.visits)

    @property
    def arrival_s(self) -> tuple[float, ...]:
        """Arrival at each visit along this trajectory at its speed, s."""
        tr = self.trajectory
        return tuple(tr.mark_length_m(m) / tr.speed_mps for m in self.visit_marks)

    @property
    def speed_mps(self) -> float:
        return self.trajectory.speed_mps

    @property
    def length_m(self) -> float:
        return self.trajectory.length_m

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration_s
