"""The study file: a user study declared in TOML (see ``examples/studies/`` and the docs).

A study names its scenario, its conditions (each a set of session knobs, checked like a
session's), its design and counterbalancing, the planned number of participants, how long a
session lasts and the questionnaires it uses::

    name = "paper-real-users"
    scenario = "real"               # a built-in name, or a scenario file beside the study file
    seed = 2017                     # counterbalancing and sessions (drawn and recorded if left out)

    [design]
    kind = "between"                # or "within"
    participants = 7                # planned
    sessions = 1                    # per participant (within: default every condition once)
    block_size = 2                  # between: randomisation block (a multiple of the conditions)

    [session]
    steps = 40                      # a session is complete after this many steps,
    minutes = 10                    # or after this much active time (pauses excluded)

    [conditions.isvr]               # session knobs: reward, solver, replan_every, values, ...
    reward = "isvr"

    [questionnaires.godspeed]
    instrument = "godspeed"         # built-in, or items / scales / reverse / range
    per = "participant"             # or "session" (default: per session within subjects)

:func:`parse_study` checks the whole file — every error one line naming the key
(``conditions.isvr.replan_every: must be an integer >= 0, got -1``) — and returns a
:class:`StudySpec`. A study's sessions re-plan synchronously unless a condition says otherwise
(``replan = "background"``), so that every participant's session replays exactly; each session's
seed is the study's, its ``spawn_key`` the participant's enrolment index and the session's
position.

The stored form (:meth:`StudySpec.to_json`) is the file's text plus the scenario it resolved to
and the seed, so a restarted service re-parses exactly what was accepted.
"""

from __future__ import annotations

import math
import os
import re
import secrets
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from apomdp.config import registry
from apomdp.config.kinds import shown
from apomdp.config.session import SessionConfig
from apomdp.config.session_setup import resolve
from apomdp.errors import ParseError, ValidationError, did_you_mean
from apomdp.formats.toml_file import parse_toml, read_toml_text
from apomdp.scenarios import BUILTIN
from apomdp.studies.design import block_assignment, latin_assignment
from apomdp.studies.instruments import Instrument, instrument_from_mapping
from apomdp.studies.length import SessionLength

#: What a study's, a participant's and a condition's names may be.
STUDY_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,31}")
PARTICIPANT_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,23}")
CONDITION_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,31}")

#: Most conditions, planned participants, sessions per participant and steps per session.
MAX_CONDITIONS = 32
MAX_PARTICIPANTS = 10_000
MAX_STEPS = 1_000_000
MAX_MINUTES = 7 * 24 * 60.0
#: Longest description (characters).
MAX_DESCRIPTION = 2_000

#: Session knobs a condition may not set: the study gives them.
STUDY_KNOBS = ("scenario", "seed", "spawn_key")

Design = Literal["between", "within"]

_TOP_KEYS = ("name", "description", "scenario", "seed", "design", "session", "conditions",
             "questionnaires")  # fmt: skip
_DESIGN_KEYS = ("kind", "participants", "sessions", "block_size")
_SESSION_KEYS = ("steps", "minutes")


def _fail(where: str, message: str) -> ValidationError:
    return ValidationError(where, message)


def check_name(pattern: re.Pattern[str], value: Any, where: str, what: str) -> str:
    """``value`` if it is a string matching ``pattern``, else a one-line error naming
    ``where``."""
    if not isinstance(value, str) or pattern.fullmatch(value) is None:
        longest = pattern.pattern.rsplit(",", 1)[-1].rstrip("}")
        raise _fail(
            where,
            f"{what} must be 1 to {int(longest) + 1} letters, digits, '_', '.' or '-' "
            f"(starting with a letter or digit), got {shown(value)}",
        )
    return value


def _table(
    data: Mapping[str, Any], key: str, where: str, allowed: tuple[str, ...]
) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, Mapping):
        raise _fail(where, f"must be a table, got {shown(value)}")
    for k in value:
        if k not in allowed:
            hint = did_you_mean(k, allowed)
            raise _fail(f"{where}.{k}", f"unknown key ({hint}allowed: {', '.join(allowed)})")
    return dict(value)


