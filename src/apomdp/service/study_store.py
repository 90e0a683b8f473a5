"""The user studies' tables of the session store (schema 3).

- ``studies``: a study's name, its stored form (:meth:`~apomdp.studies.spec.StudySpec.to_json`:
  the file's text, its scenario and seed), when it was created and closed;
- ``study_participants``: every enrolled participant, in enrolment order (``seq``), with the
  counterbalancing slot it took (a replacement takes the replaced participant's);
- ``study_sessions``: the study, participant, condition and position of each of their sessions
  (written with the sessions themselves, :func:`~apomdp.service.store.insert_session`);
- ``study_answers``: questionnaire answers, one row per participant, questionnaire and position
  (0 for a questionnaire per participant), the raw answers as JSON.

Writes run inside one transaction each (all or nothing); reads are one consistent snapshot.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from apomdp.service.store import Connection, Store, StoreError


@dataclass(frozen=True)
class StoredParticipant:
    """An enrolled participant: id, enrolment order, counterbalancing slot, when, and whom it
    replaces (``None``: nobody)."""

    participant: str
    seq: int
    slot: int
    enrolled: float
    replaces: str | None


@dataclass(frozen=True)
class StoredStudySession:
    """A study session's place: participant, condition, position (1-based)."""

    session: str
    participant: str
    condition: str
    position: int


@dataclass(frozen=True)
class StoredStudy:
    """A study as stored: its stored spec, times, participants and sessions (in order)."""

    name: str
    spec: dict[str, Any]
    created: float
    closed: float | None
    participants: tuple[StoredParticipant, ...]
    sessions: tuple[StoredStudySession, ...]


@dataclass(frozen=True)
class StoredAnswers:
    """One participant's answers to one questionnaire (``position`` 0: per participant)."""

    questionnaire: str
    participant: str
    position: int
    answers: dict[str, int]
    at: float


def insert_study(db: Connection, name: str, spec: dict[str, Any], created: float) -> None:
    """(inside a transaction) Record a new study."""
    db.execute(
        "INSERT INTO studies (name, spec, created) VALUES (?, ?, ?)",
        (name, json.dumps(spec), created),
    )


def insert_participant(db: Connection, study: str, p: StoredParticipant) -> None:
    """(inside a transaction) Record an enrolled participant."""
    db.execute(
        "INSERT INTO study_participants (study, participant, seq, slot, enrolled, replaces) "
        "VALUES (?, ?, ?, ?, ?, ?)",
        (study, p.participant, p.seq, p.slot, p.enrolled, p.replaces),
    )


def close_study(store: Store, name: str, at: float) -> None:
    """Mark a study closed at wall time ``at``."""
    with store.transaction("close the study") as db:
        db.execute("UPDATE studies SET closed = ? WHERE name = ?", (at, name))


def load_studies(store: Store) -> list[StoredStudy]:
    """Every stored study, oldest first."""
    with store.transaction("read the studies") as db:
        rows = db.execute("SELECT name, spec, created, closed FROM studies ORDER BY created, name")
        studies = rows.fetchall()
        out = []
        for name, spec, created, closed in studies:
            participants = tuple(
                StoredParticipant(str(p), int(q), int(s), float(t), None if r is None else str(r))
                for p, q, s, t, r in db.execute(
                    "SELECT participant, seq, slot, enrolled, replaces FROM study_participants "
                    "WHERE study = ? ORDER BY seq",
                    (name,),
                )
            )
            sessions = tuple(
                StoredStudySession(str(sid), str(p), str(c), int(k))
                for sid, p, c, k in db.execute(
                    "SELECT session, participant, condition, position FROM study_sessions "
                    "WHERE study = ? ORDER BY participant, position",
                    (name,),
                )
            )
            try:
                data = json.loads(spec)
            except json.JSONDecodeError as e:
                raise StoreError(f"db: study {name} has a corrupt record: {e}") from None
            out.append(
                StoredStudy(
                    str(name),
                    data,
                    float(created),
                    None if closed is None else float(closed),
                    participants,
                    sessions,
                )
            )
    return out


def save_answers(
    store: Store, study: str, questionnaire: str, rows: Sequence[StoredAnswers]
) -> int:
    """Record answers (replacing a participant's earlier answers at the same position), in one
    transaction; returns how many rows replaced earlier ones."""
    with store.transaction("record the answers") as db:
        replaced = 0
        for r in rows:
            key = (study, questionnaire, r.participant, r.position)
            old = db.execute(
                "SELECT 1 FROM study_answers WHERE study = ? AND questionnaire = ? AND "
                "participant = ? AND position = ?",
                key,
            ).fetchone()
            if old is None:
                db.execute(
                    "INSERT INTO study_answers (study, questionnaire, participant, position, "
                    "answers, at) VALUES (?, ?, ?, ?, ?, ?)",
                    (*key, json.dumps(r.answers), r.at),
                )
            else:  # (portable SQL: no INSERT OR REPLACE, which PostgreSQL does not have)
                replaced += 1
                db.execute(
                    "UPDATE study_answers SET answers = ?, at = ? WHERE study = ? AND "
                    "questionnaire = ? AND participant = ? AND position = ?",
                    (json.dumps(r.answers), r.at, *key),
                )
    return replaced


def _answers(text: str) -> dict[str, int]:
    return {str(i): int(v) for i, v in json.loads(text).items()}


def load_answers(store: Store, study: str) -> list[StoredAnswers]:
    """Every answer row of a study, by questionnaire, participant and position."""
    with store.transaction("read the answers") as db:
        rows = db.execute(
            "SELECT questionnaire, participant, position, answers, at FROM study_answers "
            "WHERE study = ? ORDER BY questionnaire, participant, position",
            (study,),
        ).fetchall()
    try:
        return [
            StoredAnswers(str(q), str(p), int(k), _answers(a), float(t)) for q, p, k, a, t in rows
        ]
    except (json.JSONDecodeError, AttributeError, ValueError) as e:
        raise StoreError(f"db: study {study} has corrupt answers: {e}") from None
