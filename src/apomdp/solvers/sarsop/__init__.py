"""SARSOP (Kurniawati, Hsu & Lee, RSS 2008): point-based POMDP planning over the reachable space.

The solver grows a belief tree rooted at the initial belief. Each *trial* walks down the tree,
choosing the action with the best upper bound and the observation with the largest weighted
excess gap, guided by SARSOP's target levels (selective deep sampling), until the node's bounds
are tight enough for the root. It backs up both bounds at each node as it reaches it (as the
reference implementation APPL does: the walk builds on what it learnt higher up the same path),
and once it ends, again along the whole path in reverse:

- the lower bound is a set of alpha vectors, initialised with the blind policy and extended by
  one point-based backup per node;
- the upper bound is a set of belief/value points over the fast informed bound's corner values,
  read through sawtooth interpolation.

Both bounds are cached per node and brought up to date incrementally (only vectors and points
added since the node's last visit are evaluated at its children). Alpha vectors that are the
best at no belief of the tree are pruned whenever the set has grown by a fraction; sampling only
ever follows the action with the best upper bound, so subtrees of actions whose upper bound is
below another action's lower bound are never visited again.

Modules, in the order of the algorithm:

- :mod:`~apomdp.solvers.sarsop.state`: the named groups of arrays the kernels take (model,
  nodes, lower bound, upper-bound points, node caches, scratch), counter slots, constants;
- :mod:`~apomdp.solvers.sarsop.bounds`: blind-policy lower bound, fast informed bound, exact
  MDP ``Q``, reading the bounds at a belief (best vector, sawtooth interpolation);
- :mod:`~apomdp.solvers.sarsop.tree`: belief nodes, successors, the belief hash table, and the
  :class:`~apomdp.solvers.sarsop.tree.Workspace` owning and growing the arrays;
- :mod:`~apomdp.solvers.sarsop.sample`: the sampling trials;
- :mod:`~apomdp.solvers.sarsop.backup`: point-based backup of both bounds, node refresh;
- :mod:`~apomdp.solvers.sarsop.prune`: alpha-vector pruning, upper-bound point compaction;
- :mod:`~apomdp.solvers.sarsop.warm`: a warm start's lower bound, the previous plan re-valued
  under the new model;
- :mod:`~apomdp.solvers.sarsop.solver`: :class:`SARSOPSolver` and the solve loop;
- :mod:`~apomdp.solvers.sarsop.results`: :class:`SARSOPResult`, :class:`BoundsRecord`,
  :class:`SARSOPPlan`.

The inner loops are compiled with numba, each kernel on its first call and only the kernels a
solver calls (:func:`compile_kernels`, :mod:`~apomdp.solvers.sarsop._warmup`); a fresh
environment compiles them once (announced kernel by kernel, see
:mod:`~apomdp.solvers.sarsop._compiling`), later processes load them from the on-disk cache.
The exact MDP bound is plain numpy.
"""

# first: the kernels' on-disk cache is keyed on every module of the package (see _cache)
from apomdp.solvers.sarsop import _cache  # noqa: F401
from apomdp.solvers.sarsop.bounds import EXACT_MDP_MAX_STATES
from apomdp.solvers.sarsop.results import (
    STOP_REASONS,
    BoundsRecord,
    SARSOPPlan,
    SARSOPResult,
    StopReason,
)
from apomdp.solvers.sarsop.solver import SARSOPSolver, compile_kernels
from apomdp.solvers.sarsop.state import MAX_DEPTH

__all__ = [
    "EXACT_MDP_MAX_STATES",
    "MAX_DEPTH",
    "STOP_REASONS",
    "BoundsRecord",
    "SARSOPPlan",
    "SARSOPResult",
    "SARSOPSolver",
    "StopReason",
    "compile_kernels",
]