def _int(value: Any, where: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise _fail(where, f"must be an integer in {lo}..{hi}, got {shown(value)}")
    return int(value)


@dataclass(frozen=True)
class Questionnaire:
    """An instrument a study administers, per participant or after every session."""

    name: str
    instrument: Instrument
    per: Literal["participant", "session"]


@dataclass(frozen=True)
class StudyCondition:
    """One condition: its name and the session knobs it sets (as given, plus ``replan``)."""

    name: str
    knobs: dict[str, Any]


@dataclass(frozen=True)
class StudySpec:
    """A checked study file.

    Attributes
    ----------
    name, description
        The study's name (its id in the service) and what it is for.
    scenario
        A built-in scenario's name or a scenario object (a file is read in).
    seed
        Root seed of the counterbalancing and of every session.
    conditions
        In the file's order (condition ``i`` is index ``i`` of the counterbalancing).
    design
        ``between`` or ``within``.
    participants
        The planned number (enrolment may go past it: replacements).
    sessions
        Sessions per participant.
    block_size
        Between subjects: the randomisation block (a multiple of the conditions).
    length
        When a session is complete.
    questionnaires
        The instruments, in the file's order.
    source
        The file's text (copied into exports).
    """

    name: str
    description: str
    scenario: str | dict[str, Any]
    seed: int
    conditions: tuple[StudyCondition, ...]
    design: Design
    participants: int
    sessions: int
    block_size: int
    length: SessionLength
    questionnaires: tuple[Questionnaire, ...] = ()
    source: str = field(default="", repr=False)

    @property
    def condition_names(self) -> tuple[str, ...]:
        """The conditions' names, in the file's order."""
        return tuple(c.name for c in self.conditions)

    def condition(self, name: str) -> StudyCondition:
        """The condition called ``name``.

        Raises
        ------
        ValidationError
            Naming ``condition`` if there is none.
        """
        for c in self.conditions:
            if c.name == name:
                return c
        raise _fail(
            "condition", f"no condition {name!r} (conditions: {', '.join(self.condition_names)})"
        )

    def session_config(self, condition: str, index: int, position: int) -> dict[str, Any]:
        """The session configuration of the ``position``-th session (1-based) of the participant
        enrolled ``index``-th (0-based) under ``condition``."""
        return {
            **self.condition(condition).knobs,
            "scenario": self.scenario,
            "seed": self.seed,
            "spawn_key": [index, position],
        }

    def assignment(self, index: int) -> tuple[str, ...]:
        """The conditions, in session order, of the participant enrolled ``index``-th
        (0-based): see :mod:`apomdp.studies.design`."""
        k = len(self.conditions)
        if self.design == "between":
            c = block_assignment(k, self.block_size, self.seed, index)
            return (self.conditions[c].name,) * self.sessions
        return tuple(
            self.conditions[c].name for c in latin_assignment(k, self.sessions, self.seed, index)
        )

    def questionnaire(self, name: str | None) -> Questionnaire:
        """The questionnaire ``name`` (``None``: the study's only one).

        Raises
        ------
        ValidationError
            Naming ``instrument`` if there is no such questionnaire (or, with ``None``, not
            exactly one).
        """
        names = [q.name for q in self.questionnaires]
        if name is None:
            if len(self.questionnaires) != 1:
                have = ", ".join(names) if names else "none"
                raise _fail("instrument", f"name the questionnaire (study {self.name} has: {have})")
            return self.questionnaires[0]
        for q in self.questionnaires:
            if q.name == name:
                return q
        raise _fail(
            "instrument",
            f"no questionnaire {name!r} in study {self.name} (has: {', '.join(names) or 'none'})",
        )

    def to_json(self) -> dict[str, Any]:
        """The stored form: the file's text, the scenario it resolved to, and the seed."""
        return {"source": self.source, "scenario": self.scenario, "seed": self.seed}


def study_from_json(data: Mapping[str, Any]) -> StudySpec:
    """A stored study (:meth:`StudySpec.to_json`) parsed again.

    Raises
    ------
    ValidationError
        If the stored form is not one.
    """
    if not isinstance(data, Mapping) or not isinstance(data.get("source"), str):
        raise _fail("study", "not a stored study (no source text)")
    return parse_study(
        data["source"], "study.toml", scenario=data.get("scenario"), seed=data.get("seed")
    )


def load_study(path: str | os.PathLike[str]) -> StudySpec:
    """Read and check a study file; a scenario file it names is read relative to it.

    Raises
    ------
    ValidationError
        Naming the file (and its key) for anything wrong with it.
    """
    where = os.fspath(path)
    text = read_toml_text(path, "study")
    return parse_study(text, Path(where).name, base_dir=Path(where).resolve().parent)


def _scenario(value: Any, base_dir: Path | None) -> str | dict[str, Any]:
    if isinstance(value, Mapping):
        return dict(value)
    if not isinstance(value, str) or not value:
        raise _fail("scenario", f"must be a scenario name or a scenario file, got {shown(value)}")
    if value in BUILTIN:
        return value
    if base_dir is None:
        raise _fail(
            "scenario",
            f"{value!r} is not a built-in scenario ({', '.join(BUILTIN)}); a scenario "
            "file is sent with the study (apomdp study create reads it)",
        )
    path = Path(value) if Path(value).is_absolute() else base_dir / value
    return registry.scenario_spec(path)


def _length(data: Mapping[str, Any]) -> SessionLength:
    t = _table(data, "session", "session", _SESSION_KEYS)
    steps = None if "steps" not in t else _int(t["steps"], "session.steps", 1, MAX_STEPS)
    minutes = None
    if "minutes" in t:
        m = t["minutes"]
        if (
            isinstance(m, bool)
            or not isinstance(m, int | float)
            or not (math.isfinite(m) and 0 < m <= MAX_MINUTES)
        ):
            raise _fail(
                "session.minutes", f"must be a number in (0, {MAX_MINUTES:g}], got {shown(m)}"
            )
        minutes = float(m)
    if steps is None and minutes is None:
        raise _fail("session", "give steps, minutes or both (when a session is complete)")
    return SessionLength(steps, minutes)


def _conditions(
    data: Mapping[str, Any], scenario: str | dict[str, Any]
) -> tuple[StudyCondition, ...]:
    raw = data.get("conditions")
    if not isinstance(raw, Mapping) or not raw:
        raise _fail("conditions", "at least one [conditions.NAME] table is needed")
    if len(raw) > MAX_CONDITIONS:
        raise _fail("conditions", f"at most {MAX_CONDITIONS}, got {len(raw)}")
    out = []
    for name, knobs in raw.items():
        where = f"conditions.{name}"
        check_name(CONDITION_NAME, name, where, "a condition's name")
        if not isinstance(knobs, Mapping):
            raise _fail(where, f"must be a table of session knobs, got {shown(knobs)}")
        for key in STUDY_KNOBS:
            if key in knobs:
                raise _fail(f"{where}.{key}", "is set by the study, not by a condition")
        given = {"replan": "sync", **knobs}
        try:  # checked as a session of it would be (values, memory), with a placeholder seed
            resolve(SessionConfig.from_mapping({**given, "scenario": scenario, "seed": 0}))
        except ValidationError as e:
            raise _fail(f"{where}.{e.field}" if e.field else where, e.message) from None
        out.append(StudyCondition(str(name), given))
    return tuple(out)


def _questionnaires(data: Mapping[str, Any], design: Design) -> tuple[Questionnaire, ...]:
    raw = data.get("questionnaires", {})
    if not isinstance(raw, Mapping):
        raise _fail("questionnaires", f"must be a table of [questionnaires.NAME], got {shown(raw)}")
    out = []
    for name, table in raw.items():
        where = f"questionnaires.{name}"
        check_name(CONDITION_NAME, name, where, "a questionnaire's name")
        if not isinstance(table, Mapping):
            raise _fail(where, f"must be a table, got {shown(table)}")
        per = table.get("per", "session" if design == "within" else "participant")
        if per not in ("participant", "session"):
            raise _fail(f"{where}.per", f"must be 'participant' or 'session', got {shown(per)}")
        out.append(Questionnaire(str(name), instrument_from_mapping(table, str(name), where), per))
    return tuple(out)


def _design(data: Mapping[str, Any], k: int) -> tuple[Design, int, int, int]:
    t = _table(data, "design", "design", _DESIGN_KEYS)
    kind = t.get("kind")
    if kind not in ("between", "within"):
        raise _fail("design.kind", f"must be 'between' or 'within', got {shown(kind)}")
    if "participants" not in t:
        raise _fail("design.participants", "required: the planned number of participants")
    planned = _int(t["participants"], "design.participants", 1, MAX_PARTICIPANTS)
    if kind == "within":
        if k < 2:
            raise _fail("design.kind", "within subjects needs at least 2 conditions")
        if "block_size" in t:
            raise _fail("design.block_size", "only applies to between-subjects designs")
        sessions = _int(t.get("sessions", k), "design.sessions", 2, k)
        return "within", planned, sessions, 0
    sessions = _int(t.get("sessions", 1), "design.sessions", 1, 100)
    block = t.get("block_size", 2 * k if k > 1 else 1)
    block = _int(block, "design.block_size", 1, 100 * k)
    if block % k:
        raise _fail("design.block_size", f"must be a multiple of {k} (the conditions), got {block}")
    return "between", planned, sessions, block


def parse_study(
    text: str,
    source: str = "study.toml",
    base_dir: Path | None = None,
    scenario: str | Mapping[str, Any] | None = None,
    seed: int | None = None,
) -> StudySpec:
    """Check a study file's text.

    Parameters
    ----------
    text
        The TOML.
    source
        The file's name, for messages about its syntax.
    base_dir
        Where a scenario file it names is read from (``None``: only built-in scenarios, unless
        ``scenario`` is given).
    scenario
        The scenario to use instead of the file's ``scenario`` key (a scenario object read by
        the caller, e.g. the client that sent the file to a service).
    seed
        The seed to use when the file gives none (``None``: drawn at random; it is recorded in
        :meth:`StudySpec.to_json`).

    Raises
    ------
    ValidationError
        Naming the key (``design.kind``, ``conditions.isvr.reward``, ...) or the file.
    """
    try:
        data = parse_toml(text, source)
    except ParseError as e:
        raise _fail("study", str(e)) from None
    for key in data:
        if key not in _TOP_KEYS:
            raise _fail(
                str(key),
                f"unknown key ({did_you_mean(key, _TOP_KEYS)}allowed: {', '.join(_TOP_KEYS)})",
            )
    name = check_name(STUDY_NAME, data.get("name"), "name", "a study's name")
    description = data.get("description", "")
    if (
        not isinstance(description, str)
        or len(description) > MAX_DESCRIPTION
        or not (description.replace("\n", " ").isprintable())
    ):
        raise _fail(
            "description", f"must be printable text of at most {MAX_DESCRIPTION} characters"
        )
    if scenario is None:
        if "scenario" not in data:
            raise _fail("scenario", "required: a built-in scenario name or a scenario file")
        scenario = _scenario(data["scenario"], base_dir)
    sc = dict(scenario) if isinstance(scenario, Mapping) else scenario
    if "seed" in data:
        seed = _int(data["seed"], "seed", 0, 2**63 - 1)
    elif seed is None:
        seed = secrets.randbits(63)
    conditions = _conditions(data, sc)
    design, planned, sessions, block = _design(data, len(conditions))
    return StudySpec(
        name=name,
        description=description,
        scenario=sc,
        seed=int(seed),
        conditions=conditions,
        design=design,
        participants=planned,
        sessions=sessions,
        block_size=block,
        length=_length(data),
        questionnaires=_questionnaires(data, design),
        source=text,
    )
