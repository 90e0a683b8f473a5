"""Warm-starting SARSOP's lower bound from a previous solve on a nearby model.

A re-plan of the αPOMDP loop solves a model that differs from the last one by a few counts.
The previous solve's alpha vectors are plan values under the *old* model: as vectors they are
not lower bounds for the new one. Their plans still are plans, though, and a plan's value
under the new model is a lower bound on the new optimum. :func:`controller_vectors` turns the
previous solution into such a plan and values it.

The plan (a finite-state controller)
    Its nodes are the previous vectors that were the best at some belief of the previous tree
    (at most ``max_vectors`` of them, those best at the most beliefs first). Node ``k`` takes
    the vector's action ``a_k``; on observation ``o`` it moves to the node best at the
    successor of its *witness* belief (a previous belief where ``k`` was the best) under the
    new model, ``b_k^{a_k, o}``. Any rule for choosing successors gives a controller; this
    one follows the old plan where it was used.
Its value under the new model
    is certified as :mod:`~apomdp.solvers.sarsop.controller` explains: small controllers are
    solved for it exactly (one linear solve); larger ones iterate the controller's backup from
    the old vectors, which are close to its value when the model changed little, so a few
    iterations make the certificate's shift negligible.

The witnesses are returned too: the solver backs up both bounds there first (the previous
tree's points, re-used), before sampling.
"""

from __future__ import annotations

import numpy as np

from apomdp.problem.model import TabularPOMDP
from apomdp.solvers.sarsop.bounds import certified_below
from apomdp.solvers.sarsop.controller import DENSE_UNKNOWNS, Controller, successors
from apomdp.solvers.sarsop.state import FloatArray, IntArray

#: At most this many previous vectors (and their witness beliefs) seed a warm-started solve.
WARM_VECTORS = 16

#: Up to this many unknowns (nodes x states) the controller's values are solved for exactly
#: (one LAPACK solve); beyond, they are iterated from the old vectors.
EXACT_UNKNOWNS = DENSE_UNKNOWNS

#: Iterations of the controller's evaluation at most (it stops earlier once the certified
#: shift is below a tenth of the solve's precision).
WARM_ITERATIONS = 100


def controller_vectors(
    model: TabularPOMDP,
    alphas: FloatArray,
    actions: IntArray,
    beliefs: FloatArray,
    precision: float,
    max_vectors: int = WARM_VECTORS,
) -> tuple[FloatArray, IntArray, FloatArray]:
    """Valid lower-bound vectors for ``model`` from a previous solution (see the module).

    Parameters
    ----------
    model
        The new model.
    alphas, actions
        The previous solution's vectors ``(K, S)`` and their actions ``(K,)``.
    beliefs
        The previous tree's beliefs ``(N, S)``.
    precision
        The solve's precision (the evaluation stops once its certified shift is below a tenth
        of it).
    max_vectors
        Keep at most this many controller nodes.

    Returns
    -------
    vectors, vector_actions, witnesses
        The controller's certified values ``(K', S)``, their actions ``(K',)`` and each node's
        witness belief ``(K', S)``; empty arrays if no previous vector was the best anywhere.
    """
    n_s = model.n_states
    g_old = np.asarray(alphas, dtype=np.float64)
    best = (np.asarray(beliefs, dtype=np.float64) @ g_old.T).argmax(axis=1)
    used, first, hits = np.unique(best, return_index=True, return_counts=True)
    order = np.lexsort((used, -hits))[:max_vectors]  # most used first; ties by index
    kept = used[order]
    if kept.size == 0:
        return np.zeros((0, n_s)), np.zeros(0, dtype=np.int64), np.zeros((0, n_s))
    acts = np.asarray(actions, dtype=np.int64)[kept]
    witnesses = np.asarray(beliefs, dtype=np.float64)[first[order]]
    v = g_old[kept]  # (a copy: fancy indexing)
    ctl = Controller.on(model, acts, _successors(model.transitions, model.Z, acts, witnesses, v))
    gamma = ctl.gamma
    if kept.size * n_s <= EXACT_UNKNOWNS:
        v = ctl.value()
    target = 0.1 * precision * (1.0 - gamma) / gamma
    bv = ctl.backup(v)
    for _ in range(WARM_ITERATIONS - 1):
        if float(np.max(v - bv)) <= target:  # the certificate's shift is small enough
            break
        v, bv = bv, ctl.backup(bv)
    return certified_below(v, bv, gamma), acts, witnesses


def _successors(
    t: FloatArray, z: FloatArray, acts: IntArray, witnesses: FloatArray, v: FloatArray
) -> IntArray:
    """``succ[k, o]``: the node best at witness ``k``'s successor under ``(a_k, o)``."""
    n_o = z.shape[2]
    succ = np.zeros((acts.size, n_o), dtype=np.int64)
    for a in np.unique(acts):
        rows = np.flatnonzero(acts == a)
        joint = successors(t, z, int(a), witnesses[rows])  # (k, O, S')
        succ[rows] = (joint @ v.T).argmax(axis=2)  # an impossible o: node 0 (any is valid)
    return succ
