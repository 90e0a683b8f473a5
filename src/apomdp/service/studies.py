"""User studies in the service: create a study, enrol participants, follow and close it.

A study (:mod:`apomdp.studies.spec`) is created from its file and stored; enrolling a
participant assigns the condition(s) and their order by the study's design
(:meth:`~apomdp.studies.spec.StudySpec.assignment`) and creates all of the participant's sessions
at once, in one transaction with the participant's record, under the ids
``<study>.<participant>.<position>``. Every session carries its study, participant, condition and
position, and its study decides when it may step
(:class:`~apomdp.service.session_types.StudyBinding`):

- never once the study is closed (409);
- the participant's sessions in their order: a session waits until the earlier ones are complete
  (or excluded from the analysis) (409);
- a session is complete once the study's session length is reached, or an operator finished it.

The counterbalancing slot of the ``n``-th participant is ``n`` (0-based, counting only
participants who replace nobody); a replacement (``replaces``) takes the replaced participant's
slot, so the design stays balanced when a participant drops out.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from typing import Any, Protocol

from apomdp.errors import ValidationError
from apomdp.service.errors import Conflict, NotFound
from apomdp.service.events import OperatorState
from apomdp.service.session import NewLiveSession, Session
from apomdp.service.session_types import StudyBinding
from apomdp.service.store import Store, StudyLink, insert_session
from apomdp.service.study_store import (
    StoredAnswers,
    StoredParticipant,
    close_study,
    insert_participant,
    insert_study,
    load_studies,
    save_answers,
)
from apomdp.studies.instruments import AnswerRow
from apomdp.studies.spec import (
    PARTICIPANT_ID,
    Questionnaire,
    StudySpec,
    check_name,
    parse_study,
    study_from_json,
)


class SessionHost(Protocol):
    """What the registry needs of the session service that runs the studies' sessions."""

    @property
    def store(self) -> Store:
        """The store the studies are kept in."""
        ...

    def session(self, session_id: str) -> Session:
        """A live session (:class:`NotFound` if there is none)."""
        ...

    def served(self, session_id: str) -> Session | None:
        """The session if this service writes it now (``None``: another replica does, or
        none), never moved here to be looked at."""
        ...

    @property
    def shared(self) -> bool:
        """Whether other replicas serve the same store (their studies change under this one)."""
        ...

    def check_ready(self) -> None:
        """Raise while restoring or shutting down."""
        ...

    def check(self, config: Mapping[str, Any]) -> None:
        """Refuse a session configuration this service would refuse (its limits)."""
        ...

    def prepare(
        self,
        config: Mapping[str, Any],
        session_id: str | None = None,
        study: StudyBinding | None = None,
    ) -> NewLiveSession:
        """A session checked and built, not yet recorded or served."""
        ...

    def add(self, sessions: Sequence[NewLiveSession]) -> None:
        """Serve sessions whose rows are recorded."""
        ...

    def creating(self, ids: Iterable[str]) -> AbstractContextManager[None]:
        """One creation at a time, ``ids`` checked free (:class:`Conflict` if one is taken)."""
        ...


#: Most studies one service keeps.
MAX_STUDIES = 1_000


def session_id_of(study: str, participant: str, position: int) -> str:
    """The id of a participant's ``position``-th session (1-based)."""
    return f"{study}.{participant}.{position}"


def checked_answers(
    study: str,
    questionnaire: Questionnaire,
    rows: Sequence[AnswerRow],
    sessions: Mapping[str, int],
    at: float | None = None,
) -> list[StoredAnswers]:
    """The rows to store (recorded at wall time ``at``, default now).

    Parameters
    ----------
    study
        The study's name (in messages).
    questionnaire
        The study's questionnaire the rows answer.
    rows
        The answer sheets, checked against the instrument already.
    sessions
        Every enrolled participant and how many sessions it has.

    Raises
    ------
    ValidationError
        Naming ``participant`` (not enrolled) or ``order`` (no such session).
    """
    now = time.time() if at is None else at
    out = []
    for r in rows:
        n = sessions.get(r.participant)
        if n is None:
            raise ValidationError("participant", f"{r.participant} is not enrolled in {study}")
        if questionnaire.per == "session" and not 1 <= r.position <= n:
            raise ValidationError("order", f"{r.participant} has sessions 1..{n}, got {r.position}")
        out.append(
            StoredAnswers(questionnaire.name, r.participant, r.position, dict(r.answers), now)
        )
    return out


