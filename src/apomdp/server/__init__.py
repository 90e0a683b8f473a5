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
- :mod:`apomdp.server.recording`: a stored session replayed into an MCAP recording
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

from apomdp.core.values import ValueTables
from apomdp.server.config import SessionConfig
from apomdp.server.errors import LimitExceeded, NotFound, Unavailable
from apomdp.server.service import SessionService
from apomdp.server.store import Store, StoreError, default_db_path
from apomdp.server.views import SessionStatus, StepResult

__all__ = [
    "LimitExceeded",
    "NotFound",
    "SessionConfig",
    "SessionService",
    "SessionStatus",
    "StepResult",
    "Store",
    "StoreError",
    "Unavailable",
    "ValueTables",
    "default_db_path",
]
