"""Compiled kernels of the SARSOP solver (numba, cached on disk after the first run).

Everything here works on flat arrays; :mod:`apomdp.solvers.sarsop.solver` owns them and grows them.

Layout
------
Model: ``R[s, a]``, ``Z[a, s', o]``, and ``T`` as CSR rows ``(a, s)`` (``t_ptr`` of length
``A*S + 1``, ``t_idx``, ``t_val``).

Lower bound: alpha vectors ``G[k, s]`` with actions ``G_act[k]``.

Upper bound: corner values ``corner[s]`` and points ``i`` stored sparsely: the support of
belief ``i`` is ``p_idx[p_ptr[i]:p_ptr[i+1]]`` with values ``p_val[...]`` and
``p_delta[i] = V_i - b_i . corner`` (< 0).

Tree node ``n``: belief ``B[n]``, depth, lower/upper value, children ``child[n, a, o]`` (-1 if
not created), and caches of the children's bounds (``clb``, ``cub``, best vector ``cbest``),
``P(o|b,a)`` (``poba``), ``Q`` bounds and ``R(b, a)``, with the number of vectors and points
already folded into the caches (``lbseen``, ``ubseen``).

Counters ``cnt``: 0 nodes, 1 vectors, 2 points, 3 point entries, 4 backups, 5 trials,
6 vectors at the last pruning, 7 retired points.
"""

from __future__ import annotations

import numba as nb
import numpy as np

EPS = 1e-12
#: Belief entries below this are rounding noise and are set to zero.
BELIEF_FLOOR = 1e-12
#: A trial ending at a belief within this of a corner also backs up the corner.
CORNER_EPS = 1e-2
STATUS_DONE = 0
STATUS_GROW = 1
STATUS_CONVERGED = 2


@nb.njit(cache=True)
def blind(r_t, t_ptr, t_idx, t_val, gamma, n_s, n_a, tol, max_iter):  # pragma: no cover
    """Blind-policy lower bound ``alpha[a, s]``, iterated upwards from ``min R / (1 - gamma)``."""
    alpha = np.full((n_a, n_s), r_t.min() / (1.0 - gamma))
    new = np.empty_like(alpha)
    scale = max(1.0, np.abs(r_t).max() / (1.0 - gamma))
    for _ in range(max_iter):
        diff = 0.0
        for a in range(n_a):
            for s in range(n_s):
                row = a * n_s + s
                acc = 0.0
                for k in range(t_ptr[row], t_ptr[row + 1]):
                    acc += t_val[k] * alpha[a, t_idx[k]]
                v = r_t[a, s] + gamma * acc
                new[a, s] = v
                d = abs(v - alpha[a, s])
                if d > diff:
                    diff = d
        alpha[:, :] = new
        if diff <= tol * scale:
            break
    return alpha


@nb.njit(cache=True)
def fib_step(q, r, z, t_ptr, t_idx, t_val, gamma, n_s, n_a, n_o, out):  # pragma: no cover
    """One application of the fast-informed-bound operator to ``q[s, a]`` (into ``out``)."""
    acc = np.empty((n_o, n_a))
    for a in range(n_a):
        for s in range(n_s):
            row = a * n_s + s
            acc[:, :] = 0.0
            for k in range(t_ptr[row], t_ptr[row + 1]):
                sp = t_idx[k]
                p = t_val[k]
                for o in range(n_o):
                    po = p * z[a, sp, o]
                    if po != 0.0:
                        for a2 in range(n_a):
                            acc[o, a2] += po * q[sp, a2]
            tot = 0.0
            for o in range(n_o):
                m = acc[o, 0]
                for a2 in range(1, n_a):
                    if acc[o, a2] > m:
                        m = acc[o, a2]
                tot += m
            out[s, a] = r[s, a] + gamma * tot


