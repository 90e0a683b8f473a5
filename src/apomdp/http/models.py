"""The service's request and response models (also its OpenAPI schema at ``/openapi.json``).

The session request, :data:`CreateSessionRequest`, is generated from the option table
(:mod:`apomdp.config.fields`): one field per session knob, with its type, description and
range in the schema. The request model checks types only (strictly: no string for a number);
ranges and applicability are checked by :class:`~apomdp.config.session.SessionConfig` with the
table's own messages, so a value is refused with the same words over HTTP as on the command
line.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PlainValidator,
    WithJsonSchema,
    create_model,
    model_validator,
)
from pydantic_core import PydanticCustomError

from apomdp.config.fields import Knob, Surface, knobs
from apomdp.config.kinds import (
    Choice,
    Flag,
    Integer,
    Params,
    Real,
    ScenarioRef,
    SpawnKey,
    Text,
    ValuesSpec,
)
from apomdp.service.views import StepResult


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    @model_validator(mode="before")
    @classmethod
    def _first_unknown_only(cls, data: Any) -> Any:
        """Keep the first unknown key of a body and drop the others before validation: the
        reply names only the first anyway, and one error per key cost ~90 bytes of memory
        per byte of a body of 87,000 unknown keys."""
        if isinstance(data, dict) and len(data) > len(cls.model_fields):
            known = set(cls.model_fields) | {
                f.alias for f in cls.model_fields.values() if f.alias is not None
            }
            first = next((k for k in data if k not in known), None)
            if first is not None:
                return {k: v for k, v in data.items() if k in known or k == first}
        return data


class ValueTablesModel(_Strict):
    """Several value functions and their weights (used as given, not normalised)."""

    functions: list[list[float]] = Field(description="K lists of S numbers: V_k(s) per state")
    weights: list[float] = Field(description="K weights w_k >= 0, not all zero")


def _annotation(knob: Knob) -> Any:
    """The request field's Python type for a knob's kind (``None``: not given)."""
    kind = knob.kind
    if isinstance(kind, ScenarioRef):
        return str | dict[str, Any]
    types: dict[type, Any] = {
        Integer: int | None,
        Real: float | None,
        Flag: bool | None,
        Choice: str | None,
        Text: str | None,
        Params: dict[str, float] | None,
        SpawnKey: list[int] | None,
        ValuesSpec: str | list[float] | ValueTablesModel | None,
    }
    return types[type(kind)]


#: Schema keywords of session fields beyond their kind's (a population's name: as a session id).
FIELD_SCHEMAS: dict[str, dict[str, Any]] = {
    "population": {"pattern": "^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$", "maxLength": 64},
}


def _field(knob: Knob) -> Any:
    required = knob.session_default is None and isinstance(knob.kind, ScenarioRef)
    default = knob.session_default
    help_text = knob.help
    if default not in (None, ()) and not isinstance(knob.kind, Params):
        help_text += f" (default: {default})"
    elif default is None and knob.unset and not required:
        help_text += f" (default: {knob.unset})"
    extra = {**knob.kind.schema(), **FIELD_SCHEMAS.get(knob.name, {})}
    return Field(
        ... if required else None,
        description=f"{help_text}; {knob.kind.describe()}",
        json_schema_extra=extra or None,
    )


def session_request_model() -> type[BaseModel]:
    """The request model of ``POST /v1/sessions``, one field per session knob, and the id."""
    fields: dict[str, Any] = {k.name: (_annotation(k), _field(k)) for k in knobs(Surface.SESSION)}
    fields["id"] = (
        str | None,
        Field(
            None,
            description="the session's id, of the caller's choosing (default: 32 random hex "
            "digits); 1 to 64 letters, digits, '_', '.' or '-', starting with a letter or digit",
            json_schema_extra={"pattern": "^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$", "maxLength": 64},
        ),
    )
    return create_model(
        "CreateSessionRequest",
        __base__=_Strict,
        __doc__="A new session: one user's model (fields from the option table).",
        **fields,
    )


if TYPE_CHECKING:

    class CreateSessionRequest(_Strict):
        """Typed stand-in for the generated model (for the type checker)."""

else:
    CreateSessionRequest = session_request_model()


class CreatedResponse(BaseModel):
    """The new session's id."""

    id: str


def _level(value: Any) -> int | str:
    """A level as the request gives it: an integer, or a label (checked by the scenario)."""
    if isinstance(value, bool) or not isinstance(value, int | str):
        raise PydanticCustomError("level_type", "must be an integer level or a label (a string)")
    return value


