"""SARSOP's point-based backup of both bounds at a node, and the node caches it reads.

For node ``b`` with successors ``b_ao`` (see :mod:`apomdp.solvers.sarsop.tree`):

Refresh (:func:`refresh`)
    The children's bounds are cached: ``clb[a, o] = max_k b_ao . G[k]`` (best vector
    ``cbest[a, o]``) and ``cub[a, o]``, the sawtooth upper bound at ``b_ao``. Only the vectors
    and points added since the node's last visit are folded in (``lbseen``, ``ubseen``).
    The vectors go through one BLAS product when the children's supports are wide, through
    each child's support otherwise. A child merged into a node created from elsewhere also
    takes that node's own upper bound (plus ``lipschitz`` times their tiny L1 distance; see
    :func:`_shared_children`). Then ``Q`` bounds follow:
    ``Q_L(b, a) = R(b, a) + gamma sum_o P(o | b, a) clb[a, o]`` (``Q_U`` likewise with ``cub``).
Lower-bound backup (:func:`backup_lower`)
    With ``a = argmax_a Q_L(b, a)`` the new vector is
    ``alpha(s) = R(s, a) + gamma sum_s' T(s, a, s') sum_o Z(a, s', o) G[cbest[a, o], s']``
    (an impossible observation takes the vector best at ``b`` itself). It is kept if it
    raises the lower bound at ``b`` by more than ``model.gain_share`` of the node's gap
    ``min(ub[b], max_a Q_U(b, a)) - L(b)`` (any gain at the root). The node's own bound
    ``lb[b]`` takes the value either way: ``b . alpha`` is a valid lower bound whether or not
    the vector is kept.
    SARSOP's solves set the share to 1e-6. At ``gamma`` near 1 nearly every backup raises its
    node's bound by a rounding-sized amount relative to the values, and each such vector
    would become the node's best. On aloha (``gamma = 0.999``, values ~530) keeping only
    the larger gains took the lower bound after 1 s from 532.2 to 534.2, and after 10 s from
    532.8 to 534.9. The share is of the gap, so it vanishes as the gap closes and never stops
    a solve short of its precision.
Upper-bound backup (:func:`backup_upper`)
    ``V_U(b) = max_a Q_U(b, a)``; if it lowers ``ub[b]``, the node's point ``(b, V_U(b))``
    replaces its previous one (retired, ``p_delta = 0``, and compacted away later) and the
    parent's cached child bound is lowered too.

Array layouts are those of :mod:`apomdp.solvers.sarsop.state`.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from apomdp.solvers.sarsop.bounds import amax, argmax, lower_value, sawtooth_children
from apomdp.solvers.sarsop.state import (
    EPS,
    LINK_ACTION,
    LINK_OBS,
    LINK_PARENT,
    LINK_POINT,
    N_BACKUPS,
    N_ENTRIES,
    N_POINTS,
    N_RETIRED,
    N_VECTORS,
)
from apomdp.solvers.sarsop.tree import Workspace, successors


# ------------------------------------------------------------------------ refresh
@nb.njit(cache=True, inline="always")
def _start_caches(n, b, model, caches):  # pragma: no cover
    """First visit of node ``n``: ``R(b, a)``, and nothing folded into the children yet."""
    r = model.r
    for a in range(model.n_a):
        acc = 0.0
        for s in range(model.n_s):
            acc += b[s] * r[s, a]
        caches.rb[n, a] = acc
        for o in range(model.n_o):
            caches.clb[n, a, o] = -np.inf
            caches.cub[n, a, o] = np.inf
            caches.cbest[n, a, o] = 0
    caches.lbseen[n, :, :] = 0
    caches.ubseen[n] = 0
    caches.init[n] = True


@nb.njit(cache=True, inline="always")
def _child_supports(n, model, caches, scratch):  # pragma: no cover
    """Supports of node ``n``'s possible children into ``csup``; ``(children, entries)``."""
    poba, joint, sup, nsup = caches.poba, scratch.joint, scratch.sup, scratch.nsup
    csup, ncsup = scratch.csup, scratch.ncsup
    m = 0
    tot_sup = 0
    for a in range(model.n_a):
        for o in range(model.n_o):
            if poba[n, a, o] > EPS:
                c = 0
                for j in range(nsup[a]):
                    sp = sup[a, j]
                    if joint[a, o, sp] > 0.0:
                        csup[m, c] = sp
                        c += 1
                ncsup[m] = c
                tot_sup += c
                m += 1
    return m, tot_sup


