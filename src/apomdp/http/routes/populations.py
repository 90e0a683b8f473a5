"""HTTP route of the populations: who is in one, and what a session joining now starts from."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Query

from apomdp.http.models import ErrorDoc, PopulationResponse, error_responses
from apomdp.http.replies import population_response
from apomdp.http.routes.deps import Service
from apomdp.http.routes.sessions import READ_ERRORS

_POPULATION_ERRORS = {
    **READ_ERRORS,
    404: ErrorDoc("No such population", {"population": "population: no population 'ward-9'"}),
    422: ErrorDoc(
        "The query parameter prior is not a prior kind",
        {"prior": "prior: input should be 'mixture', 'pooled' or 'none', got uniform"},
    ),
}

router = APIRouter()


@router.get(
    "/v1/populations/{name}",
    response_model=PopulationResponse,
    responses=error_responses((401, 404, 422, 503), _POPULATION_ERRORS),
    operation_id="getPopulation",
    tags=["populations"],
)
def get_population(
    name: str,
    service: Service,
    prior: Literal["mixture", "pooled", "none"] = Query(
        "mixture", description="the kind of the new session's prior to preview"
    ),
) -> PopulationResponse:
    """A population's sessions (ids and steps), their transitions, and what a session
    joining now would start from: the kind, the number of user types found, their
    weights. The preview is fit on demand (seed 0) and cached until a session of the
    population steps again; a fit costs what a new session's creation does."""
    return population_response(service.population(name, prior))
