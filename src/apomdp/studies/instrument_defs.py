"""Questionnaire definitions: the :class:`Instrument` type, its checks and the built-in ones.

An :class:`Instrument` is a list of items answered on an integer range ``low..high``, grouped
into scales, checked when it is made. A study file defines one as a TOML table
(:func:`instrument_from_mapping`) or names a built-in one (:data:`BUILTIN_INSTRUMENTS`: the
Godspeed questionnaire, :data:`GODSPEED`). Scoring instruments and reading their answers is
:mod:`apomdp.studies.instruments`' job.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from apomdp.errors import ValidationError, did_you_mean
from apomdp.text import check_text

#: Item and scale ids (also CSV column names).
ID_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")
#: Longest instrument name.
MAX_NAME = 64
#: Most items of an instrument.
MAX_ITEMS = 500
#: Largest absolute bound of an answer range.
MAX_BOUND = 1000
#: Longest anchor text.
MAX_ANCHOR = 200

_KEYS = frozenset({"items", "scales", "reverse", "range", "anchors", "instrument", "per"})
_ID_RULE = "a letter, then up to 63 letters, digits or '_'"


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
        check_text(text, f"{where}.{item}", MAX_ANCHOR)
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