#: One variable's observed level: an integer, or a label of a labelled variable (strict: no
#: float, bool or null). One validator rather than ``int | str``, so that a wrong value gives
#: one error at its position (``observation[1]``), not one per alternative.
Level = Annotated[
    int | str,
    PlainValidator(_level),
    WithJsonSchema({"anyOf": [{"type": "integer"}, {"type": "string"}]}),
]


class StepRequest(_Strict):
    """The user's observed state."""

    observation: list[Level] | dict[str, Level] = Field(
        description="the 1-based level of every state variable, or for a variable with level "
        "labels its label: a list in the scenario's order (the session's `variables`), or an "
        "object naming each variable once",
        examples=[
            [2, 1, 3],
            {"satisfaction": 2, "volume": 1, "distance": 3},
            {"satisfaction": 2, "volume": 1, "distance": "far"},
        ],
    )


class RankedAction(BaseModel):
    """An action and its value at the belief."""

    action: int
    action_name: str
    value: float = Field(description="Q(b, a): the best alpha vector of the action at the belief")


class ExplanationModel(BaseModel):
    """Why the action won."""

    suggested_action: int = Field(description="the policy's own action")
    suggested_action_name: str
    override: bool = Field(description="an operator's action was taken instead of the policy's")
    value_impact: float = Field(
        description="expected value impact of the action taken, sum P(s'|s,a) V(s') - V(s) under "
        "the learned model (the SVR term)"
    )
    info_bonus: float = Field(
        description="what the reward scheme adds to it (ISVR's entropy term, a count bonus): "
        "reward - value_impact"
    )
    top: list[RankedAction] = Field(description="the best actions at the belief, best first")


class StudyLinkModel(BaseModel):
    """A session's place in a user study."""

    study: str
    participant: str
    condition: str
    position: int = Field(description="the participant's n-th session (1-based)")


class OperatorModel(BaseModel):
    """A session's operator state and progress."""

    paused: bool = Field(description="steps are refused (409) until resumed")
    pending_override: int | None = Field(
        description="the action the next step answers instead of the policy's (null: none)"
    )
    pending_override_name: str | None
    excluded: str | None = Field(description="why it is excluded from analysis (null: included)")
    finished: str | None = Field(description="why an operator ended it (null: not ended by hand)")
    complete: bool = Field(description="it takes no more steps (length reached or finished)")
    active_seconds: float = Field(description="first to last step, pauses excluded")
    study: StudyLinkModel | None = Field(description="its study (null: none)")
    max_steps: int | None = Field(description="the study's session length in steps")
    max_minutes: float | None = Field(description="the study's session length in active minutes")


class EventModel(BaseModel):
    """Something an operator did to a session."""

    seq: int = Field(description="its number in the session, from 1")
    at: float = Field(description="wall time, seconds since the epoch")
    step: int = Field(description="the session's steps when it happened")
    kind: str = Field(
        description="annotation, pause, resume, override, cancel_override, undo, exclude, "
        "include or finish"
    )
    detail: dict[str, Any] = Field(
        description="annotation: text; override: action, action_name; undo: step, "
        "observation, action_name; exclude, finish: reason"
    )


class EventResponse(BaseModel):
    """The event recorded and the session's operator state after it."""

    event: EventModel
    operator: OperatorModel


class EventsResponse(BaseModel):
    """A session's operator events, in order, and its operator state."""

    events: list[EventModel]
    operator: OperatorModel


class AnnotationRequest(_Strict):
    """A note on the session now."""

    text: str = Field(description="1 to 2000 characters", examples=["participant laughed"])


class OverrideRequest(_Strict):
    """The action the next step answers instead of the policy's."""

    action: int | str = Field(description="an action's name or index", examples=["volume_up"])


class ReasonRequest(_Strict):
    """Why (excluding or ending a session)."""

    reason: str = Field(description="1 to 2000 characters", examples=["participant left early"])


class FinishRequest(_Strict):
    """Ending a session early."""

    reason: str | None = Field(None, description="why (default: ended by the operator)")


def _reply_model() -> type[BaseModel]:
    """``StepResponse``: the fields of :class:`~apomdp.service.views.StepResult`, in its order,
    with its defaults and its wire descriptions (the explanation as :class:`ExplanationModel`)."""
    hints = typing.get_type_hints(StepResult)
    wire_types: dict[str, Any] = {"explanation": ExplanationModel | None}
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(StepResult):
        default = ... if f.default is dataclasses.MISSING else f.default
        fields[f.name] = (
            wire_types.get(f.name, hints[f.name]),
            Field(default, description=f.metadata["wire"]),
        )
    return create_model(
        "StepResponse", __doc__="The robot's next action.", __module__=__name__, **fields
    )


