"""POMCP's compiled kernels: the search tree's operations and the simulations (numba, nopython).

The tree (:class:`Tree`) is a set of preallocated arrays that the Python driver
(:mod:`apomdp.solvers.pomcp_tree`) grows by doubling *before* a batch could fill them, so a
kernel never runs out of room and never drops a node:

- observation nodes ``h`` (histories): ``node_visits[h]`` (``N(h)``), ``parent[h]`` (a node is
  always created after its parent, so ``parent[h] < h``);
- their action nodes: ``visits[h, a]`` (``N(h, a)``) and ``values[h, a]`` (``Q(h, a)``, the mean
  discounted return of the simulations that took ``a`` at ``h``);
- children: an open-addressing hash table (linear probing, load at most 1/2) from the key
  ``(h * A + a) * O + o`` to the child node ``hao`` (``keys`` is -1 where empty);
- the states that reached each child of the root during the searches since the last re-root:
  ``rec_child[k]``, ``rec_state[k]`` (they become the next belief's particles);
- ``meta``: ``[number of nodes, number of hash entries, number of records, root]``.

The model is :class:`Model`, the compressed rows of
:class:`~apomdp.problem.generative.TabularGenerative` plus the leaf values. Random numbers come
from numba's generator, seeded by :func:`run_batch`'s ``seed`` at each call.
"""

# numba's nopython mode draws from NumPy's legacy global generator (np.random.seed, .random,
# .randint): seeded at every kernel call from the planner's Generator, so runs reproduce.
# ruff: noqa: NPY002

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: ``meta`` slots.
N_NODES, N_ENTRIES, N_RECORDS, ROOT = 0, 1, 2, 3
#: Leaf evaluation: a uniformly random rollout, or a value per state (``leaf_values[s]``).
LEAF_ROLLOUT, LEAF_TABLE = 0, 1

_MIX = np.int64(-7046029254386353131)  # 0x9E3779B97F4A7C15 as a signed 64-bit integer


class Tree(NamedTuple):
    """The search tree's arrays (see the module)."""

    node_visits: IntArray
    parent: IntArray
    visits: IntArray
    values: FloatArray
    keys: IntArray
    children: IntArray
    rec_child: IntArray
    rec_state: IntArray
    meta: IntArray


class Model(NamedTuple):
    """A tabular model's compressed rows, rewards and leaf values, as the kernels read them."""

    t_indptr: IntArray
    t_states: IntArray
    t_cumulative: FloatArray
    z_indptr: IntArray
    z_obs: IntArray
    z_cumulative: FloatArray
    rewards: FloatArray
    leaf_values: FloatArray


# ------------------------------------------------------------------------------ hash table
# The helpers take arrays, not the named tuples: numba counts references of every member of
# a tuple passed to a function, which costs more than the simulation itself; the entry points
# unpack the tuples once.


@nb.njit(cache=True, inline="always")
def _slot(keys: IntArray, key: int) -> int:
    """The slot holding ``key``, or the empty slot where it would go."""
    mask = keys.size - 1
    x = np.int64(key) * _MIX
    i = (x ^ (x >> 29)) & mask
    while keys[i] != -1 and keys[i] != key:
        i = (i + 1) & mask
    return int(i)


@nb.njit(cache=True)
def lookup(keys: IntArray, children: IntArray, key: int) -> int:
    """The child stored under ``key``, or -1."""
    i = _slot(keys, key)
    return int(children[i]) if keys[i] == key else -1


@nb.njit(cache=True, inline="always")
def insert(keys: IntArray, children: IntArray, key: int, child: int) -> None:
    """Store ``child`` under ``key`` (a new key; the caller keeps the load under 1/2)."""
    i = _slot(keys, key)
    keys[i] = key
    children[i] = child


@nb.njit(cache=True)
def rehash(keys: IntArray, children: IntArray, new_keys: IntArray, new_children: IntArray) -> None:
    """Move every entry of one table into an empty (larger) one."""
    for i in range(keys.size):
        if keys[i] != -1:
            insert(new_keys, new_children, keys[i], children[i])


# ------------------------------------------------------------------------------ tree rules


