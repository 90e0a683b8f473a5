"""What a SARSOP solve returns: the root's bounds over time, the result, an agent's plan."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.solvers.mdp import MDPSolution
from apomdp.solvers.sarsop.state import FloatArray
from apomdp.solvers.stopping import STOP_REASONS, StopReason

__all__ = ["STOP_REASONS", "BoundsRecord", "SARSOPPlan", "SARSOPResult", "StopReason"]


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
        Whether the target precision was reached (``stopped == "converged"``).
    stopped
        Why the solve stopped:

        - ``"converged"``: the gap at the initial belief is within the precision;
        - ``"stalled"``: the gap stopped shrinking: it shrank by no more than the solver's
          ``stall_tolerance`` (relative to itself) over ``stall_iterations`` sampling trials
          (SARSOP) or rounds (PBVI);
        - ``"timeout"``: the time limit was reached;
        - ``"max_iterations"``: the cap on trials (rounds) was reached;
        - ``"max_alpha_vectors"``: the lower bound holds ``max_alpha_vectors`` after pruning.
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
    stopped: StopReason

    @property
    def gap(self) -> float:
        """``upper - lower`` at the root."""
        return self.upper - self.lower

    def info(self) -> dict[str, Any]:
        """The solve in JSON-ready form: why it stopped, the root's bounds, its size and time."""
        return {
            "stopped": self.stopped,
            "lower": self.lower,
            "upper": self.upper,
            "gap": self.gap,
            "seconds": self.seconds,
            "iterations": self.iterations,
            "backups": self.backups,
            "alpha_vectors": self.policy.n_vectors,
            "beliefs": int(self.beliefs.shape[0]),
        }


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
        On the shortcut: the optimal value at the root belief(s) (lower = upper bound after
        policy iteration; their midpoint after value iteration).
    seconds
        Wall time of the shortcut.
    gap
        On the shortcut by value iteration (above
        :data:`~apomdp.solvers.sarsop.bounds.EXACT_MDP_MAX_STATES` states): the width of the
        bounds around ``value``, ``2 gamma residual / (1 - gamma)`` of its last sweep
        (``None``: exact policy iteration, a width of 0).
    """

    results: tuple[SARSOPResult, ...]
    batched: bool
    mdp: MDPSolution | None = None
    value: FloatArray | None = None
    seconds: float = 0.0
    gap: FloatArray | None = None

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

    def info(self) -> dict[str, Any]:
        """The plan in JSON-ready form (``solver``, ``stopped``, ``seconds``, ...).

        On the fully observable shortcut the bounds meet (``lower == upper``) after exact
        policy iteration, and are ``gap`` apart after value iteration (``mdp_solver`` says
        which; ``stopped == "timeout"`` if the time limit stopped it). Otherwise each
        key holds the value of :meth:`SARSOPResult.info`; for a batched agent, a list with one
        value per model (``seconds`` is their sum).
        """
        if self.mdp is not None:
            value = np.asarray(self.value, dtype=np.float64)
            half = 0.0 if self.gap is None else np.asarray(self.gap, dtype=np.float64) / 2

            def bound(x: FloatArray) -> Any:
                return x.tolist() if self.batched else float(x)

            return {
                "solver": "sarsop",
                "stopped": "timeout" if self.mdp.timed_out else "converged",
                "exact_mdp": True,
                "mdp_solver": "policy_iteration" if self.gap is None else "value_iteration",
                "lower": bound(value - half),
                "upper": bound(value + half),
                "seconds": self.seconds,
            }
        infos = [r.info() for r in self.results]
        out: dict[str, Any] = {"solver": "sarsop", "exact_mdp": False}
        for key in infos[0]:
            out[key] = [i[key] for i in infos] if self.batched else infos[0][key]
        if self.batched:
            out["seconds"] = float(sum(i["seconds"] for i in infos))
        return out
