"""Checked option values become library objects: a :class:`Condition`, or a session's setup.

These are the only functions that read the option table's values (:mod:`apomdp.config.fields`);
the command line, experiment specs and the service all build through them, so an option means
the same everywhere. Errors name options by their table names; surfaces rename them.
"""

from __future__ import annotations

from apomdp.agent.agent import Planner
from apomdp.agent.setup import AgentSetup
from apomdp.config import registry
from apomdp.config.options import Options
from apomdp.errors import ValidationError
from apomdp.experiments.condition import Condition
from apomdp.learning.learners import Learning
from apomdp.rewards.schemes import RewardFamily
from apomdp.scenarios import Scenario
from apomdp.simulation.setup import agent_setup
from apomdp.simulation.users import UserModel


def reward_of(o: Options) -> RewardFamily:
    """The reward family of ``reward``, ``info_weight`` and ``params`` (``discount`` converts)."""
    return registry.reward_family(o["reward"], o["info_weight"], o.get("params"), o["discount"])


#: SARSOP's knobs in the option table -> the :class:`~apomdp.solvers.sarsop.SARSOPSolver` fields
#: they set.
SARSOP_FIELDS = {
    "precision": "precision",
    "timeout": "timeout",
    "max_trials": "max_iterations",
    "max_alpha_vectors": "max_alpha_vectors",
}


def planner_of(o: Options) -> Planner:
    """The solver of ``solver`` with its knobs."""
    if o["solver"] == "qmdp":
        mdp = registry.mdp_solver(o["mdp_solver"], o["vi_tolerance"], o["vi_max_iterations"])
        return registry.planner("qmdp", mdp, warm_start=o["warm_start"])
    sarsop = {field: o[knob] for knob, field in SARSOP_FIELDS.items()}
    return registry.planner(o["solver"], warm_start=o["warm_start"], **sarsop)


def learning_of(o: Options, scenario: Scenario) -> Learning:
    """The learner of ``prior``, ``forgetting``, ``forgetting_mode``, ``window``, ``factored``
    and ``effects`` (the scenario's ``[effects]``, which it must declare)."""
    effects = None
    if o.get("effects", False):
        if scenario.effects is None:
            raise ValidationError(
                "effects", f"scenario {scenario.name!r} declares no [effects] to assume"
            )
        effects = scenario.effects
    return Learning(
        prior=o["prior"],
        forgetting=o["forgetting"],
        forgetting_mode=o["forgetting_mode"],
        window=o["window"],
        factored=o["factored"],
        effects=effects,
    )


def users_of(o: Options, scenario: Scenario) -> UserModel:
    """The simulated users (a benchmark MDP's own dynamics take the default's place).

    A population's types are drawn from the condition's ``seed``; they are structured when the
    scenario declares its actions' ``effects``.
    """
    from apomdp.simulation.population import PopulationStructure

    if scenario.is_mdp and o["users"] != "deterministic":
        raise ValidationError(
            "users",
            f"scenario {scenario.name!r} has its own dynamics; only the default "
            "(deterministic) applies",
        )
    if o["support"] is not None and o["support"] > scenario.n_states:
        raise ValidationError("support", f"must be <= {scenario.n_states} (the states of "
                              f"{scenario.name!r})")  # fmt: skip
    return registry.users(
        o["users"],
        o["support"],
        o["concentration"],
        o["noise_share"],
        o["noise_support"],
        o["drift"],
        o["change_at"],
        types=o["types"],
        type_noise=o["type_noise"],
        population_seed=o["seed"],
        structure=PopulationStructure.of(scenario),
    )


def setup(o: Options, scenario: Scenario, planner: Planner | None = None) -> AgentSetup:
    """The agent setup (sessions): reward, solver, ``t_c``, ``gamma``, learner on ``scenario``.

    ``planner`` replaces the one the options name (a spec's unavailable solver).
    """
    return agent_setup(
        scenario,
        reward_of(o),
        planner if planner is not None else planner_of(o),
        registry.schedule(o["replan_every"]),
        o["discount"],
        learning_of(o, scenario),
        observation_accuracy=o.get("observation_accuracy", 1.0),
    )


def condition(o: Options, scenario: Scenario, planner: Planner | None = None) -> Condition:
    """The experimental condition of checked options (command line or spec) on ``scenario``.

    Raises
    ------
    ValidationError
        For combinations that need the scenario to judge (a fixed ``V(s)`` with ``t_V(s)``, a
        ``support`` above the state count, other users for a benchmark MDP), naming the option.
    """
    if o["value_period"] and not scenario.random_values:
        raise ValidationError(
            "value_period",
            f"scenario {scenario.name!r} has fixed value functions; t_V(s) needs random ones "
            "(use 0)",
        )
    s = setup(o, scenario, planner)
    return Condition(
        scenario=scenario,
        reward=s.reward,
        planner=s.planner,
        schedule=s.schedule,
        trials=o["trials"],
        iterations=o["iterations"],
        seed=o["seed"],
        users=users_of(o, scenario),
        discount=s.discount,
        value_period=o["value_period"],
        observation_accuracy=o["observation_accuracy"],
        learning=learning_of(o, scenario),
        population_prior=o["population_prior"],
        wave=o["wave"],
    )
