"""``python -m apomdp.server``: run the policy service, as ``apomdp serve`` does.

The service itself lives in :mod:`apomdp.service` (sessions, store, studies), its HTTP adapter in
:mod:`apomdp.http`, the robot front-ends in :mod:`apomdp.frontends` and the clients in
:mod:`apomdp.client`. The names this package exported before that split
(:class:`SessionService`, :class:`Store`, ...) are still importable from it.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

#: Where each name this package used to export lives now (imported on first use).
_NAMES = {
    "LimitExceeded": "apomdp.service.errors",
    "NotFound": "apomdp.service.errors",
    "Unavailable": "apomdp.service.errors",
    "Conflict": "apomdp.service.errors",
    "SessionConfig": "apomdp.config.session",
    "SessionService": "apomdp.service.sessions",
    "SessionStatus": "apomdp.service.views",
    "StepResult": "apomdp.service.views",
    "Store": "apomdp.service.store",
    "StoreError": "apomdp.service.store",
    "default_db_path": "apomdp.service.store",
    "ValueTables": "apomdp.problem.values",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module 'apomdp.server' has no attribute {name!r}")
    return getattr(import_module(_NAMES[name]), name)
