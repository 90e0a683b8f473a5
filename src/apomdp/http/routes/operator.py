"""HTTP routes of the operator's actions on a session (the console's buttons).

Each route calls one :class:`~apomdp.service.operator.OperatorActions` method on a thread of the
server's pool (it takes the session's lock and commits an event) and answers the event recorded
with the session's operator state after it (:class:`~apomdp.http.models.EventResponse`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi import APIRouter
from starlette.concurrency import run_in_threadpool

from apomdp.http.models import (
    AnnotationRequest,
    ErrorDoc,
    EventModel,
    EventResponse,
    EventsResponse,
    FinishRequest,
    OperatorModel,
    OverrideRequest,
    ReasonRequest,
    error_responses,
)
from apomdp.http.payloads import event_json, operator_json
from apomdp.http.routes.deps import Service
from apomdp.service.session import Session
from apomdp.service.sessions import SessionService
from apomdp.service.store import EventRow

_CONFLICTS = {
    409: ErrorDoc(
        "The session's state refuses it now",
        {
            "paused": "session: ward.P01.1 is paused already",
            "not_paused": "session: ward.P01.1 is not paused",
            "complete": "session: ward.P01.1 is complete: it takes no more steps",
            "nothing": "session: ward.P01.1 has no step to undo",
        },
    ),
    422: ErrorDoc(
        "A field is missing, unknown, of the wrong type or out of range",
        {
            "text": "text: must be at most 2,000 characters, got 2,400",
            "action": "action: unknown action 'dance' (known: ask_question, move_forward)",
        },
    ),
}
#: The error statuses of the operator's actions with a body, and of those without one.
_BODY_CODES = (400, 401, 404, 409, 413, 415, 422, 503)
_CODES = (401, 404, 409, 413, 415, 503)


def _reply(session: Session, event: EventRow) -> EventResponse:
    status = session.status()
    op = operator_json(status.operator, status.actions)
    return EventResponse(event=EventModel(**event_json(event)), operator=OperatorModel(**op))


router = APIRouter(tags=["operator"])


async def _act(
    service: SessionService, session_id: str, do: Callable[[Session], EventRow]
) -> EventResponse:
    """``do`` on the session, on a thread of the server's pool; the event and the state after."""

    def run() -> EventResponse:
        s = service.session(session_id)
        return _reply(s, do(s))

    return await run_in_threadpool(run)


def _post(path: str, operation: str, summary: str, body: bool = False) -> Callable[[Any], Any]:
    """The decorator of an operator's action ``POST /v1/sessions/{id}/<path>``."""
    return router.post(
        f"/v1/sessions/{{session_id}}/{path}",
        response_model=EventResponse,
        responses=error_responses(_BODY_CODES if body else _CODES, _CONFLICTS),
        operation_id=operation,
        summary=summary,
    )


@router.get(
    "/v1/sessions/{session_id}/events",
    response_model=EventsResponse,
    responses=error_responses((401, 404, 503)),
    operation_id="getEvents",
)
def get_events(session_id: str, service: Service) -> EventsResponse:
    """A session's operator events (annotations, pauses, overrides, undos, ...), in order."""
    s = service.session(session_id)
    events = s.events()
    status = s.status()
    return EventsResponse(
        events=[EventModel(**event_json(e)) for e in events],
        operator=OperatorModel(**operator_json(status.operator, status.actions)),
    )


@_post("annotations", "annotate", "Annotate the session now", body=True)
async def annotate(session_id: str, body: AnnotationRequest, service: Service) -> EventResponse:
    """A timestamped note, attached to the session's current step."""
    return await _act(service, session_id, lambda s: s.annotate(body.text))


@_post("pause", "pause", "Pause the session")
async def pause(session_id: str, service: Service) -> EventResponse:
    """Steps are refused (409) until resumed; the pause is not active time."""
    return await _act(service, session_id, lambda s: s.pause())


@_post("resume", "resume", "Resume the session")
async def resume(session_id: str, service: Service) -> EventResponse:
    """Steps are accepted again."""
    return await _act(service, session_id, lambda s: s.resume())


@_post("override", "override", "Override the next action", body=True)
async def override(session_id: str, body: OverrideRequest, service: Service) -> EventResponse:
    """The next step answers this action instead of the policy's; it is learned as the
    action taken and marked as an override (the policy's own action is kept beside it)."""
    return await _act(service, session_id, lambda s: s.set_override(body.action))


@_post("override/cancel", "cancelOverride", "Cancel the pending override")
async def cancel_override(session_id: str, service: Service) -> EventResponse:
    """The next step answers the policy's action again."""
    return await _act(service, session_id, lambda s: s.cancel_override())


@_post("undo", "undo", "Undo the last step")
async def undo(session_id: str, service: Service) -> EventResponse:
    """Remove the last step (a mistyped state): the model, policy and pending action roll
    back exactly to those before it; report the state again."""
    return await _act(service, session_id, lambda s: s.undo())


@_post("exclude", "exclude", "Exclude the session from analysis", body=True)
async def exclude(session_id: str, body: ReasonRequest, service: Service) -> EventResponse:
    """Mark the session excluded, with a reason (it still runs)."""
    return await _act(service, session_id, lambda s: s.exclude(body.reason))


@_post("include", "include", "Include the session again")
async def include(session_id: str, service: Service) -> EventResponse:
    """Take an excluded session back into the analysis."""
    return await _act(service, session_id, lambda s: s.include())


@_post("finish", "finish", "End the session now", body=True)
async def finish(
    session_id: str, service: Service, body: FinishRequest | None = None
) -> EventResponse:
    """The session is complete: it takes no more steps."""
    reason = None if body is None else body.reason
    return await _act(service, session_id, lambda s: s.finish(reason))
