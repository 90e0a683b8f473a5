"""SARSOP's sampling trials: walk down the belief tree, then back up along the path.

A trial aims to shrink the root's gap ``U - L`` to ``kappa`` of its size, ``eps = kappa (U - L)``.
At node ``b`` of depth ``t`` (``width = eps gamma^-t``) it

- takes the action with the best upper bound, ``a* = argmax_a Q_U(b, a)``;
- takes the observation with the largest weighted excess uncertainty,
  ``o* = argmax_o P(o | b, a*) (U(b_ao) - L(b_ao) - width / gamma)``;
- carries SARSOP's target levels down (selective deep sampling): ``lo`` is the value the node
  needs to raise the root's lower bound, ``hi`` the root's lower bound plus ``eps``; both start
  at the root's lower bound and are lifted to this node's ``Q_L(b, a*)`` (``+ width`` for
  ``hi``), then solved for the child:
  ``lo' = (lo - R(b, a*) - gamma sum_{o != o*} P(o | b, a*) L(b_ao)) / (gamma P(o* | b, a*))``
  (``hi'`` with ``U`` in place of ``L``);
- stops when the gap at ``b`` is within ``kappa width``, or when ``U(b) <= lo`` and
  ``U(b) <= max(hi, L(b) + width)`` (going deeper would not help the root), at ``MAX_DEPTH``,
  or when no observation is possible.

Each node below the root is backed up as the walk reaches it, before its action and
observation are chosen, and when the walk ends every node of the path is backed up again,
deepest first (:mod:`apomdp.solvers.sarsop.backup`); a path ending next to a corner of the
simplex backs up the corner too. The paper backs up only on the way back; the reference
implementation (APPL) also backs up each node on the way down, and so does this one. On the
way down the new vectors and points reach the nodes further down the same path: at ``gamma``
near 1 a walk comes back to the same few beliefs hundreds of times, and each pass round such a
cycle is then one more step of value iteration on it, instead of a walk on bounds frozen at
the trial's start. Measured on aloha (``gamma = 0.999``), 10 CPU-seconds: lower bound 534.13
without the forward backups, 535.10 with them (APPL: 534.79; 535.07 after 60 s).

After each trial the vectors are pruned once their number has grown by ``prune_growth``, and
the upper bound's retired points compacted once they are more than 64 and half of all.

A batch of trials stops early when the root's gap is within the precision, or when it has not
shrunk by more than ``stall_tolerance`` of itself for ``stall_trials`` trials (:func:`stalled`).

Array layouts are those of :mod:`apomdp.solvers.sarsop.state`.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from apomdp.solvers.sarsop.backup import backup, refresh
from apomdp.solvers.sarsop.bounds import amax, argmax
from apomdp.solvers.sarsop.prune import compact_points, prune
from apomdp.solvers.sarsop.state import (
    CORNER_EPS,
    EPS,
    MAX_DEPTH,
    N_ENTRIES,
    N_IMPROVED,
    N_NODES,
    N_POINTS,
    N_RETIRED,
    N_TRIALS,
    N_VECTORS,
    N_VECTORS_PRUNED,
    STATUS_CONVERGED,
    STATUS_DONE,
    STATUS_GROW,
    STATUS_STALLED,
    TrialParams,
)
from apomdp.solvers.sarsop.tree import Workspace, child_node, corner_node


# ------------------------------------------------------------------ one step down
@nb.njit(cache=True, inline="always")
def deep_enough(n_lb, n_ub, lo, hi, width, kappa):  # pragma: no cover
    """Whether a trial stops at a node with bounds ``[n_lb, n_ub]`` and targets ``lo, hi``."""
    return n_ub <= n_lb + kappa * width or (n_ub <= lo and n_ub <= max(hi, n_lb + width))


@nb.njit(cache=True, inline="always")
def choose_observation(n, a, width, gamma, caches):  # pragma: no cover
    """The observation with the largest weighted excess uncertainty (-1 if none possible)."""
    poba, clb, cub = caches.poba, caches.clb, caches.cub
    best_o = -1
    best_s = -np.inf
    for o in range(poba.shape[2]):
        po = poba[n, a, o]
        if po > EPS:
            sc = po * (cub[n, a, o] - clb[n, a, o] - width / gamma)
            if sc > best_s:
                best_s = sc
                best_o = o
    return best_o


@nb.njit(cache=True, inline="always")
def target_levels(n, a, o, lo, hi, gamma, caches):  # pragma: no cover
    """Node ``n``'s target levels ``(lo, hi)`` carried to its child ``(a, o)``."""
    poba, clb, cub = caches.poba, caches.clb, caches.cub
    rest_l = 0.0
    rest_u = 0.0
    for o2 in range(poba.shape[2]):
        po = poba[n, a, o2]
        if o2 != o and po > EPS:
            rest_l += po * clb[n, a, o2]
            rest_u += po * cub[n, a, o2]
    po = poba[n, a, o]
    rb = caches.rb[n, a]
    return (lo - rb - gamma * rest_l) / (gamma * po), (hi - rb - gamma * rest_u) / (gamma * po)


