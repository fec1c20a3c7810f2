"""Team orienteering (docs/background.md §4): the paper's greedy multi-agent search and an ILS.

The solver is independent of geometry. It takes a travel-cost matrix over nodes (seconds or
metres, possibly asymmetric), a score per node, and per vehicle a start node, an end node and
a budget (vehicles may differ in all three: start S_i, goal G_i, T_MAX_i of Sec. 4). It returns
one route per vehicle, from its start to its end, whose cost never exceeds its budget (checked
in floating point by summing the arcs in visiting order, with no slack), visiting each waypoint
at most once, so as to maximise the total score.

Nodes that are a start or an end of some vehicle are depots: they are never visited as
waypoints and their scores are ignored. Every other node is a waypoint.

Two methods:

* :attr:`Method.GREEDY` -- the paper's baseline ("a greedy search which runs a series of graph
  searches for each agent", Sec. 4): agent after agent, extend the agent's path with the
  unvisited waypoint of best score / added cost that still lets it reach its goal in budget.
* :attr:`Method.ILS` -- iterated local search (docs/background.md §4): best-ratio insertion,
  cost-reducing local search (2-opt, or-opt, relocate and swap between vehicles), replace,
  and a perturbation (shake, ruin-and-recreate, or an exchange of two routes' tails) with
  annealing-style acceptance and restarts from the best. Its hot loops are numba kernels,
  which release the GIL: independent searches (``workers``, by default min(2, CPU count))
  run in parallel threads, each with its own random stream, and the best is kept. The
  searches pool the routes of their good solutions; every few thousand iterations and at the
  end a set packing puts together the best team of pooled routes (a route-pool
  recombination, as in the matheuristics that hold most best-known TOP results), and the
  worker with the lower best adopts it if it beats both. It is deterministic for a given
  seed and number of workers as long as the iteration budget or the stall count, not the
  wall-clock limit, ends the search.

Modules: :mod:`.problem` (input checks, the solution type, the one route cost, tunables),
:mod:`.stop` (the stopping criterion: time, iteration and no-improvement limits),
:mod:`.greedy`, :mod:`.moves` (the numba kernels of the local search and perturbation),
:mod:`.ils` (the compiled search loop and the workers that drive it), :mod:`.pool` (route pool
and set packing), :mod:`.solve` (the entry point).
"""

from aerospline.planning.orienteering.greedy import greedy_team_orienteering
from aerospline.planning.orienteering.moves import (
    _cross_exchange,
    _eject_insert,
    _exchange_tails,
    _two_opt_star,
)
from aerospline.planning.orienteering.pool import _pack_routes, _pool_add
from aerospline.planning.orienteering.problem import (
    _TUNING,
    Method,
    TeamOrienteeringSolution,
    route_cost,
)
from aerospline.planning.orienteering.solve import solve_team_orienteering, warm_up_kernels
from aerospline.planning.orienteering.stop import (
    DEFAULT_ITERATIONS,
    StoppingCriterion,
    StopReason,
)

__all__ = [
    "DEFAULT_ITERATIONS",
    "Method",
    "StopReason",
    "StoppingCriterion",
    "TeamOrienteeringSolution",
    "greedy_team_orienteering",
    "route_cost",
    "solve_team_orienteering",
    "warm_up_kernels",
]
# the private kernels and tunables above stay importable here for the tests and top_bench
_PRIVATE = (_TUNING, _cross_exchange, _eject_insert, _exchange_tails, _pack_routes, _pool_add,
            _two_opt_star)
