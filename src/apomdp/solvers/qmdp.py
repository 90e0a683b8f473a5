"""QMDP (Littman, Cassandra & Kaelbling 1995): alpha vectors from the underlying MDP's ``Q``.

``V(b) = max_a sum_s b(s) Q(s, a)``: each column of the MDP's ``Q`` is one alpha vector. It
ignores the value of information about the state, so it upper-bounds the POMDP's optimal value.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.problem.model import TabularPOMDP
from apomdp.problem.sparse_model import SparsePOMDP
from apomdp.problem.transitions import TransitionOperator
from apomdp.solvers.mdp import MDPSolution, MDPSolver, PolicyIteration, default_mdp_solver
from apomdp.solvers.stopping import StopReason, check_time_limit


@dataclass(frozen=True, eq=False)
class QMDPResult:
    """A QMDP policy with its diagnostics.

    Attributes
    ----------
    policy
        The alpha-vector policy (vector ``a`` belongs to action ``a``).
    mdp
        The underlying MDP solution (reusable as a warm start).
    seconds
        Wall time of the solve.
    stopped
        ``"converged"`` when the MDP solver met its criterion for every model,
        ``"max_iterations"`` when its iteration cap stopped it, ``"timeout"`` when the time
        limit did.
    """

    policy: AlphaVectorPolicy
    mdp: MDPSolution
    seconds: float
    stopped: StopReason = "converged"

    def info(self) -> dict[str, Any]:
        """The solve in JSON-ready form: ``solver``, ``stopped``, ``seconds``, the MDP solver's
        ``iterations`` and Bellman ``residual`` (the largest over a batch's models)."""
        return {
            "solver": "qmdp",
            "stopped": self.stopped,
            "seconds": self.seconds,
            "iterations": int(np.max(self.mdp.iterations)),
            "residual": float(np.max(self.mdp.residual)),
        }


@dataclass(frozen=True)
class QMDPSolver:
    """QMDP on top of an MDP solver.

    Parameters
    ----------
    mdp_solver
        How the underlying MDP is solved. ``None`` chooses automatically: exact policy
        iteration up to 128 states, otherwise value iteration with the paper's tolerance
        (``1e-3``) and sweep cap (100). Pass ``ValueIteration()`` for the original's behaviour.
    warm_start
        Start from the previous solution when one is given (the αPOMDP loop re-solves a model
        that changed by one sample).
    time_limit
        Stop a solve after this many seconds (``None``: never), with the MDP solver's last
        iterate (``stopped == "timeout"``). A service sets it so that no solve outlasts its
        budget; a solve that ends in time is the same with or without it.
    """

    mdp_solver: MDPSolver | None = None
    warm_start: bool = True
    time_limit: float | None = field(default=None, metadata={"recorded": "non-default"})

    def __post_init__(self) -> None:
        check_time_limit(self.time_limit)

    @property
    def name(self) -> str:
        """Registry name: ``"qmdp"``."""
        return "qmdp"

    def memory_bytes(
        self, n_states: int, n_actions: int, n_observations: int | None, batch: int
    ) -> int:
        """Bytes a plan of ``batch`` models needs: ``Q``, the policy's vectors and the MDP
        solver's work arrays (policy iteration's ``S x S`` policy matrices, when it is used)."""
        sa = n_states * n_actions
        work = 6 * sa
        if isinstance(self._mdp(n_states), PolicyIteration):
            work += 3 * n_states * n_states
        return batch * work * 8

    def _mdp(self, n_states: int) -> MDPSolver:
        return self.mdp_solver if self.mdp_solver is not None else default_mdp_solver(n_states)

    def plan(
        self,
        transitions: TransitionOperator,
        rewards: ArrayLike,
        discount: float,
        previous: QMDPResult | None = None,
        observations: NDArray[np.float64] | None = None,
        belief: NDArray[np.float64] | None = None,
    ) -> QMDPResult:
        """Solve for a (batch of) transition model(s) and reward matrices.

        Parameters
        ----------
        transitions
            Any transition operator, batched or not.
        rewards
            ``R[..., s, a]`` matching the operator's batch shape.
        discount
            ``gamma < 1``.
        previous
            A previous result to warm-start from (ignored if ``warm_start`` is false).
        observations, belief
            Ignored: QMDP plans as if the state were observed next step.
        """
        t0 = time.perf_counter()
        warm = previous.mdp if (previous is not None and self.warm_start) else None
        mdp = self._mdp(transitions.n_states)
        if self.time_limit is None:  # (an MDP solver of one's own need not take a deadline)
            sol = mdp.solve(transitions, rewards, discount, previous=warm)
        else:
            deadline = t0 + self.time_limit
            sol = mdp.solve(transitions, rewards, discount, previous=warm, deadline=deadline)
        stopped: StopReason = "converged" if mdp.converged(sol) else "max_iterations"
        if getattr(sol, "timed_out", False):
            stopped = "timeout"
        return QMDPResult(AlphaVectorPolicy.from_q(sol.q), sol, time.perf_counter() - t0, stopped)

    def solve(
        self, model: TabularPOMDP | SparsePOMDP, previous: QMDPResult | None = None
    ) -> QMDPResult:
        """Solve a :class:`~apomdp.problem.model.TabularPOMDP` or a
        :class:`~apomdp.problem.sparse_model.SparsePOMDP` (its observations are ignored)."""
        return self.plan(model.operator, model.rewards, model.discount, previous)