@nb.njit(cache=True, inline="always")
def _fold_vectors_dense(n, k0, k_end, m, model, lower, caches, scratch):  # pragma: no cover
    """Vectors ``k0..k_end-1`` at all ``m`` possible children of ``n`` in one product."""
    poba, clb, cbest = caches.poba, caches.clb, caches.cbest
    joint, csup, ncsup = scratch.joint, scratch.csup, scratch.ncsup
    cmat = np.zeros((m, model.n_s))
    i = 0
    for a in range(model.n_a):
        for o in range(model.n_o):
            po = poba[n, a, o]
            if po > EPS:
                inv = 1.0 / po
                for j in range(ncsup[i]):
                    sp = csup[i, j]
                    cmat[i, sp] = joint[a, o, sp] * inv
                i += 1
    vals = np.dot(cmat, lower.G[k0:k_end].T)
    i = 0
    for a in range(model.n_a):
        for o in range(model.n_o):
            if poba[n, a, o] > EPS:
                best_v = clb[n, a, o]
                best_k = cbest[n, a, o]
                for kk in range(k_end - k0):
                    v = vals[i, kk]
                    if v > best_v:
                        best_v = v
                        best_k = kk + k0
                clb[n, a, o] = best_v
                cbest[n, a, o] = best_k
                i += 1


@nb.njit(cache=True, inline="always")
def _fold_vectors_sparse(n, k_end, model, lower, caches, scratch):  # pragma: no cover
    """Each possible child of ``n`` reads the vectors it has not seen, on its own support."""
    G = lower.G
    poba, clb, cbest, lbseen = caches.poba, caches.clb, caches.cbest, caches.lbseen
    joint, csup, ncsup = scratch.joint, scratch.csup, scratch.ncsup
    i = 0
    for a in range(model.n_a):
        for o in range(model.n_o):
            po = poba[n, a, o]
            if po <= EPS:
                continue
            inv = 1.0 / po
            nc = ncsup[i]
            best_v = clb[n, a, o]
            best_k = cbest[n, a, o]
            for k in range(lbseen[n, a, o], k_end):
                v = 0.0
                for j in range(nc):
                    sp = csup[i, j]
                    v += joint[a, o, sp] * G[k, sp]
                v *= inv
                if v > best_v:
                    best_v = v
                    best_k = k
            clb[n, a, o] = best_v
            cbest[n, a, o] = best_k
            i += 1


@nb.njit(cache=True, inline="always")
def _q_bounds(n, model, caches):  # pragma: no cover
    """``Q_L(b, a)`` and ``Q_U(b, a)`` of node ``n`` from its children's cached bounds."""
    gamma = model.gamma
    poba, clb, cub, rb = caches.poba, caches.clb, caches.cub, caches.rb
    for a in range(model.n_a):
        ql = rb[n, a]
        qu = rb[n, a]
        for o in range(model.n_o):
            po = poba[n, a, o]
            if po > EPS:
                ql += gamma * po * clb[n, a, o]
                qu += gamma * po * cub[n, a, o]
        caches.qlb[n, a] = ql
        caches.qub[n, a] = qu


@nb.njit(cache=True, inline="always")
def _shared_children(n, model, nodes, caches, scratch):  # pragma: no cover
    """Lower ``cub[n, a, o]`` to the bound of the node its child was merged into, if better.

    A child belief that matched a node stored from elsewhere (another parent, or another
    ``(a, o)``) is that node, whose belief differs from the exact child ``b_ao`` by a
    rounding-level ``d = |b_ao - B[c]|_1``. The
    node's upper bound holds at ``b_ao`` up to ``lipschitz * d``. Sawtooth interpolation
    alone may not pass it on: its weight is set by the smallest entries, which can differ
    between the two beliefs by a large factor however close they are.
    """
    B, ub, child, link = nodes.B, nodes.ub, nodes.child, nodes.link
    poba, cub, joint = caches.poba, caches.cub, scratch.joint
    for a in range(model.n_a):
        for o in range(model.n_o):
            c = child[n, a, o]
            if c < 0 or not ub[c] < cub[n, a, o]:
                continue
            if link[c, LINK_PARENT] == n and link[c, LINK_ACTION] == a and link[c, LINK_OBS] == o:
                continue  # created here: its backups lower this cache themselves
            inv = 1.0 / poba[n, a, o]
            d = 0.0
            for s in range(model.n_s):
                d += abs(joint[a, o, s] * inv - B[c, s])
            cand = ub[c] + model.lipschitz * d
            if cand < cub[n, a, o]:
                cub[n, a, o] = cand


