"""The state a SARSOP solve works on: named groups of flat arrays, counter slots and constants.

The compiled kernels take these groups (named tuples of arrays and scalars, which numba passes
like any other argument and caches on disk) instead of long positional lists; the arrays in
them are owned and grown by :class:`apomdp.solvers.sarsop.tree.Workspace`, which rebuilds the
tuples whenever it reallocates. ``S``, ``A`` and ``O`` are the numbers of states, actions and
observations; ``N`` is the node capacity, ``K`` the vector capacity, ``P`` the point capacity
and ``E`` the capacity of the points' stored entries.

Layout
------
:class:`Model`
    ``r[s, a]`` (reward), ``z[a, s', o]`` (observation probabilities) and ``T`` as CSR rows
    ``(a, s)``: the successors of ``s`` under ``a`` are ``t_idx[t_ptr[row]:t_ptr[row + 1]]``
    with probabilities ``t_val[...]``, ``row = a * S + s`` (``t_ptr`` has ``A*S + 1`` entries).
    ``lipschitz = (max R - min R) / (2 (1 - gamma))`` bounds how fast any value function of
    the problem changes between beliefs: ``|V(b) - V(b')| <= lipschitz * |b - b'|_1``.
:class:`Nodes`
    Node ``n`` of the belief tree (a DAG: a belief reached by several paths is one node) has
    belief ``B[n, :]``, ``depth[n]``, bounds ``lb[n] <= V*(B[n]) <= ub[n]``, children
    ``child[n, a, o]`` (-1 while not created) and ``link[n, :]``: its own upper-bound point
    (``LINK_POINT``, -1 if none), and the parent, action and observation it was created from
    (``LINK_PARENT``, ``LINK_ACTION``, ``LINK_OBS``; -1 for the root and detached nodes).
:class:`Lower`
    The lower bound: alpha vectors ``G[k, s]`` with their actions ``G_act[k]``,
    ``V(b) >= max_k b . G[k]``.
:class:`Upper`
    The upper bound: corner values ``corner[s]`` (``V*(e_s) <= corner[s]``) and points ``i``
    stored sparsely: the support of belief ``b_i`` is ``p_idx[p_ptr[i]:p_ptr[i + 1]]`` with
    values ``p_val[...]``, ``p_delta[i] = V_i - b_i . corner < 0`` (0 once retired) and
    ``p_sig[i]`` a 64-bit signature of the support (bit ``s mod 64``).
:class:`Caches`
    Per node ``n`` and child ``(a, o)``: ``poba[n, a, o] = P(o | B[n], a)``, the child's
    cached bounds ``clb``/``cub`` and best vector ``cbest``, with the number of vectors
    (``lbseen[n, a, o]``) and points (``ubseen[n]``) already folded into them; ``Q`` bounds
    ``qlb[n, a]``/``qub[n, a]`` and ``rb[n, a] = R(B[n], a)``; ``init[n]`` once they are set.
:class:`Scratch`
    Work buffers of one node's expansion: ``pred[a, s'] = sum_s b(s) T(s, a, s')``,
    ``joint[a, o, s'] = pred[a, s'] Z(a, s', o)`` (so the child belief is
    ``joint[a, o] / poba[a, o]``), the support of each ``pred[a]`` (``sup[a, :nsup[a]]``), the
    supports of the possible children (``csup[m, :ncsup[m]]``), the backed-up vector ``alpha``
    and its intermediate ``h``, and the nodes of the current trial's ``path``.

Counters
--------
``cnt[N_COUNTERS]`` holds the sizes in use and the statistics; the slots are named below and
are compile-time constants inside the kernels.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

# ---------------------------------------------------------------- counter slots of ``cnt``
#: Nodes in use (``B[:cnt[N_NODES]]``).
N_NODES = 0
#: Alpha vectors in use (``G[:cnt[N_VECTORS]]``).
N_VECTORS = 1
#: Upper-bound points in use, retired ones included.
N_POINTS = 2
#: Stored entries of those points (``p_idx[:cnt[N_ENTRIES]]``).
N_ENTRIES = 3
#: Node backups performed.
N_BACKUPS = 4
#: Sampling trials completed.
N_TRIALS = 5
#: Alpha vectors kept by the last pruning (pruning runs again once the set has grown).
N_VECTORS_PRUNED = 6
#: Retired points not yet compacted away.
N_RETIRED = 7
#: Trials completed when the root's gap last shrank by more than the stall tolerance.
N_IMPROVED = 8
#: Length of ``cnt``.
N_COUNTERS = 9

# ------------------------------------------------------------------ columns of ``link``
#: The node's own upper-bound point.
LINK_POINT = 0
#: The parent the node was created from.
LINK_PARENT = 1
#: The parent's action leading to the node.
LINK_ACTION = 2
#: The observation leading to the node.
LINK_OBS = 3

# ------------------------------------------------------------------------ constants
#: Probabilities at most this are treated as impossible observations.
EPS = 1e-12
#: Belief entries below this are rounding noise and are set to zero.
BELIEF_FLOOR = 1e-12
#: A trial ending at a belief within this of a corner also backs up the corner.
CORNER_EPS = 1e-2
#: Safety cap on the depth of one trial.
MAX_DEPTH = 1000

# ------------------------------------------------------------ status of a batch of trials
#: All trials asked for were run.
STATUS_DONE = 0
#: The arrays are full: grow them (``Workspace.ensure``) and call again.
STATUS_GROW = 1
#: The root's gap is within the target precision.
STATUS_CONVERGED = 2
#: The root's gap stopped shrinking (see :class:`TrialParams`).
STATUS_STALLED = 3


class Model(NamedTuple):
    """The POMDP: rewards, observation probabilities, CSR transitions, discount and sizes;
    and ``gain_share``: a backed-up vector is kept only if it raises its node's lower bound
    by more than this share of the node's gap (any gain at the root; see
    :func:`~apomdp.solvers.sarsop.backup.backup_lower`)."""

    r: FloatArray
    z: FloatArray
    t_ptr: IntArray
    t_idx: IntArray
    t_val: FloatArray
    gamma: float
    n_s: int
    n_a: int
    n_o: int
    lipschitz: float
    gain_share: float


class Nodes(NamedTuple):
    """The belief tree's nodes (capacity ``N``)."""

    B: FloatArray
    depth: IntArray
    lb: FloatArray
    ub: FloatArray
    child: IntArray
    link: IntArray