@nb.njit(cache=True)
def new_root(tree: Tree) -> None:
    """Make the tree a single node without statistics (node 0, the root)."""
    tree.keys[:] = -1
    tree.meta[:] = 0
    tree.meta[N_NODES] = 1
    tree.node_visits[0] = 0
    tree.parent[0] = -1
    tree.visits[0, :] = 0
    tree.values[0, :] = 0.0


@nb.njit(cache=True, inline="always")
def select_action(
    node_visits: IntArray, visits: IntArray, values: FloatArray, h: int, c: float
) -> int:
    """UCB1 at node ``h``: an unvisited action first (the lowest), else the argmax of
    ``Q(h, a) + c sqrt(ln N(h) / N(h, a))`` (ties to the lowest action)."""
    n_actions = visits.shape[1]
    for a in range(n_actions):
        if visits[h, a] == 0:
            return a
    log_n = np.log(max(node_visits[h], 1))
    best, best_score = 0, -np.inf
    for a in range(n_actions):
        score = values[h, a] + c * np.sqrt(log_n / visits[h, a])
        if score > best_score:
            best, best_score = a, score
    return best


@nb.njit(cache=True, inline="always")
def child_or_new(
    keys: IntArray, children: IntArray, node_visits: IntArray, parent: IntArray,
    visits: IntArray, values: FloatArray, meta: IntArray, h: int, a: int, o: int, n_obs: int,
) -> int:  # fmt: skip
    """The child ``hao``; if absent, a new node without statistics (the caller has made
    room), which is then the last node, ``meta[N_NODES] - 1``."""
    n_actions = visits.shape[1]
    key = (h * n_actions + a) * n_obs + o
    i = _slot(keys, key)
    if keys[i] == key:
        return int(children[i])
    child = meta[N_NODES]
    meta[N_NODES] = child + 1
    node_visits[child] = 0
    parent[child] = h
    for b in range(n_actions):
        visits[child, b] = 0
        values[child, b] = 0.0
    keys[i] = key
    children[i] = child
    meta[N_ENTRIES] += 1
    return int(child)


@nb.njit(cache=True, inline="always")
def record(rec_child: IntArray, rec_state: IntArray, meta: IntArray, child: int, s: int) -> None:
    """Note that state ``s`` reached the root's child ``child`` (the caller has made room)."""
    k = meta[N_RECORDS]
    rec_child[k] = child
    rec_state[k] = s
    meta[N_RECORDS] = k + 1


@nb.njit(cache=True, inline="always")
def backup(
    node_visits: IntArray, visits: IntArray, values: FloatArray, nodes: IntArray,
    actions: IntArray, rewards: FloatArray, n: int, leaf: float, gamma: float,
) -> None:  # fmt: skip
    """Back the return up a path of ``n`` steps, deepest first: ``G = r_i + gamma G`` from the
    leaf's value; each ``(h_i, a_i)`` counts one more visit and moves its mean towards ``G``."""
    g = leaf
    for i in range(n - 1, -1, -1):
        g = rewards[i] + gamma * g
        h, a = nodes[i], actions[i]
        node_visits[h] += 1
        visits[h, a] += 1
        values[h, a] += (g - values[h, a]) / visits[h, a]


@nb.njit(cache=True)
def reroot(tree: Tree, root: int, n_obs: int) -> None:
    """Keep only the subtree of node ``root`` (in place, renumbered from 0 in creation order);
    clear the records."""
    node_visits, parent, visits, values = tree.node_visits, tree.parent, tree.visits, tree.values
    keys, children, meta = tree.keys, tree.children, tree.meta
    n = meta[N_NODES]
    n_actions = visits.shape[1]
    new_index = np.full(n, -1, dtype=np.int64)
    new_index[root] = 0
    kept = 1
    for h in range(root + 1, n):  # a descendant is created after its parent
        p = parent[h]
        if p >= root and new_index[p] >= 0:
            new_index[h] = kept
            kept += 1
    for h in range(root, n):
        j = new_index[h]
        if j < 0:
            continue
        node_visits[j] = node_visits[h]
        parent[j] = -1 if h == root else new_index[parent[h]]
        for a in range(n_actions):
            visits[j, a] = visits[h, a]
            values[j, a] = values[h, a]
    moved_keys = np.empty(meta[N_ENTRIES], dtype=np.int64)
    moved_children = np.empty(meta[N_ENTRIES], dtype=np.int64)
    m = 0
    for i in range(keys.size):
        key = keys[i]
        if key == -1:
            continue
        child = children[i]
        keys[i] = -1
        if new_index[child] <= 0:  # dropped, or the new root itself
            continue
        p, rest = key // (n_actions * n_obs), key % (n_actions * n_obs)
        moved_keys[m] = new_index[p] * n_actions * n_obs + rest
        moved_children[m] = new_index[child]
        m += 1
    for i in range(m):
        insert(keys, children, moved_keys[i], moved_children[i])
    meta[N_NODES] = kept
    meta[N_ENTRIES] = m
    meta[N_RECORDS] = 0
    meta[ROOT] = 0


