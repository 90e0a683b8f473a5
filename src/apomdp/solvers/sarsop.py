"""SARSOP (Kurniawati, Hsu & Lee, RSS 2008): point-based POMDP planning over the reachable space.

The solver grows a belief tree rooted at the initial belief. Each *trial* walks down the tree
choosing the action with the best upper bound and the observation with the largest weighted
excess gap, guided by SARSOP's target levels (selective deep sampling), until the node's bounds
are tight enough for the root; then it backs up both bounds along the path, in reverse:

- the lower bound is a set of alpha vectors (initialised with the blind policy), extended by one
  point-based backup per node, vectorised over actions, observations and vectors;
- the upper bound is a set of belief/value points over the fast informed bound's corner values,
  read through sawtooth interpolation.

Both bounds are cached per node and brought up to date incrementally (only vectors and points
added since the node's last visit are evaluated). Alpha vectors that are not the best at any
belief in the tree are pruned when the set has grown by a fraction, and sampling never descends
into actions whose upper bound is below another action's lower bound (the tree is pruned to the
near-optimal reachable space).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.core.model import TabularPOMDP, identity_observations
from apomdp.core.policy import AlphaVectorPolicy
from apomdp.core.transitions import TransitionOperator
from apomdp.errors import ValidationError
from apomdp.solvers.bounds import AlphaSet, SawtoothSet, blind_lower_bound, fast_informed_bound
from apomdp.solvers.compiled import CompiledPOMDP

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Observation probabilities below this are treated as impossible.
PROB_EPS = 1e-12
#: Safety cap on the depth of one trial.
MAX_DEPTH = 2000


@dataclass(frozen=True)
class BoundsRecord:
    """Root bounds at one moment of a solve."""

    seconds: float
    lower: float
    upper: float
    alpha_vectors: int
    beliefs: int
    iterations: int


@dataclass(frozen=True, eq=False)
class SARSOPResult:
    """Policy and diagnostics of a SARSOP solve.

    Attributes
    ----------
    policy
        The lower-bound alpha vectors as a policy.
    lower, upper
        Bounds on the optimal value at the initial belief.
    seconds
        Wall time.
    iterations
        Sampling trials run.
    backups
        Node backups performed.
    history
        Root bounds over time.
    beliefs
        Beliefs of the tree's nodes (used to warm-start a re-solve of a nearby model).
    converged
        Whether the target precision was reached.
    """

    policy: AlphaVectorPolicy
    lower: float
    upper: float
    seconds: float
    iterations: int
    backups: int
    history: tuple[BoundsRecord, ...]
    beliefs: FloatArray
    converged: bool

    @property
    def gap(self) -> float:
        """``upper - lower`` at the root."""
        return self.upper - self.lower


class _Node:
    """A belief-tree node with cached bounds of its children."""

    __slots__ = (
        "belief",
        "child_best",
        "child_lb",
        "child_ub",
        "children",
        "depth",
        "lb",
        "lb_seen",
        "poba",
        "q_lb",
        "q_ub",
        "rb",
        "ub",
        "ub_seen",
        "valid",
    )

    def __init__(self, belief: FloatArray, depth: int, lb: float, ub: float) -> None:
        self.belief = belief
        self.depth = depth
        self.lb = lb
        self.ub = ub
        self.children: dict[tuple[int, int], _Node] = {}
        self.poba: FloatArray | None = None
        self.valid: NDArray[np.bool_] | None = None
        self.rb: FloatArray | None = None
        self.child_lb: FloatArray | None = None
        self.child_ub: FloatArray | None = None
        self.child_best: IntArray | None = None
        self.q_lb: FloatArray | None = None
        self.q_ub: FloatArray | None = None
        self.lb_seen = 0
        self.ub_seen = 0


class _Search:
    """The mutable state of one SARSOP solve."""

    def __init__(self, model: CompiledPOMDP, lower: AlphaSet, upper: SawtoothSet) -> None:
        self.m = model
        self.lower = lower
        self.upper = upper
        b0 = model.b0
        self.root = _Node(b0, 0, lower.value(b0), float(upper.value(b0[None, :])[0]))
        self.nodes: list[_Node] = [self.root]
        self.backups = 0

    # ------------------------------------------------------------- bounds
    def refresh(self, node: _Node) -> None:
        """Bring the node's children bounds and Q bounds up to date."""
        m = self.m
        n_a, n_o = m.n_actions, m.n_observations
        joint, poba = m.children(node.belief)
        valid = poba > PROB_EPS
        flat_valid = valid.reshape(-1)
        beliefs = joint.reshape(n_a * n_o, -1)[flat_valid] / poba.reshape(-1)[flat_valid, None]
        if node.poba is None:
            node.rb = m.R.T @ node.belief
            node.child_lb = np.full(n_a * n_o, -np.inf)
            node.child_ub = np.full(n_a * n_o, np.inf)
            node.child_best = np.zeros(n_a * n_o, dtype=np.int64)
        node.poba, node.valid = poba, valid
        assert node.child_lb is not None and node.child_ub is not None
        assert node.child_best is not None and node.rb is not None
        # lower bound: vectors added since the last visit
        k = self.lower.size
        if node.lb_seen < k and beliefs.shape[0]:
            vals = self.lower.values(beliefs, node.lb_seen)
            best = vals.argmax(axis=1)
            top = vals[np.arange(vals.shape[0]), best]
            cur = node.child_lb[flat_valid]
            better = top > cur
            upd = np.flatnonzero(flat_valid)[better]
            node.child_lb[upd] = top[better]
            node.child_best[upd] = best[better] + node.lb_seen
        node.lb_seen = k
        # upper bound: points added since the last visit
        n_pts = self.upper.size
        if beliefs.shape[0]:
            if node.ub_seen == 0:
                ub = self.upper.corner_values(beliefs) + self.upper.correction(beliefs)
                node.child_ub[flat_valid] = ub
            elif node.ub_seen < n_pts:
                ub = self.upper.corner_values(beliefs) + self.upper.correction(
                    beliefs, node.ub_seen
                )
                node.child_ub[flat_valid] = np.minimum(node.child_ub[flat_valid], ub)
        node.ub_seen = n_pts
        g = m.discount
        lb = np.where(flat_valid, node.child_lb, 0.0).reshape(n_a, n_o)
        ub = np.where(flat_valid, node.child_ub, 0.0).reshape(n_a, n_o)
        node.q_lb = node.rb + g * (poba * lb).sum(axis=1)
        node.q_ub = node.rb + g * (poba * ub).sum(axis=1)
        node.lb = max(node.lb, float(node.q_lb.max()))
        node.ub = min(node.ub, float(node.q_ub.max()))

    def backup(self, node: _Node) -> None:
        """Point-based backup of both bounds at ``node`` (adds a vector and a point)."""
        self.refresh(node)
        m = self.m
        assert node.q_lb is not None and node.child_best is not None and node.valid is not None
        a = int(node.q_lb.argmax())
        n_o = m.n_observations
        best = node.child_best.reshape(m.n_actions, n_o)[a]
        # Observations that cannot happen at this belief still need some successor vector:
        # any vector gives a valid bound; take the one best at this belief.
        if not node.valid[a].all():
            fallback = int((self.lower.vectors @ node.belief).argmax())
            best = np.where(node.valid[a], best, fallback)
        succ = self.lower.vectors[best]  # (O, S')
        h = (m.Z[a] * succ.T).sum(axis=1)  # sum_o Z[a, s', o] alpha_o(s')
        alpha = m.R[:, a] + m.discount * m.back_project(a, h)
        value = float(alpha @ node.belief)
        if value > self.lower.value(node.belief) + 1e-12 * (1 + abs(value)):
            self.lower.add(alpha, a)
        node.lb = max(node.lb, value)
        assert node.q_ub is not None
        u = float(node.q_ub.max())
        if u < node.ub + 1e-12 * (1 + abs(u)) or u < float(node.belief @ self.upper.corner):
            self.upper.add(node.belief, u)
        node.ub = min(node.ub, u)
        self.backups += 1

    # ----------------------------------------------------------- sampling
    def child(self, node: _Node, a: int, o: int) -> _Node:
        """The (possibly new) child node for action ``a`` and observation ``o``."""
        key = (a, o)
        c = node.children.get(key)
        if c is None:
            assert node.poba is not None and node.child_lb is not None
            assert node.child_ub is not None
            joint = self.m.predict(node.belief)[a] * self.m.Z[a, :, o]
            idx = a * self.m.n_observations + o
            c = _Node(
                joint / node.poba[a, o],
                node.depth + 1,
                float(node.child_lb[idx]),
                float(node.child_ub[idx]),
            )
            node.children[key] = c
            self.nodes.append(c)
        return c

    def trial(self, kappa: float) -> None:
        """One SARSOP trial from the root, then backups along the path."""
        root = self.root
        g = self.m.discount
        self.refresh(root)
        eps = kappa * (root.ub - root.lb)
        if eps <= 0:
            return
        lo, hi = root.lb, root.lb + eps
        path: list[_Node] = []
        node = root
        n_o = self.m.n_observations
        while True:
            if node is not root:
                self.refresh(node)
            assert node.q_lb is not None and node.q_ub is not None and node.poba is not None
            assert node.child_lb is not None and node.child_ub is not None and node.rb is not None
            path.append(node)
            width = eps * g ** (-node.depth)
            if node.ub <= node.lb + kappa * width or (
                node.ub <= lo and node.ub <= max(hi, node.lb + width)
            ):
                break
            if node.depth >= MAX_DEPTH:
                break
            a = int(node.q_ub.argmax())
            q_lo = float(node.q_lb.max())
            lo2 = max(lo, q_lo)
            hi2 = max(hi, q_lo + width)
            p = node.poba[a]
            clb = node.child_lb[a * n_o : (a + 1) * n_o]
            cub = node.child_ub[a * n_o : (a + 1) * n_o]
            ok = p > PROB_EPS
            score = np.where(ok, p * (cub - clb - width / g), -np.inf)
            o = int(score.argmax())
            rest = ok.copy()
            rest[o] = False
            lo = (lo2 - node.rb[a] - g * float((p * np.where(rest, clb, 0.0)).sum())) / (g * p[o])
            hi = (hi2 - node.rb[a] - g * float((p * np.where(rest, cub, 0.0)).sum())) / (g * p[o])
            node = self.child(node, a, o)
        for n in reversed(path):
            self.backup(n)

    # ------------------------------------------------------------ pruning
    def prune_alphas(self) -> None:
        """Drop vectors that are the best at no tree belief (the root's is always kept)."""
        keep = np.zeros(self.lower.size, dtype=bool)
        keep[int((self.lower.vectors @ self.root.belief).argmax())] = True
        for n in self.nodes:
            if n.child_best is not None and n.valid is not None:
                seen = n.child_best[n.valid.reshape(-1)]
                keep[seen[seen < self.lower.size]] = True
        if keep.all():
            return
        mapping = self.lower.compact(keep)
        cum = np.concatenate(([0], np.cumsum(keep)))
        for n in self.nodes:
            if n.child_best is not None:
                n.child_best = np.maximum(mapping[n.child_best], 0)
                n.lb_seen = int(cum[n.lb_seen])

    def tree_beliefs(self) -> FloatArray:
        """Beliefs of all nodes, ``(N, S)``."""
        return np.stack([n.belief for n in self.nodes])