class Lower(NamedTuple):
    """The lower bound's alpha vectors (capacity ``K``)."""

    G: FloatArray
    G_act: IntArray


class Upper(NamedTuple):
    """The upper bound: corner values and sparse belief/value points (capacities ``P``, ``E``)."""

    corner: FloatArray
    p_ptr: IntArray
    p_idx: IntArray
    p_val: FloatArray
    p_delta: FloatArray
    p_sig: IntArray


class Caches(NamedTuple):
    """Per-node caches of the children's bounds and the ``Q`` bounds (capacity ``N``)."""

    init: BoolArray
    lbseen: IntArray
    ubseen: IntArray
    poba: FloatArray
    clb: FloatArray
    cub: FloatArray
    cbest: IntArray
    qlb: FloatArray
    qub: FloatArray
    rb: FloatArray


class Scratch(NamedTuple):
    """Work buffers, sized by the model only."""

    pred: FloatArray
    joint: FloatArray
    sup: IntArray
    nsup: IntArray
    csup: IntArray
    ncsup: IntArray
    h: FloatArray
    alpha: FloatArray
    path: IntArray


class TrialParams(NamedTuple):
    """What a batch of trials is asked to do (see :func:`~.sample.run_trials`).

    Attributes
    ----------
    max_trials
        Trials to run at most.
    precision
        Stop once the root's gap is at most this.
    kappa
        Each trial aims to shrink the root gap to this fraction of its size.
    prune_growth
        Prune the vectors when their number grew by this fraction since the last pruning.
    max_depth
        Cap on a trial's depth.
    stall_trials
        Stop (``STATUS_STALLED``) once this many trials in a row have run since the root's
        gap last shrank below ``1 - stall_tolerance`` times the gap of that moment.
    stall_tolerance
        The relative shrinking of the root's gap that counts as progress.
    """

    max_trials: int
    precision: float
    kappa: float
    prune_growth: float
    max_depth: int
    stall_trials: int
    stall_tolerance: float