# ---------------------------------------------------------------------- views
@dataclass(frozen=True)
class StudySessionView:
    """One session of a participant, as a study's status reports it.

    ``state``: ``pending`` (no step yet), ``running``, ``paused`` or ``complete``.
    """

    id: str
    condition: str
    position: int
    steps: int
    state: str
    excluded: str | None
    finished: str | None


@dataclass(frozen=True)
class ParticipantView:
    """A participant: enrolment, assignment and progress.

    ``state``: ``waiting`` (no session started), ``running``, ``done`` (every session complete
    or excluded) or ``replaced`` (another participant took its slot: withdrawn);
    ``next_session``: the session to run next (``None``: done or replaced).
    """

    participant: str
    seq: int
    slot: int
    enrolled: float
    replaces: str | None
    conditions: tuple[str, ...]
    sessions: tuple[StudySessionView, ...]
    state: str
    next_session: str | None


@dataclass(frozen=True)
class StudyView:
    """A study's status: who is done, who is running, who is next."""

    name: str
    description: str
    scenario: str
    design: str
    conditions: tuple[str, ...]
    sessions_per_participant: int
    length: str
    max_steps: int | None
    max_minutes: float | None
    seed: int
    questionnaires: tuple[str, ...]
    planned: int
    created: float
    closed: float | None
    participants: tuple[ParticipantView, ...]
    next_participant: str | None
    next_assignment: tuple[str, ...]

    @property
    def counts(self) -> dict[str, int]:
        """Participants by state (``waiting``, ``running``, ``done``, ``replaced``)."""
        out = {"waiting": 0, "running": 0, "done": 0, "replaced": 0}
        for p in self.participants:
            out[p.state] += 1
        return out


# -------------------------------------------------------------------- runtime
#: Seconds a replica keeps the studies it read back before reading them again (see
#: :meth:`StudyRegistry._refresh`): another replica's close is honoured within this.
REREAD_SECONDS = 1.0


@dataclass(frozen=True)
class _Progress:
    """Where one study session stands (for views and the order of a participant's sessions)."""

    steps: int
    complete: bool
    paused: bool
    excluded: str | None
    finished: str | None


def _check_unchanged(db: Any, study: str, participant: str, seq: int) -> None:
    """(in the enrolment's transaction) Lock the study's row and refuse the enrolment if the
    study was closed or gained a participant since it was prepared (by another replica)."""
    db.execute("UPDATE studies SET name = name WHERE name = ?", (study,))
    row = db.execute("SELECT closed FROM studies WHERE name = ?", (study,)).fetchone()
    if row is None or row[0] is not None:
        raise Conflict("study", f"{study} is closed: no more participants")
    taken = db.execute(
        "SELECT participant FROM study_participants WHERE study = ?", (study,)
    ).fetchall()
    if participant in {str(r[0]) for r in taken}:
        raise Conflict("participant", f"{participant} is enrolled in {study} already")
    if len(taken) != seq:
        raise Conflict(
            "participant",
            f"another replica enrolled a participant in {study} meanwhile; enrol {participant} "
            "again",
        )


@dataclass
class _Participant:
    record: StoredParticipant
    conditions: tuple[str, ...]
    sessions: tuple[str, ...]  # ids, by position


@dataclass
class _Study:
    spec: StudySpec
    created: float
    closed: float | None = None
    participants: dict[str, _Participant] = field(default_factory=dict)

    def next_slot(self) -> int:
        return sum(1 for p in self.participants.values() if p.record.replaces is None)

    def replaced(self) -> set[str]:
        """The participants someone replaces (withdrawn: their sessions take no more steps)."""
        return {p.record.replaces for p in self.participants.values() if p.record.replaces}


