"""POMCP's search tree as growable arrays, and the two ways of running simulations on it.

:class:`SearchTree` owns the arrays of :class:`~apomdp.solvers.pomcp_kernels.Tree` and grows
them by doubling, from Python, before a batch of simulations could fill them (each simulation
adds at most one node, one hash entry and one record), so that the kernels never run out of
room and nothing is ever dropped. The batch sizes never depend on the capacity, so a tree that
starts tiny and grows gives exactly the results of one that starts large.

:class:`CompiledSearch` runs batches in the numba kernel for a
:class:`~apomdp.problem.generative.TabularGenerative`; :class:`PythonSearch` runs the same
algorithm, simulation by simulation, for any :class:`~apomdp.problem.generative.GenerativeModel`
(the slow path: the model's ``step`` is Python), with the same tree operations (the compiled
UCB1 rule, node creation, records and backup).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.problem.generative import GenerativeModel, TabularGenerative
from apomdp.solvers import pomcp_kernels as K

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _grown(arr: NDArray[np.generic], size: int, fill: float) -> NDArray[np.generic]:
    out = np.full((size, *arr.shape[1:]), fill, dtype=arr.dtype)
    out[: arr.shape[0]] = arr
    return out


class SearchTree:
    """The arrays of a POMCP tree rooted at node 0, grown on demand.

    Parameters
    ----------
    n_actions, n_observations
        ``A`` and ``O`` (a child's key is ``(h * A + a) * O + o``).
    capacity
        Initial number of nodes (and records); the hash table starts at twice that, rounded
        up to a power of two.
    """

    def __init__(self, n_actions: int, n_observations: int, capacity: int) -> None:
        self.n_actions = n_actions
        self.n_observations = n_observations
        cap = max(int(capacity), 1)
        slots = 1 << max(1, int(2 * cap - 1).bit_length())
        self.arrays = K.Tree(
            node_visits=np.zeros(cap, dtype=np.int64),
            parent=np.full(cap, -1, dtype=np.int64),
            visits=np.zeros((cap, n_actions), dtype=np.int64),
            values=np.zeros((cap, n_actions), dtype=np.float64),
            keys=np.full(slots, -1, dtype=np.int64),
            children=np.full(slots, -1, dtype=np.int64),
            rec_child=np.zeros(cap, dtype=np.int64),
            rec_state=np.zeros(cap, dtype=np.int64),
            meta=np.zeros(4, dtype=np.int64),
        )
        #: How many times an array was doubled (nodes, hash table or records).
        self.growths = 0
        self.clear()

    # ---------------------------------------------------------------------------- sizes

    @property
    def n_nodes(self) -> int:
        """Nodes in the tree (the root included)."""
        return int(self.arrays.meta[K.N_NODES])

    @property
    def capacity(self) -> int:
        """Nodes the arrays hold before the next doubling."""
        return int(self.arrays.node_visits.shape[0])

    def clear(self) -> None:
        """Drop every node but a fresh root, every child and every record."""
        K.new_root(self.arrays)

    def reserve(self, n: int) -> None:
        """Make room for ``n`` more simulations: nodes, hash entries (load <= 1/2), records."""
        t = self.arrays
        nodes, entries, records = (int(x) for x in t.meta[:3])
        cap = t.node_visits.shape[0]
        replace: dict[str, NDArray[np.generic]] = {}
        if nodes + n > cap:
            new = cap
            while nodes + n > new:
                new *= 2
            replace["node_visits"] = _grown(t.node_visits, new, 0)
            replace["parent"] = _grown(t.parent, new, -1)
            replace["visits"] = _grown(t.visits, new, 0)
            replace["values"] = _grown(t.values, new, 0.0)
            self.growths += 1
        slots = t.keys.shape[0]
        if 2 * (entries + n) > slots:
            new = slots
            while 2 * (entries + n) > new:
                new *= 2
            keys = np.full(new, -1, dtype=np.int64)
            children = np.full(new, -1, dtype=np.int64)
            K.rehash(t.keys, t.children, keys, children)
            replace["keys"], replace["children"] = keys, children
            self.growths += 1
        rcap = t.rec_child.shape[0]
        if records + n > rcap:
            new = rcap
            while records + n > new:
                new *= 2
            replace["rec_child"] = _grown(t.rec_child, new, 0)
            replace["rec_state"] = _grown(t.rec_state, new, 0)
            self.growths += 1
        if replace:
            self.arrays = t._replace(**replace)  # type: ignore[arg-type]

    # ---------------------------------------------------------------------------- the root

    def root_statistics(self) -> tuple[IntArray, FloatArray]:
        """``N(root, a)`` and ``Q(root, a)`` (copies)."""
        t = self.arrays
        return t.visits[0].copy(), t.values[0].copy()

    def child(self, action: int, observation: int) -> int:
        """The root's child for ``(a, o)``, or -1 if the search never met it."""
        key = action * self.n_observations + observation  # the root is node 0
        return int(K.lookup(self.arrays.keys, self.arrays.children, key))

    def records(self, child: int) -> IntArray:
        """The states that reached the root's child ``child`` in the searches since the last
        re-root (in the order of the simulations)."""
        t = self.arrays
        n = int(t.meta[K.N_RECORDS])
        mine = t.rec_child[:n] == child
        return np.asarray(t.rec_state[:n][mine], dtype=np.int64)

    def reroot(self, child: int) -> None:
        """Keep the subtree of the root's child ``child`` as the new tree (tree reuse)."""
        K.reroot(self.arrays, child, self.n_observations)


class CompiledSearch:
    """Simulations in the numba kernel, in batches, for a tabular model.

    Parameters
    ----------
    model
        The sparse tabular model.
    leaf_values
        ``V(s)`` for the table leaf, or ``None`` for random rollouts.
    """

    def __init__(self, model: TabularGenerative, leaf_values: FloatArray | None) -> None:
        self.model = model
        self.leaf = K.LEAF_ROLLOUT if leaf_values is None else K.LEAF_TABLE
        values = np.zeros(model.n_states) if leaf_values is None else leaf_values
        self.arrays = K.Model(
            model.t_indptr,
            model.t_states,
            model.t_cumulative,
            model.z_indptr,
            model.z_obs,
            model.z_cumulative,
            np.ascontiguousarray(model.rewards),
            np.ascontiguousarray(values, dtype=np.float64),
        )

    def run(
        self, tree: SearchTree, particles: IntArray, n: int, c: float, horizon: int,
        rng: np.random.Generator,
    ) -> None:  # fmt: skip
        """``n`` simulations (one kernel call, seeded from ``rng``)."""
        tree.reserve(n)
        seed = int(rng.integers(0, 2**32))
        K.run_batch(tree.arrays, self.arrays, particles, n, c, self.model.discount, horizon,
                    self.model.n_observations, self.leaf, seed)  # fmt: skip

    def reinvigorate(
        self, previous: IntArray, action: int, observation: int, target: int, max_tries: int,
        rng: np.random.Generator,
    ) -> tuple[IntArray, int]:  # fmt: skip
        """Rejection sampling in the kernel (:func:`~apomdp.solvers.pomcp_kernels.reinvigorate`)."""
        seed = int(rng.integers(0, 2**32))
        kept, tries = K.reinvigorate(self.arrays, previous, action, observation, target,
                                     max_tries, seed)  # fmt: skip
        return np.asarray(kept, dtype=np.int64), int(tries)


class PythonSearch:
    """The same simulations in Python, for any :class:`~apomdp.problem.generative.GenerativeModel`.

    This is the slow path (every step is a call of the model's Python ``step``, about a
    hundred times slower than :class:`CompiledSearch`); the tree and its rules (UCB1, node
    creation, records, backup) are the compiled kernels', called one at a time. Random
    numbers come from the NumPy generator passed in.

    Parameters
    ----------
    model
        The user's model.
    leaf_values
        ``V(s)`` for the table leaf, or ``None`` for random rollouts.
    """

    def __init__(self, model: GenerativeModel, leaf_values: FloatArray | None) -> None:
        self.model = model
        self.leaf_values = leaf_values
        self.n_actions = int(model.n_actions)
        self.n_observations = int(model.n_observations)
        self.gamma = float(model.discount)

    def _step(self, s: int, a: int, rng: np.random.Generator) -> tuple[int, int, float]:
        s2, o, r = self.model.step(s, a, rng)
        if not 0 <= int(o) < self.n_observations:
            raise ValidationError(
                "model.step", f"observation must be in 0..{self.n_observations - 1}, got {o}"
            )
        return int(s2), int(o), float(r)

    def _leaf(self, s: int, depth: int, horizon: int, rng: np.random.Generator) -> float:
        if depth >= horizon:
            return 0.0
        if self.leaf_values is not None:
            if not 0 <= s < self.leaf_values.size:
                raise ValidationError(
                    "rollout", f"the leaf values cover states 0..{self.leaf_values.size - 1}, "
                    f"the model reached state {s}"
                )  # fmt: skip
            return float(self.leaf_values[s])
        total, weight = 0.0, 1.0
        for _ in range(depth, horizon):
            s, _, r = self._step(s, int(rng.integers(self.n_actions)), rng)
            total += weight * r
            weight *= self.gamma
        return total

    def run(
        self, tree: SearchTree, particles: IntArray, n: int, c: float, horizon: int,
        rng: np.random.Generator,
    ) -> None:  # fmt: skip
        """``n`` simulations, as :func:`~apomdp.solvers.pomcp_kernels.run_batch` does them."""
        size = max(horizon, 1)
        nodes = np.empty(size, dtype=np.int64)
        actions = np.empty(size, dtype=np.int64)
        rewards = np.empty(size, dtype=np.float64)
        for _ in range(n):
            tree.reserve(1)
            t = tree.arrays
            s = int(particles[rng.integers(particles.size)])
            h, depth = 0, 0
            while depth < horizon:
                a = int(K.select_action(t.node_visits, t.visits, t.values, h, c))
                s2, o, r = self._step(s, a, rng)
                nodes[depth], actions[depth], rewards[depth] = h, a, r
                before = int(t.meta[K.N_NODES])
                h = int(K.child_or_new(t.keys, t.children, t.node_visits, t.parent, t.visits,
                                       t.values, t.meta, h, a, o, self.n_observations))  # fmt: skip
                depth += 1
                if depth == 1:
                    K.record(t.rec_child, t.rec_state, t.meta, h, s2)
                s = s2
                if t.meta[K.N_NODES] > before:  # a new leaf: evaluate it
                    break
            value = self._leaf(s, depth, horizon, rng)
            K.backup(t.node_visits, t.visits, t.values, nodes, actions, rewards, depth, value,
                     self.gamma)  # fmt: skip

    def reinvigorate(
        self, previous: IntArray, action: int, observation: int, target: int, max_tries: int,
        rng: np.random.Generator,
    ) -> tuple[IntArray, int]:  # fmt: skip
        """Rejection sampling through the model's ``step``."""
        kept: list[int] = []
        tries = 0
        while len(kept) < target and tries < max_tries:
            s = int(previous[rng.integers(previous.size)])
            s2, o, _ = self._step(s, action, rng)
            tries += 1
            if o == observation:
                kept.append(s2)
        return np.asarray(kept, dtype=np.int64), tries
