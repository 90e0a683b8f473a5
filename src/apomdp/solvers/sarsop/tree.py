"""SARSOP's belief tree: nodes, their successors, the belief hash table, and the workspace.

A node holds a belief ``b``. Its children are the beliefs after action ``a`` and observation
``o``:

    ``pred_a(s') = sum_s b(s) T(s, a, s')``,  ``P(o | b, a) = sum_s' pred_a(s') Z(a, s', o)``,
    ``b_ao(s') = pred_a(s') Z(a, s', o) / P(o | b, a)``

(:func:`successors` fills ``pred``, ``joint[a, o, s'] = pred_a(s') Z(a, s', o)`` and
``poba[a, o] = P(o | b, a)``). A child is created when a trial first steps into it; its
belief, with entries below ``BELIEF_FLOOR`` dropped, is looked up in a hash table (support and
values rounded to 1e-9, checked in L1 within 1e-9), so a belief reached along several paths is
one node and the tree is a DAG.

:class:`Workspace` owns every array of a solve, grouped in the named tuples of
:mod:`apomdp.solvers.sarsop.state` that the kernels take, and grows them (rebuilding the
tuples) when a kernel reports it is out of room.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeVar

import numba as nb
import numpy as np
from numba import types
from numba.typed import Dict

from apomdp.problem.model import TabularPOMDP
from apomdp.problem.sparse_model import SparsePOMDP
from apomdp.solvers.sarsop.state import (
    BELIEF_FLOOR,
    LINK_ACTION,
    LINK_OBS,
    LINK_PARENT,
    MAX_DEPTH,
    N_COUNTERS,
    N_ENTRIES,
    N_NODES,
    N_POINTS,
    N_VECTORS,
    BoolArray,
    Caches,
    FloatArray,
    Lower,
    Model,
    Nodes,
    Scratch,
    Upper,
)


# ------------------------------------------------------------------------ kernels
@nb.njit(cache=True)
def belief_hash(b):  # pragma: no cover
    """64-bit hash of a belief's support and values rounded to 1e-9 (FNV-style)."""
    h = np.int64(1469598103934665603)
    for s in range(b.shape[0]):
        v = b[s]
        if v > 0.0:
            q = np.int64(v * 1e9 + 0.5)
            h = (h ^ (s * 1000003 + q)) * np.int64(1099511628211)
    return h


@nb.njit(cache=True, inline="always")
def successors(b, model, scratch, poba):  # pragma: no cover
    """Fill ``joint[a, o, s']``, ``poba[a, o]`` and the support of each ``pred[a]`` for ``b``."""
    z, t_ptr, t_idx, t_val = model.z, model.t_ptr, model.t_idx, model.t_val
    n_s, n_a, n_o = model.n_s, model.n_a, model.n_o
    pred, joint, sup, nsup = scratch.pred, scratch.joint, scratch.sup, scratch.nsup
    pred[:, :] = 0.0
    for s in range(n_s):
        bs = b[s]
        if bs == 0.0:
            continue
        for a in range(n_a):
            row = a * n_s + s
            for k in range(t_ptr[row], t_ptr[row + 1]):
                pred[a, t_idx[k]] += bs * t_val[k]
    for a in range(n_a):
        c = 0
        for o in range(n_o):
            poba[a, o] = 0.0
        for sp in range(n_s):
            p = pred[a, sp]
            if p > 0.0:
                sup[a, c] = sp
                c += 1
                for o in range(n_o):
                    v = p * z[a, sp, o]
                    joint[a, o, sp] = v
                    poba[a, o] += v
            else:
                for o in range(n_o):
                    joint[a, o, sp] = 0.0
        nsup[a] = c


@nb.njit(cache=True)
def new_table():  # pragma: no cover
    """An empty belief hash table (hash -> node).

    Made (and filled, :func:`table_add`) by compiled functions: the typed dictionary's own
    methods, called from Python, are compiled anew in every process (~1 s), these are cached.
    """
    return Dict.empty(key_type=types.int64, value_type=types.int64)


@nb.njit(cache=True)
def table_add(table, key, node):  # pragma: no cover
    """Register ``node`` under ``key`` unless a node already holds it."""
    if key not in table:
        table[key] = node


@nb.njit(cache=True, inline="always")
def register_node(c, key, depth, nodes, caches, table, cnt):  # pragma: no cover
    """Make the free slot ``c`` a node: counted, hashed, no children, no links, caches unset."""
    cnt[N_NODES] = c + 1
    table[key] = c
    nodes.depth[c] = depth
    caches.init[c] = False
    nodes.child[c, :, :] = -1
    nodes.link[c, :] = -1