@nb.njit(cache=True)
def fib(q0, r, z, t_ptr, t_idx, t_val, gamma, n_s, n_a, n_o, tol, max_iter):  # pragma: no cover
    """Iterate the FIB operator downwards from an upper bound ``q0`` (each iterate valid)."""
    q = q0.copy()
    new = np.empty_like(q)
    scale = max(1.0, np.abs(q).max())
    for _ in range(max_iter):
        fib_step(q, r, z, t_ptr, t_idx, t_val, gamma, n_s, n_a, n_o, new)
        diff = 0.0
        for s in range(n_s):
            for a in range(n_a):
                v = new[s, a]
                if v > q[s, a]:
                    v = q[s, a]
                d = q[s, a] - v
                if d > diff:
                    diff = d
                q[s, a] = v
        if diff <= tol * scale:
            break
    return q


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


@nb.njit(cache=True)
def mdp_q(r, t_ptr, t_idx, t_val, gamma, n_s, n_a, max_iter):  # pragma: no cover
    """Exact ``Q[s, a]`` of the underlying MDP by policy iteration (dense evaluation)."""
    pi = np.zeros(n_s, dtype=np.int64)
    for s in range(n_s):
        best = 0
        for a in range(1, n_a):
            if r[s, a] > r[s, best]:
                best = a
        pi[s] = best
    q = np.zeros((n_s, n_a))
    for _ in range(max_iter):
        m = np.eye(n_s)
        rhs = np.empty(n_s)
        for s in range(n_s):
            a = pi[s]
            row = a * n_s + s
            for k in range(t_ptr[row], t_ptr[row + 1]):
                m[s, t_idx[k]] -= gamma * t_val[k]
            rhs[s] = r[s, a]
        v = np.linalg.solve(m, rhs)
        changed = False
        for s in range(n_s):
            for a in range(n_a):
                row = a * n_s + s
                acc = 0.0
                for k in range(t_ptr[row], t_ptr[row + 1]):
                    acc += t_val[k] * v[t_idx[k]]
                q[s, a] = r[s, a] + gamma * acc
            cur = q[s, pi[s]]
            best = pi[s]
            for a in range(n_a):
                if q[s, a] > q[s, best] + 1e-10 * (1.0 + abs(cur)):
                    best = a
            if best != pi[s]:
                pi[s] = best
                changed = True
        if not changed:
            break
    return q


