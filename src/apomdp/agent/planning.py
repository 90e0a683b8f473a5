"""Planning in the αPOMDP loop: the planner protocol and one re-plan as a detachable task.

A :class:`Planner` (QMDP, SARSOP, ...) solves the current model and returns a
:class:`PlanResult`; a :class:`PlanTask` is everything one re-plan of an agent's snapshot needs,
as one object that pickles, so that a worker process can solve it. The agent
(:class:`~apomdp.agent.agent.AlphaPOMDPAgent`) solves through the same functions, so a task
solved elsewhere gives the plan the agent would have made.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.learning.learners import TransitionLearner
from apomdp.learning.streams import BatchRandom
from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.problem.transitions import TransitionOperator
from apomdp.rewards.schemes import ModelShaping, RewardScheme

FloatArray = NDArray[np.float64]


class PlanResult(Protocol):
    """What a planner returns: at least the policy (plus solver-specific diagnostics)."""

    @property
    def policy(self) -> AlphaVectorPolicy:
        """The new policy."""
        ...

    def info(self) -> dict[str, Any]:
        """The solve in JSON-ready form: at least ``solver``, ``stopped`` (a
        :data:`~apomdp.solvers.stopping.StopReason`) and ``seconds``."""
        ...


class Planner(Protocol):
    """A POMDP solver usable inside the loop (QMDP, SARSOP, ...)."""

    @property
    def name(self) -> str:
        """Registry name of the solver (``"qmdp"``, ``"sarsop"``)."""
        ...

    def plan(
        self,
        transitions: TransitionOperator,
        rewards: ArrayLike,
        discount: float,
        previous: Any = None,
        observations: FloatArray | None = None,
        belief: FloatArray | None = None,
    ) -> PlanResult:
        """Solve the current model, optionally warm-started from the previous result.

        ``observations`` is ``Z[a, s', o]`` (``None``: the state is observed exactly) and
        ``belief`` the current belief(s), which belief-tree solvers use as their root.
        """
        ...


def _reward_matrix(
    reward: RewardScheme, model: TransitionOperator, want: tuple[int, ...]
) -> FloatArray:
    """``reward``'s matrix on ``model``, checked to be of shape ``want``."""
    r = reward.matrix(model)
    if r.shape != want:
        raise ValidationError("reward", f"produced shape {r.shape}, expected {want}")
    return r


def _solve(
    planner: Planner,
    shaping: ModelShaping | None,
    model: TransitionOperator,
    rewards: FloatArray,
    discount: float,
    previous: PlanResult | None,
    observations: FloatArray | None,
    belief: FloatArray,
) -> PlanResult:
    """One solve of ``model`` (warm-started from ``previous`` unless the scheme starts cold)."""
    if shaping is not None and shaping.cold_start:
        previous = None
    if observations is None:
        return planner.plan(model, rewards, discount, previous)
    return planner.plan(model, rewards, discount, previous, observations, belief)


@dataclass(frozen=True, eq=False)
class PlanTask:
    """Everything one re-plan of a snapshot needs (:meth:`AlphaPOMDPAgent.plan_task`).

    It pickles (learners, reward schemes, planners and random streams do), so a worker process
    can solve it: :meth:`run` is what :meth:`AlphaPOMDPAgent.plan_from` does.

    Attributes
    ----------
    counts, rewards, previous
        The snapshot: a copy of the learner, the rewards (``None`` after pickling: recomputed
        from the counts) and the plan to warm-start from.
    reward
        The reward scheme (a :class:`~apomdp.rewards.schemes.ModelShaping` one plans on its own
        model, drawn here from ``rng`` if it is stochastic).
    planner, discount
        The solver and ``gamma``.
    observations, belief
        The updater's ``Z[a, s', o]`` (``None``: exact observation) and the belief.
    rng
        The random streams drawn from (the agent's, or a detached copy).
    shape
        The shape of a reward matrix, ``(*batch, S, A)``.
    """

    counts: TransitionLearner
    rewards: FloatArray | None
    previous: PlanResult | None
    reward: RewardScheme
    planner: Planner
    discount: float
    observations: FloatArray | None
    belief: FloatArray
    rng: BatchRandom | None
    shape: tuple[int, ...]

    def __reduce__(self) -> tuple[Any, ...]:
        # Pickled without the rewards: they are the scheme's matrix on the counts (or, for a
        # scheme with its own model, not used), recomputed by ``run`` at the other end.
        values = [getattr(self, f.name) for f in fields(self)]
        values[1] = None
        return (PlanTask, tuple(values))

    def run(self) -> PlanResult:
        """Solve the snapshot (drawing from :attr:`rng` if the scheme plans on a sample)."""
        shaping = self.reward if isinstance(self.reward, ModelShaping) else None
        model: TransitionOperator = self.counts
        rewards = self.rewards
        if shaping is not None:
            model = shaping.planning_model(self.counts, self.discount, self.rng)
            rewards = _reward_matrix(self.reward, model, self.shape)
        elif rewards is None:  # unpickled (the same bits as the agent's own)
            rewards = _reward_matrix(self.reward, model, self.shape)
        return _solve(
            self.planner,
            shaping,
            model,
            rewards,
            self.discount,
            self.previous,
            self.observations,
            self.belief,
        )