# ------------------------------------------------------------------------ a trial
@nb.njit(cache=True, inline="always")
def sample_path(
    params, model, nodes, table, lower, upper, caches, scratch, cnt
):  # pragma: no cover
    """Walk down from the (refreshed) root into ``scratch.path``; returns its length.

    Children are created as the walk reaches them, and backed up there (see the module
    docstring). Returns -1 if there is no room for one or for its backup.
    """
    lb, ub, child = nodes.lb, nodes.ub, nodes.child
    qlb, qub, path = caches.qlb, caches.qub, scratch.path
    gamma = model.gamma
    eps = params.kappa * (ub[0] - lb[0])
    lo = lb[0]
    hi = lb[0] + eps
    n = np.int64(0)  # the root (see run_trials on np.int64)
    t = 0
    length = 0
    while True:
        # every node but the first (the root, refreshed by the caller) is backed up, which
        # refreshes it first and leaves its successors in ``scratch`` for child_node below
        if length > 0 and not backup(n, model, nodes, lower, upper, caches, scratch, cnt):
            return -1
        path[length] = n
        length += 1
        n_lb = max(lb[n], amax(qlb[n]))
        n_ub = min(ub[n], amax(qub[n]))
        width = eps * gamma ** (-t)
        if deep_enough(n_lb, n_ub, lo, hi, width, params.kappa) or t >= params.max_depth:
            break
        a = argmax(qub[n])
        q_lo = amax(qlb[n])
        o = choose_observation(n, a, width, gamma, caches)
        if o < 0:
            break
        lo, hi = target_levels(n, a, o, max(lo, q_lo), max(hi, q_lo + width), gamma, caches)
        c = child[n, a, o]
        if c < 0:
            # ``joint`` still holds node n's successors (backed up above)
            c = child_node(n, a, o, t, nodes, table, caches, scratch, cnt)
            if c < 0:
                return -1
        t += 1
        n = c
    return length


@nb.njit(cache=True, inline="always")
def backup_path(
    length, model, nodes, table, lower, upper, caches, scratch, cnt
):  # pragma: no cover
    """Back up the trial's path, deepest node first; returns False if out of capacity.

    A trial that ends next to a corner of the simplex also backs up the corner itself:
    corner points tighten the upper bound of every belief close to them (beliefs that only
    approach a corner, like repeated noisy observations, are otherwise never tightened beyond
    the initial corner values).
    """
    B, path = nodes.B, scratch.path
    last = path[length - 1]
    s_top = argmax(B[last])
    if B[last, s_top] >= 1.0 - CORNER_EPS and B[last, s_top] < 1.0:
        c = corner_node(s_top, nodes, table, caches, cnt)
        if c < 0:
            return False
        if not backup(c, model, nodes, lower, upper, caches, scratch, cnt):
            return False
    for i in range(length - 1, -1, -1):
        if not backup(path[i], model, nodes, lower, upper, caches, scratch, cnt):
            return False
    return True


@nb.njit(cache=True, inline="always")
def has_room(model, nodes, lower, upper, cnt):  # pragma: no cover
    """Whether the arrays have room for a trial to start (a trial may still ask for more)."""
    if cnt[N_NODES] + 2 > nodes.B.shape[0] or cnt[N_VECTORS] + 2 > lower.G.shape[0]:
        return False
    return not (
        cnt[N_POINTS] + 2 > upper.p_delta.shape[0]
        or cnt[N_ENTRIES] + 2 * model.n_s > upper.p_idx.shape[0]
    )


