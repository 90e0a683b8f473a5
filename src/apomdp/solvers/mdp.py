"""Fully observable MDP solvers: value iteration and policy iteration.

Both are vectorised over states, actions and an optional leading batch of independent models,
and both accept a warm start. Convergence is decided *per model* of a batch, so a model's
solution never depends on the other models it was batched with (results are identical whatever
the batch size or the number of worker processes).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.problem.transitions import TransitionOperator

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class MDPSolution:
    """Result of an MDP solve (arrays carry the operator's batch shape).

    Attributes
    ----------
    q
        ``Q[..., s, a]``.
    values
        ``V[..., s] = max_a Q[..., s, a]`` (for value iteration: the last iterate).
    policy
        Greedy actions ``[..., s]`` (lowest index on ties).
    iterations
        Sweeps (value iteration) or improvement steps (policy iteration) per model.
    residual
        Final max-norm Bellman residual per model.
    timed_out
        Whether the solve's ``deadline`` stopped it (the arrays are then its last iterate).
    """

    q: FloatArray
    values: FloatArray
    policy: IntArray
    iterations: IntArray
    residual: FloatArray
    timed_out: bool = False


class MDPSolver(Protocol):
    """Solves ``Q = R + gamma * T V`` for a transition operator and a reward matrix."""

    def solve(
        self,
        transitions: TransitionOperator,
        rewards: ArrayLike,
        discount: float,
        previous: MDPSolution | None = None,
        deadline: float | None = None,
    ) -> MDPSolution:
        """Solve, optionally starting from a previous solution of a nearby model; stop at
        ``deadline`` (a :func:`time.perf_counter` time; ``None``: never)."""
        ...

    def converged(self, solution: MDPSolution) -> bool:
        """Whether every model of ``solution`` met the stop criterion (not the iteration cap)."""
        ...


def _check(
    transitions: TransitionOperator, rewards: ArrayLike, discount: float
) -> tuple[FloatArray, int]:
    if not 0.0 <= discount < 1.0:
        raise ValidationError(
            "discount", f"must be in [0, 1) for an infinite-horizon solver, got {discount}"
        )
    r = np.asarray(rewards, dtype=np.float64)
    want = (*transitions.batch_shape, transitions.n_states, transitions.n_actions)
    if r.shape != want:
        raise ValidationError("rewards", f"must have shape {want}, got {r.shape}")
    batch = int(np.prod(transitions.batch_shape)) if transitions.batch_shape else 1
    return r.reshape(batch, transitions.n_states, transitions.n_actions), batch


def _expect(op: TransitionOperator, v: FloatArray) -> FloatArray:
    """``op.expectation`` on a flat ``(B, S)`` array, returning ``(B, S, A)``."""
    out = op.expectation(v.reshape(*op.batch_shape, op.n_states))
    return out.reshape(v.shape[0], op.n_states, op.n_actions)


class _ShrinkingBatch:
    """The models of a batch still iterating, with the operator cut down as they finish.

    ``members`` are the global indices the current operator holds, ``live`` marks those not
    finished. Finished members are computed along (and ignored) until they are a quarter of
    the operator, which is then replaced by a subset; per-model arithmetic never changes.
    """

    def __init__(self, op: TransitionOperator, batch: int) -> None:
        self.op = op
        self.members = np.arange(batch, dtype=np.int64)
        self.live = np.ones(batch, dtype=bool)

    def retire(self, done: NDArray[np.bool_]) -> bool:
        """Mark members (aligned with ``members``) as finished; False when none is left."""
        self.live &= ~done
        n_live = int(self.live.sum())
        if n_live == 0:
            return False
        if self.op.batch_shape and n_live <= 0.75 * self.members.size:
            keep = np.flatnonzero(self.live)
            self.op = self.op.subset(keep)
            self.members = self.members[keep]
            self.live = np.ones(keep.size, dtype=bool)
        return True


def _expired(deadline: float | None) -> bool:
    """Whether ``deadline`` (a :func:`time.perf_counter` time) has passed."""
    return deadline is not None and time.perf_counter() >= deadline


def _finish(
    op: TransitionOperator,
    q: FloatArray,
    v: FloatArray,
    iters: IntArray,
    res: FloatArray,
    timed_out: bool,
) -> MDPSolution:
    bs = op.batch_shape
    s, a = op.n_states, op.n_actions
    return MDPSolution(
        q=q.reshape(*bs, s, a),
        values=v.reshape(*bs, s),
        policy=np.asarray(q.argmax(axis=-1), dtype=np.int64).reshape(*bs, s),
        iterations=iters.reshape(bs) if bs else iters.reshape(()),
        residual=res.reshape(bs) if bs else res.reshape(()),
        timed_out=timed_out,
    )


@dataclass(frozen=True)
class ValueIteration:
    """Synchronous value iteration, ``V <- max_a (R + gamma T V)``.

    Parameters
    ----------
    tolerance
        Stop a model when the max-norm change of ``V`` falls below this (paper: ``1e-3``).
    max_iterations
        Sweep cap (paper: 100).

    Notes
    -----
    The returned ``Q`` is the last sweep's ``R + gamma T V_prev``, as QMDP.jl returns it. Without
    a warm start the iteration starts from ``V = 0``, as the original code did.
    """

    tolerance: float = 1e-3
    max_iterations: int = 100

    def __post_init__(self) -> None:
        if not self.tolerance > 0:
            raise ValidationError("tolerance", f"must be > 0, got {self.tolerance}")
        if self.max_iterations < 1:
            raise ValidationError("max_iterations", f"must be >= 1, got {self.max_iterations}")

    def solve(
        self,
        transitions: TransitionOperator,
        rewards: ArrayLike,
        discount: float,
        previous: MDPSolution | None = None,
        deadline: float | None = None,
    ) -> MDPSolution:
        """Run value iteration; see :class:`MDPSolver` (the deadline is checked after every
        sweep)."""
        r, batch = _check(transitions, rewards, discount)
        s = transitions.n_states
        v = (
            np.zeros((batch, s))
            if previous is None
            else np.array(previous.values, dtype=np.float64).reshape(batch, s)
        )
        q_out = np.zeros_like(r)
        iters = np.zeros(batch, dtype=np.int64)
        res = np.full(batch, np.inf)
        work = _ShrinkingBatch(transitions, batch)
        timed_out = False
        for _ in range(self.max_iterations):
            m = work.members
            q = r[m] + discount * _expect(work.op, v[m])
            vn = q.max(axis=-1)
            delta = np.abs(vn - v[m]).max(axis=-1)
            live = work.live
            q_out[m[live]] = q[live]
            v[m[live]] = vn[live]
            res[m[live]] = delta[live]
            iters[m[live]] += 1
            if not work.retire(live & (delta < self.tolerance)):
                break
            if _expired(deadline):
                timed_out = True
                break
        return _finish(transitions, q_out, v, iters, res, timed_out)

    def converged(self, solution: MDPSolution) -> bool:
        """Whether every model's last sweep changed its values by less than ``tolerance``."""
        return bool(np.all(np.asarray(solution.residual) < self.tolerance))


@dataclass(frozen=True)
class PolicyIteration:
    """Howard's policy iteration with exact (dense linear solve) policy evaluation.

    Converges to the exact optimal ``Q`` of the model; warm-started from the previous policy
    it typically needs one or two evaluations after a one-sample model change. Each evaluation
    costs ``O(S**3)`` per model, so it suits models up to a few hundred states.

    Parameters
    ----------
    max_iterations
        Cap on improvement steps.
    improvement_tolerance
        An action replaces the current one only if it is better by more than this (relative to
        ``1 + |Q|``), which guards against cycling on floating-point ties.
    """

    max_iterations: int = 1000
    improvement_tolerance: float = 1e-10

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise ValidationError("max_iterations", f"must be >= 1, got {self.max_iterations}")

    def solve(
        self,
        transitions: TransitionOperator,
        rewards: ArrayLike,
        discount: float,
        previous: MDPSolution | None = None,
        deadline: float | None = None,
    ) -> MDPSolution:
        """Run policy iteration; see :class:`MDPSolver` (the deadline is checked before
        every evaluation after the first)."""
        r, batch = _check(transitions, rewards, discount)
        s = transitions.n_states
        if previous is None:
            pi = np.asarray(r.argmax(axis=-1), dtype=np.int64)
        else:
            pi = np.array(previous.policy, dtype=np.int64).reshape(batch, s)
        eye = np.eye(s)

        def evaluate(op: TransitionOperator, pol: IntArray, rew: FloatArray) -> FloatArray:
            n = pol.shape[0]
            p = op.policy_matrix(pol.reshape(*op.batch_shape, s)).reshape(n, s, s)
            r_pi = np.take_along_axis(rew, pol[..., None], axis=-1)[..., 0]
            return np.asarray(np.linalg.solve(eye - discount * p, r_pi[..., None])[..., 0])

        # Every model is evaluated once; afterwards only models whose policy changed are.
        work = _ShrinkingBatch(transitions, batch)
        v = evaluate(work.op, pi, r)
        q = r + discount * _expect(transitions, v)
        iters = np.ones(batch, dtype=np.int64)
        timed_out = False
        for _ in range(self.max_iterations - 1):
            m = work.members
            q_m, pi_m = q[m], pi[m]
            current = np.take_along_axis(q_m, pi_m[..., None], axis=-1)[..., 0]
            better = q_m.max(axis=-1) > current + self.improvement_tolerance * (
                1.0 + np.abs(current)
            )
            better &= work.live[:, None]
            pi[m] = np.where(better, np.asarray(q_m.argmax(axis=-1), dtype=np.int64), pi_m)
            if not work.retire(~better.any(axis=-1)):
                break
            if _expired(deadline):
                timed_out = True
                break
            m = work.members
            live = m[work.live]
            v_m = evaluate(work.op, pi[m], r[m])
            q_m = r[m] + discount * _expect(work.op, v_m)
            v[live] = v_m[work.live]
            q[live] = q_m[work.live]
            iters[live] += 1
        res = np.abs(q.max(axis=-1) - v).max(axis=-1)
        return _finish(transitions, q, v, iters, res, timed_out)

    def converged(self, solution: MDPSolution) -> bool:
        """Whether every model's policy became stable before ``max_iterations`` evaluations
        (and before the deadline)."""
        if solution.timed_out:
            return False
        return bool(np.all(np.asarray(solution.iterations) < self.max_iterations))


#: Above this many states the automatic choice switches from policy to value iteration.
AUTO_EXACT_MAX_STATES = 128


def default_mdp_solver(n_states: int) -> MDPSolver:
    """Exact policy iteration for small models, value iteration (paper tolerance) otherwise."""
    return PolicyIteration() if n_states <= AUTO_EXACT_MAX_STATES else ValueIteration()
