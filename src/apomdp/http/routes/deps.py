"""What the routes depend on: the session service the app serves.

:func:`~apomdp.http.app.create_app` keeps the service on ``app.state``; a route asks for it with
a parameter ``service: Service`` (FastAPI's dependency injection), so that the routes are plain
module-level functions and one app's service never leaks into another's.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from apomdp.service.sessions import SessionService


async def get_service(request: Request) -> SessionService:
    """The service of the app answering ``request`` (set by :func:`~apomdp.http.app.create_app`).

    An ``async`` dependency: it runs on the event loop, with no trip to the thread pool.
    """
    service: SessionService = request.app.state.service
    return service


#: A route parameter of this type receives the app's :class:`SessionService`.
Service = Annotated[SessionService, Depends(get_service)]
