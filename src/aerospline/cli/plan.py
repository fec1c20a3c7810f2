"""``aerospline plan``: route the team through the highest-priority target's locations (Sec. 4).

Reads a mission file (``aerospline.mission/1``; the embedded default mission when none is
given), plans with the team planner, fits 12-point quartic trajectories that break at every
sub-goal, checks them against each airframe, and writes a plan directory
(``docs/plan-format.md``) with a Fig. 3-like ``plan.png``. The folder is written whole or not
at all (:func:`aerospline.io.run_dir.staged_output`): it is read back before it replaces ``-o``,
and planning into a previous plan's folder leaves none of its files.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from aerospline import warmup
from aerospline.cli import _options


def register(subparsers) -> None:
    p = subparsers.add_parser("plan", help="plan the team for the highest-priority target",
                              description=__doc__.splitlines()[0])
    _options.add_mission(p, help="mission file (YAML or JSON); default: embedded", metavar=None)
    _options.add_output(p, "plan", help="plan directory to write (default: plan)", metavar=None)
    p.add_argument("--target", type=_options.count(0, 255), default=0,
                   help="index of the target in priority order (default 0: the first)")
    _options.add_seed(p, help="seed of the team planner's search", metavar=None)
    p.add_argument("--time-limit", type=_options.number("time_limit_s"), default=None,
                   help="team orienteering search limit, s (default: 0.3 s for 4 aircraft and "
                        "20 locations, scaled by sqrt(aircraft x locations / 80), at most 1.5 s)")
    _options.add_results(p, plot_help="do not draw plan.png",
                         json_help="print the plan index as JSON")
    p.set_defaults(func=run)


def load_mission_arg(path: str | None):
    """(Mission, its source text) for a MISSION argument (None: the embedded default)."""
    from aerospline.errors import InputError
    from aerospline.io import limits
    from aerospline.io.mission_file import default_mission, default_mission_text, load_mission

    if path is None:
        return default_mission(), default_mission_text()
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{path}: must be an existing mission file, got no such file")
    text = limits.read_text(p, path, "mission")
    try:
        return load_mission(p), text
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def mission_for_output(args, index: str):
    """Refuse the output folder ``args.output`` (whose index file is ``index``) before any work
    when it cannot be written, then load ``args.mission``: (Mission, its source text)."""
    from aerospline.io.run_dir import check_output_folder

    check_output_folder(args.output, index=index)
    return load_mission_arg(args.mission)


def run(args) -> int:
    from aerospline.io.plan_dir import (
        INDEX,
        plan_from_mission_plan,
        plan_with_resolution,
        read_plan_dir,
        write_plan_dir,
    )
    from aerospline.io.run_dir import staged_output
    from aerospline.mission.planner import plan_mission
    from aerospline.mission.separation import resolve_mission_dispatch

    mission, text = mission_for_output(args, INDEX)
    warmup.compile_ahead("plan")  # the first plan on a machine: two groups side by side
    mp = plan_mission(mission, target_index=args.target, seed=args.seed,
                      time_limit_s=args.time_limit)
    flying = [vp for vp in mp.vehicles if len(vp.trajectory.pieces) > 0]
    wind = mission.wind.simulator_wind().mean_ne_mps
    sep = None
    if len(flying) >= 2:  # the resolution the mission manager makes before its first dispatch
        sep = resolve_mission_dispatch(
            mission, {vp.vehicle_id: vp.trajectory for vp in flying},
            {vp.vehicle_id: vp.airframe for vp in flying}, wind_ne_mps=wind)
    plan = _rechecked(plan_with_resolution(plan_from_mission_plan(mp, mission_text=text), sep),
                      mp)
    with staged_output(args.output, index=INDEX) as stage:
        write_plan_dir(stage, plan, separation=sep, wind_ne_mps=wind)
        if not args.no_plot:
            from aerospline.viz.plan import plot_plan

            plot_plan(replace(mp, vehicles=tuple(plan.vehicles[vp.vehicle_id]  # detours drawn
                                                 for vp in mp.vehicles)), stage / "plan.png")
        read_plan_dir(stage)  # what we wrote must read back
    out = Path(args.output)
    if mp.stats.get("search_stopped_at_limit"):
        print(f"team search: stopped at its {mp.stats['search_limit_s']:.3g} s limit (the best "
              f"allocation found by then is planned)", file=sys.stderr)
    if args.json:
        print((out / INDEX).read_text().strip())
    else:
        print(f"plan for {mp.target_id} of {mission.name!r} in {mp.planning_seconds:.2f} s "
              f"(team search limit {mp.stats['search_limit_s']:.2f} s) -> {out}/")
        for vp in plan.vehicles.values():
            rep = vp.diagnostics.feasibility
            # proven bounds on some or all pieces: the maxima are upper bounds, not peaks
            le = "<= " if (getattr(rep, "certified", False)
                           or getattr(rep, "n_certified_pieces", 0) > 0) else ""
            print(f"  {vp.vehicle_id}: {', '.join(vp.sub_goal_ids) or '(no sub-goal)'}; "
                  f"{vp.length_m / 1000:.2f} km, {vp.duration_s:.0f} s of "
                  f"{vp.time_budget_s:.0f} s; {len(vp.trajectory.pieces)} pieces "
                  f"(fit within {vp.diagnostics.fit_max_deviation_m:.1f} m); max bank "
                  f"{le}{np.degrees(rep.max_bank_rad):.1f} deg, roll rate "
                  f"{le}{np.degrees(rep.max_roll_rate_radps):.1f} deg/s: "
                  f"{'feasible' if rep.feasible else 'INFEASIBLE'}")
        for vid in mp.idle_ids:
            print(f"  {vid}: idle (nothing left to cover)")
        if sep is not None:
            print(f"  separation: {format_separation(sep)}")
        if mp.unassigned_ids:
            print(f"  not covered within the budgets: {', '.join(mp.unassigned_ids)}")
    if not all(vp.diagnostics.feasibility.feasible for vp in plan.vehicles.values()):
        print("aerospline plan: some trajectories exceed the airframe limits (see above)",
              file=sys.stderr)
        return 1
    return 0


def _rechecked(plan, mp):
    """A re-routed vehicle's feasibility is its detour's (spline.feasibility.check_feasibility
    against its airframe), in its diagnostics and plan.json's ``feasible``."""
    from aerospline.spline.feasibility import check_feasibility

    before = {vp.vehicle_id: vp.trajectory for vp in mp.vehicles}
    vehicles, feasible = dict(plan.vehicles), dict(plan.extra.get("feasible", {}))
    for vid, vp in plan.vehicles.items():
        if vp.trajectory is not before.get(vid):
            rep = check_feasibility(vp.trajectory, vp.airframe)
            vehicles[vid] = replace(vp, diagnostics=replace(vp.diagnostics, feasibility=rep))
            feasible[vid] = bool(rep.feasible)
    return replace(plan, vehicles=vehicles, extra={**plan.extra, "feasible": feasible})