@nb.njit(cache=True)
def refresh(n, model, nodes, lower, upper, caches, scratch, cnt):  # pragma: no cover
    """Bring node ``n``'s children bounds and ``Q`` bounds up to date (incrementally).

    Leaves node ``n``'s successors in ``scratch`` (``joint``, ``sup``) and ``poba[n]``.
    """
    b = nodes.B[n]
    poba = caches.poba[n]
    successors(b, model, scratch, poba)
    if not caches.init[n]:
        _start_caches(n, b, model, caches)
    k_end = cnt[N_VECTORS]
    p_end = cnt[N_POINTS]
    # vectors are folded into each child's cache from its own count on (pruning resets some)
    k0 = k_end
    for a in range(model.n_a):
        for o in range(model.n_o):
            if poba[a, o] > EPS and caches.lbseen[n, a, o] < k0:
                k0 = caches.lbseen[n, a, o]
    u0 = caches.ubseen[n]
    # lower bound: vectors added since the last visit. Children with wide supports go
    # through one BLAS product; sparse ones through their own supports.
    if k_end > k0:
        m, tot_sup = _child_supports(n, model, caches, scratch)
        if m > 0 and tot_sup * 3 >= m * model.n_s:
            _fold_vectors_dense(n, k0, k_end, m, model, lower, caches, scratch)
        else:
            _fold_vectors_sparse(n, k_end, model, lower, caches, scratch)
    # upper bound: points added since the last visit
    sawtooth_children(n, u0, p_end, model, upper, caches, scratch)
    _shared_children(n, model, nodes, caches, scratch)
    _q_bounds(n, model, caches)
    caches.lbseen[n, :, :] = k_end
    caches.ubseen[n] = p_end


# ------------------------------------------------------------------------- backup
@nb.njit(cache=True, inline="always")
def _backed_up_vector(n, a, fb, b, model, lower, caches, scratch):  # pragma: no cover
    """The backup of ``b`` under ``a`` into ``scratch.alpha``; returns ``b . alpha``.

    Observation ``o`` continues with the child's best vector ``cbest[n, a, o]``, or with
    vector ``fb`` if ``o`` is impossible at ``b``.
    """
    r, z, t_ptr, t_idx, t_val = model.r, model.z, model.t_ptr, model.t_idx, model.t_val
    gamma, n_s = model.gamma, model.n_s
    G, poba, cbest = lower.G, caches.poba, caches.cbest
    h, alpha = scratch.h, scratch.alpha
    for sp in range(n_s):
        acc = 0.0
        for o in range(model.n_o):
            zz = z[a, sp, o]
            if zz != 0.0:
                k = cbest[n, a, o] if poba[n, a, o] > EPS else fb
                acc += zz * G[k, sp]
        h[sp] = acc
    val = 0.0
    for s in range(n_s):
        row = a * n_s + s
        acc = 0.0
        for kk in range(t_ptr[row], t_ptr[row + 1]):
            acc += t_val[kk] * h[t_idx[kk]]
        alpha[s] = r[s, a] + gamma * acc
        val += b[s] * alpha[s]
    return val


@nb.njit(cache=True, inline="always")
def _best_vector_dense(b, G, k_end):  # pragma: no cover
    """The first vector of ``G[:k_end]`` best at ``b``, summing over all states.

    Same choice as :func:`~apomdp.solvers.sarsop.bounds.best_vector` (the products that one
    skips are zeros), without a branch per state: faster on the dense beliefs met here.
    """
    best_v = -np.inf
    best_k = 0
    for k in range(k_end):
        v = 0.0
        for s in range(b.shape[0]):
            v += b[s] * G[k, s]
        if v > best_v:
            best_v = v
            best_k = k
    return best_k


@nb.njit(cache=True, inline="always")
def backup_lower(n, model, nodes, lower, caches, scratch, cnt):  # pragma: no cover
    """Lower-bound backup at node ``n`` (refreshed); returns False if out of capacity."""
    b = nodes.B[n]
    G, G_act = lower.G, lower.G_act
    a = argmax(caches.qlb[n])
    # fallback successor for impossible observations: the vector best at b
    fb = -1
    for o in range(model.n_o):
        if caches.poba[n, a, o] <= EPS:
            fb = _best_vector_dense(b, G, cnt[N_VECTORS])
            break
    val = _backed_up_vector(n, a, fb, b, model, lower, caches, scratch)
    cur = lower_value(b, G, cnt[N_VECTORS])
    gain = 0.0
    if n != 0:  # the node's gap: its upper bound (refreshed Q_U) less its vectors' value
        gain = model.gain_share * max(min(nodes.ub[n], amax(caches.qub[n])) - cur, 0.0)
    if val > cur + 1e-12 * (1.0 + abs(val)) + gain:
        k = cnt[N_VECTORS]
        if k >= G.shape[0]:
            return False
        alpha = scratch.alpha
        for s in range(alpha.shape[0]):  # (a loop: a slice assignment compiles its error path)
            G[k, s] = alpha[s]
        G_act[k] = a
        cnt[N_VECTORS] = k + 1
    if val > nodes.lb[n]:
        nodes.lb[n] = val
    return True


