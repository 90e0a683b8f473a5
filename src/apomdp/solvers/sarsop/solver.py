"""SARSOP (Kurniawati, Hsu & Lee, RSS 2008): point-based POMDP planning over the reachable space.

The solver grows a belief tree rooted at the initial belief. Each *trial* walks down the tree,
choosing the action with the best upper bound and the observation with the largest weighted
excess gap, guided by SARSOP's target levels (selective deep sampling), until the node's bounds
are tight enough for the root; then it backs up both bounds along the path, in reverse:

- the lower bound is a set of alpha vectors, initialised with the blind policy and extended by
  one point-based backup per node;
- the upper bound is a set of belief/value points over the fast informed bound's corner values,
  read through sawtooth interpolation.

Both bounds are cached per node and brought up to date incrementally (only vectors and points
added since the node's last visit are evaluated at its children). Alpha vectors that are the
best at no belief of the tree are pruned whenever the set has grown by a fraction; sampling only
ever follows the action with the best upper bound, so subtrees of actions whose upper bound is
below another action's lower bound are never visited again.

The inner loops are compiled with numba (:mod:`apomdp.solvers.sarsop._kernels`); the first
call in a fresh environment compiles them (a few seconds), later processes load them from the
on-disk cache.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numba import types
from numba.typed import Dict
from numpy.typing import ArrayLike, NDArray

from apomdp.core.model import TabularPOMDP, identity_observations
from apomdp.core.policy import AlphaVectorPolicy
from apomdp.core.transitions import TransitionOperator
from apomdp.errors import ValidationError
from apomdp.solvers.mdp import MDPSolution, PolicyIteration
from apomdp.solvers.sarsop import _kernels

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The compiled kernels (numba dispatchers; typed as ``Any`` for mypy).
K: Any = _kernels

#: Safety cap on the depth of one trial.
MAX_DEPTH = 1000

_compiled = False


def compile_kernels() -> None:
    """Compile (or load from numba's cache) the kernels by solving a 2-state POMDP once.

    :meth:`SARSOPSolver.solve` calls it before starting its clock, so compilation never eats
    into a time limit.
    """
    global _compiled
    if _compiled:
        return
    _compiled = True
    t = np.broadcast_to(np.eye(2), (2, 2, 2)).copy()
    z = np.full((2, 2, 2), 0.5)
    z[0] = [[0.8, 0.2], [0.2, 0.8]]
    tiny = TabularPOMDP(t, np.array([[0.0, 1.0], [1.0, 0.0]]), z, 0.9)
    SARSOPSolver(precision=1e-2, max_iterations=20).solve(tiny)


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
        Beliefs of the tree's nodes.
    fib
        The fast-informed-bound ``Q[s, a]`` used for the upper bound's corners.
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
    fib: FloatArray
    converged: bool

    @property
    def gap(self) -> float:
        """``upper - lower`` at the root."""
        return self.upper - self.lower


#: Up to this many states the MDP is solved exactly (policy iteration) for the bounds.
EXACT_MDP_MAX_STATES = 256


def _mdp_q(ws: _Workspace) -> FloatArray | None:
    """Exact ``Q`` of the underlying MDP for small models (``None`` above the size limit)."""
    if ws.n_s > EXACT_MDP_MAX_STATES:
        return None
    return np.asarray(
        K.mdp_q(ws.r, ws.t_ptr, ws.t_idx, ws.t_val, ws.gamma, ws.n_s, ws.n_a, 1000),
        dtype=np.float64,
    )


def _fully_observable(model: TabularPOMDP) -> bool:
    """True if every ``Z[a]`` is the identity (the observation is the next state)."""
    z = model.Z
    return z.shape[1] == z.shape[2] and bool(np.all(z == np.eye(z.shape[1])[None, :, :]))


def _csr(t: FloatArray) -> tuple[IntArray, IntArray, FloatArray]:
    """CSR rows ``(a, s)`` of ``T[a, s, s']``."""
    n_a, n_s, _ = t.shape
    flat = t.reshape(n_a * n_s, n_s)
    rows, cols = np.nonzero(flat)
    ptr = np.zeros(n_a * n_s + 1, dtype=np.int64)
    np.add.at(ptr, rows + 1, 1)
    return np.cumsum(ptr), cols.astype(np.int64), flat[rows, cols].astype(np.float64)


class _Workspace:
    """The arrays a solve works on (owned here, grown when the kernels ask for room)."""

    def __init__(self, model: TabularPOMDP, capacity: int = 256) -> None:
        self.n_s, self.n_a, self.n_o = model.n_states, model.n_actions, model.n_observations
        self.gamma = float(model.discount)
        self.r = np.ascontiguousarray(model.rewards)
        self.z = np.ascontiguousarray(model.Z)
        self.t_ptr, self.t_idx, self.t_val = _csr(np.asarray(model.transitions))
        s, a, o = self.n_s, self.n_a, self.n_o
        self.cnt = np.zeros(8, dtype=np.int64)
        self.corner = np.zeros(s)
        # nodes
        self.B = np.zeros((capacity, s))
        self.depth = np.zeros(capacity, dtype=np.int64)
        self.lb = np.full(capacity, -np.inf)
        self.ub = np.full(capacity, np.inf)
        self.child = np.full((capacity, a, o), -1, dtype=np.int64)
        self.init = np.zeros(capacity, dtype=np.bool_)
        self.lbseen = np.zeros((capacity, a, o), dtype=np.int64)
        self.ubseen = np.zeros(capacity, dtype=np.int64)
        self.poba = np.zeros((capacity, a, o))
        self.clb = np.zeros((capacity, a, o))
        self.cub = np.zeros((capacity, a, o))
        self.cbest = np.zeros((capacity, a, o), dtype=np.int64)
        self.qlb = np.zeros((capacity, a))
        self.qub = np.zeros((capacity, a))
        self.rb = np.zeros((capacity, a))
        # lower bound
        self.G = np.zeros((capacity, s))
        self.G_act = np.zeros(capacity, dtype=np.int64)
        # upper bound points
        self.p_ptr = np.zeros(capacity + 1, dtype=np.int64)
        self.p_idx = np.zeros(capacity * 4, dtype=np.int64)
        self.p_val = np.zeros(capacity * 4)
        self.p_delta = np.zeros(capacity)
        self.p_sig = np.zeros(capacity, dtype=np.int64)
        # node links: own upper-bound point, parent, parent's action and observation
        self.link = np.full((capacity, 4), -1, dtype=np.int64)
        # scratch
        self.pred = np.zeros((a, s))
        self.joint = np.zeros((a, o, s))
        self.sup = np.zeros((a, s), dtype=np.int64)
        self.nsup = np.zeros(a, dtype=np.int64)
        self.csup = np.zeros((a * o, s), dtype=np.int64)
        self.ncsup = np.zeros(a * o, dtype=np.int64)
        self.h = np.zeros(s)
        self.alpha = np.zeros(s)
        self.path = np.zeros(MAX_DEPTH + 2, dtype=np.int64)
        # belief hash -> node, so a belief reached by several paths is one node
        self.table = Dict.empty(key_type=types.int64, value_type=types.int64)

    # ------------------------------------------------------------ growth
    @staticmethod
    def _grow(arr: Any, size: int, fill: float = 0) -> Any:
        new = np.full((size, *arr.shape[1:]), fill, dtype=arr.dtype)
        new[: arr.shape[0]] = arr
        return new

    def ensure(self, need: int = 64) -> None:
        """Make room for ``need`` more nodes, vectors and points (trials ask for more)."""
        n_nodes, n_vec, n_pts, n_nnz = (int(x) for x in self.cnt[:4])
        if n_nodes + need > self.B.shape[0]:
            size = 2 * (n_nodes + need)
            g = self._grow
            self.B = g(self.B, size)
            self.depth = g(self.depth, size)
            self.lb = g(self.lb, size, -np.inf)
            self.ub = g(self.ub, size, np.inf)
            self.child = g(self.child, size, -1)
            self.init = g(self.init, size, False)
            self.lbseen = g(self.lbseen, size)
            self.ubseen = g(self.ubseen, size)
            self.poba = g(self.poba, size)
            self.clb = g(self.clb, size)
            self.cub = g(self.cub, size)
            self.cbest = g(self.cbest, size)
            self.qlb = g(self.qlb, size)
            self.qub = g(self.qub, size)
            self.rb = g(self.rb, size)
            self.link = g(self.link, size, -1)
        if n_vec + need > self.G.shape[0]:
            size = 2 * (n_vec + need)
            self.G = self._grow(self.G, size)
            self.G_act = self._grow(self.G_act, size)
        if n_pts + need > self.p_delta.shape[0]:
            size = 2 * (n_pts + need)
            self.p_delta = self._grow(self.p_delta, size)
            self.p_sig = self._grow(self.p_sig, size)
            self.p_ptr = self._grow(self.p_ptr, size + 1)
        if n_nnz + need * self.n_s > self.p_idx.shape[0]:
            size = 2 * (n_nnz + need * self.n_s)
            self.p_idx = self._grow(self.p_idx, size)
            self.p_val = self._grow(self.p_val, size)

    # ------------------------------------------------------------- nodes
    def add_node(self, belief: FloatArray, depth: int, share: bool = False) -> int:
        """A detached node (the root, or a replayed belief).

        With ``share`` the belief is registered so that trials reaching it reuse the node.
        """
        self.ensure()
        n = int(self.cnt[0])
        self.B[n] = belief
        self.depth[n] = depth
        self.lb[n] = -np.inf
        self.ub[n] = np.inf
        self.child[n] = -1
        self.link[n] = -1
        self.init[n] = False
        self.cnt[0] = n + 1
        if n == 0 or share:
            key = int(K.belief_hash(self.B[n]))
            if key not in self.table:
                self.table[key] = n
        return n

    def add_vector(self, alpha: FloatArray, action: int) -> None:
        """Append an alpha vector."""
        self.ensure()
        k = int(self.cnt[1])
        self.G[k] = alpha
        self.G_act[k] = action
        self.cnt[1] = k + 1

    # The kernels take the arrays positionally; these tuples list them in kernel order.
    def _model(self) -> tuple[Any, ...]:
        return (
            self.B, self.r, self.z, self.t_ptr, self.t_idx, self.t_val, self.gamma,
            self.n_s, self.n_a, self.n_o,
        )  # fmt: skip

    def _upper(self) -> tuple[Any, ...]:
        return (self.corner, self.p_ptr, self.p_idx, self.p_val, self.p_delta, self.p_sig)

    def _caches(self) -> tuple[Any, ...]:
        return (
            self.init, self.lbseen, self.ubseen, self.poba, self.clb, self.cub, self.cbest,
            self.qlb, self.qub, self.rb,
        )  # fmt: skip

    def _scratch(self) -> tuple[Any, ...]:
        return (self.pred, self.joint, self.sup, self.nsup, self.csup, self.ncsup)

    def backup(self, n: int) -> None:
        """Back up node ``n`` (compiled)."""
        self.ensure()
        K.backup(
            n, *self._model(), self.G, self.G_act, self.cnt, *self._upper(), self.link,
            self.lb, self.ub, *self._caches(), *self._scratch(), self.h, self.alpha,
        )  # fmt: skip

    def refresh(self, n: int) -> None:
        """Refresh node ``n``'s caches (compiled)."""
        K.refresh(n, *self._model(), self.G, self.cnt, *self._upper(), *self._caches(),
                  *self._scratch())  # fmt: skip

    def trials(self, n: int, precision: float, kappa: float, growth: float) -> int:
        """Run up to ``n`` trials (compiled); returns the kernel's status."""
        if self.cnt[7] > 64 and 2 * self.cnt[7] > self.cnt[2]:
            K.compact_points(
                self.cnt, self.p_ptr, self.p_idx, self.p_val, self.p_delta, self.p_sig,
                self.link, self.ubseen, self.cub,
            )  # fmt: skip
        self.ensure()
        status = K.run_trials(
            n, precision, kappa, growth, MAX_DEPTH, self.table, self.B, self.depth, self.lb,
            self.ub, self.child, *self._model()[1:], self.G, self.G_act, self.cnt,
            *self._upper(), self.link, *self._caches(), *self._scratch(), self.h, self.alpha,
            self.path,
        )  # fmt: skip
        return int(status)

    def prune(self, with_children: bool = False) -> None:
        """Prune alpha vectors (compiled); see :func:`_kernels.prune`."""
        K.prune(
            self.B, self.n_s, self.n_a, self.n_o, self.G, self.G_act, self.cnt, self.init,
            self.lbseen, self.poba, self.cbest, self.child, self.clb, self.link, with_children,
        )  # fmt: skip

    def tree_mask(self) -> NDArray[np.bool_]:
        """Nodes of the tree proper: the root and nodes with a parent (not replayed ones)."""
        n = int(self.cnt[0])
        mask = self.link[:n, 1] >= 0
        mask[0] = True
        return mask

    def root_bounds(self) -> tuple[float, float]:
        """``(lower, upper)`` at the root after a refresh."""
        self.refresh(0)
        lo = max(float(self.lb[0]), float(self.qlb[0, : self.n_a].max()))
        hi = min(float(self.ub[0]), float(self.qub[0, : self.n_a].max()))
        self.lb[0], self.ub[0] = lo, hi
        return lo, hi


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
        Memory cap: stop once the lower bound holds this many vectors after pruning.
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
    prune_growth: float = 0.25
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

    # ------------------------------------------------------------- bounds
    def _fib(self, ws: _Workspace, start: FloatArray, deadline: float | None) -> FloatArray:
        q = start
        for _ in range(200):
            new = K.fib(
                q, ws.r, ws.z, ws.t_ptr, ws.t_idx, ws.t_val, ws.gamma, ws.n_s, ws.n_a, ws.n_o,
                1e-9, 25,
            )  # fmt: skip
            done = float(np.abs(new - q).max()) <= 1e-9 * max(1.0, float(np.abs(q).max()))
            q = new
            if done or (deadline is not None and time.perf_counter() > deadline):
                break
        return np.asarray(q, dtype=np.float64)

    def _initial_upper(
        self,
        ws: _Workspace,
        previous: SARSOPResult | None,
        deadline: float | None,
        q_mdp: FloatArray | None = None,
    ) -> FloatArray:
        g = ws.gamma
        if q_mdp is not None:
            # the MDP's Q is an upper bound and the FIB operator maps it below itself
            start = q_mdp
        elif previous is not None and previous.fib.shape == (ws.n_s, ws.n_a):
            # Make the previous model's bound valid for this one: if H(q) <= q + r, then
            # q + r / (1 - gamma) is a fixed point bound (H shifts constants by gamma).
            q = previous.fib
            hq = np.empty_like(q)
            K.fib_step(
                q, ws.r, ws.z, ws.t_ptr, ws.t_idx, ws.t_val, g, ws.n_s, ws.n_a, ws.n_o, hq
            )  # fmt: skip
            excess = max(0.0, float((hq - q).max()))
            start = q + excess / (1.0 - g)
        else:
            start = np.full((ws.n_s, ws.n_a), float(ws.r.max()) / (1.0 - g))
        return self._fib(ws, start, deadline)

    @staticmethod
    def _blind(ws: _Workspace) -> FloatArray:
        """Blind-policy lower bound vectors ``(A, S)``."""
        r_t = np.ascontiguousarray(ws.r.T)
        alpha = K.blind(r_t, ws.t_ptr, ws.t_idx, ws.t_val, ws.gamma, ws.n_s, ws.n_a, 1e-9, 5000)
        return np.asarray(alpha, dtype=np.float64)

    # -------------------------------------------------------------- solve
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
            A previous result on a nearby model (same sizes). Its fast informed bound is made
            valid for the new model (shifted by its Bellman excess, then iterated a little), so
            the upper bound starts close instead of from ``max R / (1 - gamma)``; everything
            else is recomputed on the new model and the bounds stay certified. (Re-using the
            previous alpha vectors would not be: they are plan values under the old model.)
        progress
            Called with the root bounds now and then (about every 0.2 s and at the end).

        Raises
        ------
        ValidationError
            If the discount is not below 1.
        """
        if not 0.0 <= model.discount < 1.0:
            raise ValidationError(
                "discount",
                f"is {model.discount}; SARSOP solves discounted infinite-horizon problems and "
                "needs 0 <= discount < 1",
            )
        compile_kernels()
        t0 = time.perf_counter()
        deadline = None if self.timeout is None else t0 + self.timeout
        fib_deadline = None if self.timeout is None else t0 + self.fib_time_fraction * self.timeout
        ws = _Workspace(model)
        prev = warm_start
        if prev is not None and (
            prev.fib.shape != (ws.n_s, ws.n_a) or prev.policy.n_states != ws.n_s
        ):
            prev = None
        q_mdp = _mdp_q(ws)
        if q_mdp is not None and _fully_observable(model):
            # With exact observations, "take a, then act optimally on the observed state" is
            # a plan whose value is Q_MDP[:, a]: exact lower-bound vectors.
            for a in range(ws.n_a):
                ws.add_vector(q_mdp[:, a], a)
        else:
            blind = self._blind(ws)
            for a in range(ws.n_a):
                ws.add_vector(blind[a], a)
        fib = self._initial_upper(ws, prev, fib_deadline, q_mdp)
        ws.corner[:] = fib.max(axis=1)
        ws.add_node(np.asarray(model.b0, dtype=np.float64), 0)
        ws.cnt[6] = ws.cnt[1]
        history: list[BoundsRecord] = []

        def record() -> BoundsRecord:
            lo, hi = ws.root_bounds()
            rec = BoundsRecord(
                time.perf_counter() - t0, lo, hi, int(ws.cnt[1]), int(ws.cnt[0]), int(ws.cnt[5])
            )
            history.append(rec)
            if progress is not None:
                progress(rec)
            return rec

        rec = record()
        batch = 1
        last_report = time.perf_counter()
        while rec.upper - rec.lower > self.precision:
            now = time.perf_counter()
            if deadline is not None and now >= deadline:
                break
            done = int(ws.cnt[5])
            if self.max_iterations is not None and done >= self.max_iterations:
                break
            if self.max_alpha_vectors is not None and ws.cnt[1] >= self.max_alpha_vectors:
                ws.prune()
                if ws.cnt[1] >= self.max_alpha_vectors:
                    break
            n = batch
            if self.max_iterations is not None:
                n = min(n, self.max_iterations - done)
            t_batch = time.perf_counter()
            status = ws.trials(n, self.precision, self.kappa, self.prune_growth)
            elapsed = time.perf_counter() - t_batch
            # aim for batches of ~20 ms so time limits and progress stay responsive
            if elapsed < 0.01:
                batch = min(batch * 2, 1 << 16)
            elif elapsed > 0.05:
                batch = max(1, batch // 2)
            if status == K.STATUS_CONVERGED or time.perf_counter() - last_report >= 0.2:
                last_report = time.perf_counter()
                rec = record()
            else:
                lo, hi = float(ws.lb[0]), float(ws.ub[0])
                rec = BoundsRecord(rec.seconds, lo, hi, rec.alpha_vectors, rec.beliefs, done)
        ws.prune(with_children=True)
        final = record()
        k = int(ws.cnt[1])
        return SARSOPResult(
            policy=AlphaVectorPolicy(ws.G[:k].copy(), ws.G_act[:k].copy()),
            lower=final.lower,
            upper=final.upper,
            seconds=time.perf_counter() - t0,
            iterations=int(ws.cnt[5]),
            backups=int(ws.cnt[4]),
            history=tuple(history),
            beliefs=ws.B[: int(ws.cnt[0])][ws.tree_mask()].copy(),
            fib=fib,
            converged=final.upper - final.lower <= self.precision,
        )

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

        When the state is observed exactly (``observations`` omitted) SARSOP's bounds meet at
        the first root backup: the MDP's ``Q`` columns are exact lower-bound vectors (the value
        of "take ``a``, then act optimally on the observed state") and the fast informed bound
        equals the MDP bound. :meth:`solve` finds this on its own; here, for the agent's
        batches, the same result is computed for all models at once (exact policy iteration,
        warm-started from the previous plan) instead of model by model.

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
        if observations is None and n_s <= EXACT_MDP_MAX_STATES:
            warm = previous.mdp if previous is not None else None
            t0 = time.perf_counter()
            sol = PolicyIteration().solve(transitions, r, discount, warm)
            b = (
                np.full((*transitions.batch_shape, n_s), 1.0 / n_s)
                if belief is None
                else np.asarray(belief, dtype=np.float64)
            )
            value = (np.asarray(sol.q) * b[..., :, None]).sum(axis=-2).max(axis=-1)
            return SARSOPPlan((), batched, sol, np.asarray(value), time.perf_counter() - t0)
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
            model = TabularPOMDP.trusted(
                t_all[i], r_all[i], z, discount, None if b_all is None else b_all[i]
            )
            prev = None if previous is None or not previous.results else previous.results[i]
            results.append(self.solve(model, prev))
        return SARSOPPlan(tuple(results), batched)


@dataclass(frozen=True, eq=False)
class SARSOPPlan:
    """SARSOP results for the models of an agent, with one (batched) policy.

    Attributes
    ----------
    results
        One :class:`SARSOPResult` per model (empty on the fully observable shortcut).
    batched
        Whether the agent is batched (the policy then has a leading axis).
    mdp
        On the fully observable shortcut: the exact MDP solution whose ``Q`` columns are the
        vectors.
    value
        On the shortcut: the optimal value at the root belief(s) (lower = upper bound).
    seconds
        Wall time of the shortcut.
    """

    results: tuple[SARSOPResult, ...]
    batched: bool
    mdp: MDPSolution | None = None
    value: FloatArray | None = None
    seconds: float = 0.0

    @cached_property
    def policy(self) -> AlphaVectorPolicy:
        """All models' vectors, padded to one size by repeating each model's first vector."""
        if self.mdp is not None:
            return AlphaVectorPolicy.from_q(self.mdp.q)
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
