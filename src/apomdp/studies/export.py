"""A study's data as two tidy tables, read from the session store (``apomdp study export``).

``steps`` — one row per accepted step of every session of the study:

==========================  =====================================================================
column                      meaning
==========================  =====================================================================
study, participant          the study and the participant's id
condition, order            the session's condition and its position among the participant's
session, step               the session's id and the step's number (1-based)
time_utc                    when the step was accepted (ISO 8601, UTC)
*one per state variable*    the reported level: its label, or the number (the variable's name;
                            ``state.<name>`` where a name is one of these columns')
value                       the state's value ``V(s)`` (the session's weighted value functions)
value_rank                  its rank by value, 1 = most valuable; tied values share a rank (with
                            ``V = 10 * satisfaction`` there are three ranks)
top_valued                  whether the value is at least the third-best value (ties included)
action, suggested_action    the action taken and the policy's own (they differ on an override)
override                    whether an operator chose the action
reward                      the model reward ``R(s, a)`` at acting time (what ``R_c`` sums)
value_impact, info_bonus    its parts: ``sum P(s'|s,a) V(s') - V(s)`` under the learned model,
                            and what the reward scheme adds (ISVR's entropy term, ...)
cumulative_reward           ``R_c`` up to and including this step
mean_entropy                ``H(T)``: the mean entropy of the learned ``P(.|s,a)`` at acting time
policy_version              the version of the policy that chose the action
latency_ms                  how long the decision took (learning, re-planning, choosing)
top1_action .. top3_value   the best actions at the belief and their values (the explanation)
annotation                  the operator's notes made after this step, `` | ``-separated
excluded                    whether the session is excluded from analysis
==========================  =====================================================================

``participants`` — one row per participant and session: ``study, participant, condition,
order, session, steps, cumulative_reward`` (``R_c``), ``mean_value`` (mean ``V(s)`` over the
steps), ``top_value_share`` (share of steps in top-valued states, ties counted fairly),
``final_entropy`` (``H(T)`` at the last step), ``duration_s`` (first to last step, pauses
excluded), ``started_utc``, ``complete``, ``excluded``, ``exclusion_reason``, ``finished``
(why an operator ended it early), then one column per questionnaire scale, ``<questionnaire>_
<scale>`` (the scale's mean after reverse coding; a per-participant questionnaire repeats on each
of the participant's rows).

Both load as they are in pandas (``pd.read_csv``, ``pd.read_parquet``) and R (``read.csv``,
``arrow::read_parquet``): a header row, one value per cell, empty cells for missing values,
``true``/``false`` for flags.
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from apomdp.config.session import SessionConfig
from apomdp.config.session_setup import scenario_of
from apomdp.errors import MissingExtraError, ValidationError
from apomdp.formats.owned import OwnedFolder
from apomdp.problem.values import ValueTables, top_value_mask
from apomdp.service.events import OperatorState
from apomdp.service.store import Store, StoredSession
from apomdp.service.study_store import StoredAnswers, StoredStudy, load_answers, load_studies
from apomdp.studies.instruments import score
from apomdp.studies.length import SessionLength
from apomdp.studies.spec import StudySpec, study_from_json

#: The steps table's columns before the state variables, and after them.
STEP_HEAD = ("study", "participant", "condition", "order", "session", "step", "time_utc")
STEP_TAIL = (
    "value", "value_rank", "top_valued", "action", "suggested_action", "override", "reward",
    "value_impact", "info_bonus", "cumulative_reward", "mean_entropy", "policy_version",
    "latency_ms", "top1_action", "top1_value", "top2_action", "top2_value", "top3_action",
    "top3_value", "annotation", "excluded",
)  # fmt: skip
#: The participants table's columns before the questionnaire scales.
PARTICIPANT_COLUMNS = (
    "study", "participant", "condition", "order", "session", "steps", "cumulative_reward",
    "mean_value", "top_value_share", "final_entropy", "duration_s", "started_utc", "complete",
    "excluded", "exclusion_reason", "finished",
)  # fmt: skip


def utc(at: float) -> str:
    """Wall time ``at`` (seconds since the epoch) in ISO 8601, UTC, to the millisecond."""
    return datetime.fromtimestamp(at, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def dense_ranks(
    values: np.ndarray[Any, np.dtype[np.float64]],
) -> np.ndarray[Any, np.dtype[np.int64]]:
    """Each value's rank among the distinct values, 1 = the largest; equal values share one."""
    distinct = np.unique(values)[::-1]
    return np.searchsorted(-distinct, -values).astype(np.int64) + 1


