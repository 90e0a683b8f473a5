"""Checked option values: raw input from any surface against the table of
:mod:`apomdp.config.fields`.

:func:`check_options` takes what a surface received (parsed command-line options, a session's
JSON body), checks every given value with its knob's kind, fills in the defaults and refuses a
knob given where it does not apply. Errors name the knob the way the surface spells it
(``--vi-tolerance``, ``vi_tolerance``), through the ``name`` function the surface passes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from apomdp.config.fields import BY_NAME, Knob, Surface, knobs
from apomdp.errors import ValidationError, did_you_mean

#: Renders a knob's name for messages (``str`` for spec keys and session fields).
Namer = Callable[[str], str]


def cli_name(name: str) -> str:
    """A knob's command-line flag (``vi_tolerance`` -> ``--vi-tolerance``)."""
    knob = BY_NAME.get(name)
    return knob.cli_flag if knob is not None else name


@dataclass(frozen=True)
class Options:
    """Checked values of every knob of a surface, and which of them were given.

    Attributes
    ----------
    values
        Knob name -> value (defaults filled in).
    given
        The names given explicitly (the rest are defaults).
    """

    values: Mapping[str, Any]
    given: frozenset[str] = field(default_factory=frozenset)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.values)

    def get(self, name: str, default: Any = None) -> Any:
        """The value of ``name`` (``default`` if the surface does not have it)."""
        return self.values.get(name, default)

    def given_values(self) -> dict[str, Any]:
        """Only the values given explicitly."""
        return {k: v for k, v in self.values.items() if k in self.given}


def unknown_key(key: str, where: str, allowed: Sequence[str]) -> ValidationError:
    """The error for an unknown key, with the nearest allowed one as a hint."""
    hint = did_you_mean(key, allowed)
    return ValidationError(where, f"unknown key ({hint}allowed: {', '.join(sorted(allowed))})")


def applies(knob: Knob, values: Mapping[str, Any]) -> bool:
    """Whether ``knob`` applies given the other values."""
    return knob.applies is None or knob.applies.test(values)


def refuse_inapplicable(
    given: frozenset[str] | set[str], values: Mapping[str, Any], name: Namer = str
) -> None:
    """Raise for the first given knob that does not apply (in table order)."""
    for knob in (BY_NAME[k] for k in BY_NAME if k in given):
        if not applies(knob, values):
            assert knob.applies is not None
            raise ValidationError(name(knob.name), f"only applies {knob.applies.text}")


def check_options(
    raw: Mapping[str, Any],
    surface: Surface,
    name: Namer = str,
    defaults: Mapping[str, Any] | None = None,
    exclude: Sequence[str] = (),
) -> Options:
    """Check ``raw`` values against the knobs of ``surface``.

    Parameters
    ----------
    raw
        Knob name -> value as received; ``None`` means "not given".
    surface
        Whose knobs (and defaults) apply.
    name
        How messages spell a knob (:func:`cli_name` on the command line).
    defaults
        Defaults that differ on this use of the surface (``interact``'s scenario is ``real``).
    exclude
        Knobs this use does not offer (``table1`` fixes its scenario, rewards and ``t_c``).

    Raises
    ------
    ValidationError
        For an unknown knob, a value out of its range, or a knob given where it does not apply
        (naming it); nothing is built then.
    """
    offered = {k.name: k for k in knobs(surface) if k.name not in exclude}
    for key in raw:
        if key not in offered:
            raise unknown_key(str(key), name(str(key)), list(offered))
    values: dict[str, Any] = {}
    given: set[str] = set()
    for key, knob in offered.items():
        value = raw.get(key)
        if value is None:
            values[key] = (defaults or {}).get(key, knob.default_for(surface))
        else:
            values[key] = knob.kind.check(value, name(key))
            given.add(key)
    refuse_inapplicable(given, values, name)
    return Options(values, frozenset(given))
