"""The HTTP/JSON adapter of the session service (``apomdp serve``): FastAPI routes, their
request and reply models (the OpenAPI schema), the step's fast path, the offline docs pages and
the live dashboard with the operator's console.

:func:`~apomdp.http.app.create_app` builds the application over a
:class:`~apomdp.service.sessions.SessionService`; :func:`~apomdp.http.serving.serve` runs it;
the routes are in :mod:`apomdp.http.routes`, one router per resource.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.http.app import create_app
    from apomdp.http.errors import error_response, internal_error_response, library_error_response
    from apomdp.http.guard import RequestGuard, declares_json
    from apomdp.http.payloads import (
        event_json,
        explanation_json,
        link_json,
        operator_json,
        step_json,
        step_payload,
    )
    from apomdp.http.serving import bind, check_exposure, is_loopback, serve
    from apomdp.http.validation import describe_validation

#: Where each public name lives (imported on first use).
_NAMES = {
    "RequestGuard": "apomdp.http.guard",
    "bind": "apomdp.http.serving",
    "check_exposure": "apomdp.http.serving",
    "create_app": "apomdp.http.app",
    "declares_json": "apomdp.http.guard",
    "describe_validation": "apomdp.http.validation",
    "error_response": "apomdp.http.errors",
    "event_json": "apomdp.http.payloads",
    "explanation_json": "apomdp.http.payloads",
    "internal_error_response": "apomdp.http.errors",
    "is_loopback": "apomdp.http.serving",
    "library_error_response": "apomdp.http.errors",
    "link_json": "apomdp.http.payloads",
    "operator_json": "apomdp.http.payloads",
    "serve": "apomdp.http.serving",
    "step_json": "apomdp.http.payloads",
    "step_payload": "apomdp.http.payloads",
}

__all__ = [
    "RequestGuard",
    "bind",
    "check_exposure",
    "create_app",
    "declares_json",
    "describe_validation",
    "error_response",
    "event_json",
    "explanation_json",
    "internal_error_response",
    "is_loopback",
    "library_error_response",
    "link_json",
    "operator_json",
    "serve",
    "step_json",
    "step_payload",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
