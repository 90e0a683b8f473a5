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


class LeaseLost(Unavailable):
    """Another replica writes this session now (HTTP 503 with ``Retry-After``: the client's
    retry, at the replica that holds it, is answered; see :mod:`apomdp.service.leases`).

    Parameters
    ----------
    session_id
        The session.
    waited
        Seconds this replica waited for the holder to hand it over (``None``: it lost the
        lease while writing).
    """

    def __init__(self, session_id: str, waited: float | None = None) -> None:
        self.session_id = session_id
        if waited is None:
            text = f"session: {session_id} is served by another replica now; retry"
        else:
            text = (
                f"session: {session_id} is held by another replica, which did not hand it over "
                f"within {waited:g} s; retry"
            )
        super().__init__(text)


class LimitExceeded(ApomdpError):
    """Too many sessions (HTTP 429)."""


class StoreError(ApomdpError):
    """The database could not be opened, read or written (the operation did not happen)."""