@dataclass(frozen=True)
class SARSOPSolver:
    """SARSOP configuration (parameters only; :meth:`solve` does the work).

    Parameters
    ----------
    precision
        Stop when ``upper - lower`` at the initial belief is at most this.
    timeout
        Wall-time limit in seconds (``None``: none).
    max_iterations
        Cap on sampling trials (``None``: none).
    max_alpha_vectors
        Memory cap: stop adding work once the lower bound holds this many vectors after pruning.
    kappa
        Each trial aims to shrink the root gap to this fraction of its current size.
    prune_growth
        Prune alpha vectors when their number grew by this fraction since the last pruning.
    fib_time_fraction
        Share of the timeout the fast informed bound may use (it stays a valid bound when cut).
    """

    precision: float = 1e-3
    timeout: float | None = None
    max_iterations: int | None = None
    max_alpha_vectors: int | None = None
    kappa: float = 0.5
    prune_growth: float = 0.1
    fib_time_fraction: float = 0.2

    def __post_init__(self) -> None:
        if not self.precision > 0:
            raise ValidationError("precision", f"must be > 0, got {self.precision}")
        if self.timeout is not None and not self.timeout > 0:
            raise ValidationError("timeout", f"must be > 0 seconds, got {self.timeout}")
        if self.max_iterations is not None and self.max_iterations < 0:
            raise ValidationError("max_iterations", f"must be >= 0, got {self.max_iterations}")
        if self.max_alpha_vectors is not None and self.max_alpha_vectors < 1:
            raise ValidationError(
                "max_alpha_vectors", f"must be >= 1, got {self.max_alpha_vectors}"
            )
        if not 0 < self.kappa < 1:
            raise ValidationError("kappa", f"must be in (0, 1), got {self.kappa}")

    def solve(
        self,
        model: TabularPOMDP,
        warm_start: SARSOPResult | None = None,
        progress: Callable[[BoundsRecord], None] | None = None,
    ) -> SARSOPResult:
        """Solve a POMDP.

        Parameters
        ----------
        model
            The POMDP (``discount < 1``).
        warm_start
            A previous result on a nearby model: its tree beliefs are backed up first on the new
            model (bounds are recomputed, so they stay valid for the new model).
        progress
            Called with the root bounds now and then (about every 0.2 s and at the end).
        """
        return self.solve_compiled(CompiledPOMDP.from_model(model), warm_start, progress)

    def solve_compiled(
        self,
        model: CompiledPOMDP,
        warm_start: SARSOPResult | None = None,
        progress: Callable[[BoundsRecord], None] | None = None,
    ) -> SARSOPResult:
        """:meth:`solve` on an already compiled model."""
        t0 = time.perf_counter()
        deadline = None if self.timeout is None else t0 + self.timeout
        fib_limit = None if self.timeout is None else self.fib_time_fraction * self.timeout
        blind = blind_lower_bound(model)
        lower = AlphaSet(blind, np.arange(model.n_actions))
        fib = fast_informed_bound(model, time_limit=fib_limit)
        upper = SawtoothSet(fib.max(axis=1))
        search = _Search(model, lower, upper)
        if warm_start is not None and warm_start.beliefs.shape[1] == model.n_states:
            self._replay(search, warm_start.beliefs, deadline)
        history: list[BoundsRecord] = []
        iterations = 0
        last_prune = lower.size
        last_report = -1.0

        def record() -> BoundsRecord:
            rec = BoundsRecord(
                time.perf_counter() - t0,
                search.root.lb,
                search.root.ub,
                lower.size,
                len(search.nodes),
                iterations,
            )
            history.append(rec)
            if progress is not None:
                progress(rec)
            return rec

        search.refresh(search.root)
        record()
        while search.root.ub - search.root.lb > self.precision:
            now = time.perf_counter()
            if deadline is not None and now >= deadline:
                break
            if self.max_iterations is not None and iterations >= self.max_iterations:
                break
            if self.max_alpha_vectors is not None and lower.size >= self.max_alpha_vectors:
                search.prune_alphas()
                last_prune = lower.size
                if lower.size >= self.max_alpha_vectors:
                    break
            search.trial(self.kappa)
            iterations += 1
            if lower.size > (1 + self.prune_growth) * last_prune:
                search.prune_alphas()
                last_prune = lower.size
            if now - t0 - last_report >= 0.2:
                last_report = now - t0
                record()
        search.prune_alphas()
        search.refresh(search.root)
        final = record()
        policy = AlphaVectorPolicy(lower.vectors.copy(), lower.actions.copy())
        return SARSOPResult(
            policy=policy,
            lower=final.lower,
            upper=final.upper,
            seconds=time.perf_counter() - t0,
            iterations=iterations,
            backups=search.backups,
            history=tuple(history),
            beliefs=search.tree_beliefs(),
            converged=final.upper - final.lower <= self.precision,
        )

    @staticmethod
    def _replay(search: _Search, beliefs: FloatArray, deadline: float | None) -> None:
        """Back up the previous tree's beliefs (deepest first is not known; do two sweeps)."""
        for _ in range(2):
            for b in beliefs[::-1]:
                if deadline is not None and time.perf_counter() >= deadline:
                    return
                node = _Node(np.array(b), 0, -np.inf, np.inf)
                search.backup(node)

    def plan(
        self,
        transitions: TransitionOperator,
        rewards: ArrayLike,
        discount: float,
        previous: SARSOPPlan | None = None,
        observations: FloatArray | None = None,
        belief: FloatArray | None = None,
    ) -> SARSOPPlan:
        """Solve the αPOMDP agent's model(s): one SARSOP solve per model of a batch.

        Parameters
        ----------
        transitions
            The learned model (batched or not).
        rewards
            ``R[..., s, a]``.
        discount
            ``gamma``.
        previous
            The previous plan (its per-model results warm-start the solves).
        observations
            ``Z[s', o]``; identity (fully observable) if omitted.
        belief
            Root belief(s); uniform if omitted (the original code's initial belief).
        """
        r = np.asarray(rewards, dtype=np.float64)
        batched = bool(transitions.batch_shape)
        n_models = transitions.batch_shape[0] if batched else 1
        n_a, n_s = transitions.n_actions, transitions.n_states
        t_all = transitions.dense().reshape(n_models, n_a, n_s, n_s)
        z = (
            identity_observations(n_s, n_a)
            if observations is None
            else np.broadcast_to(observations, (n_a, *np.shape(observations)))
        )
        r_all = r.reshape(n_models, n_s, n_a)
        b_all = None if belief is None else np.asarray(belief).reshape(n_models, n_s)
        results = []
        for i in range(n_models):
            model = TabularPOMDP(
                t_all[i], r_all[i], z, discount, None if b_all is None else b_all[i]
            )
            prev = None if previous is None else previous.results[i]
            results.append(self.solve(model, prev))
        return SARSOPPlan(tuple(results), batched)


@dataclass(frozen=True, eq=False)
class SARSOPPlan:
    """SARSOP results for the models of an agent, with one (batched) policy.

    Attributes
    ----------
    results
        One :class:`SARSOPResult` per model.
    batched
        Whether the agent is batched (the policy then has a leading axis).
    """

    results: tuple[SARSOPResult, ...]
    batched: bool

    @cached_property
    def policy(self) -> AlphaVectorPolicy:
        """All models' vectors, padded to one size by repeating each model's first vector."""
        if not self.batched:
            return self.results[0].policy
        k = max(r.policy.n_vectors for r in self.results)
        alphas, actions = [], []
        for r in self.results:
            pad = k - r.policy.n_vectors
            al, ac = r.policy.alphas, r.policy.actions
            alphas.append(np.concatenate([al, np.repeat(al[:1], pad, axis=0)]))
            actions.append(np.concatenate([ac, np.repeat(ac[:1], pad)]))
        return AlphaVectorPolicy(np.stack(alphas), np.stack(actions))
