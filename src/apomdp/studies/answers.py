"""Questionnaire answers: checked against the study and its instrument, then stored.

:func:`~apomdp.service.studies.checked_answers` turns the rows read from a CSV file
(:func:`~apomdp.studies.instruments.read_answers_csv`: every answer in the instrument's range,
no item missing) into stored rows, refusing a participant who is not enrolled or a session
position the participant does not have. The service's registry and ``study answers --db`` both
go through it; nothing is stored unless every row passes.
"""

from __future__ import annotations

from typing import Any

from apomdp.errors import ValidationError
from apomdp.service.store import Store
from apomdp.service.studies import checked_answers
from apomdp.service.study_store import load_studies, save_answers
from apomdp.studies.instruments import read_answers_csv
from apomdp.studies.spec import study_from_json


def import_answers(
    store: Store, study: str, text: str, questionnaire: str | None, source: str
) -> dict[str, Any]:
    """Check a CSV of answers and store it (straight into the database, no service).

    Returns what the service's answer import returns: ``study``, ``questionnaire``, ``rows``,
    ``replaced`` and ``participants``.

    Raises
    ------
    ValidationError
        For an unknown study or questionnaire, and any answer the checks refuse (nothing is
        stored then).
    """
    found = next((s for s in load_studies(store) if s.name == study), None)
    if found is None:
        raise ValidationError("study", f"no study {study!r} in {store.path}")
    q = study_from_json(found.spec).questionnaire(questionnaire)
    rows = read_answers_csv(text, q.instrument, source, q.per == "session")
    sessions: dict[str, int] = {p.participant: 0 for p in found.participants}
    for s in found.sessions:
        sessions[s.participant] = max(sessions.get(s.participant, 0), s.position)
    replaced = save_answers(store, study, q.name, checked_answers(study, q, rows, sessions))
    return {
        "study": study,
        "questionnaire": q.name,
        "rows": len(rows),
        "replaced": replaced,
        "participants": sorted({r.participant for r in rows}),
    }
