"""POMCP (Silver & Veness 2010): online Monte-Carlo tree search over histories, particle beliefs.

At each decision :meth:`POMCP.plan` runs simulations from the current belief, a set of
particles (states): each draws a state from the particles, walks down the tree of histories by
UCB1 (an untried action first, then ``argmax_a Q(h, a) + c sqrt(ln N(h) / N(h, a))``), samples
the model at each step, adds the first history the tree lacks, evaluates it by a random
rollout or by a leaf value ``V(s)``, and backs the discounted return up the path. Depth is
bounded by the horizon: ``max_depth`` steps, or the first depth ``d`` with ``gamma^d < eps``,
whichever comes first; returns are truncated there (the leaf value too is 0 at the horizon).

After the real step, :meth:`POMCP.update` re-roots the tree at the child of ``(action,
observation)`` (its subtree is kept) and takes as the new belief the states that reached that
child during the search. When fewer than ``min_particles`` did, it *reinvigorates*: rejection
sampling, which pushes particles of the previous belief through the model until the
observation matches (at most ``max_tries`` draws); and if that finds none, for a tabular
model, the exact Bayes update of the previous particles' histogram, from which ``particles``
states are drawn. :attr:`POMCP.belief_updates` counts how often each happened; a belief that
cannot be rebuilt raises :class:`BeliefDepletedError`, never an empty belief.

A tabular model (:class:`~apomdp.problem.model.TabularPOMDP`, converted, or
:class:`~apomdp.problem.generative.TabularGenerative`) is searched by the numba kernels of
:mod:`apomdp.solvers.pomcp_kernels`; any other
:class:`~apomdp.problem.generative.GenerativeModel` by the same algorithm in Python (the slow
path, :class:`~apomdp.solvers.pomcp_tree.PythonSearch`).

Reproducibility: one NumPy generator, seeded once, draws the initial particles and the seed of
every kernel call; with a budget in simulations the same seed gives the same decisions, visit
counts and values (the tree's initial capacity does not matter). A budget in seconds stops at
a batch boundary that depends on the machine's speed, so it is not reproducible.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.problem.generative import GenerativeModel, TabularGenerative
from apomdp.problem.model import TabularPOMDP
from apomdp.problem.sparse_model import SparsePOMDP
from apomdp.solvers.pomcp_tree import CompiledSearch, PythonSearch, SearchTree

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

logger = logging.getLogger(__name__)

#: How :meth:`POMCP.update` rebuilt the belief.
UpdateKind = Literal["search", "rejection", "exact"]

#: The longest horizon when ``max_depth`` is not given (with ``gamma`` near 1).
MAX_HORIZON = 100_000


class BeliefDepletedError(ValidationError):
    """No particle is consistent with the observation and the belief cannot be rebuilt.

    For a tabular model, the observation has probability 0 from every state of the previous
    particles; for a Python model, rejection sampling found no consistent state within its
    tries (the exact update needs the tables).
    """


@dataclass(frozen=True)
class Decision:
    """The outcome of one :meth:`POMCP.plan`.

    Attributes
    ----------
    action
        The action of the highest value among the tried ones (the lowest index on ties).
    visits
        ``N(root, a)`` per action, shape ``(A,)``.
    values
        ``Q(root, a)``: the mean discounted return of the simulations that began with ``a``
        (NaN for an action never tried), shape ``(A,)``.
    simulations
        Simulations run by this call.
    seconds
        Wall time of this call.
    """

    action: int
    visits: IntArray
    values: FloatArray
    simulations: int
    seconds: float


@dataclass(frozen=True)
class BeliefUpdateCounts:
    """How the beliefs of :meth:`POMCP.update` were made.

    Attributes
    ----------
    from_search
        Updates whose search left at least ``min_particles`` states in the child.
    rejection
        Updates that needed rejection sampling (reinvigoration).
    exact
        Updates where rejection found nothing and the exact Bayes update was used.
    particles_added
        States added by rejection sampling, in total.
    tries
        Rejection draws made, in total.
    """

    from_search: int = 0
    rejection: int = 0
    exact: int = 0
    particles_added: int = 0
    tries: int = 0


def _positive_int(value: object, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or int(value) < 1:
        raise ValidationError(field, f"must be an integer >= 1, got {value!r}")
    return int(value)


def _number(value: object) -> bool:
    """A real number (Python or NumPy), not a bool, finite."""
    return (
        not isinstance(value, bool)
        and isinstance(value, int | float | np.integer | np.floating)
        and bool(np.isfinite(value))
    )


def _index(value: object, n: int, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not 0 <= value < n:
        raise ValidationError(field, f"must be an integer in 0..{n - 1}, got {value!r}")
    return int(value)


def horizon(discount: float, eps: float, max_depth: int | None) -> int:
    """Steps a simulation takes: while the depth ``d`` has ``gamma^d >= eps`` and
    ``d < max_depth``.

    Raises
    ------
    ValidationError
        If ``gamma = 1`` and no ``max_depth`` is given.
    """
    if max_depth is None and discount >= 1.0:
        raise ValidationError("max_depth", "is required when the discount is 1")
    cap = MAX_HORIZON if max_depth is None else max_depth
    d, weight = 0, 1.0
    while d < cap and weight >= eps:
        weight *= discount
        d += 1
    return d


class POMCP:
    """An online POMCP planner for one agent (one belief, one tree).

    Parameters
    ----------
    model
        A :class:`~apomdp.problem.model.TabularPOMDP` (made sparse) or
        :class:`~apomdp.problem.sparse_model.SparsePOMDP`, a
        :class:`~apomdp.problem.generative.TabularGenerative` (both searched by the compiled
        kernels), or any :class:`~apomdp.problem.generative.GenerativeModel` (the pure-Python
        slow path).
    c
        UCB1's exploration constant, ``>= 0``, on the scale of the returns. ``None``: the
        range of the rewards, ``max R - min R`` (a Python model must give ``c``). That is a
        scale, not a tuned value: Silver & Veness take the range of the returns seen, and a
        problem whose actions differ by far less than its rewards span explores too much
        with it (on Tiger, ``c = 110``: mean return about 12; ``c = 40``: about 17.6, against
        the optimum's 19.37; see the tests).
    simulations
        Simulations per decision. With ``seconds`` too, the first budget reached stops;
        with neither, 1000.
    seconds
        Wall time per decision, checked between batches.
    max_depth, eps
        The horizon (see :func:`horizon`); ``eps`` in ``(0, 1)``.
    rollout
        ``"random"`` (uniformly random actions to the horizon) or an
        :class:`~apomdp.policies.alpha_vectors.AlphaVectorPolicy` whose ``max_k alpha_k[s]``
        is the value of a new leaf at state ``s`` (a QMDP policy gives the MDP's value, an
        upper bound).
    particles
        Size of the initial belief (drawn from ``b0``) and of a belief drawn from the exact
        update.
    min_particles
        Fewer states in the child trigger reinvigoration; default ``max(1, particles // 10)``.
    max_tries
        Rejection draws per reinvigoration; default ``100 * min_particles``.
    seed
        Seed or generator (``None``: fresh entropy).
    batch
        Simulations per kernel call (the time budget is checked between calls).
    initial_nodes
        The tree's initial capacity (it doubles as needed).
    reuse_tree
        Keep the subtree of the real ``(action, observation)`` after :meth:`update` (default).
        Its statistics were gathered one step deeper per level, so with a ``max_depth`` much
        shorter than the discount horizon they are for a shorter horizon than the next
        search's; pass ``False`` for a strict receding horizon (the particles are kept
        either way).

    Raises
    ------
    ValidationError
        For a parameter out of range (the field and its range are named).

    Attributes
    ----------
    horizon
        Steps a simulation takes at most (:func:`horizon`).
    tree
        The search tree (:class:`~apomdp.solvers.pomcp_tree.SearchTree`), rooted at the
        current belief.
    search
        The :class:`~apomdp.solvers.pomcp_tree.CompiledSearch` or
        :class:`~apomdp.solvers.pomcp_tree.PythonSearch` that runs the simulations.
    """

    def __init__(
        self,
        model: TabularPOMDP | SparsePOMDP | TabularGenerative | GenerativeModel,
        *,
        c: float | None = None,
        simulations: int | None = None,
        seconds: float | None = None,
        max_depth: int | None = None,
        eps: float = 1e-2,
        rollout: Literal["random"] | AlphaVectorPolicy = "random",
        particles: int = 1000,
        min_particles: int | None = None,
        max_tries: int | None = None,
        seed: int | np.random.Generator | None = None,
        batch: int = 256,
        initial_nodes: int = 4096,
        reuse_tree: bool = True,
    ) -> None:
        if isinstance(model, TabularPOMDP | SparsePOMDP):
            model = TabularGenerative.from_model(model)
        self.model = model
        self.tabular = model if isinstance(model, TabularGenerative) else None
        self.n_actions = _positive_int(model.n_actions, "model.n_actions")
        self.n_observations = _positive_int(model.n_observations, "model.n_observations")
        self.c = self._exploration(c)
        if simulations is None and seconds is None:
            simulations = 1000
        self.simulations = (
            None if simulations is None else _positive_int(simulations, "simulations")
        )
        if seconds is not None and not (_number(seconds) and float(seconds) > 0):
            raise ValidationError("seconds", f"must be a number > 0, got {seconds!r}")
        self.seconds = None if seconds is None else float(seconds)
        if not (_number(eps) and 0 < float(eps) < 1):
            raise ValidationError("eps", f"must be in (0, 1), got {eps!r}")
        depth = None if max_depth is None else _positive_int(max_depth, "max_depth")
        self.horizon = horizon(float(model.discount), float(eps), depth)
        self.particles = _positive_int(particles, "particles")
        self.min_particles = _positive_int(
            max(1, self.particles // 10) if min_particles is None else min_particles,
            "min_particles",
        )
        self.max_tries = _positive_int(
            100 * self.min_particles if max_tries is None else max_tries, "max_tries"
        )
        self.batch = _positive_int(batch, "batch")
        self.reuse_tree = bool(reuse_tree)
        leaf = self._leaf_values(rollout)
        self.search: CompiledSearch | PythonSearch = (
            CompiledSearch(self.tabular, leaf) if self.tabular is not None
            else PythonSearch(model, leaf)
        )  # fmt: skip
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.tree = SearchTree(
            self.n_actions, self.n_observations, _positive_int(initial_nodes, "initial_nodes")
        )
        self._counts = BeliefUpdateCounts()
        self._particles = np.zeros(0, dtype=np.int64)
        self.reset()

    # ---------------------------------------------------------------------------- setup

    def _exploration(self, c: float | None) -> float:
        if c is None:
            if self.tabular is None:
                raise ValidationError("c", "must be given for a model without a reward table")
            r = self.tabular.rewards
            return float(r.max() - r.min())
        if not _number(c) or float(c) < 0:
            raise ValidationError("c", f"must be a finite number >= 0, got {c!r}")
        return float(c)

    def _leaf_values(self, rollout: object) -> FloatArray | None:
        if isinstance(rollout, str) and rollout == "random":
            return None
        if not isinstance(rollout, AlphaVectorPolicy):
            raise ValidationError(
                "rollout", f"must be 'random' or an AlphaVectorPolicy, got {rollout!r}"
            )
        if rollout.alphas.ndim != 2:
            raise ValidationError("rollout", "must be one policy, not a batch")
        n_states = rollout.n_states
        if self.tabular is not None and n_states != self.tabular.n_states:
            raise ValidationError(
                "rollout", f"the policy has {n_states} states, the model {self.tabular.n_states}"
            )
        return np.asarray(rollout.alphas.max(axis=0), dtype=np.float64)

    def reset(self, belief: ArrayLike | None = None, *, particles: ArrayLike | None = None) -> None:
        """Start a new episode: an empty tree and a fresh belief.

        Parameters
        ----------
        belief
            A distribution over the states of a tabular model, from which ``particles``
            states are drawn; default ``b0`` (the model's ``sample_initial``).
        particles
            Or the belief's states themselves (any model).

        Raises
        ------
        ValidationError
            If both are given, or the belief or particles are not valid for the model.
        """
        if belief is not None and particles is not None:
            raise ValidationError("belief", "give a belief or particles, not both")
        if particles is not None:
            p = np.asarray(particles)
            if p.ndim != 1 or p.size == 0 or not np.issubdtype(p.dtype, np.integer):
                raise ValidationError("particles", "must be a non-empty 1-d array of states")
            if self.tabular is not None and (p.min() < 0 or p.max() >= self.tabular.n_states):
                raise ValidationError(
                    "particles", f"states must be in 0..{self.tabular.n_states - 1}"
                )
            states = p.astype(np.int64)
        elif belief is not None:
            if self.tabular is None:
                raise ValidationError("belief", "a distribution needs a tabular model")
            b = np.asarray(belief, dtype=np.float64)
            n_s = self.tabular.n_states
            if b.shape != (n_s,) or np.any(b < 0) or abs(float(b.sum()) - 1.0) > 1e-6:
                raise ValidationError("belief", f"must be a distribution over {n_s} states")
            states = self.rng.choice(n_s, size=self.particles, p=b / b.sum()).astype(np.int64)
        elif self.tabular is not None:
            states = self.tabular.sample_initial_many(self.particles, self.rng)
        else:
            m = self.model
            states = np.array(
                [m.sample_initial(self.rng) for _ in range(self.particles)], dtype=np.int64
            )
        self._particles = states
        self.tree.clear()

    # ---------------------------------------------------------------------------- state

    @property
    def belief(self) -> IntArray:
        """The current belief's particles (a copy)."""
        return self._particles.copy()

    @property
    def belief_updates(self) -> BeliefUpdateCounts:
        """How the beliefs of :meth:`update` were made, since construction."""
        return self._counts

    @property
    def n_nodes(self) -> int:
        """Nodes of the current tree."""
        return self.tree.n_nodes

    @property
    def capacity(self) -> int:
        """Nodes the tree's arrays hold before they next double."""
        return self.tree.capacity

    # ---------------------------------------------------------------------------- planning

    def plan(self) -> Decision:
        """Search from the current belief within the budget; the best action and why.

        Returns
        -------
        Decision
            The action, each action's visit count and value at the root, the simulations
            run and the seconds taken.
        """
        t0 = time.perf_counter()
        done = 0
        n = self.batch if self.simulations is None else min(self.batch, self.simulations)
        if self.seconds is not None:
            n = min(n, 16)  # a first, small batch measures the speed
        while True:
            self.search.run(self.tree, self._particles, n, self.c, self.horizon, self.rng)
            done += n
            elapsed = time.perf_counter() - t0
            n = self.batch
            if self.simulations is not None:
                n = min(n, self.simulations - done)
                if n <= 0:
                    break
            if self.seconds is not None:
                left = self.seconds - elapsed
                if left <= 0:
                    break
                n = max(1, min(n, int(done / max(elapsed, 1e-9) * left)))
        visits, values = self.tree.root_statistics()
        shown = np.where(visits > 0, values, np.nan)
        action = int(np.argmax(np.where(visits > 0, values, -np.inf)))
        return Decision(action, visits, shown, done, time.perf_counter() - t0)

    def update(self, action: int, observation: int) -> UpdateKind:
        """Move to the belief after the real ``action`` and ``observation``.

        Returns
        -------
        str
            ``"search"``, ``"rejection"`` or ``"exact"``: how the belief was made (also
            counted in :attr:`belief_updates`).

        Raises
        ------
        ValidationError
            If the action or observation is out of range.
        BeliefDepletedError
            If no state consistent with the observation can be found (see the module).
        """
        a = _index(action, self.n_actions, "action")
        o = _index(observation, self.n_observations, "observation")
        child = self.tree.child(a, o)
        new = self.tree.records(child) if child >= 0 else np.zeros(0, dtype=np.int64)
        counts = self._counts
        kind: UpdateKind = "search"
        if new.size < self.min_particles:
            kind = "rejection"
            more, tries = self.search.reinvigorate(
                self._particles, a, o, self.min_particles - new.size, self.max_tries, self.rng
            )
            logger.debug(
                "POMCP: %d states after (a=%d, o=%d), %d added by rejection in %d draws",
                new.size, a, o, more.size, tries,
            )  # fmt: skip
            new = np.concatenate((new, more))
            counts = BeliefUpdateCounts(
                counts.from_search, counts.rejection + 1, counts.exact,
                counts.particles_added + more.size, counts.tries + tries,
            )  # fmt: skip
        if new.size == 0:
            new = self._exact(a, o)
            logger.debug("POMCP: rejection found none; belief from the exact update")
            kind = "exact"
            counts = BeliefUpdateCounts(counts.from_search, counts.rejection, counts.exact + 1,
                                        counts.particles_added, counts.tries)  # fmt: skip
        if kind == "search":
            counts = BeliefUpdateCounts(counts.from_search + 1, counts.rejection, counts.exact,
                                        counts.particles_added, counts.tries)  # fmt: skip
        self._counts = counts
        self._particles = new
        if child >= 0 and self.reuse_tree:
            self.tree.reroot(child)
        else:
            self.tree.clear()
        return kind

    def _exact(self, a: int, o: int) -> IntArray:
        m = self.tabular
        if m is None:
            raise BeliefDepletedError(
                "observation",
                f"no particle reached observation {o} after action {a} in {self.max_tries} "
                "rejection draws, and a Python model has no tables for the exact update "
                "(more particles or max_tries may help)",
            )
        hist = np.bincount(self._particles, minlength=m.n_states) / self._particles.size
        post = m.bayes_update(hist, a, o)
        if post.sum() <= 0:
            raise BeliefDepletedError(
                "observation",
                f"{o} has probability 0 after action {a} from every state of the belief",
            )
        return self.rng.choice(m.n_states, size=self.particles, p=post).astype(np.int64)