@nb.njit(cache=True, inline="always")
def stalled(gap, params, progress, cnt):  # pragma: no cover
    """Whether the root's ``gap`` has stopped shrinking; keeps track of its progress.

    ``progress[0]`` is the gap when it last shrank by more than ``stall_tolerance`` of itself
    and ``cnt[N_IMPROVED]`` the trials completed then. Counting trials, not seconds, the
    same solve stops at the same trial however fast the machine is.
    """
    if gap < (1.0 - params.stall_tolerance) * progress[0]:
        progress[0] = gap
        cnt[N_IMPROVED] = cnt[N_TRIALS]
        return False
    return cnt[N_TRIALS] - cnt[N_IMPROVED] >= params.stall_trials


@nb.njit(cache=True)
def run_trials(
    params, model, nodes, table, lower, upper, caches, scratch, cnt, progress
):  # pragma: no cover
    """Run up to ``params.max_trials`` SARSOP trials; returns a ``STATUS_*`` code.

    Each trial refreshes the root (converged or stalled: stop), samples a path, backs it up,
    prunes the vectors if they have grown enough and compacts the upper bound's points once
    many are retired. (Both by counts, between trials: how trials are split into batches
    never changes a solve.) Out of room, it returns ``STATUS_GROW``
    (a trial cut short leaves valid bounds; the caller grows the arrays and calls again).
    """
    lb, ub, qlb, qub = nodes.lb, nodes.ub, caches.qlb, caches.qub
    for _ in range(params.max_trials):
        # (np.int64, np.bool_: typed like the callers' variables, so that numba compiles
        # one version of these kernels, not another for the literal constant)
        refresh(np.int64(0), model, nodes, lower, upper, caches, scratch, cnt)
        root_lb = max(lb[0], amax(qlb[0]))
        root_ub = min(ub[0], amax(qub[0]))
        lb[0] = root_lb
        ub[0] = root_ub
        if root_ub - root_lb <= params.precision:
            return STATUS_CONVERGED
        if stalled(root_ub - root_lb, params, progress, cnt):
            return STATUS_STALLED
        if not has_room(model, nodes, lower, upper, cnt):
            return STATUS_GROW
        length = sample_path(params, model, nodes, table, lower, upper, caches, scratch, cnt)
        if length < 0:
            return STATUS_GROW
        if not backup_path(length, model, nodes, table, lower, upper, caches, scratch, cnt):
            return STATUS_GROW
        cnt[N_TRIALS] += 1
        n_vec = cnt[N_VECTORS]
        if n_vec > 64 and n_vec > (1.0 + params.prune_growth) * max(cnt[N_VECTORS_PRUNED], 1):
            prune(model, nodes, lower, caches, cnt, np.bool_(False))
        if cnt[N_RETIRED] > 64 and 2 * cnt[N_RETIRED] > cnt[N_POINTS]:
            compact_points(upper, nodes, caches, cnt)
    return STATUS_DONE


# ------------------------------------------------------------------ Python driver
def sample_trials(
    ws: Workspace,
    n: int,
    precision: float,
    kappa: float,
    prune_growth: float,
    stall_trials: int | None = None,
    stall_tolerance: float = 0.0,
) -> int:
    """Run up to ``n`` trials on ``ws`` (compiled), making room first; returns the status.

    ``stall_trials`` and ``stall_tolerance`` are those of :class:`TrialParams` (``None``: no
    stall rule).
    """
    ws.ensure(2)  # only what a trial needs to start: growing never depends on batch bounds
    params = TrialParams(
        n,
        float(precision),
        float(kappa),
        float(prune_growth),
        MAX_DEPTH,
        np.iinfo(np.int64).max if stall_trials is None else int(stall_trials),
        float(stall_tolerance),
    )
    status = run_trials(
        params,
        ws.model,
        ws.nodes,
        ws.table,
        ws.lower,
        ws.upper,
        ws.caches,
        ws.scratch,
        ws.cnt,
        ws.progress,
    )
    return int(status)
