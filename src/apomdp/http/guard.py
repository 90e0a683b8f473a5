"""The ASGI middleware in front of every route: the bearer token, the body size limit, JSON bodies.

:class:`RequestGuard` answers 401, 413, 415 (and 400 for a malformed ``Content-Length``) before a
request reaches the routes, with the same one-line ``{"detail": ...}`` bodies as they do.
"""

from __future__ import annotations

import hmac
import json

from starlette.exceptions import HTTPException

from apomdp.http.asgi import ASGIApp, Message, Receive, Scope, Send, app_path, replay_body
from apomdp.http.hosts import host_name, is_allowed

#: Methods whose request body the app reads (the size limit and the JSON check apply to them).
BODY_METHODS = frozenset({"POST", "PUT", "PATCH"})

#: The answer (415) to a body that is neither JSON nor declared as JSON.
NOT_JSON = "body: send a JSON object (Content-Type: application/json)"


def declares_json(content_type: bytes) -> bool:
    """Whether a ``Content-Type`` header value is JSON (``application/json`` or ``+json``)."""
    mime = content_type.split(b";", 1)[0].strip().lower()
    return mime == b"application/json" or (
        mime.startswith(b"application/") and mime.endswith(b"+json")
    )


class RequestGuard:
    """ASGI middleware: the ``Host`` check, bearer-token check, request-body size limit and JSON
    bodies.

    A request whose ``Host`` header names another server is refused (400) when ``hosts`` is
    given (:mod:`apomdp.http.hosts`: the defence against DNS rebinding); a request without a
    ``Host`` header (HTTP/1.0; no browser sends one) goes on.

    A body (of a ``POST``) that is not declared as JSON, sent with another ``Content-Type``
    (``curl -d`` declares ``application/x-www-form-urlencoded``) or with none, is read here: if
    it parses as JSON it goes on as ``application/json``, else the answer is 415
    :data:`NOT_JSON`; an empty body goes on as it is. One exception: such a body is refused
    (415) when the request has an ``Origin`` header, that is, comes from a browser. A web page
    can send a form or text body to any address without the browser asking the server first
    (no CORS preflight), so reading it as JSON would let any page visited on the robot's
    machine create sessions on a server without a token. Robots, ``curl`` and the Python client
    send no ``Origin``.

    Parameters
    ----------
    app
        The wrapped application.
    token
        Required bearer token, or ``None`` for no authentication.
    max_body
        Largest accepted request body in bytes (413 beyond it).
    public
        Paths (below the ``root_path``) served without the token.
    public_prefixes
        Prefixes of such paths: a prefix followed by one non-empty path segment (no ``/``) is
        served without the token.
    hosts
        The ``Host`` names answered (any loopback address too), or ``None`` for any
        (:func:`~apomdp.http.hosts.allowed_hosts`).
    """

    def __init__(
        self,
        app: ASGIApp,
        token: str | None,
        max_body: int,
        public: frozenset[str] = frozenset(),
        public_prefixes: tuple[str, ...] = (),
        hosts: frozenset[str] | None = None,
    ) -> None:
        self.app = app
        self.hosts = hosts
        self.token = token.encode() if token else None
        self.max_body = int(max_body)
        self.public = public
        self.public_prefixes = tuple(public_prefixes)

    async def _reject(self, send: Send, status: int, detail: str, auth: bool = False) -> None:
        body = json.dumps({"detail": detail}, separators=(",", ":")).encode()
        headers = [(b"content-type", b"application/json"), (b"content-length", b"%d" % len(body))]
        if auth:
            headers.append((b"www-authenticate", b"Bearer"))
        await send({"type": "http.response.start", "status": status, "headers": headers})
        await send({"type": "http.response.body", "body": body})

    def _answers(self, host: bytes) -> bool:
        """Whether a request for ``host`` (its ``Host`` header) is for this server."""
        return self.hosts is None or is_allowed(host_name(host), self.hosts)

    def _foreign(self, host: bytes) -> str:
        """The answer to a request for another server."""
        shown = host.decode("ascii", "replace")
        shown = repr(shown) if len(shown) <= 60 else repr(shown[:57]) + "..."
        names = sorted(f"[{n}]" if ":" in n else n for n in self.hosts or ())
        return (
            f"host: {shown} is not a name of this server (it answers {', '.join(names)}; "
            "more with --allowed-host)"
        )

    def _is_public(self, scope: Scope) -> bool:
        path = app_path(scope)
        if path in self.public:
            return True
        for prefix in self.public_prefixes:
            rest = path[len(prefix) :]
            if path.startswith(prefix) and rest and "/" not in rest:
                return True
        return False

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        auth = b""
        length = None
        content_type = None
        origin = False
        host = None
        for name, value in scope.get("headers", ()):
            if name == b"host":
                host = value
            elif name == b"authorization":
                auth = value
            elif name == b"content-length":
                length = value
            elif name == b"content-type":
                content_type = value
            elif name == b"origin":
                origin = True
        if host is not None and not self._answers(host):
            await self._reject(send, 400, self._foreign(host))
            return
        if self.token is not None and not self._is_public(scope):
            scheme, _, given = auth.partition(b" ")
            if scheme.lower() != b"bearer" or not hmac.compare_digest(given.strip(), self.token):
                await self._reject(
                    send, 401, "authorization: missing or invalid bearer token", auth=True
                )
                return
        if scope.get("method") not in BODY_METHODS:
            await self.app(scope, receive, send)
            return
        too_large = f"body: larger than the limit of {self.max_body} bytes"
        if length is not None:
            try:
                n = int(length)
            except ValueError:
                await self._reject(send, 400, "content-length: not an integer")
                return
            if n > self.max_body:
                await self._reject(send, 413, too_large)
                return
        if content_type is None or not declares_json(content_type):
            await self._undeclared(scope, receive, send, origin)
            return
        seen = 0

        async def limited() -> Message:
            nonlocal seen
            message = await receive()
            if message.get("type") == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_body:
                    raise HTTPException(413, too_large)
            return message

        await self.app(scope, limited, send)

    async def _undeclared(self, scope: Scope, receive: Receive, send: Send, origin: bool) -> None:
        """A body not declared as JSON: read, and passed on as JSON if it is (else 415)."""
        chunks = []
        size = 0
        while True:
            message = await receive()
            if message.get("type") != "http.request":
                return  # the client went away
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_body:
                await self._reject(
                    send, 413, f"body: larger than the limit of {self.max_body} bytes"
                )
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        if body:
            if origin:  # from a browser: never read as JSON (see the class docstring)
                await self._reject(send, 415, NOT_JSON)
                return
            try:
                json.loads(body)
            except (ValueError, RecursionError):  # not UTF-8 or not JSON (or nested too deeply)
                await self._reject(send, 415, NOT_JSON)
                return
            headers = [(k, v) for k, v in scope.get("headers", ()) if k != b"content-type"]
            scope = {**scope, "headers": [*headers, (b"content-type", b"application/json")]}
        await self.app(scope, replay_body(body, receive), send)
