"""One user's agent, described as data, and the one function that builds it.

:class:`AgentSetup` holds everything that defines an αPOMDP agent except what differs per
user: the value functions (the reward *scheme* built from the family) and the random streams.
:func:`build_agent` turns a setup into an :class:`~apomdp.agent.agent.AlphaPOMDPAgent` for one
user or a batch; the simulator, the policy service, ``interact`` and the conductor all go
through it, so an option reaches every one of them the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from apomdp.agent.agent import AlphaPOMDPAgent, Planner
from apomdp.agent.schedule import ReplanSchedule
from apomdp.beliefs.bayes import PointBeliefSmoothing
from apomdp.beliefs.updaters import BeliefUpdater, ExactObservation, NoisyObservation
from apomdp.errors import ValidationError
from apomdp.learning.factored import check_parents
from apomdp.learning.learners import Learning, TransitionLearner
from apomdp.priors.population import PopulationPrior
from apomdp.problem.observation import FactoredObservationModel
from apomdp.problem.spaces import StateSpace
from apomdp.rewards.schemes import ModelShaping, RewardFamily, RewardScheme


@dataclass(frozen=True)
class Draws:
    """Whether a strategy draws random numbers when acting and when planning."""

    acting: bool
    planning: bool

    @property
    def any(self) -> bool:
        """Whether it draws at all (then the agent needs random streams)."""
        return self.acting or self.planning


def draws_of(family: RewardFamily, scheme: RewardScheme) -> Draws:
    """Whether a strategy draws at random: an action rule when acting, a stochastic planning
    model (posterior sampling) when planning; ``scheme`` is the family's scheme."""
    plans = isinstance(scheme, ModelShaping) and bool(scheme.stochastic)
    return Draws(family.action_rule() is not None, plans)


@dataclass(frozen=True, eq=False)
class AgentSetup:
    """What defines an agent, apart from the users' value functions and random streams.

    Parameters
    ----------
    space
        The factored state space.
    n_actions
        Number of actions.
    reward
        The reward family (SVR / ISVR / MSVR or an exploration strategy).
    planner
        The POMDP solver.
    schedule
        When to re-plan (``t_c``).
    discount
        ``gamma``.
    learning
        How ``T`` is learned (prior, forgetting, window, factored with its parents).
    smoothing
        The point belief of an exact observation.
    observation
        How the user is observed: ``None`` exactly (the paper), else a noisy sensor.
    """

    space: StateSpace
    n_actions: int
    reward: RewardFamily
    planner: Planner
    schedule: ReplanSchedule
    discount: float = 0.95
    learning: Learning = field(default_factory=Learning)
    smoothing: PointBeliefSmoothing = field(default_factory=PointBeliefSmoothing)
    observation: FactoredObservationModel | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.discount < 1.0:
            raise ValidationError("discount", f"must be in [0, 1), got {self.discount}")
        if self.observation is not None and self.observation.space != self.space:
            raise ValidationError("observation", "must be a model of the setup's state space")

    @property
    def n_states(self) -> int:
        """Number of flat states."""
        return self.space.n_states

    def updater(self) -> BeliefUpdater:
        """The belief updater: exact observation, or the sensor's ``Z[a, s', o]``."""
        if self.observation is None:
            return ExactObservation(self.n_states, self.smoothing)
        return NoisyObservation(self.observation.tensor(self.n_actions))

    def draws(self, scheme: RewardScheme) -> Draws:
        """Whether the strategy draws at random when acting and when planning (``scheme`` is
        the family's scheme for some users)."""
        return draws_of(self.reward, scheme)


def build_agent(
    setup: AgentSetup,
    scheme: RewardScheme,
    batch: int | None = None,
    rng: Sequence[np.random.Generator] | None = None,
    prior: PopulationPrior | None = None,
) -> AlphaPOMDPAgent:
    """The agent of ``setup`` for one user (``batch=None``) or a batch of ``batch`` users.

    Parameters
    ----------
    setup
        What defines the agent.
    scheme
        The reward scheme on the users' value functions (from ``setup.reward``), batch-shaped.
    batch
        ``None`` or the number of users.
    rng
        One generator per user, for strategies that draw (see :meth:`AgentSetup.draws`);
        ignored otherwise.
    prior
        A population prior the users start from (:mod:`apomdp.priors.population`;
        ``None``: the setup's learner). It must have been fit for the setup's learner (flat or
        factored with the same parents; no forgetting or window), on the same state and action
        counts, and replaces the learner's uniform pseudo-count with its own floor.

    Raises
    ------
    ValidationError
        If the strategy draws at random and no generators are given, or ``prior`` does not fit
        the setup.
    """
    draws = setup.draws(scheme)
    if draws.any and rng is None:
        raise ValidationError("rng", f"{setup.reward.name} draws at random: give its streams")
    return AlphaPOMDPAgent(
        setup.n_states,
        setup.n_actions,
        scheme,
        setup.planner,
        setup.schedule,
        setup.discount,
        updater=setup.updater(),
        learner=_learner(setup, batch, prior),
        batch=batch,
        action_rule=setup.reward.action_rule(),
        rng=rng if draws.any else None,
    )


def _learner(
    setup: AgentSetup, batch: int | None, prior: PopulationPrior | None
) -> TransitionLearner:
    """The setup's learner, or ``prior``'s (checked against the setup)."""
    if prior is None:
        return setup.learning.build(setup.n_states, setup.n_actions, batch, setup.space)
    learning = setup.learning
    if learning.forgetting != 1.0 or learning.window is not None:
        raise ValidationError("population_prior", "needs a learner without forgetting or a window")
    if prior.factored != learning.factored or (
        prior.layout is not None
        and (
            prior.layout.parents != check_parents(setup.space, learning.parents)
            or prior.layout.effects != learning.effects
        )
    ):
        raise ValidationError(
            "population_prior",
            "was fit for another learner (flat or factored, with the same parents and effects)",
        )
    if (prior.n_states, prior.n_actions) != (setup.n_states, setup.n_actions):
        raise ValidationError(
            "population_prior",
            f"was fit on {prior.n_states} states and {prior.n_actions} actions, the setup has "
            f"{setup.n_states} and {setup.n_actions}",
        )
    return prior.learner(batch)