@nb.njit(cache=True, inline="always")
def child_node(n, a, o, t, nodes, table, caches, scratch, cnt):  # pragma: no cover
    """The child ``(a, o)`` of node ``n`` (at trial depth ``t``), created or shared.

    ``scratch.joint`` must hold node ``n``'s successors. Returns -1 if there is no room.
    """
    B = nodes.B
    fresh = cnt[N_NODES]
    if fresh >= B.shape[0]:
        return -1
    po = caches.poba[n, a, o]
    joint = scratch.joint
    # drop round-off mass (it would make supports, hashes and points spurious)
    tot = 0.0
    for sp in range(B.shape[1]):
        v = joint[a, o, sp] / po
        if v < BELIEF_FLOOR:
            v = 0.0
        B[fresh, sp] = v
        tot += v
    for sp in range(B.shape[1]):
        B[fresh, sp] /= tot
    key = belief_hash(B[fresh])
    c = -1
    if key in table:
        old = table[key]
        diff = 0.0
        for sp in range(B.shape[1]):
            diff += abs(B[old, sp] - B[fresh, sp])
        if diff <= 1e-9:
            c = old
    if c < 0:
        c = fresh
        register_node(c, key, t + 1, nodes, caches, table, cnt)
        nodes.lb[c] = caches.clb[n, a, o]
        nodes.ub[c] = caches.cub[n, a, o]
        nodes.link[c, LINK_PARENT] = n
        nodes.link[c, LINK_ACTION] = a
        nodes.link[c, LINK_OBS] = o
    nodes.child[n, a, o] = c
    return c


@nb.njit(cache=True, inline="always")
def corner_node(s, nodes, table, caches, cnt):  # pragma: no cover
    """The detached node of the corner belief ``e_s`` (created if new); -1 if there is no room."""
    B = nodes.B
    fresh = cnt[N_NODES]
    if fresh >= B.shape[0]:
        return -1
    B[fresh, :] = 0.0
    B[fresh, s] = 1.0
    key = belief_hash(B[fresh])
    c = table[key] if key in table else -1  # noqa: SIM401 - numba types .get as Optional
    if c < 0:
        c = fresh
        register_node(c, key, 0, nodes, caches, table, cnt)
        nodes.lb[c] = -np.inf
        nodes.ub[c] = np.inf
    return c


# ---------------------------------------------------------------------- workspace
def _grow(arr: Any, size: int, fill: float = 0) -> Any:
    """``arr`` with its first axis enlarged to ``size``, the new rows set to ``fill``."""
    new = np.full((size, *arr.shape[1:]), fill, dtype=arr.dtype)
    new[: arr.shape[0]] = arr
    return new


_Group = TypeVar("_Group", Nodes, Caches, Lower)

#: Values of unset rows (0 where not listed).
_FILL: Mapping[str, float] = {"lb": -np.inf, "ub": np.inf, "child": -1, "link": -1}


def _grown(group: _Group, size: int) -> _Group:
    """Every array of ``group`` enlarged to ``size`` rows."""
    return group._replace(
        **{f: _grow(x, size, _FILL.get(f, 0)) for f, x in zip(group._fields, group, strict=True)}
    )


