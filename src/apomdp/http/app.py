"""HTTP/JSON adapter (FastAPI) over the session service.

The app is thin: it validates request bodies against the pydantic models of
:mod:`apomdp.http.models` (which are also the OpenAPI schema at ``/openapi.json``, browsable
offline at ``/docs`` and ``/redoc``, see :mod:`apomdp.http.docs`), calls
:class:`~apomdp.service.sessions.SessionService`, and maps errors to ``4xx`` JSON
``{"detail": "<field>: <message>"}``:

- malformed JSON 400; unknown field, wrong type, out-of-range value 422; unknown session 404;
  missing or wrong bearer token 401; body over the size limit 413; a body that is not JSON
  and not declared as such 415; too many sessions 429; storage failure or shutdown 503.

Each operation documents exactly the error statuses it can answer, with example bodies. A
request body is read as JSON whatever its ``Content-Type`` (``curl -d`` declares a form), except
from a browser (see :class:`RequestGuard`). The token is not needed for ``/v1/health``, the
docs pages, the schema and the live dashboard's pages and files, which hold no session data
(:data:`PUBLIC_PATHS`, :data:`PUBLIC_PREFIXES`; the dashboard's script sends the token with
its data requests, see :mod:`apomdp.http.dashboard`).

The routes are in :mod:`apomdp.http.routes` (one router per resource), the token, size and
JSON checks in :mod:`apomdp.http.guard`, the one-line validation errors in
:mod:`apomdp.http.validation`, and serving (socket, uvicorn, signals) in
:mod:`apomdp.http.serving`.

Endpoints run on the server's thread pool (steps included, so that one heavy session cannot
stall the event loop and with it every other request), so requests on different sessions run
in parallel while the service's per-session lock serialises steps on one session. While stored
sessions are being restored every session endpoint and ``/v1/health`` answer 503 with
``Retry-After`` (the health probe without the restore's progress: it says nothing about
sessions).
"""

from __future__ import annotations

from collections.abc import Iterable

from fastapi import Depends, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from fastapi.security import HTTPBearer
from starlette.exceptions import HTTPException

from apomdp import __version__
from apomdp.errors import ApomdpError
from apomdp.http import hosts
from apomdp.http.dashboard import PUBLIC_PATHS as UI_PATHS
from apomdp.http.dashboard import PUBLIC_PREFIXES as UI_PREFIXES
from apomdp.http.dashboard import install_dashboard
from apomdp.http.docs import PUBLIC_PATHS as DOCS_PATHS
from apomdp.http.docs import DocumentedApp, install_docs
from apomdp.http.errors import (
    error_response,
    internal_error_response,
    library_error_response,
)
from apomdp.http.fast_step import FastStep
from apomdp.http.guard import RequestGuard
from apomdp.http.models import TAGS
from apomdp.http.routes import health, operator, populations, sessions, studies
from apomdp.http.routes.health import HEALTH_PATH
from apomdp.http.stopping import StopAnswer
from apomdp.http.validation import describe_validation
from apomdp.service.sessions import SessionService

#: Largest accepted request body (bytes).
DEFAULT_MAX_BODY = 1 << 20

#: The paths served without the bearer token: the health probe, the docs pages and their
#: files, the schema, and the dashboard's pages and files (none of them holds session data).
PUBLIC_PATHS = frozenset({HEALTH_PATH, *DOCS_PATHS, *UI_PATHS})
#: Prefixes of paths served without the token: a prefix and one more non-empty path segment
#: (a session's dashboard page, the same static shell for any id).
PUBLIC_PREFIXES = UI_PREFIXES


def _install_handlers(app: FastAPI) -> None:
    async def on_request_validation(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, RequestValidationError)
        status, detail = describe_validation(list(exc.errors()))
        return error_response(status, detail)

    async def on_http(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, HTTPException)
        return JSONResponse(
            {"detail": exc.detail}, status_code=exc.status_code, headers=exc.headers
        )

    async def on_apomdp(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, ApomdpError)
        return library_error_response(exc, request.method, request.url.path)

    async def on_other(request: Request, exc: Exception) -> Response:
        return internal_error_response(exc, request.method, request.url.path)

    app.add_exception_handler(RequestValidationError, on_request_validation)
    app.add_exception_handler(HTTPException, on_http)
    app.add_exception_handler(ApomdpError, on_apomdp)
    app.add_exception_handler(Exception, on_other)


def create_app(
    service: SessionService,
    token: str | None = None,
    max_body: int = DEFAULT_MAX_BODY,
    fast_step: bool = True,
    allowed_hosts: Iterable[str] = (),
) -> FastAPI:
    """The FastAPI application serving ``service``.

    Parameters
    ----------
    service
        The session service (owned by the caller, who closes it).
    token
        If given, every request but those of :data:`PUBLIC_PATHS` needs
        ``Authorization: Bearer <token>`` (the schema then declares it, so that the docs page
        can send it).
    max_body
        Request-body limit in bytes.
    fast_step
        Answer well-formed steps without FastAPI's routing and validation
        (:mod:`apomdp.http.fast_step`; the same replies, faster).
    allowed_hosts
        ``Host`` names answered besides ``localhost`` and the loopback addresses; without a
        token only those are answered, with one only if names are given
        (:mod:`apomdp.http.hosts`: DNS rebinding).

    Raises
    ------
    ValidationError
        Naming ``--allowed-host``, for a name that is neither a host name nor an IP address.
    """
    answered = hosts.allowed_hosts(token, allowed_hosts)
    app = DocumentedApp(
        title="apomdp policy service",
        version=__version__,
        description="αPOMDP sessions for robots: report the user's observed state, get the "
        "next action; the model learns every transition and re-plans in the background.",
        openapi_tags=TAGS,
        docs_url=None,
        redoc_url=None,
    )
    if fast_step:  # inside RequestGuard (added after it, so outermost): token first
        app.add_middleware(FastStep, service=service)
    app.add_middleware(
        RequestGuard,
        token=token,
        max_body=max_body,
        public=PUBLIC_PATHS,
        public_prefixes=PUBLIC_PREFIXES,
        hosts=answered,
    )
    # outermost: a request cut short by a stop gets a 503 (and is not recorded afterwards)
    app.add_middleware(StopAnswer, on_stop=service.stop_writes)
    _install_handlers(app)
    install_docs(app)
    install_dashboard(app)
    # The token is checked by RequestGuard; the scheme only documents it (and gives /docs its
    # "Authorize" button). auto_error=False: it never refuses anything itself.
    bearer = HTTPBearer(
        scheme_name="bearer",
        description="the server's token (apomdp serve --token)",
        auto_error=False,
    )
    guarded = [Depends(bearer)] if token else []
    app.state.service = service  # what the routes receive (routes.deps.get_service)
    for routes in (operator.router, studies.router, sessions.router, populations.router):
        app.include_router(routes, dependencies=guarded)
    app.include_router(health.router)  # the probe needs no token
    return app