# ------------------------------------------------------------------------------ the model


@nb.njit(cache=True, inline="always")
def _draw_with(
    indptr: IntArray, items: IntArray, cumulative: FloatArray, row: int, u: float
) -> int:
    """The entry of a compressed row that the uniform ``u`` picks (inverse CDF)."""
    lo, hi = indptr[row], indptr[row + 1]
    while hi - lo > 1:  # the first k with cumulative[k] > u; cumulative[hi - 1] == 1 > u
        mid = (lo + hi) // 2
        if cumulative[mid - 1] > u:
            hi = mid
        else:
            lo = mid
    return int(items[lo])


@nb.njit(cache=True, inline="always")
def _draw(indptr: IntArray, items: IntArray, cumulative: FloatArray, row: int) -> int:
    """A draw from one compressed row (no random number for a one-entry row)."""
    if indptr[row + 1] - indptr[row] == 1:
        return int(items[indptr[row]])
    return _draw_with(indptr, items, cumulative, row, np.random.random())


@nb.njit(cache=True)
def sample_steps(model: Model, s: int, a: int, n: int, seed: int) -> tuple[IntArray, IntArray]:
    """``n`` independent draws of ``(s', o)`` from ``(s, a)``, as the search draws them (to
    test the sampler)."""
    np.random.seed(seed)
    n_states = model.rewards.shape[0]
    t_indptr, t_states, t_cum = model.t_indptr, model.t_states, model.t_cumulative
    z_indptr, z_obs, z_cum = model.z_indptr, model.z_obs, model.z_cumulative
    nexts = np.empty(n, dtype=np.int64)
    obs = np.empty(n, dtype=np.int64)
    for i in range(n):
        s2 = _draw(t_indptr, t_states, t_cum, a * n_states + s)
        nexts[i] = s2
        obs[i] = _draw(z_indptr, z_obs, z_cum, a * n_states + s2)
    return nexts, obs


@nb.njit(cache=True, inline="always")
def rollout(
    t_indptr: IntArray, t_states: IntArray, t_cumulative: FloatArray, rewards: FloatArray,
    s: int, steps: int, gamma: float,
) -> float:  # fmt: skip
    """The discounted return of ``steps`` uniformly random actions from state ``s``.

    One uniform per step: ``A`` times it, its integer part is the action and its fractional
    part (uniform, independent of the action) draws the next state; a rollout needs no
    observation.
    """
    n_states, n_actions = rewards.shape
    total, weight = 0.0, 1.0
    for _ in range(steps):
        u = np.random.random() * n_actions
        a = min(int(u), n_actions - 1)
        total += weight * rewards[s, a]
        weight *= gamma
        s = _draw_with(t_indptr, t_states, t_cumulative, a * n_states + s, u - a)
    return total


# ------------------------------------------------------------------------------ the search


