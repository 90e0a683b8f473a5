"""The protocols the agent plans and acts through: reward schemes, their families, hooks.

- :class:`RewardScheme`: a transition model in, a reward matrix ``R[..., s, a]`` out (SVR,
  ISVR, MSVR, a known ``R``, or an exploration strategy's reward);
- :class:`RewardFamily`: the recipe the experiment runner and the service hold, which builds a
  scheme for a batch of users' value functions (or a benchmark's known reward);
- :class:`ActionRule`: overrides the policy's greedy action (epsilon-greedy);
- :class:`ModelShaping`: a scheme that plans on a model of its own (R-MAX's optimistic model,
  a posterior sample, the oracle's truth) instead of the learned one.

Implementations live in :mod:`apomdp.rewards.state_value`, :mod:`apomdp.exploration.schemes`,
:mod:`apomdp.exploration.optimistic` and :mod:`apomdp.exploration.strategies`; they all import
this module, never each other in a cycle.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.learning.streams import BatchRandom
from apomdp.problem.transitions import TransitionOperator

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@runtime_checkable
class RewardScheme(Protocol):
    """Anything that turns a transition model into a reward matrix ``R[..., s, a]``."""

    def matrix(self, transitions: TransitionOperator) -> FloatArray:
        """Rewards for every state-action pair, shape ``batch + (S, A)``."""
        ...


@runtime_checkable
class ActionRule(Protocol):
    """Overrides the policy's (greedy) action, e.g. to explore at random."""

    def choose(self, greedy: IntArray, n_actions: int, rng: BatchRandom) -> IntArray:
        """The actions to take, given the greedy ones (shape ``batch``)."""
        ...


@runtime_checkable
class ModelShaping(Protocol):
    """A reward scheme that plans on a model of its own instead of the learned counts.

    Attributes
    ----------
    stochastic
        True if :meth:`planning_model` draws at random (then it is called only at re-plans).
    cold_start
        True if plans must start from scratch (then a plan is a function of the model and
        the rewards only, and the agent skips re-plans when neither changed).
    """

    @property
    def stochastic(self) -> bool:
        """Whether the planning model is random."""
        ...

    @property
    def cold_start(self) -> bool:
        """Whether plans start from scratch."""
        ...

    def planning_model(
        self, learned: TransitionOperator, discount: float, rng: BatchRandom | None
    ) -> TransitionOperator:
        """The model to plan (and compute rewards) on, from the learned one."""
        ...


class RewardFamily(Protocol):
    """A recipe for a reward scheme per batch of users, plus how it explores.

    :class:`~apomdp.rewards.state_value.StateValueFamily` (the paper's SVR / ISVR / MSVR) and the
    families of :mod:`apomdp.exploration.strategies` implement it; the experiment runner only uses
    this interface.
    """

    @property
    def name(self) -> str:
        """Label (the registry name)."""
        ...

    @property
    def n_functions(self) -> int:
        """``K`` random value functions per trial."""
        ...

    @property
    def info_weight(self) -> float:
        """Weight of the paper's entropy term (0 when the scheme has none)."""
        ...

    def build(self, values: ArrayLike, weights: ArrayLike) -> RewardScheme:
        """The scheme for value functions ``batch + (K, S)`` and weights ``batch + (K,)``."""
        ...

    def build_fixed(self, rewards: ArrayLike) -> RewardScheme:
        """The scheme for a known reward ``R[..., s, a]`` (benchmark MDPs)."""
        ...

    def params(self) -> dict[str, Any]:
        """Knob values as plain data (recorded with the results)."""
        ...

    def action_rule(self) -> ActionRule | None:
        """An acting rule consulted on every action (``None``: greedy)."""
        ...

    @property
    def needs_true_model(self) -> bool:
        """True if the scheme plans on the simulated user's true dynamics (the oracle)."""
        ...