#: The robot's next action: generated from :class:`~apomdp.service.views.StepResult`.
StepResponse = _reply_model()


class SessionSummary(BaseModel):
    """One line of the session list."""

    id: str
    created: float
    scenario: str
    reward: str = Field(description="the reward scheme or exploration strategy")
    steps: int
    policy_version: int
    last_action: int | None
    last_action_name: str | None = Field(description="the last action's name (null: no step)")
    mean_entropy: float
    top3_share: float | None = Field(
        description="share of steps whose observed state is among the 3 highest-ranked (ties "
        "broken by state index: the paper's t_3)"
    )
    top_value_share: float | None = Field(
        None,
        description="share of steps whose state's value is at least the third-best value, ties "
        "included (with V = 10 * satisfaction: every state of the best satisfaction)",
    )
    cumulative_reward: float = Field(0.0, description="R_c: the model rewards summed")
    operator: OperatorModel | None = Field(None, description="operator state and study")


class PriorDescription(BaseModel):
    """A fitted population prior."""

    kind: str = Field(description="pooled or mixture")
    factored: bool = Field(False, description="fit on a factored learner's factor cells")
    users: int = Field(description="sessions it was fit from")
    types: int = Field(description="user types found (1 for pooled)")
    weights: list[float] = Field(description="the types' weights (sum 1)")
    prior_cells: int = Field(description="transition cells some member made (the support)")


class SessionPopulationModel(BaseModel):
    """A session's population and the prior it started from."""

    name: str
    kind: str = Field(description="the prior: none (joined without using it), pooled, mixture")
    members: int = Field(
        description="sessions the prior was fit from, as of this session's creation (0: the "
        "flat prior)"
    )
    member_steps: int = Field(description="their steps used, in all (each one's first n)")
    prior: PriorDescription | None = Field(description="the fitted prior (null: flat)")
    type_posterior: list[float] | None = Field(
        description="mixture: the posterior over the types now, P(k | this session's counts)"
    )
    digest: str | None = Field(description="hash of the prior's arrays (null: flat)")


class SessionResponse(SessionSummary):
    """A session's configuration and progress."""

    config: dict[str, Any]
    variables: dict[str, int]
    actions: list[str]
    n_states: int
    samples: int = Field(description="transitions integrated (steps - 1, or 0)")
    policy_digest: str = Field(description="hash of the acting policy's alpha vectors")
    replanning: bool = Field(description="a background re-plan is running")
    last_observation: list[int] | None
    replay_mismatches: int = Field(description="restored actions that differ from the log")
    values: ValueTablesModel = Field(description="the effective value functions")
    reward_params: dict[str, Any] = Field(
        description="its effective knobs (defaults and derived values included)"
    )
    learning: dict[str, Any] = Field(
        description="the learner: prior, forgetting, forgetting_mode, window, factored"
    )
    solve: dict[str, Any] = Field(
        description="the acting policy's solve: solver, stopped (converged, stalled, timeout, "
        "max_iterations, max_alpha_vectors), seconds, and the solver's figures (SARSOP: lower, "
        "upper, gap at the root belief; QMDP: the MDP's iterations and residual)",
        examples=[{"solver": "qmdp", "stopped": "converged", "seconds": 0.002}],
    )
    population: SessionPopulationModel | None = Field(
        None, description="the population the session joined and its prior (null: none)"
    )
    plan_age: int = Field(0, description="samples learned since the acting policy's model")
    explanation: ExplanationModel | None = Field(
        None, description="why the last step's action won (null: no step yet)"
    )


class PopulationSessionModel(BaseModel):
    """One session of a population."""

    id: str
    steps: int


class PopulationResponse(BaseModel):
    """A population: its sessions, and the prior a session created now would start from."""

    name: str
    n_states: int
    n_actions: int
    sessions: list[PopulationSessionModel] = Field(description="its sessions, oldest first")
    samples: int = Field(description="their transitions, in all (steps - 1 each)")
    kind: str = Field(description="the kind asked for (query prior)")
    next_prior: PriorDescription | None = Field(
        description="what a new session of that kind would start from (fit with seed 0); "
        "null: the flat prior (no session has a transition yet, or prior=none)"
    )


class SessionListResponse(BaseModel):
    """All live sessions, oldest first."""

    sessions: list[SessionSummary]


class FactorModel(BaseModel):
    """One variable's factor of a factored model."""

    variable: str
    parents: list[str] = Field(description="the variables its next level depends on")
    counts: list[list[list[float]]] = Field(
        description="N[action][parent configuration, C order over parents][next level]"
    )


