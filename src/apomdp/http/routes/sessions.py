"""HTTP routes of the sessions: create, list, step, read (status, model, history), end.

A step is usually answered before it gets here (:mod:`apomdp.http.fast_step`, the same reply);
the route below answers the rest, with FastAPI's validation and its one-line errors.
"""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, Header, Query
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from apomdp.http.dashboard import HistoryResponse, history_json
from apomdp.http.models import (
    ERROR_DOCS,
    CreatedResponse,
    CreateSessionRequest,
    ErrorDoc,
    FactorModel,
    ModelResponse,
    SessionListResponse,
    SessionResponse,
    SessionSummary,
    StepRequest,
    StepResponse,
    error_responses,
)
from apomdp.http.payloads import step_json
from apomdp.http.replies import status_response, summary_fields
from apomdp.http.routes.deps import Service
from apomdp.service.history import HISTORY_PAGE, HISTORY_PAGE_MAX
from apomdp.service.step_keys import KEY_HEADER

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


def not_ready() -> dict[str, str]:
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
            "solve_cost": "vi_max_iterations: one solve of this session would take about 9 min "
            "(value iteration: up to 10000000 sweeps of 0.0556 ms on 'full' with "
            "vi_max_iterations 10000000, vi_tolerance 1e-300, discount 0.9999999999); this "
            "service allows 30 s per solve (--solve-budget): lower vi_max_iterations or "
            "discount, or raise vi_tolerance",
        },
    ),
    409: ErrorDoc("A session of that id exists", {"id": "session: 'alice' exists already"}),
    503: ErrorDoc(
        ERROR_DOCS[503].description,
        {**not_ready(), "storage": "db: cannot create the session: disk full"},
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
            "key_reused": "Idempotency-Key: 'k-1' was used for step 1 with another observation",
            "key": "Idempotency-Key: must be 1 to 255 visible ASCII characters, got 'a b'",
        },
    )
}
READ_ERRORS = {
    503: ErrorDoc("Restoring stored sessions or shutting down; retry later", not_ready())
}
_HISTORY_ERRORS = {
    **READ_ERRORS,
    422: ErrorDoc(
        "A query parameter is not an integer or out of range",
        {
            "since": "since: must be >= 0, got -1",
            "limit": f"limit: must be <= {HISTORY_PAGE_MAX}, got 100000",
            "type": "since: must be an integer, got ten",
        },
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
        {**not_ready(), "storage": "db: cannot delete the session: disk I/O error"},
    ),
}

router = APIRouter()


@router.post(
    "/v1/sessions",
    status_code=201,
    response_model=CreatedResponse,
    responses={
        **error_responses((400, 401, 409, 413, 415, 422, 429, 503), _CREATE_ERRORS),
        201: {"links": SESSION_LINKS},
    },
    operation_id="createSession",
    tags=["sessions"],
)
def create_session(body: CreateSessionRequest, service: Service) -> CreatedResponse:
    """Start a session (one user's model), under the id given or a random one."""
    config = body.model_dump(exclude_unset=True)
    session_id = config.pop("id", None)
    return CreatedResponse(id=service.create(config, session_id=session_id))


@router.get(
    "/v1/sessions",
    response_model=SessionListResponse,
    responses=error_responses((401, 503), READ_ERRORS),
    operation_id="listSessions",
    tags=["sessions"],
)
def list_sessions(service: Service) -> SessionListResponse:
    """All live sessions."""
    return SessionListResponse(
        sessions=[SessionSummary(**summary_fields(s)) for s in service.list()]
    )


@router.post(
    "/v1/sessions/{session_id}/step",
    response_model=StepResponse,
    responses=error_responses((400, 401, 404, 409, 413, 415, 422, 503), _STEP_ERRORS),
    operation_id="step",
    tags=["steps"],
)
async def step(
    session_id: str,
    body: StepRequest,
    service: Service,
    idempotency_key: Annotated[
        str | None,
        Header(
            alias=KEY_HEADER,
            description="a key of the client's choosing (1 to 255 visible ASCII characters): a "
            "step repeating the key of an earlier step of the session is answered with that "
            "step's reply and not learned again (retry a step you got no answer to with the "
            "same key); the same key with another observation is a 422",
        ),
    ] = None,
) -> Response:
    """Report the observed state, learn the last transition, get the next action.

    The observation is a list of levels in the scenario's order, or an object of
    variable = level.
    """
    # The levels as given, by position or by name: the state space checks and orders them.
    # Off the event loop: a heavy session's step must not stall the other requests.
    # (A well-formed body seldom gets here: FastStep answers it with the same reply.)
    r = await run_in_threadpool(service.step, session_id, body.observation, idempotency_key)
    return Response(step_json(r), media_type="application/json")


@router.get(
    "/v1/sessions/{session_id}",
    response_model=SessionResponse,
    responses=error_responses((401, 404, 503), READ_ERRORS),
    operation_id="getSession",
    tags=["sessions"],
)
def get_session(session_id: str, service: Service) -> SessionResponse:
    """A session's configuration and progress."""
    return status_response(service.get(session_id))


@router.get(
    "/v1/sessions/{session_id}/model",
    response_model=ModelResponse,
    responses=error_responses((401, 404, 503), READ_ERRORS),
    operation_id="getModel",
    tags=["model"],
)
def get_model(session_id: str, service: Service) -> ModelResponse:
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


@router.get(
    "/v1/sessions/{session_id}/history",
    response_model=HistoryResponse,
    responses=error_responses((401, 404, 422, 503), _HISTORY_ERRORS),
    operation_id="getHistory",
    tags=["sessions"],
)
def get_history(
    session_id: str,
    service: Service,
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


@router.delete(
    "/v1/sessions/{session_id}",
    status_code=204,
    responses=error_responses((401, 404, 409, 503), _DELETE_ERRORS),
    operation_id="deleteSession",
    tags=["sessions"],
)
def delete_session(session_id: str, service: Service) -> Response:
    """End a session (deleted from the store too)."""
    service.delete(session_id)
    return Response(status_code=204)
