"""Clients of a running service: the Python HTTP client (:mod:`~apomdp.client.api`:
:class:`~apomdp.client.api.Client` and its errors) and the conductor that plays simulated
users against a service (:mod:`~apomdp.client.conductor`, ``apomdp conduct``).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.client.api import (
        Client,
        ClientError,
        ConnectionFailed,
        RequestRejected,
        ServerError,
        SessionNotFound,
        StepReply,
        Unauthorized,
    )
    from apomdp.client.conductor import (
        conduct,
        learning_fields,
        planner_fields,
        replan_period,
        reward_fields,
        run_trial,
        session_config,
    )

#: Where each public name lives (imported on first use).
_NAMES = {
    "Client": "apomdp.client.api",
    "ClientError": "apomdp.client.api",
    "ConnectionFailed": "apomdp.client.api",
    "RequestRejected": "apomdp.client.api",
    "ServerError": "apomdp.client.api",
    "SessionNotFound": "apomdp.client.api",
    "StepReply": "apomdp.client.api",
    "Unauthorized": "apomdp.client.api",
    "conduct": "apomdp.client.conductor",
    "learning_fields": "apomdp.client.conductor",
    "planner_fields": "apomdp.client.conductor",
    "replan_period": "apomdp.client.conductor",
    "reward_fields": "apomdp.client.conductor",
    "run_trial": "apomdp.client.conductor",
    "session_config": "apomdp.client.conductor",
}

__all__ = [
    "Client",
    "ClientError",
    "ConnectionFailed",
    "RequestRejected",
    "ServerError",
    "SessionNotFound",
    "StepReply",
    "Unauthorized",
    "conduct",
    "learning_fields",
    "planner_fields",
    "replan_period",
    "reward_fields",
    "run_trial",
    "session_config",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
