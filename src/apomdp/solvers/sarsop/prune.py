"""Keeping SARSOP's bounds small: alpha-vector pruning and upper-bound point compaction.

Vector pruning (:func:`prune`)
    SARSOP only needs the lower bound at the beliefs it has sampled (the reachable space), so a
    vector is kept if it is the best at some node of the tree. A tree node's best vector is
    its parent's cached ``cbest``; for the root and detached nodes (PBVI's points, replayed
    beliefs) it is computed. At the end of a solve the best vectors of every possible child of
    the tree's nodes are kept too (``with_children``: the beliefs a policy meets one step off
    the tree). Vectors are renumbered in order, and each node's caches follow: a child whose
    best vector was dropped is recomputed at the next visit, and the count of vectors folded
    into a cache (``lbseen``) becomes the number of kept vectors below it.
Point compaction (:func:`compact_points`)
    A node's point is retired (``p_delta = 0``) when the node backs up a better one. Retired
    points are dropped and the rest renumbered once they are many (more than 64 and half of
    all, checked after each trial by :func:`~apomdp.solvers.sarsop.sample.run_trials`).
    Caches stay valid: a cached upper bound is a minimum over points that were valid when
    folded (a retired point's value was a valid bound too), and each node's count of folded
    points (``ubseen``) is mapped to the new numbering.

Array layouts are those of :mod:`apomdp.solvers.sarsop.state`.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from apomdp.solvers.sarsop.bounds import best_vector
from apomdp.solvers.sarsop.state import (
    EPS,
    LINK_PARENT,
    LINK_POINT,
    N_ENTRIES,
    N_NODES,
    N_POINTS,
    N_RETIRED,
    N_VECTORS,
    N_VECTORS_PRUNED,
)
from apomdp.solvers.sarsop.tree import Workspace


# ----------------------------------------------------------------- vector pruning
@nb.njit(cache=True, inline="always")
def _used_vectors(model, nodes, lower, caches, cnt, with_children):  # pragma: no cover
    """Mask of the vectors best at some node (or, ``with_children``, some possible child)."""
    k_end = cnt[N_VECTORS]
    keep = np.zeros(k_end, dtype=np.bool_)
    n_nodes = cnt[N_NODES]
    for n in range(n_nodes):
        if nodes.link[n, LINK_PARENT] >= 0:
            continue
        keep[best_vector(nodes.B[n], lower.G, k_end)] = True
    for n in range(n_nodes):
        if not caches.init[n]:
            continue
        for a in range(model.n_a):
            for o in range(model.n_o):
                possible = caches.poba[n, a, o] > EPS
                if (with_children or nodes.child[n, a, o] >= 0) and possible:
                    k = caches.cbest[n, a, o]
                    if k < k_end:
                        keep[k] = True
    return keep


@nb.njit(cache=True, inline="always")
def _keep_vectors(keep, lower):  # pragma: no cover
    """Move the kept vectors to the front, in order; ``(new_index, before, kept)``.

    ``new_index[k]`` is vector ``k``'s new number (-1 if dropped) and ``before[k]`` the number
    of kept vectors below ``k`` (``before[k_end]`` all of them).
    """
    G, G_act = lower.G, lower.G_act
    k_end = keep.shape[0]
    new_index = np.full(k_end, -1, dtype=np.int64)
    before = np.zeros(k_end + 1, dtype=np.int64)
    j = 0
    for k in range(k_end):
        before[k] = j
        if keep[k]:
            new_index[k] = j
            if j != k:
                for s in range(G.shape[1]):  # (a loop: a slice copy compiles its error path)
                    G[j, s] = G[k, s]
                G_act[j] = G_act[k]
            j += 1
    before[k_end] = j
    return new_index, before, j


@nb.njit(cache=True, inline="always")
def _renumber_caches(new_index, before, n_nodes, model, caches):  # pragma: no cover
    """The nodes' cached best vectors and folded counts in the new numbering."""
    cbest, clb, lbseen = caches.cbest, caches.clb, caches.lbseen
    k_end = new_index.shape[0]
    for n in range(n_nodes):
        if not caches.init[n]:
            continue
        for a in range(model.n_a):
            for o in range(model.n_o):
                k = cbest[n, a, o]
                nk = new_index[k] if k < k_end else -1
                if nk < 0:
                    cbest[n, a, o] = 0
                    clb[n, a, o] = -np.inf
                    lbseen[n, a, o] = 0
                else:
                    cbest[n, a, o] = nk
                    lbseen[n, a, o] = before[min(lbseen[n, a, o], k_end)]


@nb.njit(cache=True)
def prune(model, nodes, lower, caches, cnt, with_children):  # pragma: no cover
    """Keep only the vectors that are the best at some belief of the tree."""
    keep = _used_vectors(model, nodes, lower, caches, cnt, with_children)
    new_index, before, kept = _keep_vectors(keep, lower)
    _renumber_caches(new_index, before, cnt[N_NODES], model, caches)
    cnt[N_VECTORS] = kept
    cnt[N_VECTORS_PRUNED] = kept


# --------------------------------------------------------------- point compaction
@nb.njit(cache=True)
def compact_points(upper, nodes, caches, cnt):  # pragma: no cover
    """Drop retired points, renumbering the rest (the nodes' links and caches follow)."""
    p_ptr, p_idx, p_val = upper.p_ptr, upper.p_idx, upper.p_val
    p_delta, p_sig = upper.p_delta, upper.p_sig
    n_pts = cnt[N_POINTS]
    new_index = np.full(n_pts, -1, dtype=np.int64)
    before = np.zeros(n_pts + 1, dtype=np.int64)
    j = 0
    e = 0
    for i in range(n_pts):
        before[i] = j
        if p_delta[i] == 0.0:
            continue
        start = p_ptr[i]
        stop = p_ptr[i + 1]
        p_ptr[j] = e
        for k in range(start, stop):
            p_idx[e] = p_idx[k]
            p_val[e] = p_val[k]
            e += 1
        p_delta[j] = p_delta[i]
        p_sig[j] = p_sig[i]
        new_index[i] = j
        j += 1
    before[n_pts] = j
    p_ptr[j] = e
    link, ubseen = nodes.link, caches.ubseen
    for n in range(cnt[N_NODES]):
        pi = link[n, LINK_POINT]
        if pi >= 0:
            link[n, LINK_POINT] = new_index[pi]
        ubseen[n] = before[min(ubseen[n], n_pts)]
    cnt[N_POINTS] = j
    cnt[N_ENTRIES] = e
    cnt[N_RETIRED] = 0


# ------------------------------------------------------------------ Python drivers
def prune_vectors(ws: Workspace, with_children: bool = False) -> None:
    """Prune ``ws``'s alpha vectors (compiled); see :func:`prune`."""
    prune(ws.model, ws.nodes, ws.lower, ws.caches, ws.cnt, with_children)