class ModelResponse(BaseModel):
    """The learned (effective) transition counts."""

    n_states: int
    n_actions: int
    prior: float
    samples: int = Field(description="transitions integrated")
    effective_samples: float = Field(
        description="total effective count (less than samples with forgetting or a window)"
    )
    cells: list[tuple[int, int, int, int | float]] = Field(
        description="observed cells [action, state, next_state, count] of a flat model "
        "(after forgetting, inside the window); empty for a factored model"
    )
    factors: list[FactorModel] = Field(description="a factored model's tables (else empty)")


class HealthResponse(BaseModel):
    """The service is up and ready."""

    status: str = Field(description='always "ok"', examples=["ok"])


class ErrorResponse(BaseModel):
    """Every error: one line naming the field."""

    detail: str


@dataclass(frozen=True)
class ErrorDoc:
    """How an error status is documented: what it means, and example details by name."""

    description: str
    examples: Mapping[str, str]


#: The error statuses' documentation, unless an operation gives its own.
ERROR_DOCS: dict[int, ErrorDoc] = {
    400: ErrorDoc(
        "Malformed JSON",
        {"malformed": "body: malformed JSON (Expecting ',' delimiter at position 17)"},
    ),
    401: ErrorDoc(
        "Missing or wrong bearer token (only when the server has one)",
        {"token": "authorization: missing or invalid bearer token"},
    ),
    404: ErrorDoc("No such session", {"session": "session: no session '0f3c9a'"}),
    409: ErrorDoc(
        "The session's or study's state refuses it now",
        {
            "paused": "session: ward.P01.1 is paused by the operator; retry after resume",
            "complete": "session: ward.P01.1 is complete after 40 steps: its length (40 steps) "
            "is reached",
        },
    ),
    413: ErrorDoc(
        "Request body over the size limit",
        {"size": "body: larger than the limit of 1048576 bytes"},
    ),
    415: ErrorDoc(
        "Body is not JSON (and not declared as application/json)",
        {"not_json": "body: send a JSON object (Content-Type: application/json)"},
    ),
    422: ErrorDoc("A field is missing, unknown, of the wrong type or out of range", {}),
    429: ErrorDoc("Too many sessions", {"sessions": "sessions: at most 10000 sessions at once"}),
    503: ErrorDoc(
        "Restoring stored sessions, shutting down, or the session store failed; retry later",
        {
            "restoring": "service: restoring sessions (3 of 40); retry shortly",
            "shutting_down": "service: shutting down",
            "storage": "db: cannot record the step: disk full",
        },
    ),
}


def error_responses(
    codes: Iterable[int], docs: Mapping[int, ErrorDoc] | None = None
) -> dict[int | str, dict[str, Any]]:
    """The OpenAPI ``responses`` of the error statuses ``codes``, each with example bodies.

    Parameters
    ----------
    codes
        The statuses the operation can answer.
    docs
        The operation's own documentation of some of them (else :data:`ERROR_DOCS`).

    Raises
    ------
    ValueError
        If a status is documented without an example.
    """
    out: dict[int | str, dict[str, Any]] = {}
    for code in codes:
        doc = (docs or {}).get(code, ERROR_DOCS[code])
        if not doc.examples:
            raise ValueError(f"no example for status {code}")
        examples = {name: {"value": {"detail": d}} for name, d in doc.examples.items()}
        out[code] = {
            "model": ErrorResponse,
            "description": doc.description,
            "content": {"application/json": {"examples": examples}},
        }
    return out


#: The OpenAPI tags, in the order the docs show them.
TAGS: list[dict[str, Any]] = [
    {"name": "sessions", "description": "Start, list, inspect and end sessions (one per user)."},
    {"name": "steps", "description": "Report the user's observed state; get the next action."},
    {"name": "model", "description": "What a session has learned: its transition counts."},
    {
        "name": "operator",
        "description": "What an operator does to a live session: annotate, pause and resume, "
        "override the next action, undo the last step, exclude it, end it.",
    },
    {
        "name": "studies",
        "description": "User studies: create from a study file, enrol participants (conditions "
        "and order by the design), follow, close, import questionnaire answers, export.",
    },
    {
        "name": "populations",
        "description": "Named groups of sessions: a new session's prior is fit from them.",
    },
    {"name": "health", "description": "Liveness and readiness probe (no token needed)."},
]

#: One message for a wrong-typed value of a union field (instead of one per alternative).
UNION_MESSAGES = {
    "observation": "must be a list of levels or an object of variable = level",
    "scenario": "must be a scenario name or a scenario object",
    "values": 'must be an expression, a list of numbers, or {"functions": [[...]], '
    '"weights": [...]}',
}
