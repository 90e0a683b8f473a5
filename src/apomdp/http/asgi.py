"""The few ASGI pieces the service's middleware share: types, the app-relative path, a replay.

:class:`~apomdp.http.guard.RequestGuard` and :class:`~apomdp.http.fast_step.FastStep` work
on raw ASGI messages; both need a request's path below the mount point, and both may read a
body before handing the request on.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def app_path(scope: Scope) -> str:
    """The request's path below the app's ``root_path`` (where it is mounted)."""
    path = str(scope.get("path", ""))
    root = str(scope.get("root_path", ""))
    return path[len(root) :] if root and path.startswith(root) else path


def replay_body(body: bytes, receive: Receive) -> Receive:
    """A ``receive`` that gives the already-read ``body`` first, then the client's messages."""
    pending: Message | None = {"type": "http.request", "body": body, "more_body": False}

    async def replay() -> Message:
        nonlocal pending
        if pending is not None:
            message, pending = pending, None
            return message
        return await receive()

    return replay
