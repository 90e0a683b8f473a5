"""How the service's errors become HTTP replies: one mapping for every route and fast path.

``{"detail": "<field>: <message>"}`` with the status of the error's kind: unknown session 404,
refused value 422, a paused or complete session or a closed study 409, too many sessions 429,
shutting down or restoring 503 (``Retry-After``), storage failure 503, any other library
refusal 400; an unexpected failure is a logged 500.
"""

from __future__ import annotations

import logging

from fastapi.responses import JSONResponse

from apomdp.errors import ApomdpError, ValidationError
from apomdp.service.errors import Conflict, LimitExceeded, NotFound, Unavailable
from apomdp.service.store import StoreError

logger = logging.getLogger("apomdp.http.app")


def error_response(status: int, detail: str) -> JSONResponse:
    """``{"detail": detail}`` with ``status``."""
    return JSONResponse({"detail": detail}, status_code=status)


def library_error_response(exc: ApomdpError, method: str, path: str) -> JSONResponse:
    """The reply to a library error raised while serving ``method path``."""
    if isinstance(exc, NotFound):
        return error_response(404, str(exc))
    if isinstance(exc, ValidationError):
        return error_response(422, str(exc))
    if isinstance(exc, Conflict):
        return error_response(409, str(exc))
    if isinstance(exc, LimitExceeded):
        return error_response(429, str(exc))
    if isinstance(exc, Unavailable):
        return JSONResponse({"detail": str(exc)}, status_code=503, headers={"Retry-After": "1"})
    if isinstance(exc, StoreError):
        logger.error("%s %s: %s", method, path, exc)
        return error_response(503, str(exc))
    return error_response(400, str(exc))


def internal_error_response(exc: BaseException, method: str, path: str) -> JSONResponse:
    """The reply to an unexpected failure (logged with its traceback)."""
    logger.exception("%s %s failed", method, path, exc_info=exc)
    return error_response(500, "server: internal error")
