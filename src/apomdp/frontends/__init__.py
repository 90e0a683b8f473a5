"""The robot front-ends: a ROS 1 node (:mod:`~apomdp.frontends.ros1`, the original
``policy_calculator``'s service) and a person at a terminal (:mod:`~apomdp.frontends.interact`),
over one session in this process or of a running service (:mod:`~apomdp.frontends.ports`).
They hold no learning or planning logic.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.frontends.interact import (
        InteractSummary,
        ask_state,
        format_summary,
        level_of_answer,
        population_line,
        prompt_of,
        run,
    )
    from apomdp.frontends.ports import LocalPort, PortStatus, RemotePort, SessionPort
    from apomdp.frontends.ros1 import (
        ROSPY_HINT,
        NodeNames,
        PolicyNode,
        RospyMissing,
        decision_fields,
        load_rospy,
        model_fields,
        rospy_available,
        start_node,
    )

#: Where each public name lives (imported on first use).
_NAMES = {
    "InteractSummary": "apomdp.frontends.interact",
    "LocalPort": "apomdp.frontends.ports",
    "NodeNames": "apomdp.frontends.ros1",
    "PolicyNode": "apomdp.frontends.ros1",
    "PortStatus": "apomdp.frontends.ports",
    "ROSPY_HINT": "apomdp.frontends.ros1",
    "RemotePort": "apomdp.frontends.ports",
    "RospyMissing": "apomdp.frontends.ros1",
    "SessionPort": "apomdp.frontends.ports",
    "ask_state": "apomdp.frontends.interact",
    "decision_fields": "apomdp.frontends.ros1",
    "format_summary": "apomdp.frontends.interact",
    "level_of_answer": "apomdp.frontends.interact",
    "load_rospy": "apomdp.frontends.ros1",
    "model_fields": "apomdp.frontends.ros1",
    "population_line": "apomdp.frontends.interact",
    "prompt_of": "apomdp.frontends.interact",
    "rospy_available": "apomdp.frontends.ros1",
    "run": "apomdp.frontends.interact",
    "start_node": "apomdp.frontends.ros1",
}

__all__ = [
    "ROSPY_HINT",
    "InteractSummary",
    "LocalPort",
    "NodeNames",
    "PolicyNode",
    "PortStatus",
    "RemotePort",
    "RospyMissing",
    "SessionPort",
    "ask_state",
    "decision_fields",
    "format_summary",
    "level_of_answer",
    "load_rospy",
    "model_fields",
    "population_line",
    "prompt_of",
    "rospy_available",
    "run",
    "start_node",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
