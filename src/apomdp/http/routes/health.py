"""HTTP route of the health probe (liveness and readiness; needs no token)."""

from __future__ import annotations

from fastapi import APIRouter

from apomdp.http.models import ErrorDoc, HealthResponse, error_responses
from apomdp.http.routes.deps import Service
from apomdp.service.errors import Unavailable

HEALTH_PATH = "/v1/health"

#: What ``/v1/health`` answers (503) while stored sessions are being restored.
HEALTH_RESTORING = "service: restoring stored sessions; retry shortly"

_HEALTH_ERRORS = {
    503: ErrorDoc(
        "Not ready: restoring stored sessions, or shutting down; retry later",
        {"restoring": HEALTH_RESTORING, "shutting_down": "service: shutting down"},
    )
}

router = APIRouter()


@router.get(
    HEALTH_PATH,
    response_model=HealthResponse,
    responses=error_responses((503,), _HEALTH_ERRORS),
    operation_id="health",
    tags=["health"],
)
async def health(service: Service) -> HealthResponse:
    """Liveness and readiness probe: 200 once stored sessions are restored, 503 while they
    are or while shutting down. Needs no token, and says nothing about sessions."""
    # On the event loop (it only reads two flags): a pool of threads busy with solves must
    # not keep a probe waiting for a thread.
    try:
        service.check_ready()
    except Unavailable:
        if service.restoring is not None:
            raise Unavailable(HEALTH_RESTORING) from None
        service.check_ready()  # shutting down (raises again), or the restore just ended
    return HealthResponse(status="ok")
