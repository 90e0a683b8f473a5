"""The SARSOP solver: its configuration and the solve loop.

:meth:`SARSOPSolver.solve` follows the paper's loop (Kurniawati, Hsu & Lee, RSS 2008, Alg. 1):

1. initialise the bounds (:mod:`~apomdp.solvers.sarsop.bounds`): blind-policy (or exact MDP)
   vectors below, the fast informed bound's corners above, and the tree's root at ``b0``;
2. repeat until the root's gap is within ``precision``, it stalls (has not shrunk by more than
   ``stall_tolerance`` of itself over ``stall_iterations`` trials) or a limit stops it
   (``timeout``, ``max_iterations``, ``max_alpha_vectors``): *sample* a path down the tree
   (:mod:`~apomdp.solvers.sarsop.sample`), *back up* both bounds along it, deepest node first
   (:mod:`~apomdp.solvers.sarsop.backup`), and *prune* the vectors once their number has grown
   (:mod:`~apomdp.solvers.sarsop.prune`);
3. beyond the paper, after 1, 4, 16, ... trials (:data:`GRAPH_EVERY`): value the plan the
   lower bound executes from the root exactly (its policy graph,
   :mod:`~apomdp.solvers.sarsop.controller`) and add its certified vectors if they raise the
   root's lower bound by more than :data:`GRAPH_GAIN` of the gap. Backups carry a plan's
   long-run value to the root one step of lookahead per trial; the exact value of the plan's
   cycles carries it at once (saci, discount 0.95, converges after 1 trial instead of 71).
   Models with more than :data:`~apomdp.solvers.sarsop.controller.GRAPH_MAX_STATES` states
   skip it.

Step 2 runs compiled, in batches of trials sized to take ~20 ms (doubled below 10 ms, halved
above 50 ms), so that the limits and the progress reports stay responsive. Batches change
nothing else: a solve of ``n`` trials gives the same bits however they were batched. The root's
bounds are recorded (:class:`BoundsRecord`) at the start, about every 0.2 s, on convergence and
at the end.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from apomdp.errors import ValidationError
from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.problem.model import TabularPOMDP, identity_observations
from apomdp.problem.sparse_model import SparsePOMDP
from apomdp.problem.transitions import TransitionOperator
from apomdp.solvers.mdp import MDPSolver, PolicyIteration, ValueIteration
from apomdp.solvers.sarsop._compiling import COMPILE_NOTICE, announce_compiles
from apomdp.solvers.sarsop._warmup import KERNELS, compile_kernels_named, tiny_pomdp
from apomdp.solvers.sarsop.backup import backup_node, root_bounds
from apomdp.solvers.sarsop.bounds import (
    EXACT_MDP_MAX_STATES,
    blind_policy_vectors,
    exact_mdp_q,
    initial_upper_bound,
)
from apomdp.solvers.sarsop.controller import GRAPH_MAX_STATES, policy_graph_vectors
from apomdp.solvers.sarsop.prune import prune_vectors
from apomdp.solvers.sarsop.results import BoundsRecord, SARSOPPlan, SARSOPResult, StopReason
from apomdp.solvers.sarsop.sample import sample_trials
from apomdp.solvers.sarsop.state import (
    MAX_DEPTH,
    N_BACKUPS,
    N_NODES,
    N_TRIALS,
    N_VECTORS,
    N_VECTORS_PRUNED,
    STATUS_CONVERGED,
    STATUS_STALLED,
    FloatArray,
)
from apomdp.solvers.sarsop.tree import Workspace
from apomdp.solvers.sarsop.warm import controller_vectors
from apomdp.solvers.stopping import check_stall_rule, check_time_limit

__all__ = [
    "COMPILE_NOTICE",
    "EXACT_MDP_MAX_STATES",
    "MAX_DEPTH",
    "BoundsRecord",
    "SARSOPPlan",
    "SARSOPResult",
    "SARSOPSolver",
    "compile_kernels",
]

#: Largest number of trials in one compiled batch.
MAX_BATCH = 1 << 16

#: A backed-up vector is kept only if it raises its node's lower bound by more than this share
#: of the node's gap (any gain at the root; see :func:`~apomdp.solvers.sarsop.backup.backup_lower`).
GAIN_SHARE = 1e-6

#: The value of the lower bound's plan from the root is added to the bound only if it raises
#: the root's lower bound by more than this share of the root's gap (see
#: :meth:`SARSOPSolver._value_policy_graph`).
GRAPH_GAIN = 0.01

#: The lower bound's plan is valued after 1 trial, then each time the trials have grown this
#: many times (1, 4, 16, ...: a few steps in a short re-plan, a handful in a long solve).
GRAPH_EVERY = 4

#: Most value-iteration sweeps of a fully observed plan above
#: :data:`~apomdp.solvers.sarsop.bounds.EXACT_MDP_MAX_STATES` states (from zero at gamma = 0.95
#: it takes about 300 to ``precision`` 1e-3; a warm start a few; the time limit still applies).
OBSERVED_MAX_SWEEPS = 100_000

#: The solvers whose kernels this process has compiled or loaded (see :func:`compile_kernels`).
_ready: set[str] = set()


def compile_kernels(notice: Callable[[str], None] | None = None, solver: str = "sarsop") -> None:
    """Compile (or load from numba's cache) the kernels ``solver`` calls, and only those.

    They are compiled for the argument types every solve passes (those of a 2-state
    workspace), without running them. :meth:`SARSOPSolver.solve` (and PBVI's) calls it before
    starting its clock, so compilation never eats into a time limit. A PBVI solve never
    compiles SARSOP's trials (see :data:`~apomdp.solvers.sarsop._warmup.KERNELS`).

    Parameters
    ----------
    notice
        Called with :data:`~apomdp.solvers.sarsop._compiling.COMPILE_NOTICE` and then one line
        per kernel as numba starts compiling it (a cold cache), e.g. to tell a waiting user;
        nothing is said when the kernels load from the cache.
    solver
        ``"sarsop"`` or ``"pbvi"``: whose kernels.

    Raises
    ------
    ValidationError
        If ``solver`` is neither.
    """
    if solver in _ready:
        return
    if solver not in KERNELS:
        raise ValidationError("solver", f"must be one of {', '.join(KERNELS)}, got {solver!r}")
    _ready.add(solver)
    try:
        with announce_compiles(notice):
            compile_kernels_named(KERNELS[solver], Workspace(tiny_pomdp()))
    except BaseException:
        _ready.discard(solver)
        raise


def _next_batch(batch: int, elapsed: float) -> int:
    """The next batch size: aim for batches of ~20 ms so limits and progress stay responsive."""
    if elapsed < 0.01:
        return min(batch * 2, MAX_BATCH)
    if elapsed > 0.05:
        return max(1, batch // 2)
    return batch


def _dense_if_small(model: TabularPOMDP | SparsePOMDP) -> TabularPOMDP | SparsePOMDP:
    """A sparse model of at most :data:`GRAPH_MAX_STATES` states as a dense one (for the
    policy graph and the warm start, which work on dense transitions); else ``model``."""
    if isinstance(model, SparsePOMDP) and model.n_states <= GRAPH_MAX_STATES:
        return model.to_dense()
    return model


def _fully_observable(model: TabularPOMDP | SparsePOMDP) -> bool:
    """True if every ``Z[a]`` is the identity (the observation is the next state)."""
    z = model.Z
    return z.shape[1] == z.shape[2] and bool(np.all(z == np.eye(z.shape[1])[None, :, :]))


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
    warm_start
        Start from the ``previous`` result :meth:`solve` and :meth:`plan` are given (false:
        ignore it and solve from scratch).
    stall_iterations
        Stop (``stopped == "stalled"``) once this many sampling trials in a row have not
        shrunk the root's gap by more than ``stall_tolerance`` of the gap it had when it last
        did (``None``: never; then only the other limits stop a solve whose bounds no longer
        move). Trials are counted, not seconds, so the same solve stops at the same trial on
        any machine.
    stall_tolerance
        The relative shrinking of the root's gap that counts as progress for
        ``stall_iterations``: ``gap < (1 - stall_tolerance) * reference_gap``.
    time_limit
        A hard cap in seconds on a whole solve, on top of ``timeout`` (``None``: none). Unlike
        ``timeout`` it leaves the fast informed bound its own share untouched, so a solve that
        ends within it is the same with or without it; a service sets it so that no solve
        outlasts its budget.
    """

    precision: float = 1e-3
    timeout: float | None = None
    max_iterations: int | None = None
    max_alpha_vectors: int | None = None
    kappa: float = 0.5
    prune_growth: float = 0.25
    fib_time_fraction: float = 0.2
    warm_start: bool = field(default=True, metadata={"recorded": "non-default"})
    stall_iterations: int | None = field(default=1000, metadata={"recorded": "non-default"})
    stall_tolerance: float = field(default=1e-3, metadata={"recorded": "non-default"})
    time_limit: float | None = field(default=None, metadata={"recorded": "non-default"})

    @property
    def name(self) -> str:
        """Registry name: ``"sarsop"``."""
        return "sarsop"

    def memory_bytes(
        self, n_states: int, n_actions: int, n_observations: int | None, batch: int
    ) -> int:
        """Bytes :meth:`plan` needs for ``batch`` models: with exact observations, policy
        iteration's dense systems up to :data:`EXACT_MDP_MAX_STATES` states and value
        iteration's ``S x A`` arrays above (:meth:`observed_mdp_solver`); otherwise the
        models' dense ``A x S x S`` transitions, the observation tensor, and one solve's belief
        tree (its initial capacity, grown about fourfold)."""
        s, a = n_states, n_actions
        if n_observations is None and s <= EXACT_MDP_MAX_STATES:
            return batch * (6 * s * a + 3 * s * s) * 8
        if n_observations is None:  # value iteration on the learned model
            return batch * 8 * s * a * 8
        o = s if n_observations is None else n_observations
        dense = batch * a * s * s
        csr = 2 * a * s * s
        tree = 4 * 256 * (2 * s + 10 * a * o)
        return (dense + a * s * o + csr + tree + batch * 6 * s * a) * 8

    def observed_mdp_solver(self, n_states: int, discount: float) -> MDPSolver:
        """The MDP solver :meth:`plan` uses when the state is observed exactly: exact policy
        iteration up to :data:`EXACT_MDP_MAX_STATES` states; above, value iteration run until
        its values are within ``precision / 2`` of the optimum (a sweep changing them by less
        than ``precision (1 - gamma) / (2 gamma)``), each sweep a pass over the learned
        model's cells, and stopped by ``timeout`` as well as ``time_limit``.

        Raises
        ------
        ValidationError
            If ``discount`` is not in ``[0, 1)``.
        """
        if not 0.0 <= discount < 1.0:
            raise ValidationError("discount", f"is {discount}; SARSOP needs 0 <= discount < 1")
        if n_states <= EXACT_MDP_MAX_STATES:
            return PolicyIteration()
        tolerance = self.precision if discount == 0 else self.precision * (1 - discount) / (
            2 * discount)  # fmt: skip
        return ValueIteration(tolerance=tolerance, max_iterations=OBSERVED_MAX_SWEEPS)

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
        check_stall_rule(self.stall_iterations, self.stall_tolerance)
        check_time_limit(self.time_limit)

    def _deadlines(self, t0: float) -> tuple[float | None, float | None]:
        """The solve's deadline and the fast informed bound's, for a solve started at ``t0``."""
        deadline = None if self.timeout is None else t0 + self.timeout
        fib = None if self.timeout is None else t0 + self.fib_time_fraction * self.timeout
        if self.time_limit is not None:
            hard = t0 + self.time_limit
            deadline = hard if deadline is None else min(deadline, hard)
            fib = hard if fib is None else min(fib, hard)
        return deadline, fib

    def solve(
        self,
        model: TabularPOMDP | SparsePOMDP,
        previous: SARSOPResult | None = None,
        progress: Callable[[BoundsRecord], None] | None = None,
    ) -> SARSOPResult:
        """Solve a POMDP.

        Parameters
        ----------
        model
            The POMDP (``discount < 1``), with dense or sparse transitions (the belief tree
            works on their CSR rows either way; a sparse model's warm start re-values the
            previous plan only up to :data:`GRAPH_MAX_STATES` states).
        previous
            A previous result on a nearby model (same sizes; ignored without ``warm_start``).
            Its fast informed bound is made valid for the new model (shifted by its Bellman
            excess, then iterated a little), so the upper bound starts close instead of from
            ``max R / (1 - gamma)``. Its alpha vectors are plan values under the old model,
            not bounds for the new one; their plan is re-valued under the new model instead
            (a certified lower bound, :mod:`~apomdp.solvers.sarsop.warm`) and both bounds are
            backed up at its beliefs before sampling. The bounds stay certified.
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
        deadline, fib_deadline = self._deadlines(t0)
        ws = Workspace(model, gain_share=GAIN_SHARE)
        model = _dense_if_small(model)
        previous = previous if self.warm_start else None
        fib = self._initialise_bounds(ws, model, previous, fib_deadline)
        history: list[BoundsRecord] = []

        def record() -> BoundsRecord:
            lo, hi = root_bounds(ws)
            cnt = ws.cnt
            rec = BoundsRecord(
                time.perf_counter() - t0,
                lo,
                hi,
                int(cnt[N_VECTORS]),
                int(cnt[N_NODES]),
                int(cnt[N_TRIALS]),
            )
            history.append(rec)
            if progress is not None:
                progress(rec)
            return rec

        rec = record()
        batch = 1
        # the trial count after which the lower bound's plan is valued next (1, 4, 16, ...)
        graph_at = 1 if ws.n_s <= GRAPH_MAX_STATES else np.iinfo(np.int64).max
        last_report = time.perf_counter()
        stopped: StopReason | None = None
        while rec.upper - rec.lower > self.precision:
            stopped = self._limit(ws, deadline)
            if stopped is not None:
                break
            done = int(ws.cnt[N_TRIALS])
            t_batch = time.perf_counter()
            # sample trials: each samples a path, backs up along it and prunes if grown
            n = max(1, min(self._batch_size(batch, done), graph_at - done))
            status = self._trials(ws, n)
            batch = _next_batch(n, time.perf_counter() - t_batch)  # (n: what was timed)
            improved = False
            if graph_at <= int(ws.cnt[N_TRIALS]) and status != STATUS_CONVERGED:
                graph_at *= GRAPH_EVERY
                improved = self._value_policy_graph(ws, model)
            if (
                improved
                or status in (STATUS_CONVERGED, STATUS_STALLED)
                or (time.perf_counter() - last_report >= 0.2)
            ):
                last_report = time.perf_counter()
                rec = record()
            else:
                lo, hi = float(ws.nodes.lb[0]), float(ws.nodes.ub[0])
                rec = BoundsRecord(rec.seconds, lo, hi, rec.alpha_vectors, rec.beliefs, done)
            if status == STATUS_STALLED:
                stopped = "stalled"
                break
        prune_vectors(ws, with_children=True)
        final = record()
        if final.upper - final.lower <= self.precision:
            stopped = "converged"
        return self._result(ws, final, history, fib, t0, stopped or "converged")

    # ---------------------------------------------------------- solve steps
    def _initialise_bounds(
        self,
        ws: Workspace,
        model: TabularPOMDP | SparsePOMDP,
        previous: SARSOPResult | None,
        fib_deadline: float | None,
    ) -> FloatArray:
        """Initial vectors and corner values, and the root; returns the fast informed bound."""
        prev_fib = None
        if (
            previous is not None
            and previous.fib.shape == (ws.n_s, ws.n_a)
            and previous.policy.n_states == ws.n_s
        ):
            prev_fib = previous.fib
        q_mdp = exact_mdp_q(ws.model)
        if q_mdp is not None and _fully_observable(model):
            # With exact observations, "take a, then act optimally on the observed state" is
            # a plan whose value is Q_MDP[:, a]: exact lower-bound vectors.
            for a in range(ws.n_a):
                ws.add_vector(q_mdp[:, a], a)
        else:
            blind = blind_policy_vectors(ws.model)
            for a in range(ws.n_a):
                ws.add_vector(blind[a], a)
        witnesses = self._warm_vectors(ws, model, previous)
        fib = initial_upper_bound(ws.model, prev_fib, fib_deadline, q_mdp)
        ws.upper.corner[:] = fib.max(axis=1)
        ws.add_node(np.asarray(model.b0, dtype=np.float64), 0)
        # the previous tree's points, re-used: both bounds backed up there before sampling
        for w in witnesses:
            backup_node(ws, ws.add_node(w, 0))
        ws.cnt[N_VECTORS_PRUNED] = ws.cnt[N_VECTORS]
        return fib

    def _warm_vectors(
        self, ws: Workspace, model: TabularPOMDP | SparsePOMDP, previous: SARSOPResult | None
    ) -> FloatArray:
        """Add the previous plan's certified values under ``model`` as lower-bound vectors
        (:mod:`~apomdp.solvers.sarsop.warm`); returns their witness beliefs (none without a
        usable ``previous``)."""
        if (
            previous is None
            or not isinstance(model, TabularPOMDP)
            or previous.policy.n_states != ws.n_s
            or previous.beliefs.shape[0] == 0
            or int(previous.policy.actions.max()) >= ws.n_a
        ):
            return np.zeros((0, ws.n_s))
        vectors, actions, witnesses = controller_vectors(
            model,
            previous.policy.alphas,
            previous.policy.actions,
            previous.beliefs,
            self.precision,
        )
        for alpha, a in zip(vectors, actions, strict=True):
            ws.add_vector(alpha, int(a))
        return witnesses

    def _value_policy_graph(self, ws: Workspace, model: TabularPOMDP | SparsePOMDP) -> bool:
        """Add the certified value of the plan the lower bound executes from the root
        (:func:`~apomdp.solvers.sarsop.controller.policy_graph_vectors`) if it raises the
        root's lower bound; returns whether it did."""
        if not isinstance(model, TabularPOMDP):
            return False
        k = int(ws.cnt[N_VECTORS])
        root = ws.nodes.B[0]
        vectors, actions = policy_graph_vectors(model, ws.lower.G[:k], ws.lower.G_act[:k], root)
        value = float(vectors[0] @ root)
        lower, upper = float(ws.nodes.lb[0]), float(ws.nodes.ub[0])
        if not value > lower + GRAPH_GAIN * (upper - lower):
            return False
        for alpha, a in zip(vectors, actions, strict=True):
            ws.add_vector(alpha, int(a))
        ws.nodes.lb[0] = value
        return True

    def _limit(self, ws: Workspace, deadline: float | None) -> StopReason | None:
        """The limit that stops the solve, if one does (the vector cap after pruning once more)."""
        now = time.perf_counter()
        if deadline is not None and now >= deadline:
            return "timeout"
        if self.max_iterations is not None and int(ws.cnt[N_TRIALS]) >= self.max_iterations:
            return "max_iterations"
        if self.max_alpha_vectors is not None and ws.cnt[N_VECTORS] >= self.max_alpha_vectors:
            prune_vectors(ws)
            if ws.cnt[N_VECTORS] >= self.max_alpha_vectors:
                return "max_alpha_vectors"
        return None

    def _batch_size(self, batch: int, done: int) -> int:
        """Trials in the next batch: ``batch``, within ``max_iterations``."""
        if self.max_iterations is None:
            return batch
        return min(batch, self.max_iterations - done)

    def _trials(self, ws: Workspace, n: int) -> int:
        """Run up to ``n`` trials; returns the batch's status."""
        return sample_trials(
            ws,
            n,
            self.precision,
            self.kappa,
            self.prune_growth,
            self.stall_iterations,
            self.stall_tolerance,
        )

    def _result(
        self,
        ws: Workspace,
        final: BoundsRecord,
        history: list[BoundsRecord],
        fib: FloatArray,
        t0: float,
        stopped: StopReason,
    ) -> SARSOPResult:
        """The result: the lower bound's vectors as the policy, and the diagnostics."""
        k = int(ws.cnt[N_VECTORS])
        return SARSOPResult(
            policy=AlphaVectorPolicy(ws.lower.G[:k].copy(), ws.lower.G_act[:k].copy()),
            lower=final.lower,
            upper=final.upper,
            seconds=time.perf_counter() - t0,
            iterations=int(ws.cnt[N_TRIALS]),
            backups=int(ws.cnt[N_BACKUPS]),
            history=tuple(history),
            beliefs=ws.nodes.B[: int(ws.cnt[N_NODES])][ws.tree_mask()].copy(),
            fib=fib,
            converged=stopped == "converged",
            stopped=stopped,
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
        batches, the same result is computed for all models at once by
        :meth:`observed_mdp_solver` (warm-started from the previous plan) instead of model by
        model, on the learned model itself (no dense ``A x S x S`` array, no belief tree).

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
            ``Z[a, s', o]``; identity (fully observable) if omitted.
        belief
            Root belief(s); uniform if omitted (the original code's initial belief).
        """
        r = np.asarray(rewards, dtype=np.float64)
        batched = bool(transitions.batch_shape)
        n_models = transitions.batch_shape[0] if batched else 1
        n_a, n_s = transitions.n_actions, transitions.n_states
        if not self.warm_start:
            previous = None
        if observations is None:
            warm = previous.mdp if previous is not None else None
            t0 = time.perf_counter()
            mdp_solver = self.observed_mdp_solver(n_s, discount)
            limit = self.time_limit
            if isinstance(mdp_solver, ValueIteration) and self.timeout is not None:
                limit = self.timeout if limit is None else min(limit, self.timeout)
            deadline = None if limit is None else t0 + limit
            sol = mdp_solver.solve(transitions, r, discount, warm, deadline)
            b = (
                np.full((*transitions.batch_shape, n_s), 1.0 / n_s)
                if belief is None
                else np.asarray(belief, dtype=np.float64)
            )
            value = (np.asarray(sol.q) * b[..., :, None]).sum(axis=-2).max(axis=-1)
            gap = None
            if isinstance(mdp_solver, ValueIteration):  # |Q - Q*| <= gamma |V_prev - V*|
                residual = np.asarray(sol.residual, dtype=np.float64).reshape(value.shape)
                gap = 2 * discount * residual / (1 - discount)
            secs = time.perf_counter() - t0
            return SARSOPPlan((), batched, sol, np.asarray(value), secs, gap)
        t_all = transitions.dense().reshape(n_models, n_a, n_s, n_s)
        z = (
            identity_observations(n_s, n_a)
            if observations is None
            else np.asarray(observations, dtype=np.float64)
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
