"""The simulator: simulated users, and the episode loop that plays agents against them.

User models draw a batch of users per condition (:mod:`~apomdp.simulation.users`; one user's
dynamics in :mod:`~apomdp.simulation.user_dynamics`; users drawn from a population of types in
:mod:`~apomdp.simulation.population`); :func:`~apomdp.simulation.episode.run_episodes` is the
loop of the paper's simulated evaluation, :mod:`~apomdp.simulation.pomdp_rollout` evaluates a
policy on a known POMDP, and :mod:`~apomdp.simulation.setup` builds a condition's agent.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.simulation.episode import EpisodeBatch, run_episodes
    from apomdp.simulation.pomdp_rollout import RolloutResult, evaluate_policy
    from apomdp.simulation.population import PopulationStructure, PopulationUsers
    from apomdp.simulation.setup import agent_setup
    from apomdp.simulation.user_dynamics import (
        ChangingUser,
        DeterministicUser,
        SimulatedUser,
        SparseUser,
        StochasticUser,
    )
    from apomdp.simulation.users import (
        ChangingUsers,
        DeterministicUsers,
        NoisyUsers,
        ScenarioUsers,
        StochasticUsers,
        UserModel,
    )

#: Where each public name lives (imported on first use).
_NAMES = {
    "ChangingUser": "apomdp.simulation.user_dynamics",
    "ChangingUsers": "apomdp.simulation.users",
    "DeterministicUser": "apomdp.simulation.user_dynamics",
    "DeterministicUsers": "apomdp.simulation.users",
    "EpisodeBatch": "apomdp.simulation.episode",
    "NoisyUsers": "apomdp.simulation.users",
    "PopulationStructure": "apomdp.simulation.population",
    "PopulationUsers": "apomdp.simulation.population",
    "RolloutResult": "apomdp.simulation.pomdp_rollout",
    "ScenarioUsers": "apomdp.simulation.users",
    "SimulatedUser": "apomdp.simulation.user_dynamics",
    "SparseUser": "apomdp.simulation.user_dynamics",
    "StochasticUser": "apomdp.simulation.user_dynamics",
    "StochasticUsers": "apomdp.simulation.users",
    "UserModel": "apomdp.simulation.users",
    "agent_setup": "apomdp.simulation.setup",
    "evaluate_policy": "apomdp.simulation.pomdp_rollout",
    "run_episodes": "apomdp.simulation.episode",
}

__all__ = [
    "ChangingUser",
    "ChangingUsers",
    "DeterministicUser",
    "DeterministicUsers",
    "EpisodeBatch",
    "NoisyUsers",
    "PopulationStructure",
    "PopulationUsers",
    "RolloutResult",
    "ScenarioUsers",
    "SimulatedUser",
    "SparseUser",
    "StochasticUser",
    "StochasticUsers",
    "UserModel",
    "agent_setup",
    "evaluate_policy",
    "run_episodes",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
