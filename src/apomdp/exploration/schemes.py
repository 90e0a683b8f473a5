"""Exploration strategies beyond the paper, as reward schemes with small hooks.

SVR (Eq. 8) is potential-based shaping: ``sum_t gamma^t (V(s_{t+1}) - V(s_t))`` telescopes, so
``Q_SVR(s, a) = (1 - gamma) Q_{r=V(s')}(s, a) - V(s)`` and SVR's optimal policy is that of the
reward ``V(s')``. A bonus ``b`` added to the SVR reward is therefore worth ``b / (1 - gamma)``
in *V units* (points of ``V``): ISVR's one-bit entropy bonus is worth 20 points of ``V`` at
``gamma = 0.95``. Every knob below that has a size is given in V units, and converted with
:func:`reward_units` (``x_reward = x_V * (1 - gamma)``).

The strategies (registry names in brackets):

- count bonuses [``mbie-eb``, ``beb``]: SVR + ``beta / sqrt(n)`` (MBIE-EB, Strehl & Littman
  2008) or ``beta / (1 + n)`` (BEB, Kolter & Ng 2009), ``n = n(s, a)`` the visits of the pair;
- information gain [``isvr-ig``]: SVR + weight * the Dirichlet expected information gain of one
  more sample of the pair (it vanishes with data, unlike ISVR's entropy of the mean row, which
  tends to the outcome entropy of a random reaction and never does: the "noisy TV" trap);
- R-MAX [``rmax``] (Brafman & Tennenholtz 2002): a pair visited fewer than ``m`` times is
  *unknown* and worth the most any pair can be worth (:class:`RMaxReward`), known pairs use
  the empirical model;
- posterior sampling [``psrl``] (Strens 2000; Osband, Russo & Van Roy 2013): at each re-plan,
  draw ``T`` from the Dirichlet posterior and plan SVR on the sample;
- epsilon-greedy [``egreedy``]: SVR, and with probability ``epsilon`` a uniformly random action;
- the oracle [``oracle``]: SVR (equivalently reward ``V(s')``) on the simulated user's *true*
  dynamics, re-planned only when they or ``V`` change — the yardstick for regret.

This module holds the schemes that act or plan at random or on the truth (epsilon-greedy,
posterior sampling, the oracle) and the V-unit conversions; R-MAX is in
:mod:`apomdp.exploration.optimistic`, the count and information bonuses in
:mod:`apomdp.rewards.bonuses`, and the families the registry builds (one per strategy name) in
:mod:`apomdp.exploration.strategies`.

Hooks used by :class:`~apomdp.agent.agent.AlphaPOMDPAgent` (protocols of
:mod:`apomdp.rewards.schemes`): a reward scheme that also implements ``ModelShaping`` plans on a
model of its own instead of the learned counts; an ``ActionRule`` may override the policy's
action. Randomness comes from :class:`~apomdp.learning.streams.BatchRandom`, one generator per user
of a batch, so a user's draws never depend on its batch mates.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.learning.learners import PosteriorSampling
from apomdp.learning.streams import BatchRandom
from apomdp.problem.transitions import TransitionOperator
from apomdp.rewards.schemes import RewardScheme

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def reward_units(v_units: float, discount: float) -> float:
    """A bonus in V units as an SVR reward: ``v_units * (1 - discount)``."""
    return float(v_units) * (1.0 - float(discount))


def v_units(reward: float, discount: float) -> float:
    """An SVR reward as V units: ``reward / (1 - discount)``."""
    return float(reward) / (1.0 - float(discount))


@dataclass(frozen=True)
class EpsilonGreedy:
    """With probability ``epsilon`` a uniformly random action, otherwise the greedy one.

    Every user draws exactly two uniforms per action (whether it explores or not).
    """

    epsilon: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.epsilon) and 0.0 <= self.epsilon <= 1.0):
            raise ValidationError("epsilon", f"must be in [0, 1], got {self.epsilon!r}")

    def choose(self, greedy: IntArray, n_actions: int, rng: BatchRandom) -> IntArray:
        """Mix the greedy actions with uniform random ones."""
        g = np.asarray(greedy, dtype=np.int64)
        u = rng.uniforms(2)
        if g.ndim == 0:
            u = u[0]
            explore, pick = bool(u[0] < self.epsilon), int(u[1] * n_actions)
            return np.asarray(min(pick, n_actions - 1) if explore else int(g), dtype=np.int64)
        if u.shape[0] != g.shape[0]:
            raise ValidationError("rng", f"has {u.shape[0]} streams for {g.shape[0]} users")
        random_action = np.minimum((u[:, 1] * n_actions).astype(np.int64), n_actions - 1)
        return np.asarray(np.where(u[:, 0] < self.epsilon, random_action, g), dtype=np.int64)


@dataclass(frozen=True, eq=False)
class PosteriorSamplingReward:
    """PSRL: plan the base reward on a model drawn from the posterior at every re-plan.

    Each row ``(s, a)`` is drawn from ``Dir(pseudo_count + N[a, s, .])`` (flat counts) or each
    factor row likewise (factored learners), user ``b`` from its own stream.

    Parameters
    ----------
    base
        SVR or a known reward.
    pseudo_count
        Prior pseudo-count per cell of the sampling posterior (``> 0``).
    """

    base: RewardScheme
    pseudo_count: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.pseudo_count) and self.pseudo_count > 0):
            raise ValidationError("pseudo_count", f"must be > 0, got {self.pseudo_count!r}")

    stochastic = True
    cold_start = False

    def planning_model(
        self, learned: TransitionOperator, discount: float, rng: BatchRandom | None
    ) -> TransitionOperator:
        """A posterior sample of the learned model."""
        if rng is None:
            raise ValidationError("rng", "psrl needs random generators (one per user)")
        if not isinstance(learned, PosteriorSampling):
            raise ValidationError("reward", "psrl needs a learned model with a posterior")
        return learned.posterior_sample(self.pseudo_count, rng.generators)

    def matrix(self, transitions: TransitionOperator) -> FloatArray:
        """The base reward on the given (sampled) model."""
        return self.base.matrix(transitions)


@dataclass(frozen=True, eq=False)
class TrueModelReward:
    """The oracle: the base reward planned on the simulated user's true dynamics.

    Parameters
    ----------
    base
        SVR (equivalent to the reward ``V(s')``) or a known reward.
    truth
        Returns the current true model of the batch; it must return the *same* object while
        the dynamics are unchanged (re-plans are skipped then). Bound by the simulation.
    """

    base: RewardScheme
    truth: Callable[[], TransitionOperator] | None = None

    stochastic = False
    cold_start = True

    def with_truth(self, truth: Callable[[], TransitionOperator]) -> TrueModelReward:
        """The same scheme bound to a source of true models."""
        return replace(self, truth=truth)

    def planning_model(
        self, learned: TransitionOperator, discount: float, rng: BatchRandom | None
    ) -> TransitionOperator:
        """The true model."""
        if self.truth is None:
            raise ValidationError("reward", "the oracle needs the simulated user's dynamics")
        model = self.truth()
        if model.n_states != learned.n_states or model.batch_shape != learned.batch_shape:
            raise ValidationError("truth", "the true model does not match the agent's shape")
        return model

    def matrix(self, transitions: TransitionOperator) -> FloatArray:
        """The base reward on the given model."""
        return self.base.matrix(transitions)