def format_separation(res) -> str:
    """One line: least distance before, the actions and their cost, the verdict (``res``: a
    :class:`~aerospline.mission.separation.DispatchResolution`)."""
    from aerospline.mission.separation import ResolutionKind

    worst = min(res.before.pairs, key=lambda p: p.least_m)
    head = (f"least {worst.least_m:.0f} m ({'-'.join(worst.pair)} at {worst.at_s:.0f} s) "
            f"against {res.before.required_m:.0f} m")
    if res.before.clear:
        return head + ": clear"

    def say(a):
        if a.kind is ResolutionKind.SPEED:
            return f"{a.vehicle} flies slower until {a.delay_s:.0f} s late"
        if a.kind is ResolutionKind.ALTITUDE:
            return f"{a.vehicle} climbs {a.altitude_change_m:.0f} m"
        if a.kind is ResolutionKind.ROUTE:
            return f"{a.vehicle} re-routed ({a.cost_m:.0f} m, {a.cost_s:.1f} s longer)"
        return f"{'-'.join(a.pair)} unresolved"

    after = min(res.after.pairs, key=lambda p: p.least_m)
    return (head + f": {'; '.join(say(a) for a in res.actions)} -> least {after.least_m:.0f} m, "
            f"{'resolved' if res.resolved else 'NOT resolved'}")


__all__ = ["register", "run", "load_mission_arg", "mission_for_output", "format_separation"]
