"""The answer to a request cut short by a stop: 503 "shutting down", not a 500.

When the server stops (SIGTERM, Ctrl-C), requests in flight get
:data:`~apomdp.http.serving.GRACE_SECONDS` to finish; uvicorn then cancels those still
running (a create inside a long solve) and answers each that has not started its reply with
a bare ``500 Internal Server Error``. :class:`StopAnswer`, the outermost middleware, answers
them first with what they are: ``503`` with the service's one-line error and ``Retry-After``,
which a client retries against the restarted server. Before the first such answer the service
stops writing (:meth:`~apomdp.service.sessions.SessionService.stop_writes`), so that a request
told "shutting down" is not recorded afterwards by the thread still working on it.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable

from apomdp.http.asgi import ASGIApp, Message, Receive, Scope, Send

#: What a request cut short by a stop is told.
STOPPED = "service: shutting down"


class StopAnswer:
    """ASGI middleware: a request cancelled before its reply started is answered 503.

    Parameters
    ----------
    app
        The application it wraps.
    on_stop
        Called (on the event loop) before the first such answer.
    """

    def __init__(self, app: ASGIApp, on_stop: Callable[[], None] | None = None) -> None:
        self.app = app
        self.on_stop = on_stop
        self._stopped = False

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def tracked(message: Message) -> None:
            nonlocal started
            if message.get("type") == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, tracked)
        except asyncio.CancelledError:
            if not self._stopped and self.on_stop is not None:
                self._stopped = True
                self.on_stop()
            if not started:
                body = json.dumps({"detail": STOPPED}).encode()
                headers = [
                    (b"content-type", b"application/json"),
                    (b"content-length", b"%d" % len(body)),
                    (b"retry-after", b"5"),
                    (b"connection", b"close"),
                ]
                await send({"type": "http.response.start", "status": 503, "headers": headers})
                await send({"type": "http.response.body", "body": body})
            raise