class Workspace:
    """The arrays a solve works on, grouped as the kernels take them, grown on demand.

    Parameters
    ----------
    model
        The POMDP.
    capacity
        Initial rows of the node, vector and point arrays.
    gain_share
        ``model.gain_share`` of the kernels (see :class:`~apomdp.solvers.sarsop.state.Model`;
        0: keep every vector that raises its node's bound, as PBVI does).

    Attributes
    ----------
    model, nodes, lower, upper, caches, scratch
        The groups of :mod:`apomdp.solvers.sarsop.state` (rebuilt by :meth:`ensure`: read
        them again after anything that may grow them).
    cnt
        The counters (slots ``N_NODES``, ``N_VECTORS``, ... of the state module).
    table
        Belief hash -> node, so a belief reached by several paths is one node.
    progress
        ``progress[0]``: the root's gap when it last shrank by more than the stall tolerance
        (``inf`` before the first trial; see :func:`~apomdp.solvers.sarsop.sample.stalled`).
    """

    def __init__(
        self, model: TabularPOMDP | SparsePOMDP, capacity: int = 256, gain_share: float = 0.0
    ) -> None:
        self.n_s, self.n_a, self.n_o = model.n_states, model.n_actions, model.n_observations
        self.gamma = float(model.discount)
        s, a, o = self.n_s, self.n_a, self.n_o
        t_ptr, t_idx, t_val = model.csr()
        self.model = Model(
            r=np.ascontiguousarray(model.rewards),
            z=np.ascontiguousarray(model.Z),
            t_ptr=t_ptr,
            t_idx=t_idx,
            t_val=t_val,
            gamma=self.gamma,
            n_s=s,
            n_a=a,
            n_o=o,
            lipschitz=float(np.ptp(model.rewards)) / (2.0 * (1.0 - self.gamma)),
            gain_share=float(gain_share),
        )
        self.cnt = np.zeros(N_COUNTERS, dtype=np.int64)
        self.nodes = Nodes(
            B=np.zeros((capacity, s)),
            depth=np.zeros(capacity, dtype=np.int64),
            lb=np.full(capacity, -np.inf),
            ub=np.full(capacity, np.inf),
            child=np.full((capacity, a, o), -1, dtype=np.int64),
            link=np.full((capacity, 4), -1, dtype=np.int64),
        )
        self.caches = Caches(
            init=np.zeros(capacity, dtype=np.bool_),
            lbseen=np.zeros((capacity, a, o), dtype=np.int64),
            ubseen=np.zeros(capacity, dtype=np.int64),
            poba=np.zeros((capacity, a, o)),
            clb=np.zeros((capacity, a, o)),
            cub=np.zeros((capacity, a, o)),
            cbest=np.zeros((capacity, a, o), dtype=np.int64),
            qlb=np.zeros((capacity, a)),
            qub=np.zeros((capacity, a)),
            rb=np.zeros((capacity, a)),
        )
        self.lower = Lower(G=np.zeros((capacity, s)), G_act=np.zeros(capacity, dtype=np.int64))
        self.upper = Upper(
            corner=np.zeros(s),
            p_ptr=np.zeros(capacity + 1, dtype=np.int64),
            p_idx=np.zeros(capacity * 4, dtype=np.int64),
            p_val=np.zeros(capacity * 4),
            p_delta=np.zeros(capacity),
            p_sig=np.zeros(capacity, dtype=np.int64),
        )
        self.scratch = Scratch(
            pred=np.zeros((a, s)),
            joint=np.zeros((a, o, s)),
            sup=np.zeros((a, s), dtype=np.int64),
            nsup=np.zeros(a, dtype=np.int64),
            csup=np.zeros((a * o, s), dtype=np.int64),
            ncsup=np.zeros(a * o, dtype=np.int64),
            h=np.zeros(s),
            alpha=np.zeros(s),
            path=np.zeros(MAX_DEPTH + 2, dtype=np.int64),
        )
        self.table = new_table()
        self.progress = np.full(1, np.inf)

    def ensure(self, need: int = 64) -> None:
        """Make room for ``need`` more nodes, vectors and points (trials ask for more)."""
        n_nodes, n_vec, n_pts, n_nnz = (
            int(self.cnt[i]) for i in (N_NODES, N_VECTORS, N_POINTS, N_ENTRIES)
        )
        if n_nodes + need > self.nodes.B.shape[0]:
            size = 2 * (n_nodes + need)
            self.nodes = _grown(self.nodes, size)
            self.caches = _grown(self.caches, size)
        if n_vec + need > self.lower.G.shape[0]:
            self.lower = _grown(self.lower, 2 * (n_vec + need))
        up = self.upper
        if n_pts + need > up.p_delta.shape[0]:
            size = 2 * (n_pts + need)
            up = up._replace(
                p_delta=_grow(up.p_delta, size),
                p_sig=_grow(up.p_sig, size),
                p_ptr=_grow(up.p_ptr, size + 1),
            )
        if n_nnz + need * self.n_s > up.p_idx.shape[0]:
            size = 2 * (n_nnz + need * self.n_s)
            up = up._replace(p_idx=_grow(up.p_idx, size), p_val=_grow(up.p_val, size))
        self.upper = up

    def add_node(self, belief: FloatArray, depth: int, share: bool = False) -> int:
        """A detached node (the root, or a replayed belief).

        With ``share`` the belief is registered so that trials reaching it reuse the node.
        """
        self.ensure()
        nodes = self.nodes
        n = int(self.cnt[N_NODES])
        nodes.B[n] = belief
        nodes.depth[n] = depth
        nodes.lb[n] = -np.inf
        nodes.ub[n] = np.inf
        nodes.child[n] = -1
        nodes.link[n] = -1
        self.caches.init[n] = False
        self.cnt[N_NODES] = n + 1
        if n == 0 or share:
            table_add(self.table, belief_hash(nodes.B[n]), n)
        return n

    def add_vector(self, alpha: FloatArray, action: int) -> None:
        """Append an alpha vector."""
        self.ensure()
        k = int(self.cnt[N_VECTORS])
        self.lower.G[k] = alpha
        self.lower.G_act[k] = action
        self.cnt[N_VECTORS] = k + 1

    def tree_mask(self) -> BoolArray:
        """Nodes of the tree proper: the root and nodes with a parent (not replayed ones)."""
        n = int(self.cnt[N_NODES])
        mask: BoolArray = self.nodes.link[:n, LINK_PARENT] >= 0
        mask[0] = True
        return mask
