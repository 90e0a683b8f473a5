"""Alpha vectors as a plan: finite-state controllers and their certified values.

A set of alpha vectors describes a plan: at a belief, take the action of the vector that is
best there, and continue with the vector best at the next belief. Replacing beliefs by a
*witness* per vector turns the plan into a finite-state controller: node ``k`` is a vector
with its action ``a_k`` and a witness belief ``w_k``; on observation ``o`` it moves to node
``succ[k, o]``, a vector best at ``w_k``'s successor ``w_k^{a_k, o}``. Any rule for choosing
successors gives a controller, and a controller's value is a lower bound on the optimum:

Its value
    ``V_k(s) = R(s, a_k) + gamma sum_s' T(s, a_k, s') sum_o Z(a_k, s', o) V_succ(k, o)(s')``
    is the fixed point of the controller's backup ``B``, which is monotone and a
    ``gamma``-contraction. :meth:`Controller.value` solves for it exactly (one linear solve,
    sparse for large controllers); :meth:`Controller.certify` shifts a value by one step of ``B``
    (:func:`~apomdp.solvers.sarsop.bounds.certified_below`) so that it is at most the
    controller's value in every state, rounding included. Running the controller from node
    ``k`` at belief ``b`` earns ``b . V_k`` in expectation, and the optimum earns at least that,
    so each certified ``V_k`` is a valid lower-bound vector wherever it is read.

Two uses:

- the warm start of a re-plan (:mod:`~apomdp.solvers.sarsop.warm`): the previous solve's
  vectors, with witnesses from its tree, valued under the *new* model;
- policy evaluation during a solve (:func:`policy_graph_vectors`): the current lower bound's
  vectors as a controller from the root (the policy graph the lower bound executes from ``b0``),
  valued exactly. Backups improve a vector one step of lookahead at a time, which at a discount
  near 1 takes many trials to carry a good plan's long-run value back to the root; the exact
  value of the plan's cycles does it at once (point-based policy iteration, Ji et al., AAAI
  2007, applied to SARSOP's vectors).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from apomdp.problem.model import TabularPOMDP
from apomdp.solvers.sarsop.bounds import certified_below
from apomdp.solvers.sarsop.state import EPS, FloatArray, IntArray

#: Up to this many unknowns (nodes x states) a controller's value is solved densely (LAPACK);
#: beyond, with a sparse LU factorisation.
DENSE_UNKNOWNS = 512

#: A policy graph has at most this many unknowns (nodes x states): past that, a successor
#: that would be a new node is the best of the nodes already in the graph. (Larger graphs
#: cost more than they gain: on Hallway2, 92 states, graphs of 4096 unknowns took half of a
#: 10 s solve, of 1024 unknowns 2 %, and gave a better bound.)
GRAPH_UNKNOWNS = 1024

#: Models with more states than this get no policy graph (it would have under 4 nodes; a
#: one-node graph is a blind policy, already in the initial lower bound).
GRAPH_MAX_STATES = GRAPH_UNKNOWNS // 4


def policy_graph(
    model: TabularPOMDP,
    alphas: FloatArray,
    actions: IntArray,
    root: FloatArray,
    max_nodes: int,
) -> tuple[IntArray, IntArray]:
    """The controller the vectors execute from ``root`` (see the module).

    Node 0 is the vector best at ``root``, with ``root`` as its witness. For each node in turn,
    each possible observation's successor of its witness gets the vector best there, a new node
    (with that successor as its witness) the first time a vector is reached, once ``max_nodes``
    are in the graph the best of its nodes. An impossible observation leads to node 0 (never
    followed, so any node is valid).

    Returns
    -------
    vectors, succ
        The nodes' vector indices ``(K,)`` into ``alphas`` and their successors ``(K, O)``.
    """
    t, z = model.transitions, model.Z
    g = np.asarray(alphas, dtype=np.float64)
    n_o = z.shape[2]
    first = int(np.argmax(g @ root))
    vectors, witnesses = [first], [np.asarray(root, dtype=np.float64)]
    node_of = {first: 0}
    succ: list[list[int]] = []
    i = 0
    while i < len(vectors):
        joint = successors(t, z, int(actions[vectors[i]]), witnesses[i])
        p = joint.sum(axis=1)
        best = (joint @ g.T).argmax(axis=1)
        row = []
        for o in range(n_o):
            j = int(best[o])
            if p[o] <= EPS:
                row.append(0)
            elif j in node_of:
                row.append(node_of[j])
            elif len(vectors) < max_nodes:
                node_of[j] = len(vectors)
                row.append(len(vectors))
                vectors.append(j)
                witnesses.append(joint[o] / p[o])
            else:
                row.append(int((g[vectors] @ joint[o]).argmax()))
        succ.append(row)
        i += 1
    return np.asarray(vectors, dtype=np.int64), np.asarray(succ, dtype=np.int64)


def successors(t: FloatArray, z: FloatArray, a: int, beliefs: FloatArray) -> FloatArray:
    """The unnormalised successors ``P(s', o | b, a)`` of ``beliefs`` ``(..., S)`` under ``a``,
    shape ``(..., O, S')`` (their sums over ``s'`` are the observations' probabilities)."""
    return np.asarray((beliefs @ t[a])[..., None, :] * z[a].T, dtype=np.float64)


def policy_graph_vectors(
    model: TabularPOMDP, alphas: FloatArray, actions: IntArray, root: FloatArray
) -> tuple[FloatArray, IntArray]:
    """Certified lower-bound vectors: the exact value of :func:`policy_graph` from ``root``.

    The graph has at most :data:`GRAPH_UNKNOWNS` unknowns (nodes x states).

    Returns
    -------
    vectors, vector_actions
        One certified vector per node ``(K, S)`` (node 0 is the one to read at ``root``) and
        the nodes' actions ``(K,)``.
    """
    max_nodes = max(1, GRAPH_UNKNOWNS // model.n_states)
    nodes, succ = policy_graph(model, alphas, actions, root, max_nodes)
    ctl = Controller.on(model, np.asarray(actions, dtype=np.int64)[nodes], succ)
    return ctl.certify(ctl.value()), ctl.acts


@dataclass(frozen=True)
class Controller:
    """A finite-state controller on a model: node ``k`` takes action ``acts[k]`` and, on
    observation ``o``, moves to node ``succ[k, o]``.

    Parameters
    ----------
    t, z, r, gamma
        The model: ``T[a, s, s']``, ``Z[a, s', o]``, ``R[s, a]`` and the discount.
    acts
        Each node's action ``(K,)``.
    succ
        Each node's successor per observation ``(K, O)``.
    """

    t: FloatArray
    z: FloatArray
    r: FloatArray
    gamma: float
    acts: IntArray
    succ: IntArray

    @classmethod
    def on(cls, model: TabularPOMDP, acts: IntArray, succ: IntArray) -> Controller:
        """The controller ``(acts, succ)`` on ``model``."""
        return cls(model.transitions, model.Z, model.rewards, float(model.discount), acts, succ)

    def value(self) -> FloatArray:
        """The node values ``V[k, s]``, solving ``(I - gamma M) V = R`` (``M`` the controller's
        transitions between (node, state) pairs): dense up to :data:`DENSE_UNKNOWNS` unknowns,
        sparse beyond."""
        n_k = self.succ.shape[0]
        n_s = self.t.shape[1]
        n = n_k * n_s
        rows, cols, vals = self._transition_entries()
        rhs = np.ascontiguousarray(self.r[:, self.acts].T).reshape(-1)
        if n <= DENSE_UNKNOWNS:
            m = np.bincount(rows * n + cols, weights=vals, minlength=n * n).reshape(n, n)
            values = np.linalg.solve(np.eye(n) - self.gamma * m, rhs)
        else:  # scipy loads here only (numba has loaded scipy.linalg already)
            import scipy.sparse as sp
            from scipy.sparse.linalg import spsolve

            m = sp.csc_matrix((vals, (rows, cols)), shape=(n, n))
            values = spsolve(sp.identity(n, format="csc") - self.gamma * m, rhs)
        return np.asarray(values, dtype=np.float64).reshape(n_k, n_s)

    def backup(self, v: FloatArray) -> FloatArray:
        """One application of the controller's backup ``B`` to the node values ``v``."""
        out = np.empty_like(v)
        for a in np.unique(self.acts):
            rows = np.flatnonzero(self.acts == a)
            # h[k, s'] = sum_o Z(a, s', o) V_succ(k, o)(s')
            h = np.einsum("po,kop->kp", self.z[a], v[self.succ[rows]])
            out[rows] = self.r[:, a][None, :] + self.gamma * (h @ self.t[a].T)
        return out

    def certify(self, v: FloatArray) -> FloatArray:
        """Node values at most the controller's value in every state, from any estimate ``v``
        (one more backup, :func:`~apomdp.solvers.sarsop.bounds.certified_below`)."""
        return certified_below(v, self.backup(v), self.gamma)

    def _transition_entries(self) -> tuple[IntArray, IntArray, FloatArray]:
        """The nonzero entries of ``M`` (duplicates to be summed): ``(k, s) -> (succ[k, o],
        s')`` with ``T(s, a_k, s') Z(a_k, s', o)``."""
        n_s = self.t.shape[1]
        rows, cols, vals = [], [], []
        for a in np.unique(self.acts):
            ks = np.flatnonzero(self.acts == a)
            flow = self.t[a][None, :, :] * self.z[a].T[:, None, :]  # (O, S, S')
            o, s, sp = np.nonzero(flow)
            rows.append((ks[:, None] * n_s + s[None, :]).reshape(-1))
            cols.append((self.succ[ks][:, o] * n_s + sp[None, :]).reshape(-1))
            vals.append(np.tile(flow[o, s, sp], ks.size))
        return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
