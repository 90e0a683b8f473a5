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

Endpoints run on the server's thread pool (steps included, so that one heavy session cannot
stall the event loop and with it every other request), so requests on different sessions run
in parallel while the service's per-session lock serialises steps on one session. While stored
sessions are being restored every session endpoint and ``/v1/health`` answer 503 with
``Retry-After`` (the health probe without the restore's progress: it says nothing about
sessions).
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import logging
import signal
import socket
import threading
from typing import Any, Literal

from fastapi import Depends, FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from fastapi.security import HTTPBearer
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException

from apomdp import __version__
from apomdp.errors import ApomdpError, ValidationError
from apomdp.http.asgi import ASGIApp, Message, Receive, Scope, Send, app_path, replay_body
from apomdp.http.dashboard import PUBLIC_PATHS as UI_PATHS
from apomdp.http.dashboard import PUBLIC_PREFIXES as UI_PREFIXES
from apomdp.http.dashboard import HistoryResponse, history_json, install_dashboard
from apomdp.http.docs import PUBLIC_PATHS as DOCS_PATHS
from apomdp.http.docs import DocumentedApp, install_docs
from apomdp.http.errors import (
    error_response,
    internal_error_response,
    library_error_response,
)
from apomdp.http.fast_step import FastStep
from apomdp.http.models import (
    ERROR_DOCS,
    TAGS,
    UNION_MESSAGES,
    CreatedResponse,
    CreateSessionRequest,
    ErrorDoc,
    ExplanationModel,
    FactorModel,
    HealthResponse,
    ModelResponse,
    PopulationResponse,
    PopulationSessionModel,
    PriorDescription,
    SessionListResponse,
    SessionPopulationModel,
    SessionResponse,
    SessionSummary,
    StepRequest,
    StepResponse,
    ValueTablesModel,
    error_responses,
)
from apomdp.http.operator_routes import operator_router
from apomdp.http.payloads import explanation_json, operator_json, step_json
from apomdp.http.study_routes import study_router
from apomdp.service.errors import Unavailable
from apomdp.service.history import HISTORY_PAGE, HISTORY_PAGE_MAX
from apomdp.service.sessions import SessionService
from apomdp.service.views import Explanation, PopulationSummary, SessionPopulation, SessionStatus

logger = logging.getLogger(__name__)

#: Largest accepted request body (bytes).
DEFAULT_MAX_BODY = 1 << 20

HEALTH_PATH = "/v1/health"
#: The paths served without the bearer token: the health probe, the docs pages and their
#: files, the schema, and the dashboard's pages and files (none of them holds session data).
PUBLIC_PATHS = frozenset({HEALTH_PATH, *DOCS_PATHS, *UI_PATHS})
#: Prefixes of paths served without the token: a prefix and one more non-empty path segment
#: (a session's dashboard page, the same static shell for any id).
PUBLIC_PREFIXES = UI_PREFIXES

#: Methods whose request body the app reads (the size limit and the JSON check apply to them).
BODY_METHODS = frozenset({"POST", "PUT", "PATCH"})

#: The answer (415) to a body that is neither JSON nor declared as JSON.
NOT_JSON = "body: send a JSON object (Content-Type: application/json)"

#: What ``/v1/health`` answers (503) while stored sessions are being restored.
HEALTH_RESTORING = "service: restoring stored sessions; retry shortly"


