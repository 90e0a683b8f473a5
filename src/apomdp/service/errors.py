"""The service's own errors, each with its HTTP status (validation errors are 422)."""

from __future__ import annotations

from apomdp.errors import ApomdpError


class NotFound(ApomdpError):
    """No such session (HTTP 404).

    Parameters
    ----------
    field
        What was looked up (``"session"``).
    message
        Which one was missing.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class Conflict(ApomdpError):
    """The request is well formed but the state of a session or study refuses it now (HTTP 409):
    a paused or complete session, a closed study, a participant enrolled twice.

    Parameters
    ----------
    field
        What refuses it (``"session"``, ``"study"``, ``"participant"``).
    message
        Why, and what would make it acceptable.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class Unavailable(ApomdpError):
    """The service is shutting down or a session's storage failed (HTTP 503)."""


class LimitExceeded(ApomdpError):
    """Too many sessions (HTTP 429)."""


class StoreError(ApomdpError):
    """The database could not be opened, read or written (the operation did not happen)."""
