"""Questionnaires (psychometric instruments): definition, scoring, reliability and CSV answers.

An :class:`Instrument` is a list of items answered on an integer range ``low..high``, grouped
into scales. A study file defines one as a TOML table (:func:`instrument_from_mapping`) or names
a built-in one (:data:`BUILTIN_INSTRUMENTS`: the Godspeed questionnaire, :data:`GODSPEED`).

Scoring. A reverse-coded item's answer ``x`` is recoded to ``low + high - x`` (so that a higher
value always means more of what the scale measures); a scale's score is the mean of its items'
recoded answers. Items in no scale (attention checks) are answered and range-checked but not
scored.

Reliability. Cronbach's alpha of a table of ``n`` respondents by ``k`` items ``x[r, i]`` is::

    alpha = k / (k - 1) * (1 - sum_i var(x[:, i]) / var(sum_i x[:, i]))

with sample variances (``ddof=1``).

Answers. :func:`read_answers_csv` reads one instrument's answers from a CSV file (a header row,
then one row per participant, or per participant and session), checking the whole file before
returning anything.

The definitions (:class:`Instrument` and its checks, :func:`instrument_from_mapping`, the
built-in instruments) are in :mod:`apomdp.studies.instrument_defs`; their names are importable
from here too.
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from apomdp.errors import ValidationError, did_you_mean
from apomdp.studies.instrument_defs import BUILTIN_INSTRUMENTS as BUILTIN_INSTRUMENTS
from apomdp.studies.instrument_defs import GODSPEED as GODSPEED
from apomdp.studies.instrument_defs import ID_PATTERN as ID_PATTERN
from apomdp.studies.instrument_defs import MAX_ANCHOR as MAX_ANCHOR
from apomdp.studies.instrument_defs import MAX_BOUND as MAX_BOUND
from apomdp.studies.instrument_defs import MAX_ITEMS as MAX_ITEMS
from apomdp.studies.instrument_defs import MAX_NAME as MAX_NAME
from apomdp.studies.instrument_defs import Instrument as Instrument
from apomdp.studies.instrument_defs import _shortlist, _shown
from apomdp.studies.instrument_defs import instrument_from_mapping as instrument_from_mapping

#: Participant ids in answer files.
PARTICIPANT_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,23}")
#: Most rows of answers in one CSV file.
MAX_ROWS = 100_000
#: Largest session position (``order`` column).
MAX_ORDER = 1000
#: Columns of an answer file that are ignored (besides those starting with ``#``).
IGNORED_COLUMNS = frozenset({"timestamp", "note"})

_PARTICIPANT_RULE = "1 to 24 characters: a letter or digit, then letters, digits, '_', '.' or '-'"
_INTEGER = re.compile(r"[+-]?[0-9]{1,9}")


def recode(instrument: Instrument, answers: Mapping[str, int]) -> dict[str, int]:
    """Answers with the reverse-coded items recoded.

    Parameters
    ----------
    instrument
        The instrument answered.
    answers
        Item id -> raw answer.

    Returns
    -------
    dict[str, int]
        Item id -> answer, ``low + high - x`` for a reverse-coded item, ``x`` otherwise.
    """
    flip = instrument.low + instrument.high
    return {item: flip - x if item in instrument.reverse else x for item, x in answers.items()}


def score(instrument: Instrument, answers: Mapping[str, int]) -> dict[str, float]:
    """Scale scores: the mean of each scale's recoded answers.

    Parameters
    ----------
    instrument
        The instrument answered.
    answers
        Item id -> raw answer, for every item of a scale (the caller has checked).

    Returns
    -------
    dict[str, float]
        Scale name -> score, in the instrument's scale order.
    """
    recoded = recode(instrument, answers)
    return {
        scale: sum(recoded[item] for item in members) / len(members)
        for scale, members in instrument.scales
    }


def cronbach_alpha(table: npt.ArrayLike) -> float:
    """Cronbach's alpha of a table of answers.

    ``alpha = k / (k - 1) * (1 - sum_i var(item_i) / var(total))`` where ``total`` is each
    respondent's sum over the ``k`` items, with sample variances (``ddof=1``).

    Parameters
    ----------
    table
        Answers, shape ``(n_respondents, k_items)`` (recoded, for reverse-coded items).

    Returns
    -------
    float
        Alpha (at most 1, may be negative); ``nan`` when ``n < 2``, ``k < 2`` or the total has
        no variance.

    Raises
    ------
    ValidationError
        If ``table`` is not a 2-D array of finite numbers.
    """
    try:
        x = np.asarray(table, dtype=float)
    except (TypeError, ValueError):
        raise ValidationError("table", "must be a 2-D array of numbers") from None
    if x.ndim != 2:
        raise ValidationError("table", f"must be a 2-D array (respondents x items), got {x.ndim}-D")
    if not np.isfinite(x).all():
        raise ValidationError("table", "must hold finite numbers only")
    n, k = x.shape
    if n < 2 or k < 2:
        return float("nan")
    total = float(x.sum(axis=1).var(ddof=1))
    if total == 0:
        return float("nan")
    return float(k / (k - 1) * (1 - x.var(axis=0, ddof=1).sum() / total))


@dataclass(frozen=True)
class AnswerRow:
    """One row of an answer file.

    Attributes
    ----------
    participant
        Participant id.
    position
        1-based session order for a per-session instrument, 0 for a per-participant one.
    answers
        ``(item id, raw answer)`` in the instrument's item order.
    """

    participant: str
    position: int
    answers: tuple[tuple[str, int], ...]


def read_answers_csv(
    text: str, instrument: Instrument, source: str, per_session: bool
) -> list[AnswerRow]:
    """Read and check one instrument's answers from CSV text.

    The file is comma separated with a header row (a UTF-8 byte order mark, ``\\r\\n`` line
    endings and empty lines are tolerated; a row of blank cells, such as ``,,,`` left by a
    spreadsheet, counts as empty). Columns: ``participant``, one per item of the
    instrument, and ``order`` (the session's 1-based position) exactly when ``per_session``.
    Columns named ``timestamp`` or ``note``, or whose name starts with ``#``, are ignored; any
    other column is refused. Every cell of a used column must be filled: answers are integers
    in ``low..high`` (surrounding spaces allowed).

    Parameters
    ----------
    text
        The file's text.
    instrument
        The instrument answered.
    source
        The file's name, for messages.
    per_session
        Whether the instrument is answered after every session (then ``order`` is required).

    Returns
    -------
    list[AnswerRow]
        The rows, in file order.

    Raises
    ------
    ValidationError
        For the first problem, naming ``source:line.column`` (``source`` alone for a problem of
        the header or the whole file): a missing, unknown or duplicate column, a missing or bad
        answer, a bad participant id or order, the same participant (and order) twice, no rows
        or more than 100,000. Nothing is returned then.
    """
    rows = _csv_rows(text, source)
    header = next(rows, None)
    if header is None:
        raise ValidationError(source, "no answers (a header row and rows of answers are needed)")
    columns = _columns(header[1], instrument, source, per_session)
    out: list[AnswerRow] = []
    first: dict[tuple[str, int], int] = {}
    for line, cells in rows:
        if len(out) == MAX_ROWS:
            raise ValidationError(source, f"more than {MAX_ROWS} rows of answers")
        if len(cells) != len(header[1]):
            raise ValidationError(
                f"{source}:{line}", f"has {len(cells)} cells, the header has {len(header[1])}"
            )
        row = _answer_row(cells, columns, instrument, f"{source}:{line}", per_session)
        key = (row.participant, row.position)
        if key in first:
            again = f" for order {row.position}" if per_session else ""
            raise ValidationError(
                f"{source}:{line}.participant",
                f"{row.participant!r} answered twice{again} (first on line {first[key]})",
            )
        first[key] = line
        out.append(row)
    if not out:
        raise ValidationError(source, "no answers (the file has a header row only)")
    return out


def _csv_rows(text: str, source: str) -> Iterator[tuple[int, list[str]]]:
    """``(line, cells)`` of each row that is not empty (``line`` where the row ends)."""
    reader = csv.reader(io.StringIO(text.removeprefix("\ufeff"), newline=""))
    while True:
        try:
            cells = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:
            raise ValidationError(f"{source}:{reader.line_num}", f"not valid CSV ({exc})") from None
        if any(cell.strip() for cell in cells):
            yield reader.line_num, cells


def _columns(
    header: list[str], instrument: Instrument, source: str, per_session: bool
) -> dict[str, int]:
    """Used column name -> its index; refuses unknown, duplicate and missing columns."""
    needed = ["participant", *(["order"] if per_session else []), *instrument.items]
    index: dict[str, int] = {}
    for i, raw in enumerate(header):
        name = raw.strip()
        if name.startswith("#") or name in IGNORED_COLUMNS:
            continue
        if name in index:
            raise ValidationError(source, f"column {name!r} appears twice in the header")
        if name not in needed:
            raise ValidationError(source, _unknown_column(name, i + 1, instrument))
        index[name] = i
    why = {
        "participant": "it names who answered",
        "order": f"{instrument.name} is answered after every session",
    }
    for name in needed:
        if name not in index:
            reason = why.get(name, f"every item of {instrument.name} is needed")
            raise ValidationError(source, f"missing column {name!r} ({reason})")
    return index


def _unknown_column(name: str, number: int, instrument: Instrument) -> str:
    if not name:
        return f"column {number} of the header has no name"
    if name == "order":
        return f"unexpected column 'order' ({instrument.name} is answered once per participant)"
    return (
        f"unknown column {_shown(name)} ({did_you_mean(name, instrument.items)}instrument "
        f"{instrument.name} has items {_shortlist(instrument.items)}; columns 'timestamp', "
        "'note' and those starting with '#' are ignored)"
    )


def _answer_row(
    cells: list[str],
    columns: dict[str, int],
    instrument: Instrument,
    where: str,
    per_session: bool,
) -> AnswerRow:
    participant = cells[columns["participant"]].strip()
    if not PARTICIPANT_PATTERN.fullmatch(participant):
        raise ValidationError(
            f"{where}.participant", f"must be {_PARTICIPANT_RULE} (got {_shown(participant)})"
        )
    position = (
        _integer(cells[columns["order"]], 1, MAX_ORDER, f"{where}.order", "missing order")
        if per_session
        else 0
    )
    answers = tuple(
        (
            item,
            _integer(
                cells[columns[item]],
                instrument.low,
                instrument.high,
                f"{where}.{item}",
                "missing answer",
            ),
        )
        for item in instrument.items
    )
    return AnswerRow(participant, position, answers)


def _integer(cell: str, low: int, high: int, where: str, missing: str) -> int:
    """The integer in ``cell``, checked to be in ``low..high``."""
    text = cell.strip()
    allowed = f"must be an integer in {low}..{high}"
    if not text:
        raise ValidationError(where, f"{missing} ({allowed})")
    if not _INTEGER.fullmatch(text):
        raise ValidationError(where, f"{allowed}, got {_shown(text)}")
    value = int(text)
    if not low <= value <= high:
        raise ValidationError(where, f"{allowed}, got {value}")
    return value