# ------------------------------------------------------------- error messages
def _json_repr(value: Any) -> str:
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _path(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out or "body"


def _message(err: dict[str, Any], raw: bool = False) -> str:
    kind = err.get("type", "")
    given = err.get("input")
    if raw:  # a query parameter: the text as sent
        shown = str(given)
        got = f", got {shown if len(shown) <= 40 else shown[:37] + '...'}"
    else:
        got = f", got {_json_repr(given)}" if "input" in err else ""
    ctx = err.get("ctx") or {}
    if kind == "missing":
        return "required field missing"
    if kind == "extra_forbidden":
        return "unknown field"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"must be an integer{got}"
    if kind in ("float_type", "float_parsing"):
        return f"must be a number{got}"
    if kind == "string_type":
        return f"must be a string{got}"
    if kind == "list_type":
        return f"must be a list{got}"
    if kind in ("bool_type", "bool_parsing"):
        return f"must be true or false{got}"
    if kind == "too_long":
        return f"must have at most {ctx.get('max_length')} items{got}"
    if kind in ("dict_type", "model_type", "model_attributes_type"):
        return f"must be a JSON object{got}"
    if kind == "greater_than_equal":
        return f"must be >= {ctx.get('ge')}{got}"
    if kind == "less_than_equal":
        return f"must be <= {ctx.get('le')}{got}"
    msg = str(err.get("msg", "invalid"))
    return msg[:1].lower() + msg[1:] + got


def describe_validation(errors: list[dict[str, Any]]) -> tuple[int, str]:
    """One line (and a status code) for pydantic/FastAPI request validation errors."""
    if not errors:
        return 422, "body: invalid request"
    # An unknown field is named first: it is usually the misspelling of a missing one.
    errors = sorted(errors, key=lambda e: e.get("type") != "extra_forbidden")
    first = errors[0]
    loc = tuple(first.get("loc", ()))
    if first.get("type") == "json_invalid":
        err = (first.get("ctx") or {}).get("error", "decode error")
        where = f" at position {loc[1]}" if len(loc) > 1 else ""
        return 400, f"body: malformed JSON ({err}{where})"
    if loc[:1] == ("query",) and len(loc) > 1:
        return 422, f"{_path(loc[1:])}: {_message(first, raw=True)}"
    if loc[:1] != ("body",):
        return 422, f"{_path(loc)}: {_message(first)}"
    loc = loc[1:]
    if loc and loc[0] in UNION_MESSAGES and first.get("type") != "missing":
        top = loc[0]
        mine = [e for e in errors if tuple(e.get("loc", ()))[1:2] == (top,)]
        deep = [e for e in mine if len(e.get("loc", ())) > 3]
        if not deep:
            return 422, f"{top}: {UNION_MESSAGES[str(top)]}"
        first = deep[0]
        loc = (top, *tuple(first["loc"])[3:])
    return 422, f"{_path(loc)}: {_message(first)}"


# ------------------------------------------------------------------ middleware
def declares_json(content_type: bytes) -> bool:
    """Whether a ``Content-Type`` header value is JSON (``application/json`` or ``+json``)."""
    mime = content_type.split(b";", 1)[0].strip().lower()
    return mime == b"application/json" or (
        mime.startswith(b"application/") and mime.endswith(b"+json")
    )


class RequestGuard:
    """ASGI middleware: bearer-token check, request-body size limit and JSON bodies.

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
    """

    def __init__(
        self,
        app: ASGIApp,
        token: str | None,
        max_body: int,
        public: frozenset[str] = frozenset(),
        public_prefixes: tuple[str, ...] = (),
    ) -> None:
        self.app = app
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
        for name, value in scope.get("headers", ()):
            if name == b"authorization":
                auth = value
            elif name == b"content-length":
                length = value
            elif name == b"content-type":
                content_type = value
            elif name == b"origin":
                origin = True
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


# ------------------------------------------------------------------------- app
def _summary_fields(s: SessionStatus) -> dict[str, Any]:
    """The fields of a session's line in the list (also the start of its full status)."""
    return {
        "id": s.id,
        "created": s.created,
        "scenario": s.scenario,
        "reward": s.reward,
        "steps": s.steps,
        "policy_version": s.policy_version,
        "last_action": s.last_action,
        "last_action_name": None if s.last_action is None else s.actions[s.last_action],
        "mean_entropy": s.mean_entropy,
        "top3_share": s.top3_share,
        "top_value_share": s.top_value_share,
        "cumulative_reward": s.cumulative_reward,
        "operator": operator_json(s.operator, s.actions),
    }


def _population_model(p: SessionPopulation | None) -> SessionPopulationModel | None:
    if p is None:
        return None
    return SessionPopulationModel(
        name=p.name,
        kind=p.kind,
        members=p.members,
        member_steps=p.member_steps,
        prior=None if p.prior is None else PriorDescription(**p.prior),
        type_posterior=None if p.type_posterior is None else list(p.type_posterior),
        digest=p.digest,
    )


def _population_response(p: PopulationSummary) -> PopulationResponse:
    return PopulationResponse(
        name=p.name,
        n_states=p.n_states,
        n_actions=p.n_actions,
        sessions=[PopulationSessionModel(id=sid, steps=n) for sid, n in p.sessions],
        samples=p.samples,
        kind=p.kind,
        next_prior=None if p.next_prior is None else PriorDescription(**p.next_prior),
    )


def _status_response(s: SessionStatus) -> SessionResponse:
    return SessionResponse(
        **_summary_fields(s),
        config=s.config,
        variables=s.variables,
        actions=list(s.actions),
        n_states=s.n_states,
        samples=s.samples,
        policy_digest=s.policy_digest,
        replanning=s.replanning,
        last_observation=None if s.last_observation is None else list(s.last_observation),
        replay_mismatches=s.replay_mismatches,
        values=ValueTablesModel.model_validate(s.values),
        reward_params=s.reward_params,
        learning=s.learning,
        solve=s.solve,
        population=_population_model(s.population),
        plan_age=s.plan_age,
        explanation=_explanation_model(s.explanation),
    )


def _explanation_model(why: Explanation | None) -> ExplanationModel | None:
    data = explanation_json(why)
    return None if data is None else ExplanationModel.model_validate(data)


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


#: OpenAPI links from a created session to the operations on it (clients and schema-driven
#: testers follow them).
SESSION_LINKS = {
    name: {"operationId": op, "parameters": {"session_id": "$response.body#/id"}}
    for name, op in (
        ("step", "step"),
        ("status", "getSession"),
        ("model", "getModel"),
        ("history", "getHistory"),
        ("end", "deleteSession"),
    )
}


def _not_ready() -> dict[str, str]:
    """Example 503 details of a service that is restoring or shutting down."""
    return {
        "restoring": "service: restoring sessions (3 of 40); retry shortly",
        "shutting_down": "service: shutting down",
    }


#: The errors whose examples depend on the operation.
_REFUSED = ERROR_DOCS[422].description
_CREATE_ERRORS = {
    422: ErrorDoc(
        _REFUSED,
        {
            "unknown_field": "speed: unknown field",
            "range": "replan_every: must be an integer >= 0, got -2",
            "scenario": "scenario: unknown scenario 'moon' (built-in: reduced, full, real, "
            "riverswim, sixarms, chain, or a .toml file)",
            "population": "population: must be 1 to 64 letters, digits, '_', '.' or '-' "
            "(starting with a letter or digit), got 'ward 3'",
            "population_prior": "population_prior: only applies to sessions in a population "
            "(give population)",
            "id": "session: 'alice' exists already",
        },
    ),
    503: ErrorDoc(
        ERROR_DOCS[503].description,
        {**_not_ready(), "storage": "db: cannot create the session: disk full"},
    ),
}
_STEP_ERRORS = {
    422: ErrorDoc(
        _REFUSED,
        {
            "range": "observation.volume: must be in 1..3, got 7",
            "missing": "observation.volume: required variable missing (variables: "
            "satisfaction, volume, distance)",
            "unknown": "observation.colour: unknown variable (variables: satisfaction, "
            "volume, distance)",
            "length": "observation: expected 3 levels (satisfaction, volume, distance), got 2",
        },
    )
}
_READ_ERRORS = {
    503: ErrorDoc("Restoring stored sessions or shutting down; retry later", _not_ready())
}
_HISTORY_ERRORS = {
    **_READ_ERRORS,
    422: ErrorDoc(
        "A query parameter is not an integer or out of range",
        {
            "since": "since: must be >= 0, got -1",
            "limit": f"limit: must be <= {HISTORY_PAGE_MAX}, got 100000",
            "type": "since: must be an integer, got ten",
        },
    ),
}
_POPULATION_ERRORS = {
    **_READ_ERRORS,
    404: ErrorDoc("No such population", {"population": "population: no population 'ward-9'"}),
    422: ErrorDoc(
        "The query parameter prior is not a prior kind",
        {"prior": "prior: input should be 'mixture', 'pooled' or 'none', got uniform"},
    ),
}
_DELETE_ERRORS = {
    409: ErrorDoc(
        "The session belongs to a study (it is kept; exclude it instead)",
        {
            "study": "session: ward.P01.1 belongs to study ward and is kept; exclude it from "
            "the analysis instead"
        },
    ),
    503: ErrorDoc(
        ERROR_DOCS[503].description,
        {**_not_ready(), "storage": "db: cannot delete the session: disk I/O error"},
    ),
}
_HEALTH_ERRORS = {
    503: ErrorDoc(
        "Not ready: restoring stored sessions, or shutting down; retry later",
        {"restoring": HEALTH_RESTORING, "shutting_down": "service: shutting down"},
    )
}


def create_app(
    service: SessionService,
    token: str | None = None,
    max_body: int = DEFAULT_MAX_BODY,
    fast_step: bool = True,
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
    """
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
    )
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
    app.include_router(operator_router(service, guarded))
    app.include_router(study_router(service, guarded))

    @app.post(
        "/v1/sessions",
        status_code=201,
        response_model=CreatedResponse,
        responses={
            **error_responses((400, 401, 413, 415, 422, 429, 503), _CREATE_ERRORS),
            201: {"links": SESSION_LINKS},
        },
        operation_id="createSession",
        tags=["sessions"],
        dependencies=guarded,
    )
    def create_session(body: CreateSessionRequest) -> CreatedResponse:
        """Start a session (one user's model), under the id given or a random one."""
        config = body.model_dump(exclude_unset=True)
        session_id = config.pop("id", None)
        return CreatedResponse(id=service.create(config, session_id=session_id))

    @app.get(
        "/v1/sessions",
        response_model=SessionListResponse,
        responses=error_responses((401, 503), _READ_ERRORS),
        operation_id="listSessions",
        tags=["sessions"],
        dependencies=guarded,
    )
    def list_sessions() -> SessionListResponse:
        """All live sessions."""
        return SessionListResponse(
            sessions=[SessionSummary(**_summary_fields(s)) for s in service.list()]
        )

    @app.post(
        "/v1/sessions/{session_id}/step",
        response_model=StepResponse,
        responses=error_responses((400, 401, 404, 409, 413, 415, 422, 503), _STEP_ERRORS),
        operation_id="step",
        tags=["steps"],
        dependencies=guarded,
    )
    async def step(session_id: str, body: StepRequest) -> Response:
        """Report the observed state, learn the last transition, get the next action.

        The observation is a list of levels in the scenario's order, or an object of
        variable = level.
        """
        # The levels as given, by position or by name: the state space checks and orders them.
        # Off the event loop: a heavy session's step must not stall the other requests.
        # (A well-formed body seldom gets here: FastStep answers it with the same reply.)
        r = await run_in_threadpool(service.step, session_id, body.observation)
        return Response(step_json(r), media_type="application/json")

    @app.get(
        "/v1/sessions/{session_id}",
        response_model=SessionResponse,
        responses=error_responses((401, 404, 503), _READ_ERRORS),
        operation_id="getSession",
        tags=["sessions"],
        dependencies=guarded,
    )
    def get_session(session_id: str) -> SessionResponse:
        """A session's configuration and progress."""
        return _status_response(service.get(session_id))

    @app.get(
        "/v1/sessions/{session_id}/model",
        response_model=ModelResponse,
        responses=error_responses((401, 404, 503), _READ_ERRORS),
        operation_id="getModel",
        tags=["model"],
        dependencies=guarded,
    )
    def get_model(session_id: str) -> ModelResponse:
        """The learned transition counts."""
        m = service.model(session_id)
        return ModelResponse(
            n_states=m.n_states,
            n_actions=m.n_actions,
            prior=m.prior,
            samples=m.samples,
            effective_samples=m.effective_samples,
            cells=list(m.cells),
            factors=[
                FactorModel(
                    variable=f.variable,
                    parents=list(f.parents),
                    counts=[[list(row) for row in table] for table in f.counts],
                )
                for f in m.factors
            ],
        )

    @app.get(
        "/v1/sessions/{session_id}/history",
        response_model=HistoryResponse,
        responses=error_responses((401, 404, 422, 503), _HISTORY_ERRORS),
        operation_id="getHistory",
        tags=["sessions"],
        dependencies=guarded,
    )
    def get_history(
        session_id: str,
        since: int = Query(
            0, ge=0, description="return the steps after this one (0: from the first held)"
        ),
        limit: int = Query(
            HISTORY_PAGE,
            ge=0,
            le=HISTORY_PAGE_MAX,
            description="most steps returned (the oldest first; 0: only the figures)",
        ),
    ) -> Response:
        """A session's figures now and its steps after `since`, from memory (the last
        100,000 steps are held): what the live dashboard (`/ui`) polls."""
        payload = history_json(service.history(session_id, since, limit))
        return Response(
            json.dumps(payload, separators=(",", ":"), allow_nan=False),
            media_type="application/json",
        )

    @app.get(
        "/v1/populations/{name}",
        response_model=PopulationResponse,
        responses=error_responses((401, 404, 422, 503), _POPULATION_ERRORS),
        operation_id="getPopulation",
        tags=["populations"],
        dependencies=guarded,
    )
    def get_population(
        name: str,
        prior: Literal["mixture", "pooled", "none"] = Query(
            "mixture", description="the kind of the new session's prior to preview"
        ),
    ) -> PopulationResponse:
        """A population's sessions (ids and steps), their transitions, and what a session
        joining now would start from: the kind, the number of user types found, their
        weights. The preview is fit on demand (seed 0) and cached until a session of the
        population steps again; a fit costs what a new session's creation does."""
        return _population_response(service.population(name, prior))

    @app.delete(
        "/v1/sessions/{session_id}",
        status_code=204,
        responses=error_responses((401, 404, 409, 503), _DELETE_ERRORS),
        operation_id="deleteSession",
        tags=["sessions"],
        dependencies=guarded,
    )
    def delete_session(session_id: str) -> Response:
        """End a session (deleted from the store too)."""
        service.delete(session_id)
        return Response(status_code=204)

    @app.get(
        HEALTH_PATH,
        response_model=HealthResponse,
        responses=error_responses((503,), _HEALTH_ERRORS),
        operation_id="health",
        tags=["health"],
    )
    def health() -> HealthResponse:
        """Liveness and readiness probe: 200 once stored sessions are restored, 503 while they
        are or while shutting down. Needs no token, and says nothing about sessions."""
        try:
            service.check_ready()
        except Unavailable:
            if service.restoring is not None:
                raise Unavailable(HEALTH_RESTORING) from None
            service.check_ready()  # shutting down (raises again), or the restore just ended
        return HealthResponse(status="ok")

    return app


# ---------------------------------------------------------------------- serving
def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (``localhost``, ``127.0.0.0/8``, ``::1``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_exposure(host: str, token: str | None) -> None:
    """Refuse to serve on a non-loopback address without a token.

    Raises
    ------
    ValidationError
        Naming ``host``.
    """
    if not token and not is_loopback(host):
        raise ValidationError(
            "host",
            f"refusing to serve on {host} (not a loopback address) without a token; "
            "pass --token or set APOMDP_TOKEN",
        )


def bind(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port`` (``port`` 0 picks a free one).

    Raises
    ------
    ValidationError
        If the address cannot be bound.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # proto=IPPROTO_TCP matters: asyncio only sets TCP_NODELAY on accepted sockets whose proto
    # says TCP, and without it Nagle's algorithm adds ~40 ms to every reply.
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(512)
    except OSError as e:
        sock.close()
        raise ValidationError(
            "port", f"cannot listen on {host}:{port}: {e.strerror or e}"
        ) from None
    return sock


def serve(app: FastAPI, sock: socket.socket, log_level: str = "warning") -> None:
    """Run ``app`` with uvicorn on a bound socket until SIGINT/SIGTERM, then return.

    uvicorn re-raises the signal that stopped it once it has shut down; a no-op handler is
    installed meanwhile so that this returns normally and the caller can close the service
    (drain background re-plans, checkpoint the store) and exit with status 0.
    """
    import uvicorn

    config = uvicorn.Config(
        app, log_level=log_level, access_log=False, lifespan="off", timeout_graceful_shutdown=10
    )
    server = uvicorn.Server(config)
    if threading.current_thread() is not threading.main_thread():
        server.run(sockets=[sock])
        return
    saved = {sig: signal.signal(sig, _ignore) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.run(sockets=[sock])
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def _ignore(signum: int, frame: object) -> None:
    """A signal handler that does nothing (see :func:`serve`)."""
