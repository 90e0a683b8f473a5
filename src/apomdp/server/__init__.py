"""The robot side: a policy service for real or simulated users.

A robot reports its user's observed state and receives the next action, while the model learns
from every transition and re-plans, in the background or synchronously. The pieces, one job
each:

- :mod:`apomdp.server.config`: a session's configuration (the session knobs of the option
  table, checked);
- :mod:`apomdp.server.setup`: what a configuration resolves to (scenario, agent setup, value
  functions, seeds);
- :mod:`apomdp.server.session`: one live session (agent, lock, step log, background planner);
- :mod:`apomdp.server.service`: the session service (create, step, restore, delete);
- :mod:`apomdp.server.views`, :mod:`apomdp.server.errors`: what it reports and how it fails;
- :mod:`apomdp.server.store`: the SQLite write-ahead log that makes sessions survive restarts;
- :mod:`apomdp.recordings.sessions`: a stored session replayed into an MCAP recording
  (``apomdp export``);
- :mod:`apomdp.server.models` and :mod:`apomdp.server.app`: the FastAPI adapter
  (``apomdp serve``); :mod:`apomdp.server.docs`: its docs pages, served offline;
- :mod:`apomdp.server.conductor`: plays simulated users against a server (``apomdp conduct``);
- :mod:`apomdp.server.interact`: a person at a terminal plays the user (``apomdp interact``);
- :mod:`apomdp.server.ros1`: the ROS 1 node serving ``apomdp/get_action`` (``apomdp ros1``;
  its messages are generated into :mod:`apomdp.srv` and :mod:`apomdp.msg` from ``ros/``);
- :mod:`apomdp.client`: the HTTP client.

``python -m apomdp.server`` runs the server like ``apomdp serve``.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

#: Where each public name lives (imported on first use: importing a module of this package,
#: e.g. :mod:`apomdp.server.config`, loads no other).
_NAMES = {
    "LimitExceeded": "apomdp.server.errors",
    "NotFound": "apomdp.server.errors",
    "Unavailable": "apomdp.server.errors",
    "Conflict": "apomdp.server.errors",
    "SessionConfig": "apomdp.server.config",
    "SessionService": "apomdp.server.service",
    "SessionStatus": "apomdp.server.views",
    "StepResult": "apomdp.server.views",
    "Store": "apomdp.server.store",
    "StoreError": "apomdp.server.store",
    "default_db_path": "apomdp.server.store",
    "ValueTables": "apomdp.problem.values",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module 'apomdp.server' has no attribute {name!r}")
    return getattr(import_module(_NAMES[name]), name)
