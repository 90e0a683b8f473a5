"""Request and reply models of the study routes (also their OpenAPI schema)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class CreateStudyRequest(_Strict):
    """A study file."""

    source: str = Field(description="the study file's TOML text")
    scenario: str | dict[str, Any] | None = Field(
        None,
        description="the scenario to use instead of the file's `scenario` (needed when it "
        "names a scenario file: that file's content as an object)",
    )


class EnrolRequest(_Strict):
    """A participant to enrol."""

    participant: str = Field(description="the participant's id", examples=["P01"])
    replaces: str | None = Field(
        None,
        description="an enrolled participant this one replaces: the new one takes its "
        "counterbalancing slot (its conditions and order)",
    )


class AnswersRequest(_Strict):
    """Questionnaire answers as CSV text."""

    questionnaire: str | None = Field(
        None, description="which of the study's questionnaires (default: its only one)"
    )
    csv: str = Field(
        description="a header row (participant, order for a questionnaire after every session, "
        "one column per item), then one row per participant (and session)"
    )
    source: str = Field("answers.csv", description="the file's name, for messages")


class AnswersResponse(BaseModel):
    """What was imported."""

    study: str
    questionnaire: str
    rows: int = Field(description="answer rows imported")
    replaced: int = Field(description="of which replaced earlier answers")
    participants: list[str]


class StudySessionModel(BaseModel):
    """One session of a participant."""

    id: str
    condition: str
    position: int = Field(description="its place in the participant's order (1-based)")
    steps: int
    state: str = Field(description="pending, running, paused or complete")
    excluded: str | None = Field(description="why it is excluded from analysis (null: included)")
    finished: str | None = Field(description="why an operator ended it early (null: not)")


class ParticipantResponse(BaseModel):
    """A participant's assignment and progress."""

    participant: str
    seq: int = Field(description="enrolment order (0-based)")
    slot: int = Field(description="counterbalancing slot (a replacement takes the replaced one's)")
    enrolled: float = Field(description="wall time of the enrolment")
    replaces: str | None
    conditions: list[str] = Field(description="the conditions, in session order")
    sessions: list[StudySessionModel]
    state: str = Field(description="waiting, running, done or replaced (withdrawn)")
    next_session: str | None = Field(description="the session to run next (null: done)")


class StudyResponse(BaseModel):
    """A study's status."""

    name: str
    description: str
    scenario: str
    design: str = Field(description="between or within")
    conditions: list[str]
    sessions_per_participant: int
    length: str = Field(description="when a session is complete, e.g. '40 steps'")
    max_steps: int | None
    max_minutes: float | None
    seed: int = Field(description="root seed of the counterbalancing and of every session")
    questionnaires: list[str]
    planned: int = Field(description="participants planned")
    enrolled: int
    waiting: int = Field(description="participants enrolled whose sessions have not started")
    running: int
    done: int
    replaced: int = Field(0, description="participants withdrawn: another took their slot")
    created: float
    closed: float | None = Field(description="wall time it was closed (null: open)")
    participants: list[ParticipantResponse] = Field(description="in enrolment order")
    next_participant: str | None = Field(
        description="the first enrolled participant still waiting (null: none)"
    )
    next_assignment: list[str] = Field(
        description="the conditions the next participant enrolled will get (empty: closed)"
    )


class StudySummary(BaseModel):
    """One line of the study list."""

    name: str
    design: str
    conditions: list[str]
    planned: int
    enrolled: int
    waiting: int
    running: int
    done: int
    replaced: int = 0
    closed: float | None


class StudyListResponse(BaseModel):
    """Every study, oldest first."""

    studies: list[StudySummary]


class TableModel(BaseModel):
    """A tidy table."""

    columns: list[str]
    rows: list[list[Any]]


class StudyExportResponse(BaseModel):
    """A study's stored file and its tidy tables."""

    study: dict[str, Any] = Field(description="source (the file's text), scenario and seed")
    created: float
    closed: float | None
    steps: TableModel = Field(description="one row per step")
    participants: TableModel = Field(description="one row per participant and session")
