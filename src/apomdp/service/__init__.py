"""The session service: robot sessions that learn and plan, stored so they survive restarts.

No HTTP here (the adapters are :mod:`apomdp.http`, :mod:`apomdp.frontends`; a session's
configuration is :mod:`apomdp.config.session`). One live session (:mod:`~apomdp.service.session`,
with its background planning :mod:`~apomdp.service.session_plans`, its replay
:mod:`~apomdp.service.session_replay`, its views :mod:`~apomdp.service.session_views`, its
restore :mod:`~apomdp.service.session_restore` and the operator's actions of
:mod:`~apomdp.service.operator` and :mod:`~apomdp.service.events`), the service of many
(:mod:`~apomdp.service.sessions`), what it reports (:mod:`~apomdp.service.views`, the one
declaration of the step reply; :mod:`~apomdp.service.history`) and how it fails
(:mod:`~apomdp.service.errors`); the SQLite store (:mod:`~apomdp.service.store`, its schema
:mod:`~apomdp.service.store_schema` and rows :mod:`~apomdp.service.store_rows`,
:mod:`~apomdp.service.checkpointer`, :mod:`~apomdp.service.study_store`), user studies
(:mod:`~apomdp.service.studies`), populations (:mod:`~apomdp.service.populations`) and planning
in worker processes (:mod:`~apomdp.service.plan_workers`, :mod:`~apomdp.service.plan_mirror`).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.service.errors import Conflict, LimitExceeded, NotFound, Unavailable
    from apomdp.service.planner_defaults import default_planners, default_threads
    from apomdp.service.session import NewLiveSession, Session
    from apomdp.service.session_replay import ReplayedStep
    from apomdp.service.session_restore import restore_session
    from apomdp.service.session_types import Decision, StudyBinding
    from apomdp.service.sessions import SessionService, planner_pools
    from apomdp.service.store import (
        EventRow,
        Membership,
        MemberSteps,
        NewSession,
        PlanRow,
        StepDetail,
        StepRow,
        Store,
        StoredSession,
        StoreError,
        StudyLink,
        default_db_path,
        insert_session,
    )
    from apomdp.service.studies import (
        MAX_STUDIES,
        ParticipantView,
        StudyRegistry,
        StudySessionView,
        StudyView,
        session_id_of,
    )
    from apomdp.service.views import (
        Explanation,
        FactorTable,
        ModelSnapshot,
        OperatorView,
        PopulationSummary,
        SessionHistory,
        SessionPopulation,
        SessionStatus,
        StepRecord,
        StepResult,
        VariableInfo,
    )

#: Where each public name lives (imported on first use).
_NAMES = {
    "Conflict": "apomdp.service.errors",
    "Decision": "apomdp.service.session_types",
    "EventRow": "apomdp.service.store",
    "Explanation": "apomdp.service.views",
    "FactorTable": "apomdp.service.views",
    "LimitExceeded": "apomdp.service.errors",
    "MAX_STUDIES": "apomdp.service.studies",
    "MemberSteps": "apomdp.service.store",
    "Membership": "apomdp.service.store",
    "ModelSnapshot": "apomdp.service.views",
    "NewLiveSession": "apomdp.service.session",
    "NewSession": "apomdp.service.store",
    "NotFound": "apomdp.service.errors",
    "OperatorView": "apomdp.service.views",
    "ParticipantView": "apomdp.service.studies",
    "PlanRow": "apomdp.service.store",
    "PopulationSummary": "apomdp.service.views",
    "ReplayedStep": "apomdp.service.session_replay",
    "Session": "apomdp.service.session",
    "SessionHistory": "apomdp.service.views",
    "SessionPopulation": "apomdp.service.views",
    "SessionService": "apomdp.service.sessions",
    "SessionStatus": "apomdp.service.views",
    "StepDetail": "apomdp.service.store",
    "StepRecord": "apomdp.service.views",
    "StepResult": "apomdp.service.views",
    "StepRow": "apomdp.service.store",
    "Store": "apomdp.service.store",
    "StoreError": "apomdp.service.store",
    "StoredSession": "apomdp.service.store",
    "StudyBinding": "apomdp.service.session_types",
    "StudyLink": "apomdp.service.store",
    "StudyRegistry": "apomdp.service.studies",
    "StudySessionView": "apomdp.service.studies",
    "StudyView": "apomdp.service.studies",
    "Unavailable": "apomdp.service.errors",
    "VariableInfo": "apomdp.service.views",
    "default_db_path": "apomdp.service.store",
    "default_planners": "apomdp.service.planner_defaults",
    "default_threads": "apomdp.service.planner_defaults",
    "insert_session": "apomdp.service.store",
    "planner_pools": "apomdp.service.sessions",
    "restore_session": "apomdp.service.session_restore",
    "session_id_of": "apomdp.service.studies",
}

__all__ = [
    "MAX_STUDIES",
    "Conflict",
    "Decision",
    "EventRow",
    "Explanation",
    "FactorTable",
    "LimitExceeded",
    "MemberSteps",
    "Membership",
    "ModelSnapshot",
    "NewLiveSession",
    "NewSession",
    "NotFound",
    "OperatorView",
    "ParticipantView",
    "PlanRow",
    "PopulationSummary",
    "ReplayedStep",
    "Session",
    "SessionHistory",
    "SessionPopulation",
    "SessionService",
    "SessionStatus",
    "StepDetail",
    "StepRecord",
    "StepResult",
    "StepRow",
    "Store",
    "StoreError",
    "StoredSession",
    "StudyBinding",
    "StudyLink",
    "StudyRegistry",
    "StudySessionView",
    "StudyView",
    "Unavailable",
    "VariableInfo",
    "default_db_path",
    "default_planners",
    "default_threads",
    "insert_session",
    "planner_pools",
    "restore_session",
    "session_id_of",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
