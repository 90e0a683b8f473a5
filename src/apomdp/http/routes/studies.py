"""HTTP routes of the user studies: create, list, follow, enrol, close, answers, export.

The request and reply models are in :mod:`apomdp.http.study_models`; the work is done by the
service's :class:`~apomdp.service.studies.StudyRegistry` (and, for the export,
:func:`~apomdp.studies.export.study_data` on the service's store).
"""

from __future__ import annotations

import json
from dataclasses import asdict

from fastapi import APIRouter
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from apomdp.http.models import ErrorDoc, error_responses
from apomdp.http.routes.deps import Service
from apomdp.http.study_models import (
    AnswersRequest,
    AnswersResponse,
    CreateStudyRequest,
    EnrolRequest,
    ParticipantResponse,
    StudyExportResponse,
    StudyListResponse,
    StudyResponse,
    StudySummary,
)
from apomdp.service.studies import ParticipantView, StudyView
from apomdp.studies.export import study_data
from apomdp.studies.instruments import read_answers_csv

_STUDY_404 = {404: ErrorDoc("No such study", {"study": "study: no study 'ward'"})}
_CREATE_ERRORS = {
    409: ErrorDoc("A study of that name exists", {"name": "name: a study 'ward' exists already"}),
    422: ErrorDoc(
        "The study file is refused (the key is named)",
        {
            "kind": "design.kind: must be 'between' or 'within', got 'mixed'",
            "knob": "conditions.isvr.replan_every: must be an integer >= 0, got -1",
        },
    ),
}
_ENROL_ERRORS = {
    **_STUDY_404,
    409: ErrorDoc(
        "The study is closed, or the participant is enrolled already",
        {
            "twice": "participant: P01 is enrolled in ward already",
            "closed": "study: ward is closed: no more participants",
        },
    ),
    422: ErrorDoc(
        "A malformed participant id",
        {
            "participant": "participant: a participant id must be 1 to 24 letters, digits, '_', "
            "'.' or '-' (starting with a letter or digit), got 'P 01'"
        },
    ),
}
_ANSWER_ERRORS = {
    **_STUDY_404,
    422: ErrorDoc(
        "An answer is out of range or missing (nothing is imported)",
        {
            "range": "answers.csv:3.like_2: must be an integer in 1..5, got '7'",
            "missing": "answers.csv:4.anth_1: missing answer",
        },
    ),
}


def _study(view: StudyView) -> StudyResponse:
    return StudyResponse.model_validate({**asdict(view), **view.counts,
                                         "enrolled": len(view.participants)})  # fmt: skip


def _participant(view: ParticipantView) -> ParticipantResponse:
    return ParticipantResponse.model_validate(asdict(view))


router = APIRouter(tags=["studies"])


@router.post(
    "/v1/studies",
    status_code=201,
    response_model=StudyResponse,
    responses=error_responses((400, 401, 409, 413, 415, 422, 503), _CREATE_ERRORS),
    operation_id="createStudy",
)
def create_study(body: CreateStudyRequest, service: Service) -> StudyResponse:
    """Create a study from its file's text (and, when the file names a scenario file, that
    scenario as an object)."""
    return _study(service.studies.create(body.source, body.scenario))


@router.get(
    "/v1/studies",
    response_model=StudyListResponse,
    responses=error_responses((401, 503)),
    operation_id="listStudies",
)
def list_studies(service: Service) -> StudyListResponse:
    """Every study, oldest first."""
    service.check_ready()
    return StudyListResponse(
        studies=[
            StudySummary(
                name=v.name,
                design=v.design,
                conditions=list(v.conditions),
                planned=v.planned,
                enrolled=len(v.participants),
                **v.counts,
                closed=v.closed,
            )
            for v in service.studies.list()
        ]
    )


@router.get(
    "/v1/studies/{name}",
    response_model=StudyResponse,
    responses=error_responses((401, 404, 503), _STUDY_404),
    operation_id="getStudy",
)
def get_study(name: str, service: Service) -> StudyResponse:
    """A study's status: its participants with their conditions and progress, who is done,
    who is running, who is next."""
    service.check_ready()
    return _study(service.studies.get(name))


@router.post(
    "/v1/studies/{name}/participants",
    status_code=201,
    response_model=ParticipantResponse,
    responses=error_responses((400, 401, 404, 409, 413, 415, 422, 503), _ENROL_ERRORS),
    operation_id="enrol",
)
def enrol(name: str, body: EnrolRequest, service: Service) -> ParticipantResponse:
    """Enrol a participant: the design assigns the condition(s) and their order and the
    participant's sessions are created (``<study>.<participant>.<position>``)."""
    return _participant(service.studies.enrol(name, body.participant, body.replaces))


@router.get(
    "/v1/studies/{name}/participants/{participant}",
    response_model=ParticipantResponse,
    responses=error_responses((401, 404, 503), _STUDY_404),
    operation_id="getParticipant",
)
def get_participant(name: str, participant: str, service: Service) -> ParticipantResponse:
    """A participant's conditions, sessions and the session to run next."""
    service.check_ready()
    return _participant(service.studies.participant(name, participant))


@router.post(
    "/v1/studies/{name}/close",
    response_model=StudyResponse,
    responses=error_responses((401, 404, 409, 503), _STUDY_404),
    operation_id="closeStudy",
)
def close_study(name: str, service: Service) -> StudyResponse:
    """Close a study: no more participants, and its sessions take no more steps."""
    return _study(service.studies.close(name))


@router.post(
    "/v1/studies/{name}/answers",
    response_model=AnswersResponse,
    responses=error_responses((400, 401, 404, 413, 415, 422, 503), _ANSWER_ERRORS),
    operation_id="importAnswers",
)
def import_answers(name: str, body: AnswersRequest, service: Service) -> AnswersResponse:
    """Import questionnaire answers (CSV text: a participant column, ``order`` for a
    questionnaire after every session, one column per item). Every answer is checked
    against the instrument; one bad cell refuses the whole file."""
    q = service.studies.spec(name).questionnaire(body.questionnaire)
    rows = read_answers_csv(body.csv, q.instrument, body.source, q.per == "session")
    replaced = service.studies.save_answers(name, q.name, rows)
    return AnswersResponse(
        study=name, questionnaire=q.name, rows=len(rows), replaced=replaced,
        participants=sorted({r.participant for r in rows}),
    )  # fmt: skip


@router.get(
    "/v1/studies/{name}/export",
    response_model=StudyExportResponse,
    responses=error_responses((401, 404, 503), _STUDY_404),
    operation_id="exportStudy",
)
async def export_study(name: str, service: Service) -> Response:
    """The study's file and tidy tables (``steps``, ``participants``; see ``apomdp study
    export``)."""
    service.check_ready()
    service.studies.spec(name)  # 404 for an unknown study
    data = await run_in_threadpool(study_data, service.store, name)
    body = json.dumps(data.to_json(), separators=(",", ":"), allow_nan=False)
    return Response(body, media_type="application/json")
