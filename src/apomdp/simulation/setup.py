"""A scenario plus the loop's options become an :class:`~apomdp.agent.setup.AgentSetup`.

:func:`agent_setup` is the one place where a scenario fills in what the options leave open: a
factored learner without declared parents takes the scenario's ``[parents]``, and an
observation accuracy below 1 becomes the scenario's noisy sensor. Experiment conditions and
service sessions both build their agents' setups through it.
"""

from __future__ import annotations

from apomdp.agent.agent import Planner
from apomdp.agent.schedule import ReplanSchedule
from apomdp.agent.setup import AgentSetup
from apomdp.beliefs.bayes import PointBeliefSmoothing
from apomdp.errors import ValidationError
from apomdp.learning.learners import Learning
from apomdp.problem.observation import FactoredObservationModel
from apomdp.rewards.schemes import RewardFamily
from apomdp.scenarios import Scenario


def agent_setup(
    scenario: Scenario,
    reward: RewardFamily,
    planner: Planner,
    schedule: ReplanSchedule,
    discount: float = 0.95,
    learning: Learning | None = None,
    smoothing: PointBeliefSmoothing | None = None,
    observation_accuracy: float = 1.0,
) -> AgentSetup:
    """The agent setup of ``scenario`` with these options.

    Parameters
    ----------
    scenario
        Spaces (and the parents a factored learner defaults to).
    reward, planner, schedule, discount
        The reward family, the solver, ``t_c`` and ``gamma``.
    learning
        The learner (default: the paper's flat counts).
    smoothing
        The point belief of an exact observation (default: the original's).
    observation_accuracy
        Below 1, each state variable is read correctly with this probability
        (:class:`~apomdp.problem.observation.FactoredObservationModel`); 1 observes exactly.
    """
    if not 0.0 < observation_accuracy <= 1.0:
        raise ValidationError(
            "observation_accuracy", f"must be in (0, 1], got {observation_accuracy}"
        )
    learn = (learning or Learning()).with_default_parents(scenario.parents)
    sensor = (
        None
        if observation_accuracy == 1.0
        else FactoredObservationModel.from_accuracy(scenario.space, observation_accuracy)
    )
    return AgentSetup(
        scenario.space,
        scenario.n_actions,
        reward,
        planner,
        schedule,
        discount,
        learn,
        smoothing if smoothing is not None else PointBeliefSmoothing(),
        sensor,
    )
