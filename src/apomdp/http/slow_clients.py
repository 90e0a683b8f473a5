"""Slow and idle clients: every connection has a deadline for its request, and the server a
bound on its connections.

uvicorn closes a keep-alive connection that stays idle after a response
(``timeout_keep_alive``) but waits forever for a request whose headers or body trickle in, and
accepts connections until the process runs out of file descriptors: 1,100 half-sent sockets
then starve every other client, the health probe included. :class:`DeadlineProtocol` (uvicorn's
``httptools`` protocol with deadlines) closes a connection that has not sent a whole request
within :data:`HEADER_SECONDS` of its first byte (or of opening), or whose body has not arrived
within :data:`BODY_SECONDS` of its headers; :func:`connection_limit` raises the process's
file-descriptor limit to what the system allows and bounds the connections below it, so that
the descriptors the service needs itself (its database, planner pipes, logs) are never the
ones a flood took.
"""

from __future__ import annotations

import asyncio
import resource
from typing import Any

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

__all__ = [
    "BODY_SECONDS",
    "HEADER_SECONDS",
    "RESERVED_FDS",
    "DeadlineProtocol",
    "connection_limit",
]

#: Seconds a connection has, from opening (or from the first byte of a request on a kept-alive
#: connection), to send the request line and headers.
HEADER_SECONDS = 10.0
#: Seconds a request has, after its headers, to send its body.
BODY_SECONDS = 30.0
#: File descriptors kept for the service itself (database, WAL, planner pipes, logs).
RESERVED_FDS = 128
#: The file-descriptor limit asked for (the system's hard limit, if lower).
WANTED_FDS = 65_536


class DeadlineProtocol(HttpToolsProtocol):
    """uvicorn's ``httptools`` HTTP/1.1 protocol, closing connections too slow to send their
    request (see the module docstring)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._deadline: asyncio.TimerHandle | None = None

    def _arm(self, seconds: float) -> None:
        self._disarm()
        self._deadline = self.loop.call_later(seconds, self._too_slow)

    def _disarm(self) -> None:
        if self._deadline is not None:
            self._deadline.cancel()
            self._deadline = None

    def _too_slow(self) -> None:
        """The request did not arrive in time: close the connection (nothing is answered)."""
        self._deadline = None
        cycle = self.cycle  # the current request's, or the last one's on a kept-alive connection
        if cycle is None or cycle.response_complete or not cycle.response_started:
            self.transport.close()

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        """Start the connection's first deadline."""
        super().connection_made(transport)
        self._arm(HEADER_SECONDS)

    def connection_lost(self, exc: Exception | None) -> None:
        """Drop the deadline with the connection."""
        self._disarm()
        super().connection_lost(exc)

    def on_message_begin(self) -> None:
        """A request starts (a kept-alive connection's next one): its headers are due."""
        super().on_message_begin()
        if self._deadline is None:
            self._arm(HEADER_SECONDS)

    def on_headers_complete(self) -> None:
        """The headers are in: the body is due."""
        super().on_headers_complete()
        self._arm(BODY_SECONDS)

    def on_message_complete(self) -> None:
        """The whole request is in: no deadline while the app answers."""
        self._disarm()
        super().on_message_complete()


def connection_limit() -> int:
    """Raise this process's file-descriptor limit towards :data:`WANTED_FDS` (as far as the
    hard limit allows) and return the number of connections to accept at once: the limit less
    :data:`RESERVED_FDS` (at least 64)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = WANTED_FDS if hard == resource.RLIM_INFINITY else min(WANTED_FDS, hard)
    if soft != resource.RLIM_INFINITY and soft < want:
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (want, hard))
            soft = want
        except (ValueError, OSError):  # pragma: no cover - a sandbox that refuses
            pass
    usable = WANTED_FDS if soft == resource.RLIM_INFINITY else soft
    return max(64, int(usable) - RESERVED_FDS)
