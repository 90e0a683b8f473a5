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
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from apomdp.errors import ValidationError, did_you_mean

#: Item and scale ids (also CSV column names).
ID_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")
#: Participant ids in answer files.
PARTICIPANT_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,23}")
#: Longest instrument name.
MAX_NAME = 64
#: Most items of an instrument.
MAX_ITEMS = 500
#: Largest absolute bound of an answer range.
MAX_BOUND = 1000
#: Longest anchor text.
MAX_ANCHOR = 200
#: Most rows of answers in one CSV file.
MAX_ROWS = 100_000
#: Largest session position (``order`` column).
MAX_ORDER = 1000
#: Columns of an answer file that are ignored (besides those starting with ``#``).
IGNORED_COLUMNS = frozenset({"timestamp", "note"})

_KEYS = frozenset({"items", "scales", "reverse", "range", "anchors", "instrument", "per"})
_ID_RULE = "a letter, then up to 63 letters, digits or '_'"
_PARTICIPANT_RULE = "1 to 24 characters: a letter or digit, then letters, digits, '_', '.' or '-'"
_INTEGER = re.compile(r"[+-]?[0-9]{1,9}")


@dataclass(frozen=True)
class Instrument:
    """A questionnaire: items answered on an integer range, grouped into scales.

    Attributes
    ----------
    name
        Its name, e.g. ``"godspeed"`` (1 to 64 printable characters).
    items
        Item ids, in order (also the CSV column names): unique, 1 to 500 of them.
    scales
        ``(scale name, its item ids)``, in order. Every scale has items; an item belongs to at
        most one scale; items in no scale (attention checks) are allowed.
    reverse
        Reverse-coded item ids (a subset of ``items``).
    low, high
        Lowest and highest allowed answer (inclusive), ``low < high``, both within ±1000.
    anchors
        Optional ``(item id, text)``, e.g. ``("anth_1", "Fake - Natural")``.
    source
        Optional citation text.

    Raises
    ------
    ValidationError
        If an invariant above does not hold (naming ``<name>.<attribute>``).
    """

    name: str
    items: tuple[str, ...]
    scales: tuple[tuple[str, tuple[str, ...]], ...]
    reverse: frozenset[str]
    low: int
    high: int
    anchors: tuple[tuple[str, str], ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        _check_name(self.name, "name")
        _check_items(self.items, f"{self.name}.items")
        _check_scales(self.scales, self.items, f"{self.name}.scales")
        _check_reverse(tuple(self.reverse), self.items, f"{self.name}.reverse")
        _check_range(self.low, self.high, f"{self.name}.range")
        _check_anchors(self.anchors, self.items, f"{self.name}.anchors")


def _check_name(value: object, where: str) -> None:
    if not isinstance(value, str) or not 1 <= len(value) <= MAX_NAME or not value.isprintable():
        raise ValidationError(
            where,
            f"an instrument's name must be 1 to {MAX_NAME} printable characters, "
            f"got {_shown(value)}",
        )


def _check_id(value: object, where: str) -> None:
    if not isinstance(value, str) or not ID_PATTERN.fullmatch(value):
        raise ValidationError(where, f"must be an id: {_ID_RULE} (got {_shown(value)})")


def _check_items(items: Sequence[object], where: str) -> None:
    if not 1 <= len(items) <= MAX_ITEMS:
        raise ValidationError(where, f"must list 1 to {MAX_ITEMS} item ids, got {len(items)}")
    seen: set[object] = set()
    for item in items:
        _check_id(item, where)
        if item in seen:
            raise ValidationError(where, f"item {item!r} is listed twice")
        seen.add(item)


def _check_scales(
    scales: Sequence[tuple[object, Sequence[object]]], items: Sequence[str], where: str
) -> None:
    if not scales:
        raise ValidationError(where, "must define at least one scale (name = list of item ids)")
    owner: dict[object, object] = {}
    names: set[object] = set()
    for name, members in scales:
        _check_id(name, f"{where}.{name}")
        if name in names:
            raise ValidationError(f"{where}.{name}", "scale is defined twice")
        names.add(name)
        if not members:
            raise ValidationError(f"{where}.{name}", "must list at least one item id")
        for item in members:
            if item not in items:
                raise ValidationError(
                    f"{where}.{name}", f"unknown item {_shown(item)} (items: {_shortlist(items)})"
                )
            if item in owner:
                raise ValidationError(
                    f"{where}.{name}", f"item {item!r} is already in scale {owner[item]!r}"
                )
            owner[item] = name


def _check_reverse(reverse: Sequence[object], items: Sequence[str], where: str) -> None:
    for i, item in enumerate(reverse):
        if item not in items:
            raise ValidationError(
                where, f"unknown item {_shown(item)} (items: {_shortlist(items)})"
            )
        if item in reverse[:i]:
            raise ValidationError(where, f"item {item!r} is listed twice")


def _check_range(low: object, high: object, where: str) -> None:
    if (
        not isinstance(low, int)
        or not isinstance(high, int)
        or isinstance(low, bool)
        or isinstance(high, bool)
    ):
        raise ValidationError(where, f"must be two integers [low, high], got {_shown([low, high])}")
    if not -MAX_BOUND <= low < high <= MAX_BOUND:
        raise ValidationError(
            where,
            f"must be [low, high] with -{MAX_BOUND} <= low < high <= {MAX_BOUND}, "
            f"got [{low}, {high}]",
        )


def _check_anchors(
    anchors: Sequence[tuple[object, object]], items: Sequence[str], where: str
) -> None:
    seen: set[object] = set()
    for item, text in anchors:
        if item not in items or item in seen:
            problem = "is given twice" if item in seen else "is not an item"
            raise ValidationError(f"{where}.{item}", f"{problem} (items: {_shortlist(items)})")
        if not isinstance(text, str) or not 1 <= len(text) <= MAX_ANCHOR:
            raise ValidationError(
                f"{where}.{item}", f"must be a text of 1 to {MAX_ANCHOR} characters"
            )
        seen.add(item)


def _shown(value: object, limit: int = 40) -> str:
    """``repr(value)``, cut to ``limit`` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _shortlist(names: Sequence[str], limit: int = 8) -> str:
    """``"a, b, c"``, or the first ``limit`` names and how many there are."""
    if len(names) <= limit:
        return ", ".join(names)
    return f"{', '.join(names[:limit])}, ... ({len(names)} in all)"


def _list_of(data: Mapping[str, Any], key: str, where: str, default: object = None) -> list[Any]:
    value = data.get(key, default)
    if value is None:
        builtins = ", ".join(BUILTIN_INSTRUMENTS)
        raise ValidationError(
            f"{where}.{key}", f"missing (required unless 'instrument' names a built-in: {builtins})"
        )
    if not isinstance(value, list):
        raise ValidationError(f"{where}.{key}", f"must be a list, got {_shown(value)}")
    return value


def _table_of(data: Mapping[str, Any], key: str, where: str) -> Mapping[str, Any]:
    value = data.get(key)
    if not isinstance(value, Mapping):
        raise ValidationError(f"{where}.{key}", f"must be a table, got {_shown(value)}")
    return value


def _builtin(data: Mapping[str, Any], name: str, where: str) -> Instrument:
    chosen = data["instrument"]
    if not isinstance(chosen, str) or chosen not in BUILTIN_INSTRUMENTS:
        hint = did_you_mean(chosen, BUILTIN_INSTRUMENTS)
        raise ValidationError(
            f"{where}.instrument",
            f"unknown built-in instrument {_shown(chosen)} "
            f"({hint}choose from: {', '.join(BUILTIN_INSTRUMENTS)})",
        )
    for key in data:
        if key not in ("instrument", "per"):
            raise ValidationError(
                f"{where}.{key}",
                f"not allowed with instrument = {chosen!r} (a built-in instrument is used as is; "
                "only 'per' may be given with it)",
            )
    return replace(BUILTIN_INSTRUMENTS[chosen], name=name)


def instrument_from_mapping(data: Mapping[str, Any], name: str, where: str) -> Instrument:
    """Build an instrument from a TOML table of a study file.

    Parameters
    ----------
    data
        The table. Either ``instrument = "godspeed"`` (a built-in, used as is), or ``items``
        (list of item ids), ``scales`` (table: scale name = list of item ids), ``range``
        (``[low, high]``), and optionally ``reverse`` (list of reverse-coded item ids, default
        none) and ``anchors`` (table: item id = text). ``per`` may be given in both forms and is
        ignored here (the study layer reads it).
    name
        The instrument's name (the table's key in the study file; a built-in takes this name).
    where
        Key path of the table, prefixed to the keys in error messages
        (``"questionnaires.sus"``).

    Returns
    -------
    Instrument
        The checked instrument.

    Raises
    ------
    ValidationError
        Naming ``f"{where}.{key}"`` for an unknown key (listing the allowed ones), a missing
        key, a wrong type or a bad value (with the allowed values); ``where`` itself if
        ``data`` is not a table or ``name`` is empty or longer than 64 characters.
    """
    if not isinstance(data, Mapping):
        raise ValidationError(where, "must be a table")
    for key in data:
        if key not in _KEYS:
            hint = did_you_mean(key, _KEYS)
            raise ValidationError(
                f"{where}.{key}", f"unknown key ({hint}allowed: {', '.join(sorted(_KEYS))})"
            )
    _check_name(name, where)
    if "instrument" in data:
        return _builtin(data, name, where)
    items = _list_of(data, "items", where)
    _check_items(items, f"{where}.items")
    scales = _scales(data, where)
    _check_scales(scales, items, f"{where}.scales")
    reverse = _list_of(data, "reverse", where, default=[])
    _check_reverse(reverse, items, f"{where}.reverse")
    bounds = _list_of(data, "range", where)
    if len(bounds) != 2:
        raise ValidationError(f"{where}.range", f"must be two integers [low, high], got {bounds}")
    _check_range(bounds[0], bounds[1], f"{where}.range")
    anchors = tuple(_table_of(data, "anchors", where).items()) if "anchors" in data else ()
    _check_anchors(anchors, items, f"{where}.anchors")
    low, high = bounds
    return Instrument(name, tuple(items), scales, frozenset(reverse), low, high, anchors)


def _scales(data: Mapping[str, Any], where: str) -> tuple[tuple[str, tuple[str, ...]], ...]:
    table = _table_of(data, "scales", where)
    for scale, members in table.items():
        if not isinstance(members, list):
            raise ValidationError(
                f"{where}.scales.{scale}", f"must be a list of item ids, got {_shown(members)}"
            )
    return tuple((scale, tuple(members)) for scale, members in table.items())


#: Godspeed items and anchors, in order (the scale is given by the id's prefix).
_GODSPEED_ANCHORS = (
    ("anth_1", "Fake - Natural"),
    ("anth_2", "Machinelike - Humanlike"),
    ("anth_3", "Unconscious - Conscious"),
    ("anth_4", "Artificial - Lifelike"),
    ("anth_5", "Moving rigidly - Moving elegantly"),
    ("anim_1", "Dead - Alive"),
    ("anim_2", "Stagnant - Lively"),
    ("anim_3", "Mechanical - Organic"),
    ("anim_4", "Artificial - Lifelike"),
    ("anim_5", "Inert - Interactive"),
    ("anim_6", "Apathetic - Responsive"),
    ("like_1", "Dislike - Like"),
    ("like_2", "Unfriendly - Friendly"),
    ("like_3", "Unkind - Kind"),
    ("like_4", "Unpleasant - Pleasant"),
    ("like_5", "Awful - Nice"),
    ("intel_1", "Incompetent - Competent"),
    ("intel_2", "Ignorant - Knowledgeable"),
    ("intel_3", "Irresponsible - Responsible"),
    ("intel_4", "Unintelligent - Intelligent"),
    ("intel_5", "Foolish - Sensible"),
    ("safe_1", "Anxious - Relaxed"),
    ("safe_2", "Agitated - Calm"),
    ("safe_3", "Quiescent - Surprised"),
)
_GODSPEED_SCALES = (
    ("anthropomorphism", "anth"),
    ("animacy", "anim"),
    ("likeability", "like"),
    ("perceived_intelligence", "intel"),
    ("perceived_safety", "safe"),
)


def _godspeed() -> Instrument:
    items = tuple(item for item, _ in _GODSPEED_ANCHORS)
    return Instrument(
        name="godspeed",
        items=items,
        scales=tuple(
            (scale, tuple(item for item in items if item.startswith(f"{prefix}_")))
            for scale, prefix in _GODSPEED_SCALES
        ),
        reverse=frozenset({"safe_3"}),
        low=1,
        high=5,
        anchors=_GODSPEED_ANCHORS,
        source=(
            "Bartneck, C., Kulić, D., Croft, E. & Zoghbi, S. (2009). Measurement instruments "
            "for the anthropomorphism, animacy, likeability, perceived intelligence, and "
            "perceived safety of robots. International Journal of Social Robotics, 1(1), 71-81."
        ),
    )


#: The Godspeed questionnaire (Bartneck, Kulić, Croft & Zoghbi 2009, Int. J. Social Robotics
#: 1(1):71-81): 24 items on a 5-point semantic differential (1..5) in five scales,
#: anthropomorphism (``anth_1..5``), animacy (``anim_1..6``), likeability (``like_1..5``),
#: perceived intelligence (``intel_1..5``) and perceived safety (``safe_1..3``). ``safe_3``
#: (Quiescent - Surprised) is reverse-coded, following common practice: a higher answer,
#: "surprised", means less calm. A lab using another convention defines its own instrument.
GODSPEED: Instrument = _godspeed()

#: Built-in instruments, by the name a study file gives them (``instrument = "godspeed"``).
BUILTIN_INSTRUMENTS: dict[str, Instrument] = {"godspeed": GODSPEED}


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
