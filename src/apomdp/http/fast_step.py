"""The step's fast path: a well-formed step skips FastAPI's routing and validation.

``POST /v1/sessions/{id}/step`` is the request a robot sends many times a second. Its body is
small and almost always well formed: ``{"observation": [levels...]}`` or ``{"observation":
{variable: level}}``, levels being integers or labels. :class:`FastStep`, an ASGI middleware
inside the token and size checks of :class:`~apomdp.http.guard.RequestGuard`, recognises such a
body with a few type checks, calls :meth:`SessionService.step` and answers with the same JSON.
The step runs on the event loop when it is quick (:meth:`SessionService.quick_step`: it only
hands its re-plan to a worker process and commits without waiting for the disk), else on a
worker thread like the route. Anything else — malformed JSON, another
key, a float or a boolean level, another method or path — goes on untouched to the FastAPI
route, whose validation gives the documented one-line errors; errors raised by the step itself
(a level out of range, an unknown session, a shutdown) are answered by the same mapping the
route uses (:mod:`apomdp.http.errors`). The route stays the documented operation: the
fast path changes no reply, only how long it takes (``benchmarks/bench_server.py``).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import re
from typing import Any

from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException
from starlette.responses import JSONResponse

from apomdp.errors import ApomdpError
from apomdp.http.asgi import ASGIApp, Receive, Scope, Send, app_path, replay_body
from apomdp.http.errors import internal_error_response, library_error_response
from apomdp.http.payloads import step_json
from apomdp.service.session import Session
from apomdp.service.sessions import SessionService

#: The step's path (the session id is one non-empty path segment).
STEP_PATH = re.compile(r"/v1/sessions/(?P<session_id>[^/]+)/step")


def _level(value: object) -> bool:
    return type(value) is int or type(value) is str  # not bool, not float


def simple_observation(body: bytes) -> list[Any] | dict[str, Any] | None:
    """The observation of a well-formed step body, or ``None`` for anything else.

    Well formed: a JSON object whose only key is ``observation``, holding a list of levels or
    an object of ``variable: level``, each level an integer or a string (the request model
    accepts exactly these; the state space then checks the values).
    """
    try:
        data = json.loads(body)
    except (ValueError, RecursionError):
        return None
    if type(data) is not dict or len(data) != 1 or "observation" not in data:
        return None
    obs = data["observation"]
    if type(obs) is list and all(_level(v) for v in obs):
        return obs
    if type(obs) is dict and all(_level(v) for v in obs.values()):
        return obs
    return None


async def plan_installed(session: Session) -> None:
    """Wait, on the event loop, at most ``session.plan_wait`` seconds for the re-plan it is
    running (what :meth:`Session._await_plan <apomdp.service.session.Session._await_plan>`
    does on a thread, without the thread)."""
    loop = asyncio.get_running_loop()
    done = asyncio.Event()

    def wake() -> None:  # (from the planner thread)
        loop.call_soon_threadsafe(done.set)

    if session.when_planned(wake):
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(done.wait(), session.plan_wait)


class FastStep:
    """ASGI middleware answering well-formed steps directly (see the module docstring).

    Parameters
    ----------
    app
        The wrapped application (the FastAPI app with the documented step route).
    service
        The session service the route calls too.
    """

    def __init__(self, app: ASGIApp, service: SessionService) -> None:
        self.app = app
        self.service = service

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        match = None
        if scope["type"] == "http" and scope.get("method") == "POST":
            match = STEP_PATH.fullmatch(app_path(scope))
        if match is None:
            await self.app(scope, receive, send)
            return
        chunks = []
        try:
            while True:
                message = await receive()
                if message.get("type") != "http.request":
                    return  # the client went away
                chunks.append(message.get("body", b""))
                if not message.get("more_body", False):
                    break
        except HTTPException as e:  # RequestGuard's size limit, met while reading
            reply = JSONResponse({"detail": e.detail}, status_code=e.status_code, headers=e.headers)
            await reply(scope, receive, send)
            return
        body = b"".join(chunks)
        observation = simple_observation(body)
        if observation is None:
            await self.app(scope, replay_body(body, receive), send)
            return
        method, where = "POST", str(scope.get("path", ""))
        key = None
        for name, value in scope.get("headers", ()):
            if name == b"idempotency-key":
                key = value.decode("latin-1")
        try:
            sid = match["session_id"]
            waiting = self.service.waiting_session(sid)
            if waiting is not None:  # wait for its re-plan here, then step it in place
                await plan_installed(waiting)
                r = self.service.step(sid, observation, key, wait=False)
            elif self.service.quick_step(sid):
                r = self.service.step(sid, observation, key)
            else:
                r = await run_in_threadpool(self.service.step, sid, observation, key)
        except ApomdpError as e:
            await library_error_response(e, method, where)(scope, receive, send)
            return
        except Exception as e:  # as the app's last-resort handler: logged, a 500
            await internal_error_response(e, method, where)(scope, receive, send)
            return
        content = step_json(r)
        headers = [
            (b"content-type", b"application/json"),
            (b"content-length", b"%d" % len(content)),
        ]
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": content})
