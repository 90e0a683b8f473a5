"""Scenarios: the problem definitions the simulator and the service both use.

A :class:`~apomdp.scenarios.scenario.Scenario` holds an interaction's state variables, actions
and value functions ``V(s)`` (or a benchmark MDP's reward and dynamics); the paper's and the
benchmark scenarios are built in (:mod:`~apomdp.scenarios.catalog`), others come from TOML
files (:mod:`~apomdp.scenarios.files`); :mod:`~apomdp.scenarios.draws` lays out the random
numbers of a trial or a session (random value functions, the strategies' stream).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.scenarios.catalog import (
        BUILTIN,
        FULL_EFFECTS,
        PAPER_ACTIONS,
        PAPER_VARIABLES,
        builtin,
        chain,
        full,
        real,
        reduced,
        riverswim,
        sixarms,
    )
    from apomdp.scenarios.draws import (
        RANDOM_VALUE_RANGE,
        draw_random_functions,
        draw_values,
        strategy_generator,
    )
    from apomdp.scenarios.files import (
        MAX_LEVELS,
        MAX_SCENARIO_ACTIONS,
        MAX_SCENARIO_STATES,
        load_scenario,
        scenario_from_mapping,
    )
    from apomdp.scenarios.scenario import Scenario, check_effects

#: Where each public name lives (imported on first use).
_NAMES = {
    "RANDOM_VALUE_RANGE": "apomdp.scenarios.draws",
    "MAX_LEVELS": "apomdp.scenarios.files",
    "MAX_SCENARIO_ACTIONS": "apomdp.scenarios.files",
    "MAX_SCENARIO_STATES": "apomdp.scenarios.files",
    "FULL_EFFECTS": "apomdp.scenarios.catalog",
    "PAPER_ACTIONS": "apomdp.scenarios.catalog",
    "PAPER_VARIABLES": "apomdp.scenarios.catalog",
    "BUILTIN": "apomdp.scenarios.catalog",
    "Scenario": "apomdp.scenarios.scenario",
    "builtin": "apomdp.scenarios.catalog",
    "chain": "apomdp.scenarios.catalog",
    "check_effects": "apomdp.scenarios.scenario",
    "draw_random_functions": "apomdp.scenarios.draws",
    "draw_values": "apomdp.scenarios.draws",
    "full": "apomdp.scenarios.catalog",
    "load_scenario": "apomdp.scenarios.files",
    "real": "apomdp.scenarios.catalog",
    "reduced": "apomdp.scenarios.catalog",
    "riverswim": "apomdp.scenarios.catalog",
    "scenario_from_mapping": "apomdp.scenarios.files",
    "sixarms": "apomdp.scenarios.catalog",
    "strategy_generator": "apomdp.scenarios.draws",
}

__all__ = [
    "BUILTIN",
    "FULL_EFFECTS",
    "MAX_LEVELS",
    "MAX_SCENARIO_ACTIONS",
    "MAX_SCENARIO_STATES",
    "PAPER_ACTIONS",
    "PAPER_VARIABLES",
    "RANDOM_VALUE_RANGE",
    "Scenario",
    "builtin",
    "chain",
    "check_effects",
    "draw_random_functions",
    "draw_values",
    "full",
    "load_scenario",
    "real",
    "reduced",
    "riverswim",
    "scenario_from_mapping",
    "sixarms",
    "strategy_generator",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