@nb.njit(cache=True)
def _children(b, n_s, n_a, n_o, z, t_ptr, t_idx, t_val, pred, joint, poba, sup, nsup):
    """Fill ``joint[a, o, s']``, ``poba[a, o]`` and the support of each ``pred[a]``."""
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
def refresh(
    n, B, r, z, t_ptr, t_idx, t_val, gamma, n_s, n_a, n_o,
    G, cnt, corner, p_ptr, p_idx, p_val, p_delta, p_sig,
    init, lbseen, ubseen, poba_all, clb, cub, cbest, qlb, qub, rb,
    pred, joint, sup, nsup, csup, ncsup,
):  # pragma: no cover
    """Bring node ``n``'s children bounds and Q bounds up to date (incrementally)."""
    b = B[n]
    poba = poba_all[n]
    _children(b, n_s, n_a, n_o, z, t_ptr, t_idx, t_val, pred, joint, poba, sup, nsup)
    if not init[n]:
        for a in range(n_a):
            acc = 0.0
            for s in range(n_s):
                acc += b[s] * r[s, a]
            rb[n, a] = acc
            for o in range(n_o):
                clb[n, a, o] = -np.inf
                cub[n, a, o] = np.inf
                cbest[n, a, o] = 0
        lbseen[n, :, :] = 0
        ubseen[n] = 0
        init[n] = True
    k_end = cnt[1]
    p_end = cnt[2]
    # vectors are folded into each child's cache from its own count on (pruning resets some)
    k0 = k_end
    for a in range(n_a):
        for o in range(n_o):
            if poba[a, o] > EPS and lbseen[n, a, o] < k0:
                k0 = lbseen[n, a, o]
    u0 = ubseen[n]
    # lower bound: vectors added since the last visit. Children with wide supports go
    # through one BLAS product; sparse ones through their own supports.
    if k_end > k0:
        m = 0
        tot_sup = 0
        for a in range(n_a):
            for o in range(n_o):
                if poba[a, o] > EPS:
                    c = 0
                    for j in range(nsup[a]):
                        sp = sup[a, j]
                        if joint[a, o, sp] > 0.0:
                            csup[m, c] = sp
                            c += 1
                    ncsup[m] = c
                    tot_sup += c
                    m += 1
        if m > 0 and tot_sup * 3 >= m * n_s:
            cmat = np.zeros((m, n_s))
            i = 0
            for a in range(n_a):
                for o in range(n_o):
                    po = poba[a, o]
                    if po > EPS:
                        inv = 1.0 / po
                        for j in range(ncsup[i]):
                            sp = csup[i, j]
                            cmat[i, sp] = joint[a, o, sp] * inv
                        i += 1
            vals = np.dot(cmat, G[k0:k_end].T)
            i = 0
            for a in range(n_a):
                for o in range(n_o):
                    if poba[a, o] > EPS:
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
        else:
            i = 0
            for a in range(n_a):
                for o in range(n_o):
                    po = poba[a, o]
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
    for a in range(n_a):
        ns = nsup[a]
        for o in range(n_o):
            po = poba[a, o]
            if po <= EPS:
                continue
            inv = 1.0 / po
            # upper bound: points added since the last visit
            if u0 < p_end or cub[n, a, o] == np.inf:
                cv = 0.0
                csig = np.int64(0)
                for j in range(ns):
                    sp = sup[a, j]
                    v = joint[a, o, sp]
                    if v > 0.0:
                        cv += v * corner[sp]
                        csig |= np.int64(1) << (sp & 63)
                cv *= inv
                ub = cub[n, a, o]
                if ub > cv:
                    ub = cv
                for i in range(u0, p_end):
                    if p_delta[i] == 0.0 or p_sig[i] & ~csig:
                        continue  # retired, or a state of point i is impossible here (phi = 0)
                    phi = np.inf
                    for e in range(p_ptr[i], p_ptr[i + 1]):
                        ratio = joint[a, o, p_idx[e]] * inv / p_val[e]
                        if ratio < phi:
                            phi = ratio
                            if phi == 0.0:
                                break
                    cand = cv + phi * p_delta[i]
                    if cand < ub:
                        ub = cand
                cub[n, a, o] = ub
        ql = rb[n, a]
        qu = rb[n, a]
        for o in range(n_o):
            po = poba[a, o]
            if po > EPS:
                ql += gamma * po * clb[n, a, o]
                qu += gamma * po * cub[n, a, o]
        qlb[n, a] = ql
        qub[n, a] = qu
    lbseen[n, :, :] = k_end
    ubseen[n] = p_end


@nb.njit(cache=True)
def _argmax(x):  # pragma: no cover
    best = 0
    for i in range(1, x.shape[0]):
        if x[i] > x[best]:
            best = i
    return best


