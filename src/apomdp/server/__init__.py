"""The robot side: a policy service for real or simulated users (project issue 5).

A robot reports its user's observed state and receives the next action, while the model learns
from every transition and re-plans, in the background or synchronously. The pieces:

- :mod:`apomdp.server.sessions`: the session service, pure Python (no HTTP);
- :mod:`apomdp.server.store`: the SQLite write-ahead log that makes sessions survive restarts;
- :mod:`apomdp.server.app`: the FastAPI adapter (``apomdp serve``);
- :mod:`apomdp.server.conductor`: plays simulated users against a server (``apomdp conduct``);
- :mod:`apomdp.server.interact`: a person at a terminal plays the user (``apomdp interact``);
- :mod:`apomdp.client`: the HTTP client.

``python -m apomdp.server`` runs the server like ``apomdp serve``.
"""

from apomdp.server.sessions import (
    NotFound,
    SessionConfig,
    SessionService,
    SessionStatus,
    StepResult,
    ValueTables,
)
from apomdp.server.store import Store, StoreError, default_db_path

__all__ = [
    "NotFound",
    "SessionConfig",
    "SessionService",
    "SessionStatus",
    "StepResult",
    "Store",
    "StoreError",
    "ValueTables",
    "default_db_path",
]
