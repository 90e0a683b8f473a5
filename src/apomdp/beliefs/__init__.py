"""Beliefs: how observations become the belief a policy acts on.

The Bayes filter and the original's smoothed point belief (:mod:`~apomdp.beliefs.bayes`), and
the belief updaters of the agent's loop (:mod:`~apomdp.beliefs.updaters`): the paper's exact
observation, or a noisy sensor's exact posterior with learning from expected counts.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.beliefs.bayes import PointBeliefSmoothing, update
    from apomdp.beliefs.updaters import (
        BeliefStep,
        BeliefUpdater,
        ExactObservation,
        NoisyObservation,
        Samples,
    )

#: Where each public name lives (imported on first use).
_NAMES = {
    "BeliefStep": "apomdp.beliefs.updaters",
    "BeliefUpdater": "apomdp.beliefs.updaters",
    "ExactObservation": "apomdp.beliefs.updaters",
    "NoisyObservation": "apomdp.beliefs.updaters",
    "PointBeliefSmoothing": "apomdp.beliefs.bayes",
    "Samples": "apomdp.beliefs.updaters",
    "update": "apomdp.beliefs.bayes",
}

__all__ = [
    "BeliefStep",
    "BeliefUpdater",
    "ExactObservation",
    "NoisyObservation",
    "PointBeliefSmoothing",
    "Samples",
    "update",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