@nb.njit(cache=True)
def backup(
    n, B, r, z, t_ptr, t_idx, t_val, gamma, n_s, n_a, n_o,
    G, G_act, cnt, corner, p_ptr, p_idx, p_val, p_delta, p_sig, link,
    lb, ub, init, lbseen, ubseen, poba_all, clb, cub, cbest, qlb, qub, rb,
    pred, joint, sup, nsup, csup, ncsup, h, alpha,
):  # pragma: no cover
    """Point-based backup of both bounds at node ``n``; returns False if out of capacity."""
    refresh(
        n, B, r, z, t_ptr, t_idx, t_val, gamma, n_s, n_a, n_o,
        G, cnt, corner, p_ptr, p_idx, p_val, p_delta, p_sig,
        init, lbseen, ubseen, poba_all, clb, cub, cbest, qlb, qub, rb,
        pred, joint, sup, nsup, csup, ncsup,
    )
    b = B[n]
    cnt[4] += 1
    a = _argmax(qlb[n])
    # fallback successor for impossible observations: the vector best at b
    fb = -1
    for o in range(n_o):
        if poba_all[n, a, o] <= EPS:
            fb = 0
            break
    if fb == 0:
        best_v = -np.inf
        for k in range(cnt[1]):
            v = 0.0
            for s in range(n_s):
                v += b[s] * G[k, s]
            if v > best_v:
                best_v = v
                fb = k
    for sp in range(n_s):
        acc = 0.0
        for o in range(n_o):
            zz = z[a, sp, o]
            if zz != 0.0:
                k = cbest[n, a, o] if poba_all[n, a, o] > EPS else fb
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
    cur = -np.inf
    for k in range(cnt[1]):
        v = 0.0
        for s in range(n_s):
            if b[s] != 0.0:
                v += b[s] * G[k, s]
        if v > cur:
            cur = v
    if val > cur + 1e-12 * (1.0 + abs(val)):
        k = cnt[1]
        if k >= G.shape[0]:
            return False
        G[k, :] = alpha
        G_act[k] = a
        cnt[1] = k + 1
    if val > lb[n]:
        lb[n] = val
    u = qub[n, 0]
    for aa in range(1, n_a):
        if qub[n, aa] > u:
            u = qub[n, aa]
    if u < ub[n] - 1e-12 * (1.0 + abs(u)):
        cv = 0.0
        nnz = 0
        for s in range(n_s):
            if b[s] > 0.0:
                cv += b[s] * corner[s]
                nnz += 1
        d = u - cv
        if d < 0.0:
            pi = link[n, 0]
            # A node keeps one live point: the previous one is retired (it no longer lowers any
            # bound) and the new one appended, so every cache - beliefs are shared between
            # paths - picks it up incrementally. Retired points are compacted away now and then.
            if True:
                if pi >= 0:
                    p_delta[pi] = 0.0
                    cnt[7] += 1
                i = cnt[2]
                e = cnt[3]
                if i >= p_delta.shape[0] or e + nnz > p_idx.shape[0]:
                    return False
                sig = np.int64(0)
                for s in range(n_s):
                    if b[s] > 0.0:
                        p_idx[e] = s
                        p_val[e] = b[s]
                        sig |= np.int64(1) << (s & 63)
                        e += 1
                p_delta[i] = d
                p_sig[i] = sig
                p_ptr[i + 1] = e
                cnt[2] = i + 1
                cnt[3] = e
                link[n, 0] = i
        ub[n] = u
        par = link[n, 1]
        if par >= 0:
            pa = link[n, 2]
            po = link[n, 3]
            if u < cub[par, pa, po]:
                cub[par, pa, po] = u
    return True


@nb.njit(cache=True)
def prune(
    B, n_s, n_a, n_o, G, G_act, cnt, init, lbseen, poba_all, cbest, child, clb, link,
    with_children,
):  # pragma: no cover
    """Keep only the vectors that are the best at some belief of the tree.

    A tree node's best vector is its parent's cached ``cbest``; for the root and for detached
    nodes (PBVI's points, replayed beliefs) it is computed. With ``with_children`` the best
    vectors of every possible child of the tree's nodes are kept too (the beliefs a policy
    meets one step off the tree). Cached children whose best vector is dropped are invalidated
    (recomputed at the next visit).
    """
    k_end = cnt[1]
    keep = np.zeros(k_end, dtype=np.bool_)
    n_nodes = cnt[0]
    for n in range(n_nodes):
        if link[n, 1] >= 0:
            continue
        best_v = -np.inf
        best_k = 0
        for k in range(k_end):
            v = 0.0
            for s in range(n_s):
                if B[n, s] != 0.0:
                    v += B[n, s] * G[k, s]
            if v > best_v:
                best_v = v
                best_k = k
        keep[best_k] = True
    for n in range(n_nodes):
        if not init[n]:
            continue
        for a in range(n_a):
            for o in range(n_o):
                if (with_children or child[n, a, o] >= 0) and poba_all[n, a, o] > EPS:
                    k = cbest[n, a, o]
                    if k < k_end:
                        keep[k] = True
    new_index = np.full(k_end, -1, dtype=np.int64)
    before = np.zeros(k_end + 1, dtype=np.int64)  # kept vectors with a smaller index
    j = 0
    for k in range(k_end):
        before[k] = j
        if keep[k]:
            new_index[k] = j
            if j != k:
                G[j, :] = G[k, :]
                G_act[j] = G_act[k]
            j += 1
    before[k_end] = j
    for n in range(n_nodes):
        if not init[n]:
            continue
        for a in range(n_a):
            for o in range(n_o):
                k = cbest[n, a, o]
                nk = new_index[k] if k < k_end else -1
                if nk < 0:
                    cbest[n, a, o] = 0
                    clb[n, a, o] = -np.inf
                    lbseen[n, a, o] = 0
                else:
                    cbest[n, a, o] = nk
                    lbseen[n, a, o] = before[min(lbseen[n, a, o], k_end)]
    cnt[1] = j
    cnt[6] = j


