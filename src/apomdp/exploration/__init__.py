"""Exploration strategies beyond the paper's entropy bonus.

The strategy families of the registry (:mod:`~apomdp.exploration.strategies`: R-MAX, MBIE-EB,
BEB, posterior sampling, the Dirichlet information gain, epsilon-greedy, the oracle), R-MAX's
optimistic model (:mod:`~apomdp.exploration.optimistic`), and the action rule and planning
models they use (:mod:`~apomdp.exploration.schemes`), with the conversion between reward units
and V units.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.exploration.optimistic import OptimisticModel, RMaxReward
    from apomdp.exploration.schemes import (
        EpsilonGreedy,
        PosteriorSamplingReward,
        TrueModelReward,
        reward_units,
        v_units,
    )
    from apomdp.exploration.strategies import (
        CountBonusFamily,
        EpsilonGreedyFamily,
        ExplorationFamily,
        InformationGainFamily,
        OracleFamily,
        PosteriorSamplingFamily,
        RMaxFamily,
    )

#: Where each public name lives (imported on first use).
_NAMES = {
    "CountBonusFamily": "apomdp.exploration.strategies",
    "EpsilonGreedy": "apomdp.exploration.schemes",
    "EpsilonGreedyFamily": "apomdp.exploration.strategies",
    "ExplorationFamily": "apomdp.exploration.strategies",
    "InformationGainFamily": "apomdp.exploration.strategies",
    "OptimisticModel": "apomdp.exploration.optimistic",
    "OracleFamily": "apomdp.exploration.strategies",
    "PosteriorSamplingFamily": "apomdp.exploration.strategies",
    "PosteriorSamplingReward": "apomdp.exploration.schemes",
    "RMaxFamily": "apomdp.exploration.strategies",
    "RMaxReward": "apomdp.exploration.optimistic",
    "TrueModelReward": "apomdp.exploration.schemes",
    "reward_units": "apomdp.exploration.schemes",
    "v_units": "apomdp.exploration.schemes",
}

__all__ = [
    "CountBonusFamily",
    "EpsilonGreedy",
    "EpsilonGreedyFamily",
    "ExplorationFamily",
    "InformationGainFamily",
    "OptimisticModel",
    "OracleFamily",
    "PosteriorSamplingFamily",
    "PosteriorSamplingReward",
    "RMaxFamily",
    "RMaxReward",
    "TrueModelReward",
    "reward_units",
    "v_units",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