@nb.njit(cache=True)
def run_batch(
    tree: Tree, model: Model, particles: IntArray, n_sims: int, c: float, gamma: float,
    horizon: int, n_obs: int, leaf: int, seed: int,
) -> None:  # fmt: skip
    """``n_sims`` simulations, each from a particle drawn uniformly from the root's belief.

    A simulation descends by UCB1 while the nodes exist, adds the first new node, evaluates
    it (a random :func:`rollout` to the horizon, or ``leaf_values[s]``; 0 at the horizon)
    and backs the return up (:func:`backup`). The caller has made room for ``n_sims`` more
    nodes, hash entries and records.
    """
    np.random.seed(seed)
    node_visits, parent, visits, values = tree.node_visits, tree.parent, tree.visits, tree.values
    keys, children, rec_child, rec_state = tree.keys, tree.children, tree.rec_child, tree.rec_state
    meta = tree.meta
    t_indptr, t_states, t_cum = model.t_indptr, model.t_states, model.t_cumulative
    z_indptr, z_obs, z_cum = model.z_indptr, model.z_obs, model.z_cumulative
    rewards, leaf_values = model.rewards, model.leaf_values
    n_states = rewards.shape[0]
    size = max(horizon, 1)
    nodes = np.empty(size, dtype=np.int64)
    actions = np.empty(size, dtype=np.int64)
    path_rewards = np.empty(size, dtype=np.float64)
    n_actions = visits.shape[1]
    mask = keys.size - 1
    root = meta[ROOT]
    # The body inlines select_action, child_or_new, record and backup by hand: numba counts
    # the references of every array passed to a helper, even an inlined one, and at a few
    # nanoseconds an array that doubled the time of a simulation (tests check that the
    # Python search, which calls the helpers, builds the same tree).
    for _ in range(n_sims):
        s = particles[np.random.randint(0, particles.size)]
        h, depth = root, 0
        while depth < horizon:
            a = -1  # UCB1
            for b in range(n_actions):
                if visits[h, b] == 0:
                    a = b
                    break
            if a < 0:
                log_n = np.log(max(node_visits[h], 1))
                best = -np.inf
                for b in range(n_actions):
                    score = values[h, b] + c * np.sqrt(log_n / visits[h, b])
                    if score > best:
                        a, best = b, score
            s2 = _draw(t_indptr, t_states, t_cum, a * n_states + s)
            o = _draw(z_indptr, z_obs, z_cum, a * n_states + s2)
            nodes[depth] = h
            actions[depth] = a
            path_rewards[depth] = rewards[s, a]
            depth += 1
            key = (h * n_actions + a) * n_obs + o  # the child, or a new leaf
            x = key * _MIX
            i = (x ^ (x >> 29)) & mask
            while keys[i] != -1 and keys[i] != key:
                i = (i + 1) & mask
            created = keys[i] != key
            if created:
                child = meta[N_NODES]
                meta[N_NODES] = child + 1
                node_visits[child] = 0
                parent[child] = h
                for b in range(n_actions):
                    visits[child, b] = 0
                    values[child, b] = 0.0
                keys[i] = key
                children[i] = child
                meta[N_ENTRIES] += 1
            else:
                child = children[i]
            if depth == 1:  # the states that reach the root's children: the next beliefs
                k = meta[N_RECORDS]
                rec_child[k] = child
                rec_state[k] = s2
                meta[N_RECORDS] = k + 1
            s, h = s2, child
            if created:
                break
        if depth >= horizon:
            g = 0.0
        elif leaf == LEAF_TABLE:
            g = leaf_values[s]
        else:
            g = rollout(t_indptr, t_states, t_cum, rewards, s, horizon - depth, gamma)
        for j in range(depth - 1, -1, -1):  # backup
            g = path_rewards[j] + gamma * g
            hj, aj = nodes[j], actions[j]
            node_visits[hj] += 1
            visits[hj, aj] += 1
            values[hj, aj] += (g - values[hj, aj]) / visits[hj, aj]


@nb.njit(cache=True)
def reinvigorate(
    model: Model, previous: IntArray, a: int, o: int, target: int, max_tries: int, seed: int
) -> tuple[IntArray, int]:
    """Rejection sampling: push particles of the previous belief through ``a`` and keep the
    successors whose observation is ``o``, until ``target`` are kept or ``max_tries`` made.
    Returns the kept states and the number of tries."""
    np.random.seed(seed)
    n_states = model.rewards.shape[0]
    t_indptr, t_states, t_cum = model.t_indptr, model.t_states, model.t_cumulative
    z_indptr, z_obs, z_cum = model.z_indptr, model.z_obs, model.z_cumulative
    out = np.empty(target, dtype=np.int64)
    kept, tries = 0, 0
    while kept < target and tries < max_tries:
        s = previous[np.random.randint(0, previous.size)]
        s2 = _draw(t_indptr, t_states, t_cum, a * n_states + s)
        tries += 1
        if _draw(z_indptr, z_obs, z_cum, a * n_states + s2) == o:
            out[kept] = s2
            kept += 1
    return out[:kept], tries