@nb.njit(cache=True)
def compact_points(cnt, p_ptr, p_idx, p_val, p_delta, p_sig, link, ubseen, cub):  # pragma: no cover
    """Drop retired points, renumbering the rest.

    Caches stay valid: a cached upper bound is a minimum over points that were valid when
    folded (a retired point's value was a valid bound too), and each node's count of folded
    points is mapped to the new numbering.
    """
    n_pts = cnt[2]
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
    for n in range(cnt[0]):
        pi = link[n, 0]
        if pi >= 0:
            link[n, 0] = new_index[pi]
        ubseen[n] = before[min(ubseen[n], n_pts)]
    cnt[2] = j
    cnt[3] = e
    cnt[7] = 0


@nb.njit(cache=True)
def run_trials(
    max_trials, precision, kappa, prune_growth, max_depth, table,
    B, depth, lb, ub, child,
    r, z, t_ptr, t_idx, t_val, gamma, n_s, n_a, n_o,
    G, G_act, cnt, corner, p_ptr, p_idx, p_val, p_delta, p_sig, link,
    init, lbseen, ubseen, poba_all, clb, cub, cbest, qlb, qub, rb,
    pred, joint, sup, nsup, csup, ncsup, h, alpha, path,
):  # pragma: no cover
    """Run up to ``max_trials`` SARSOP trials; returns a status code."""
    for _ in range(max_trials):
        refresh(
            0, B, r, z, t_ptr, t_idx, t_val, gamma, n_s, n_a, n_o,
            G, cnt, corner, p_ptr, p_idx, p_val, p_delta, p_sig,
            init, lbseen, ubseen, poba_all, clb, cub, cbest, qlb, qub, rb,
            pred, joint, sup, nsup, csup, ncsup,
        )
        root_lb = max(lb[0], qlb[0].max())
        root_ub = min(ub[0], qub[0].max())
        lb[0] = root_lb
        ub[0] = root_ub
        if root_ub - root_lb <= precision:
            return STATUS_CONVERGED
        if cnt[0] + 2 > B.shape[0] or cnt[1] + 2 > G.shape[0]:
            return STATUS_GROW
        if cnt[2] + 2 > p_delta.shape[0] or cnt[3] + 2 * n_s > p_idx.shape[0]:
            return STATUS_GROW
        eps = kappa * (root_ub - root_lb)
        lo = root_lb
        hi = root_lb + eps
        n = 0
        t = 0
        length = 0
        while True:
            if length > 0:  # the root was refreshed above; a DAG path may come back to it
                refresh(
                    n, B, r, z, t_ptr, t_idx, t_val, gamma, n_s, n_a, n_o,
                    G, cnt, corner, p_ptr, p_idx, p_val, p_delta, p_sig,
                    init, lbseen, ubseen, poba_all, clb, cub, cbest, qlb, qub, rb,
                    pred, joint, sup, nsup, csup, ncsup,
                )
            path[length] = n
            length += 1
            n_lb = max(lb[n], qlb[n].max())
            n_ub = min(ub[n], qub[n].max())
            width = eps * gamma ** (-t)
            if n_ub <= n_lb + kappa * width or (n_ub <= lo and n_ub <= max(hi, n_lb + width)):
                break
            if t >= max_depth:
                break
            a = _argmax(qub[n])
            q_lo = qlb[n].max()
            lo2 = max(lo, q_lo)
            hi2 = max(hi, q_lo + width)
            best_o = -1
            best_s = -np.inf
            for o in range(n_o):
                po = poba_all[n, a, o]
                if po > EPS:
                    sc = po * (cub[n, a, o] - clb[n, a, o] - width / gamma)
                    if sc > best_s:
                        best_s = sc
                        best_o = o
            if best_o < 0:
                break
            rest_l = 0.0
            rest_u = 0.0
            for o in range(n_o):
                po = poba_all[n, a, o]
                if o != best_o and po > EPS:
                    rest_l += po * clb[n, a, o]
                    rest_u += po * cub[n, a, o]
            po = poba_all[n, a, best_o]
            lo = (lo2 - rb[n, a] - gamma * rest_l) / (gamma * po)
            hi = (hi2 - rb[n, a] - gamma * rest_u) / (gamma * po)
            c = child[n, a, best_o]
            if c < 0:
                # the child's belief: ``joint`` still holds node n's children (refreshed above);
                # a belief met before (another path) is shared, so the tree is a DAG
                if cnt[0] >= B.shape[0]:
                    return STATUS_GROW
                fresh = cnt[0]
                # drop round-off mass (it would make supports, hashes and points spurious)
                tot = 0.0
                for sp in range(n_s):
                    v = joint[a, best_o, sp] / po
                    if v < BELIEF_FLOOR:
                        v = 0.0
                    B[fresh, sp] = v
                    tot += v
                for sp in range(n_s):
                    B[fresh, sp] /= tot
                key = belief_hash(B[fresh])
                c = -1
                if key in table:
                    old = table[key]
                    diff = 0.0
                    for sp in range(n_s):
                        diff += abs(B[old, sp] - B[fresh, sp])
                    if diff <= 1e-9:
                        c = old
                if c < 0:
                    c = fresh
                    cnt[0] = c + 1
                    table[key] = c
                    depth[c] = t + 1
                    lb[c] = clb[n, a, best_o]
                    ub[c] = cub[n, a, best_o]
                    init[c] = False
                    child[c, :, :] = -1
                    link[c, 0] = -1
                    link[c, 1] = n
                    link[c, 2] = a
                    link[c, 3] = best_o
                child[n, a, best_o] = c
            t += 1
            n = c
        # A trial that ends next to a corner of the simplex also backs up the corner itself:
        # corner points tighten the upper bound of every belief close to them (beliefs that
        # only approach a corner, like repeated noisy observations, are otherwise never
        # tightened beyond the initial corner values).
        last = path[length - 1]
        s_top = _argmax(B[last])
        if B[last, s_top] >= 1.0 - CORNER_EPS and B[last, s_top] < 1.0:
            if cnt[0] >= B.shape[0]:
                return STATUS_GROW
            fresh = cnt[0]
            B[fresh, :] = 0.0
            B[fresh, s_top] = 1.0
            key = belief_hash(B[fresh])
            c = table[key] if key in table else -1  # noqa: SIM401 - numba types .get as Optional
            if c < 0:
                c = fresh
                cnt[0] = c + 1
                table[key] = c
                depth[c] = 0
                lb[c] = -np.inf
                ub[c] = np.inf
                init[c] = False
                child[c, :, :] = -1
                link[c, :] = -1
            ok = backup(
                c, B, r, z, t_ptr, t_idx, t_val, gamma, n_s, n_a, n_o,
                G, G_act, cnt, corner, p_ptr, p_idx, p_val, p_delta, p_sig, link,
                lb, ub, init, lbseen, ubseen, poba_all, clb, cub, cbest, qlb, qub, rb,
                pred, joint, sup, nsup, csup, ncsup, h, alpha,
            )
            if not ok:
                return STATUS_GROW
        for i in range(length - 1, -1, -1):
            ok = backup(
                path[i], B, r, z, t_ptr, t_idx, t_val, gamma, n_s, n_a, n_o,
                G, G_act, cnt, corner, p_ptr, p_idx, p_val, p_delta, p_sig, link,
                lb, ub, init, lbseen, ubseen, poba_all, clb, cub, cbest, qlb, qub, rb,
                pred, joint, sup, nsup, csup, ncsup, h, alpha,
            )
            if not ok:
                return STATUS_GROW
        cnt[5] += 1
        if cnt[1] > 64 and cnt[1] > (1.0 + prune_growth) * max(cnt[6], 1):
            prune(
                B, n_s, n_a, n_o, G, G_act, cnt, init, lbseen, poba_all, cbest, child, clb,
                link, False,
            )
    return STATUS_DONE