@nb.njit(cache=True, inline="always")
def _replace_point(n, d, nnz, nodes, upper, cnt):  # pragma: no cover
    """Node ``n``'s point becomes ``(b, b . corner + d)``; returns False if out of capacity.

    A node keeps one live point: the previous one is retired (it no longer lowers any bound)
    and the new one appended, so every cache - beliefs are shared between paths - picks it up
    incrementally. Retired points are compacted away now and then.
    """
    b = nodes.B[n]
    link = nodes.link
    p_ptr, p_idx, p_val = upper.p_ptr, upper.p_idx, upper.p_val
    p_delta, p_sig = upper.p_delta, upper.p_sig
    pi = link[n, LINK_POINT]
    if pi >= 0:
        p_delta[pi] = 0.0
        cnt[N_RETIRED] += 1
    i = cnt[N_POINTS]
    e = cnt[N_ENTRIES]
    if i >= p_delta.shape[0] or e + nnz > p_idx.shape[0]:
        return False
    sig = np.int64(0)
    for s in range(b.shape[0]):
        if b[s] > 0.0:
            p_idx[e] = s
            p_val[e] = b[s]
            sig |= np.int64(1) << (s & 63)
            e += 1
    p_delta[i] = d
    p_sig[i] = sig
    p_ptr[i + 1] = e
    cnt[N_POINTS] = i + 1
    cnt[N_ENTRIES] = e
    link[n, LINK_POINT] = i
    return True


@nb.njit(cache=True, inline="always")
def backup_upper(n, model, nodes, upper, caches, cnt):  # pragma: no cover
    """Upper-bound backup at node ``n`` (refreshed); returns False if out of capacity."""
    b = nodes.B[n]
    ub, link, qub, corner = nodes.ub, nodes.link, caches.qub, upper.corner
    u = qub[n, 0]
    for aa in range(1, model.n_a):
        if qub[n, aa] > u:
            u = qub[n, aa]
    if u < ub[n] - 1e-12 * (1.0 + abs(u)):
        cv = 0.0
        nnz = 0
        for s in range(model.n_s):
            if b[s] > 0.0:
                cv += b[s] * corner[s]
                nnz += 1
        d = u - cv
        if d < 0.0 and not _replace_point(n, d, nnz, nodes, upper, cnt):
            return False
        ub[n] = u
        par = link[n, LINK_PARENT]
        if par >= 0:
            pa = link[n, LINK_ACTION]
            po = link[n, LINK_OBS]
            if u < caches.cub[par, pa, po]:
                caches.cub[par, pa, po] = u
    return True


@nb.njit(cache=True)
def backup(n, model, nodes, lower, upper, caches, scratch, cnt):  # pragma: no cover
    """Point-based backup of both bounds at node ``n``; returns False if out of capacity."""
    refresh(n, model, nodes, lower, upper, caches, scratch, cnt)
    cnt[N_BACKUPS] += 1
    if not backup_lower(n, model, nodes, lower, caches, scratch, cnt):
        return False
    return backup_upper(n, model, nodes, upper, caches, cnt)


# ------------------------------------------------------------------ Python drivers
def backup_node(ws: Workspace, n: int) -> None:
    """Back up node ``n`` of ``ws`` (compiled), making room first."""
    ws.ensure()
    backup(n, ws.model, ws.nodes, ws.lower, ws.upper, ws.caches, ws.scratch, ws.cnt)


def refresh_node(ws: Workspace, n: int) -> None:
    """Refresh node ``n``'s caches (compiled); its successors are left in ``ws.scratch``."""
    refresh(n, ws.model, ws.nodes, ws.lower, ws.upper, ws.caches, ws.scratch, ws.cnt)


def root_bounds(ws: Workspace) -> tuple[float, float]:
    """``(lower, upper)`` at the root after a refresh (stored at the root too)."""
    refresh_node(ws, 0)
    nodes, caches = ws.nodes, ws.caches
    lo = max(float(nodes.lb[0]), float(caches.qlb[0, : ws.n_a].max()))
    hi = min(float(nodes.ub[0]), float(caches.qub[0, : ws.n_a].max()))
    nodes.lb[0], nodes.ub[0] = lo, hi
    return lo, hi