@dataclass(frozen=True)
class Table:
    """A tidy table: column names and rows (one value per cell; ``None`` for missing)."""

    columns: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]

    def column(self, name: str) -> list[Any]:
        """One column's values, in row order."""
        k = self.columns.index(name)
        return [r[k] for r in self.rows]

    def records(self) -> list[dict[str, Any]]:
        """The rows as mappings of column to value."""
        return [dict(zip(self.columns, r, strict=True)) for r in self.rows]

    def to_csv(self) -> str:
        """CSV text: a header row, ``true``/``false`` for flags, empty cells for ``None``."""
        out = io.StringIO()
        w = csv.writer(out, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow([_cell(v) for v in r])
        return out.getvalue()

    def to_json(self) -> dict[str, Any]:
        """``{"columns": [...], "rows": [[...], ...]}`` (non-finite numbers as ``null``)."""
        return {
            "columns": list(self.columns),
            "rows": [[_finite(v) for v in r] for r in self.rows],
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Table:
        """A table of :meth:`to_json`."""
        return cls(tuple(data["columns"]), tuple(tuple(r) for r in data["rows"]))


def _cell(v: Any) -> Any:
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return v


def _finite(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


@dataclass(frozen=True)
class StudyData:
    """Everything exported of a study: its file, when it was created and closed, the tables."""

    spec: StudySpec
    created: float
    closed: float | None
    steps: Table
    participants: Table
    answers: tuple[StoredAnswers, ...] = ()

    def answers_table(self, questionnaire: str) -> Table:
        """The raw answer sheets of one questionnaire: participant, order (0: once per
        participant) and one column per item, as imported."""
        q = self.spec.questionnaire(questionnaire)
        rows = tuple(
            (a.participant, a.position, *(a.answers.get(i) for i in q.instrument.items))
            for a in self.answers
            if a.questionnaire == q.name
        )
        return Table(("participant", "order", *q.instrument.items), rows)

    def to_json(self) -> dict[str, Any]:
        """The service's export reply: the stored study, both tables and the answers."""
        return {
            "study": self.spec.to_json(),
            "created": self.created,
            "closed": self.closed,
            "steps": self.steps.to_json(),
            "participants": self.participants.to_json(),
            "answers": [
                {"questionnaire": a.questionnaire, "participant": a.participant,
                 "order": a.position, "answers": a.answers, "at": a.at}
                for a in self.answers
            ],
        }  # fmt: skip

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> StudyData:
        """The export reply read back."""
        answers = tuple(
            StoredAnswers(str(a["questionnaire"]), str(a["participant"]), int(a["order"]),
                          {str(k): int(v) for k, v in a["answers"].items()}, float(a["at"]))
            for a in data.get("answers", ())
        )  # fmt: skip
        return cls(
            study_from_json(data["study"]),
            float(data["created"]),
            None if data.get("closed") is None else float(data["closed"]),
            Table.from_json(data["steps"]),
            Table.from_json(data["participants"]),
            answers,
        )


@dataclass(frozen=True)
class _SessionRows:
    """One session's rows of both tables."""

    steps: list[tuple[Any, ...]]
    summary: dict[str, Any]


def _state_columns(names: Sequence[str]) -> list[str]:
    fixed = set(STEP_HEAD) | set(STEP_TAIL)
    return [f"state.{n}" if n in fixed else n for n in names]


def _session_rows(spec: StudySpec, stored: StoredSession, length: SessionLength) -> _SessionRows:
    link = stored.study
    assert link is not None
    sc = scenario_of(SessionConfig.from_mapping(stored.config))
    values, weights = ValueTables.from_json(stored.values).arrays()
    with np.errstate(all="ignore"):
        v = weights @ values
    ranks = dense_ranks(v)
    top = top_value_mask(values.sum(axis=0)[None, :])[0]
    operator = OperatorState.replay(stored.events)
    notes: dict[int, list[str]] = {}
    for e in stored.events:
        if e.kind == "annotation":
            notes.setdefault(e.step, []).append(str(e.detail["text"]))
    names = sc.actions.names
    space = sc.space
    excluded = operator.excluded is not None
    rows = []
    cum = 0.0
    for row in stored.steps:
        d = row.detail
        if d is None:
            raise ValidationError("study", f"session {stored.id} has steps without figures")
        cum += d.reward
        levels = space.state(row.state)
        state = [
            space.level_label(i, lv) if space.labels[i] is not None else lv
            for i, lv in enumerate(levels)
        ]
        best: list[Any] = []
        for a, q in list(d.top)[:3] + [(None, None)] * (3 - min(3, len(d.top))):
            best += [None if a is None else names[a], q]
        rows.append((
            link.study, link.participant, link.condition, link.position, stored.id, row.step,
            utc(row.at), *state, float(v[row.state]), int(ranks[row.state]),
            bool(top[row.state]), names[row.action], names[d.suggested], d.override, d.reward,
            d.impact, d.bonus, cum, d.entropy, d.version, 1e3 * d.latency, *best,
            " | ".join(notes.get(row.step, [])) or None, excluded,
        ))  # fmt: skip
    n = len(stored.steps)
    first = stored.steps[0].at if n else None
    duration = operator.active_seconds(first, stored.steps[-1].at if n else None)
    complete = operator.finished is not None or length.reached(n, duration)
    visited = [r.state for r in stored.steps]
    summary = {
        "study": link.study,
        "participant": link.participant,
        "condition": link.condition,
        "order": link.position,
        "session": stored.id,
        "steps": n,
        "cumulative_reward": cum if n else None,
        "mean_value": float(np.mean(v[visited])) if n else None,
        "top_value_share": float(np.mean(top[visited])) if n else None,
        "final_entropy": stored.steps[-1].detail.entropy if n and stored.steps[-1].detail else None,
        "duration_s": duration if n else None,
        "started_utc": None if first is None else utc(first),
        "complete": bool(complete),
        "excluded": excluded,
        "exclusion_reason": operator.excluded,
        "finished": operator.finished,
    }
    return _SessionRows(rows, summary)


def _scale_columns(spec: StudySpec) -> list[tuple[str, str, str]]:
    """(column, questionnaire, scale) of every questionnaire scale, in the file's order."""
    return [
        (f"{q.name}_{scale}", q.name, scale)
        for q in spec.questionnaires
        for scale, _ in q.instrument.scales
    ]


def _scores(
    spec: StudySpec, answers: Sequence[StoredAnswers]
) -> dict[tuple[str, str, int], dict[str, float]]:
    """(questionnaire, participant, position) -> scale scores."""
    by_name = {q.name: q for q in spec.questionnaires}
    out = {}
    for a in answers:
        q = by_name.get(a.questionnaire)
        if q is not None:
            out[(a.questionnaire, a.participant, a.position)] = score(q.instrument, a.answers)
    return out


def study_data(store: Store, name: str) -> StudyData:
    """A study's tables, read from ``store``.

    Raises
    ------
    ValidationError
        Naming ``study`` if there is no such study (or it cannot be read).
    """
    found: StoredStudy | None = next((s for s in load_studies(store) if s.name == name), None)
    if found is None:
        raise ValidationError("study", f"no study {name!r} in {store.path}")
    spec = study_from_json(found.spec)
    variables = _state_columns(_space_names(spec))
    step_rows: list[tuple[Any, ...]] = []
    summaries = []
    for s in found.sessions:
        stored = store.load(s.session)
        if stored is None or stored.study is None:
            continue
        rows = _session_rows(spec, stored, spec.length)
        step_rows += rows.steps
        summaries.append(rows.summary)
    answers = load_answers(store, name)
    scores = _scores(spec, answers)
    scales = _scale_columns(spec)
    per = {q.name: q.per for q in spec.questionnaires}
    participant_rows = []
    for summary in sorted(
        summaries, key=lambda x: (_enrolled(found, x["participant"]), x["order"])
    ):
        extra = []
        for _, q, scale in scales:
            position = summary["order"] if per[q] == "session" else 0
            got = scores.get((q, summary["participant"], position))
            extra.append(None if got is None else got[scale])
        participant_rows.append((*(summary[c] for c in PARTICIPANT_COLUMNS), *extra))
    step_rows.sort(key=lambda r: (_enrolled(found, r[1]), r[3], r[5]))
    return StudyData(
        spec,
        found.created,
        found.closed,
        Table((*STEP_HEAD, *variables, *STEP_TAIL), tuple(step_rows)),
        Table((*PARTICIPANT_COLUMNS, *(c for c, _, _ in scales)), tuple(participant_rows)),
        tuple(answers),
    )


def _enrolled(study: StoredStudy, participant: str) -> int:
    for p in study.participants:
        if p.participant == participant:
            return p.seq
    return len(study.participants)


def _space_names(spec: StudySpec) -> tuple[str, ...]:
    sc = scenario_of(SessionConfig.from_mapping({"scenario": spec.scenario}))
    return sc.space.variables


#: What an export folder holds, and the README written into it.
EXPORT_README = """# {name}: exported study data

Written by apomdp {version} on {when} from {where}.

- `steps.csv`, `steps.parquet`: one row per step of every session of the study;
- `participants.csv`, `participants.parquet`: one row per participant and session;
- `answers_<questionnaire>.csv`: the questionnaires' answer sheets as imported (raw answers);
- `study.toml`: the study file as the service accepted it (seed {seed}).

The columns are described in the documentation of `apomdp.studies.export` (docs/studies.md);
both tables load as they are with `pandas.read_csv` / `pandas.read_parquet` and R's `read.csv` /
`arrow::read_parquet`.
"""


def _parquet(table: Table) -> bytes:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise MissingExtraError("pyarrow", "report", "writing Parquet files") from None
    columns = {name: table.column(name) for name in table.columns}
    out = io.BytesIO()
    pq.write_table(pa.table(columns), out)
    return out.getvalue()


def write_export(
    data: StudyData, out: str | os.PathLike[str], where: str, force: bool = False
) -> list[Path]:
    """Write a study's export folder (created if needed); returns the files written.

    Every file is written atomically; ``where`` (the service's URL or the database) is noted in
    the README.

    A file of the folder that apomdp did not write is not replaced: the export is refused,
    naming it, before any file is written, unless ``force``
    (:class:`~apomdp.formats.owned.OwnedFolder`).

    Raises
    ------
    ValidationError
        Naming ``--out`` if the folder cannot be written, or a file is in the way.
    MissingExtraError
        Without pyarrow (``pip install 'apomdp[report]'``).
    """
    from apomdp import __version__

    owned = OwnedFolder(out, "--out", force)
    folder = owned.root
    blobs = {
        "steps.parquet": _parquet(data.steps),
        "participants.parquet": _parquet(data.participants),
        "steps.csv": data.steps.to_csv().encode(),
        "participants.csv": data.participants.to_csv().encode(),
        "study.toml": data.spec.source.encode(),
        **{
            f"answers_{q.name}.csv": data.answers_table(q.name).to_csv().encode()
            for q in data.spec.questionnaires
        },
        "README.md": EXPORT_README.format(
            name=data.spec.name,
            version=__version__,
            when=utc(time.time()),
            where=where,
            seed=data.spec.seed,
        ).encode(),
    }
    written = [folder / name for name in blobs]
    owned.check(written)  # all or nothing: a file in the way is refused before any is written
    for path, blob in zip(written, blobs.values(), strict=True):
        owned.write(path, blob)
    return written
