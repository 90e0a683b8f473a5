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
    ``V_k(s) = R(s, a_k) + gamma sum_s' T(s, a_k, s') sum_o Z(a_k, s', o) V_succ(k, o)(s')``
    is the fixed point of the controller's backup ``B``, which is monotone and a
    ``gamma``-contraction. Small controllers are solved for it exactly (one linear solve);
    larger ones iterate ``B`` from the old vectors. Either way the result is certified by one
    more step (:func:`~apomdp.solvers.sarsop.bounds.certified_below`): with ``V' = B V`` and
    ``delta = max(V - V', 0)`` (the most any entry fell), ``L = V' - gamma delta / (1 -
    gamma)`` is at most the controller's value from each node in every state (no shift at all
    while the iterates only rise).
    Executing the controller from node ``k`` at belief ``b`` earns ``b . V_k >= b . L_k`` in
    expectation, and the optimum earns at least that: every ``L_k`` is a valid lower-bound
    vector for the new model, wherever it is read. The old vectors are close to ``V`` when the
    model changed little, so a few iterations make the shift negligible.

The witnesses are returned too: the solver backs up both bounds there first (the previous
tree's points, re-used), before sampling.
"""

from __future__ import annotations

import numpy as np

from apomdp.core.model import TabularPOMDP
from apomdp.solvers.sarsop.bounds import certified_below
from apomdp.solvers.sarsop.state import FloatArray, IntArray

#: At most this many previous vectors (and their witness beliefs) seed a warm-started solve.
WARM_VECTORS = 16

#: Up to this many unknowns (nodes x states) the controller's values are solved for exactly
#: (one LAPACK solve); beyond, they are iterated from the old vectors.
EXACT_UNKNOWNS = 512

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
    t, z, r = model.transitions, model.Z, model.rewards
    succ = _successors(t, z, acts, witnesses, v)
    gamma = float(model.discount)
    if kept.size * n_s <= EXACT_UNKNOWNS:
        v = _value_exactly(t, z, r, gamma, acts, succ)
    target = 0.1 * precision * (1.0 - gamma) / gamma
    bv = _evaluate_once(t, z, r, gamma, acts, succ, v)
    for _ in range(WARM_ITERATIONS - 1):
        if float(np.max(v - bv)) <= target:  # the certificate's shift is small enough
            break
        v, bv = bv, _evaluate_once(t, z, r, gamma, acts, succ, bv)
    return certified_below(v, bv, gamma), acts, witnesses


def _successors(
    t: FloatArray, z: FloatArray, acts: IntArray, witnesses: FloatArray, v: FloatArray
) -> IntArray:
    """``succ[k, o]``: the node best at witness ``k``'s successor under ``(a_k, o)``."""
    n_o = z.shape[2]
    succ = np.zeros((acts.size, n_o), dtype=np.int64)
    for a in np.unique(acts):
        rows = np.flatnonzero(acts == a)
        pred = witnesses[rows] @ t[a]  # (k, S'): P(s' | b_k, a)
        joint = pred[:, None, :] * z[a].T[None, :, :]  # (k, O, S'), unnormalised successors
        succ[rows] = (joint @ v.T).argmax(axis=2)  # an impossible o: node 0 (any is valid)
    return succ


def _value_exactly(
    t: FloatArray, z: FloatArray, r: FloatArray, gamma: float, acts: IntArray, succ: IntArray
) -> FloatArray:
    """The controller's values ``V[k, s]``, solving ``(I - gamma M) V = R`` (``M`` its
    transitions between (node, state) pairs)."""
    n_k, n_o = succ.shape
    n_s = t.shape[1]
    m = np.zeros((n_k, n_k, n_s, n_s))  # [k, j, s, s']: from (k, s) to (j, s')
    for a in np.unique(acts):
        rows = np.flatnonzero(acts == a)
        # node k (action a) moves to succ[k, o] with T(s, a, s') Z(a, s', o)
        flow = t[a][None, :, :] * z[a].T[:, None, :]  # (O, S, S')
        for o in range(n_o):
            np.add.at(m, (rows, succ[rows, o]), flow[o])
    m = m.transpose(0, 2, 1, 3)
    lhs = np.eye(n_k * n_s) - gamma * m.reshape(n_k * n_s, n_k * n_s)
    rhs = r[:, acts].T.reshape(-1)
    values = np.asarray(np.linalg.solve(lhs, rhs), dtype=np.float64)
    return values.reshape(n_k, n_s)


def _evaluate_once(
    t: FloatArray,
    z: FloatArray,
    r: FloatArray,
    gamma: float,
    acts: IntArray,
    succ: IntArray,
    v: FloatArray,
) -> FloatArray:
    """One application of the controller's backup ``B`` to the node values ``v``."""
    out = np.empty_like(v)
    for a in np.unique(acts):
        rows = np.flatnonzero(acts == a)
        # h[k, s'] = sum_o Z(a, s', o) V_succ(k, o)(s')
        h = np.einsum("po,kop->kp", z[a], v[succ[rows]])
        out[rows] = r[:, a][None, :] + gamma * (h @ t[a].T)
    return out
