"""The agent: the paper's loop of acting, observing, learning and re-planning (Alg. 1).

:class:`~apomdp.agent.agent.AlphaPOMDPAgent` runs it for a batch of users at once
(``start``, ``act``, ``observe``); :mod:`~apomdp.agent.setup` builds one from its parts,
:mod:`~apomdp.agent.schedule` says when to re-plan (every ``t_c`` steps, never, growing),
:mod:`~apomdp.agent.planning` is the planner interface and its tasks,
:mod:`~apomdp.agent.checkpoint` an agent's state to resume from and
:mod:`~apomdp.agent.memory` what a batch of agents needs in memory.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.agent.agent import AlphaPOMDPAgent
    from apomdp.agent.checkpoint import AgentCheckpoint
    from apomdp.agent.memory import MemoryEstimate, agent_memory
    from apomdp.agent.planning import Planner, PlanResult, PlanTask
    from apomdp.agent.schedule import Every, Growing, Never, ReplanSchedule, from_period
    from apomdp.agent.setup import AgentSetup, Draws, build_agent

#: Where each public name lives (imported on first use).
_NAMES = {
    "AgentCheckpoint": "apomdp.agent.checkpoint",
    "AgentSetup": "apomdp.agent.setup",
    "AlphaPOMDPAgent": "apomdp.agent.agent",
    "Draws": "apomdp.agent.setup",
    "Every": "apomdp.agent.schedule",
    "Growing": "apomdp.agent.schedule",
    "MemoryEstimate": "apomdp.agent.memory",
    "Never": "apomdp.agent.schedule",
    "PlanResult": "apomdp.agent.planning",
    "PlanTask": "apomdp.agent.planning",
    "Planner": "apomdp.agent.planning",
    "ReplanSchedule": "apomdp.agent.schedule",
    "agent_memory": "apomdp.agent.memory",
    "build_agent": "apomdp.agent.setup",
    "from_period": "apomdp.agent.schedule",
}

__all__ = [
    "AgentCheckpoint",
    "AgentSetup",
    "AlphaPOMDPAgent",
    "Draws",
    "Every",
    "Growing",
    "MemoryEstimate",
    "Never",
    "PlanResult",
    "PlanTask",
    "Planner",
    "ReplanSchedule",
    "agent_memory",
    "build_agent",
    "from_period",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