class StudyRegistry:
    """The studies of one session service.

    Parameters
    ----------
    service
        The session service whose store holds the studies and which serves their sessions.
    """

    def __init__(self, service: SessionHost) -> None:
        self._service = service
        self._studies: dict[str, _Study] = {}
        self._lock = threading.Lock()
        self._read_at = -float("inf")  # (a replica: when the studies were last read back)
        #: Studies that could not be read back (name -> why).
        self.restore_errors: dict[str, str] = {}

    # ------------------------------------------------------------- internals
    def _study(self, name: str) -> _Study:
        study = self._studies.get(name)
        if study is None:
            raise NotFound("study", f"no study {name!r}")
        return study

    def _session(self, sid: str) -> Session | None:
        try:
            return self._service.session(sid)
        except NotFound:
            return None

    def _progress(self, sid: str, spec: StudySpec) -> _Progress | None:
        """Where session ``sid`` stands: from the live session if this service writes it, else
        (another replica does) from the store, without moving it here; ``None``: none."""
        live = self._service.served(sid) if self._service.shared else self._session(sid)
        if live is not None:
            op = live.operator
            return _Progress(live.steps, live.complete, op.paused, op.excluded, op.finished)
        if not self._service.shared:
            return None
        got = self._service.store.progress(sid)
        if got is None:
            return None
        steps, first, last, events = got
        op_state = OperatorState.replay(events)
        done = op_state.finished is not None or spec.length.reached(
            steps, op_state.active_seconds(first, last)
        )
        return _Progress(steps, done, op_state.paused, op_state.excluded, op_state.finished)

    def _refresh(self, force: bool = False) -> None:
        """(a replica) Read the studies back from the store, at most once a second unless
        ``force``: other replicas enrol participants and close studies too."""
        if not self._service.shared:
            return
        now = time.monotonic()
        with self._lock:
            if not force and now - self._read_at < REREAD_SECONDS:
                return
            self._read_at = now
            fresh = StudyRegistry(self._service)
            fresh.restore()
            self._studies = fresh._studies
            self.restore_errors = fresh.restore_errors

    def binding(self, link: StudyLink) -> StudyBinding:
        """What a study session needs of its study (length and gate)."""
        first = self._study(link.study)

        def gate() -> None:
            self._refresh()
            study = self._studies.get(link.study, first)
            if study.closed is not None:
                raise Conflict("study", f"{link.study} is closed: its sessions take no more steps")
            if link.participant in study.replaced():
                raise Conflict(
                    "participant", f"{link.participant} is replaced in {link.study}: its sessions "
                    "take no more steps",
                )  # fmt: skip
            p = study.participants.get(link.participant)
            for sid in () if p is None else p.sessions[: link.position - 1]:
                s = self._progress(sid, study.spec)
                if s is not None and not s.complete and s.excluded is None:
                    raise Conflict(
                        "session",
                        f"{session_id_of(link.study, link.participant, link.position)} waits for "
                        f"{sid}, the participant's earlier session, to be complete",
                    )

        return StudyBinding(link, first.spec.length, gate)

    # ------------------------------------------------------------------- API
    def restore(self) -> None:
        """Read the stored studies back (before their sessions are restored)."""
        for stored in load_studies(self._service.store):
            if stored.name in self._studies:  # restored already (its sessions hold it)
                continue
            try:
                spec = study_from_json(stored.spec)
            except ValidationError as e:
                self.restore_errors[stored.name] = str(e)
                continue
            study = _Study(spec, stored.created, stored.closed)
            by_participant: dict[str, list[tuple[int, str, str]]] = {}
            for s in stored.sessions:
                by_participant.setdefault(s.participant, []).append(
                    (s.position, s.session, s.condition)
                )
            for p in stored.participants:
                rows = sorted(by_participant.get(p.participant, []))
                study.participants[p.participant] = _Participant(
                    p, tuple(c for _, _, c in rows), tuple(sid for _, sid, _ in rows)
                )
            self._studies[stored.name] = study

    def create(self, source: str, scenario: str | Mapping[str, Any] | None = None) -> StudyView:
        """Create a study from its file's text (and the scenario it names, if a file).

        Raises
        ------
        ValidationError
            Naming the file's key, or ``name`` if a study of that name exists.
        """
        self._refresh(force=True)
        if not isinstance(source, str):
            raise ValidationError("source", "must be the study file's text")
        spec = parse_study(source, "study", scenario=scenario)
        for c in spec.conditions:  # against this service's limits (the file checked the rest)
            try:
                self._service.check(spec.session_config(c.name, 0, 1))
            except ValidationError as e:
                where = f"conditions.{c.name}"
                field = f"{where}.{e.field}" if e.field else where
                raise ValidationError(field, e.message) from None
        with self._lock:
            self._service.check_ready()
            if spec.name in self._studies:
                raise Conflict("name", f"a study {spec.name!r} exists already")
            if len(self._studies) >= MAX_STUDIES:
                raise Conflict("studies", f"at most {MAX_STUDIES} studies")
            created = time.time()
            with self._service.store.transaction("create the study") as db:
                insert_study(db, spec.name, spec.to_json(), created)
            self._studies[spec.name] = _Study(spec, created)
        return self.get(spec.name)

    def names(self) -> list[str]:
        """The studies' names, oldest first."""
        self._refresh()
        with self._lock:
            return list(self._studies)

    def spec(self, name: str) -> StudySpec:
        """A study's checked file."""
        self._refresh()
        with self._lock:
            return self._study(name).spec

    def enrol(self, name: str, participant: str, replaces: str | None = None) -> ParticipantView:
        """Enrol a participant: assign the condition(s) and order, create the sessions.

        Raises
        ------
        NotFound
            No such study (or no participant ``replaces``).
        Conflict
            The study is closed, the participant is enrolled already, or ``replaces`` is
            replaced already.
        ValidationError
            A malformed participant id.
        """
        self._refresh(force=True)
        check_name(PARTICIPANT_ID, participant, "participant", "a participant id")
        with self._lock:
            self._service.check_ready()
            study = self._study(name)
            if study.closed is not None:
                raise Conflict("study", f"{name} is closed: no more participants")
            if participant in study.participants:
                raise Conflict("participant", f"{participant} is enrolled in {name} already")
            slot = study.next_slot()
            if replaces is not None:
                old = study.participants.get(replaces)
                if old is None:
                    raise NotFound("replaces", f"no participant {replaces!r} in {name}")
                taken = [p for p in study.participants.values() if p.record.replaces == replaces]
                if taken:
                    raise Conflict(
                        "replaces",
                        f"{replaces} is replaced by {taken[0].record.participant} already",
                    )
                slot = old.record.slot
            seq = len(study.participants)
            conditions = study.spec.assignment(slot)
            prepared = []
            for k, condition in enumerate(conditions, start=1):
                link = StudyLink(name, participant, condition, k)
                config = study.spec.session_config(condition, seq, k)
                sid = session_id_of(name, participant, k)
                prepared.append(self._service.prepare(config, sid, self.binding(link)))
            record = StoredParticipant(participant, seq, slot, time.time(), replaces)
            with self._service.creating(p.session.id for p in prepared):
                with self._service.store.transaction("enrol the participant") as db:
                    _check_unchanged(db, name, participant, seq)
                    for new in prepared:
                        insert_session(db, new.row)
                    insert_participant(db, name, record)
                    self._service.store.own(db, [p.session.id for p in prepared])
                self._service.add(prepared)
            study.participants[participant] = _Participant(
                record, conditions, tuple(p.session.id for p in prepared)
            )
        return self.participant(name, participant)

    def close(self, name: str) -> StudyView:
        """Close a study: no more enrolments, and its sessions take no more steps.

        Raises
        ------
        Conflict
            If it is closed already.
        """
        self._refresh(force=True)
        with self._lock:
            study = self._study(name)
            if study.closed is not None:
                raise Conflict("study", f"{name} is closed already")
            at = time.time()
            close_study(self._service.store, name, at)
            study.closed = at
        return self.get(name)

    def save_answers(self, name: str, questionnaire: str | None, rows: Sequence[AnswerRow]) -> int:
        """Store checked questionnaire answers (all in one transaction); returns how many
        replaced earlier answers.

        Raises
        ------
        ValidationError
            A participant not enrolled, or a position the participant has no session at.
        """
        self._refresh(force=True)
        with self._lock:
            study = self._study(name)
            q = study.spec.questionnaire(questionnaire)
            sessions = {p: len(x.sessions) for p, x in study.participants.items()}
            stored = checked_answers(name, q, rows, sessions)
            return save_answers(self._service.store, name, q.name, stored)

    # ----------------------------------------------------------------- views
    def _session_view(
        self, sid: str, condition: str, position: int, spec: StudySpec
    ) -> StudySessionView:
        s = self._progress(sid, spec)
        if s is None:  # not restored (its record could not be read): shown as pending
            return StudySessionView(sid, condition, position, 0, "pending", None, None)
        if s.complete:
            state = "complete"
        elif s.paused:
            state = "paused"
        else:
            state = "running" if s.steps else "pending"
        return StudySessionView(sid, condition, position, s.steps, state, s.excluded, s.finished)

    def _participant_view(
        self, p: _Participant, spec: StudySpec, replaced: bool = False
    ) -> ParticipantView:
        sessions = tuple(
            self._session_view(sid, c, k, spec)
            for k, (sid, c) in enumerate(zip(p.sessions, p.conditions, strict=True), start=1)
        )
        left = [s for s in sessions if s.state != "complete" and s.excluded is None]
        started = any(s.steps for s in sessions)
        state = "done" if not left else ("running" if started else "waiting")
        if replaced and left:
            state, left = "replaced", []
        r = p.record
        return ParticipantView(
            r.participant, r.seq, r.slot, r.enrolled, r.replaces, p.conditions, sessions, state,
            left[0].id if left else None,
        )  # fmt: skip

    def participant(self, name: str, participant: str) -> ParticipantView:
        """One participant's assignment and progress."""
        self._refresh()
        with self._lock:
            study = self._study(name)
            p = study.participants.get(participant)
            if p is None:
                raise NotFound("participant", f"no participant {participant!r} in {name}")
            replaced = participant in study.replaced()
        return self._participant_view(p, study.spec, replaced)

    def get(self, name: str) -> StudyView:
        """A study's status."""
        self._refresh()
        with self._lock:
            study = self._study(name)
            participants = list(study.participants.values())
            replaced = study.replaced()
            slot = study.next_slot()
        spec = study.spec
        views = tuple(
            self._participant_view(p, spec, p.record.participant in replaced) for p in participants
        )
        waiting = [p.participant for p in views if p.state == "waiting"]
        scenario = (
            spec.scenario
            if isinstance(spec.scenario, str)
            else str(spec.scenario.get("name", "scenario"))
        )
        return StudyView(
            name=spec.name,
            description=spec.description,
            scenario=scenario,
            design=spec.design,
            conditions=spec.condition_names,
            sessions_per_participant=spec.sessions,
            length=spec.length.describe(),
            max_steps=spec.length.steps,
            max_minutes=spec.length.minutes,
            seed=spec.seed,
            questionnaires=tuple(q.name for q in spec.questionnaires),
            planned=spec.participants,
            created=study.created,
            closed=study.closed,
            participants=views,
            next_participant=waiting[0] if waiting else None,
            next_assignment=() if study.closed is not None else spec.assignment(slot),
        )

    def list(self) -> list[StudyView]:
        """Every study's status, oldest first."""
        return [self.get(n) for n in self.names()]


__all__ = [
    "MAX_STUDIES",
    "ParticipantView",
    "StudyRegistry",
    "StudySessionView",
    "StudyView",
    "session_id_of",
]
