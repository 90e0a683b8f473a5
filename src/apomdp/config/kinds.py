"""The value types of the option table: how a value is checked, parsed and described.

A kind checks a typed value (from TOML or JSON) and parses a command-line string, and both
fail with the same one-line message (``must be an integer >= 1, got 0``), so an option reads
the same on every surface. :mod:`apomdp.config.fields` declares every option with one of them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from apomdp.errors import ValidationError, did_you_mean
from apomdp.problem.values import ValueTables


def shown(value: Any, limit: int = 40) -> str:
    """``repr(value)`` cut to ``limit`` characters (values echoed in messages)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def number_text(x: float) -> str:
    """A number as messages quote it, the same whichever surface sent it (``0`` for 0 and 0.0)."""
    if math.isfinite(x) and x.is_integer() and abs(x) < 1e16:
        return str(int(x))
    return repr(x)


class Kind(Protocol):
    """How one option's values are checked and parsed."""

    def check(self, value: Any, where: str) -> Any:
        """The checked value, or a :class:`ValidationError` naming ``where``."""
        ...

    def parse(self, text: str, where: str) -> Any:
        """A command-line string as a checked value (same errors as :meth:`check`)."""
        ...

    def describe(self) -> str:
        """What is allowed, e.g. ``"an integer >= 0"`` (help texts and schemas)."""
        ...

    def schema(self) -> dict[str, Any]:
        """JSON-schema keywords (``minimum``, ``enum``, ...) for the service's OpenAPI."""
        ...


@dataclass(frozen=True)
class Integer:
    """An integer in ``lo..hi`` (``hi`` ``None``: no upper bound)."""

    lo: int
    hi: int | None = None

    def describe(self) -> str:
        """``an integer >= lo`` or ``an integer in lo..hi``."""
        return (
            f"an integer >= {self.lo}" if self.hi is None else f"an integer in {self.lo}..{self.hi}"
        )

    def check(self, value: Any, where: str) -> int:
        """Integers only (not booleans, not floats), in range."""
        ok = isinstance(value, int) and not isinstance(value, bool)
        if not ok or value < self.lo or (self.hi is not None and value > self.hi):
            raise ValidationError(where, f"must be {self.describe()}, got {shown(value)}")
        return int(value)

    def parse(self, text: str, where: str) -> int:
        """``int(text)``, checked."""
        try:
            value = int(text)
        except ValueError:
            raise ValidationError(where, f"must be {self.describe()}, got {text!r}") from None
        return self.check(value, where)

    def schema(self) -> dict[str, Any]:
        """``minimum`` and ``maximum``."""
        out: dict[str, Any] = {"minimum": self.lo}
        if self.hi is not None:
            out["maximum"] = self.hi
        return out


@dataclass(frozen=True)
class Real:
    """A finite number in ``[lo, hi]``, with open ends where marked."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False

    def describe(self) -> str:
        """E.g. ``a number in (0, 1]``."""
        left = "(" if self.lo_open else "["
        right = ")" if self.hi_open else "]"
        return f"a number in {left}{self.lo:g}, {self.hi:g}{right}"

    def contains(self, x: float) -> bool:
        """Whether ``x`` is finite and in range."""
        return (
            math.isfinite(x)
            and (x > self.lo if self.lo_open else x >= self.lo)
            and (x < self.hi if self.hi_open else x <= self.hi)
        )

    def check(self, value: Any, where: str) -> float:
        """Numbers only (integers allowed, booleans not), in range."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValidationError(where, f"must be {self.describe()}, got {shown(value)}")
        x = float(value)
        if not self.contains(x):
            raise ValidationError(where, f"must be {self.describe()}, got {number_text(x)}")
        return x

    def parse(self, text: str, where: str) -> float:
        """``float(text)``, checked (a refusal quotes the text as given)."""
        try:
            value = float(text)
        except ValueError:
            raise ValidationError(where, f"must be {self.describe()}, got {text!r}") from None
        return self.check(value, where)

    def schema(self) -> dict[str, Any]:
        """``minimum``/``exclusiveMinimum`` and ``maximum``/``exclusiveMaximum``."""
        return {
            "exclusiveMinimum" if self.lo_open else "minimum": self.lo,
            "exclusiveMaximum" if self.hi_open else "maximum": self.hi,
        }


@dataclass(frozen=True)
class Choice:
    """One of a set of names (``names`` may be a function, for registries filled late)."""

    what: str
    names: tuple[str, ...] | Callable[[], Sequence[str]]

    def allowed(self) -> tuple[str, ...]:
        """The names, in order."""
        return tuple(self.names() if callable(self.names) else self.names)

    def describe(self) -> str:
        """``one of a, b, c``."""
        return f"one of {', '.join(self.allowed())}"

    def check(self, value: Any, where: str) -> str:
        """A string among :meth:`allowed`."""
        allowed = self.allowed()
        if not isinstance(value, str):
            raise ValidationError(
                where,
                f"must be a string naming a {self.what} ({', '.join(allowed)}), got {shown(value)}",
            )
        if value not in allowed:
            raise ValidationError(
                where,
                f"unknown {self.what} {shown(value)} ({did_you_mean(value, allowed)}choose from "
                f"{', '.join(allowed)})",
            )
        return value

    def parse(self, text: str, where: str) -> str:
        """The name itself, checked."""
        return self.check(text, where)

    def schema(self) -> dict[str, Any]:
        """``enum``."""
        return {"enum": list(self.allowed())}


@dataclass(frozen=True)
class Flag:
    """``true`` or ``false``; on the command line a switch (see
    :class:`~apomdp.config.fields.Knob`)."""

    def describe(self) -> str:
        """``true or false``."""
        return "true or false"

    def check(self, value: Any, where: str) -> bool:
        """Booleans only (not 0 and 1)."""
        if not isinstance(value, bool):
            raise ValidationError(where, f"must be true or false, got {shown(value)}")
        return value

    def parse(self, text: str, where: str) -> bool:
        """``true``/``false`` (switches never parse text; this is for completeness)."""
        low = text.strip().lower()
        if low not in ("true", "false"):
            raise ValidationError(where, f"must be true or false, got {text!r}")
        return low == "true"

    def schema(self) -> dict[str, Any]:
        """No keywords."""
        return {}


@dataclass(frozen=True)
class Text:
    """A non-empty string."""

    def describe(self) -> str:
        """``a non-empty string``."""
        return "a non-empty string"

    def check(self, value: Any, where: str) -> str:
        """A string with something in it."""
        if not isinstance(value, str) or not value.strip():
            raise ValidationError(where, f"must be a non-empty string, got {shown(value)}")
        return value

    def parse(self, text: str, where: str) -> str:
        """The text, checked."""
        return self.check(text, where)

    def schema(self) -> dict[str, Any]:
        """``minLength``."""
        return {"minLength": 1}


@dataclass(frozen=True)
class ScenarioRef:
    """A scenario: a built-in name or a ``.toml`` path; a session also takes the TOML content
    as an object (JSON data only)."""

    def describe(self) -> str:
        """What is allowed."""
        return "a built-in scenario name, a scenario .toml file or (sessions) a scenario object"

    def check(self, value: Any, where: str) -> str | dict[str, Any]:
        """A non-empty string, or a mapping of JSON data (a scenario object)."""
        if isinstance(value, Mapping):
            try:
                data: dict[str, Any] = json.loads(json.dumps(dict(value)))
            except (TypeError, ValueError):
                raise ValidationError(where, "must contain JSON data only") from None
            return data
        if not isinstance(value, str) or not value.strip():
            raise ValidationError(where, "must be a scenario name or a scenario object")
        return value

    def parse(self, text: str, where: str) -> str:
        """The name or path."""
        return Text().check(text, where)

    def schema(self) -> dict[str, Any]:
        """No keywords."""
        return {}


@dataclass(frozen=True)
class Params:
    """Knobs of a reward: ``{name: number}``; on the command line ``--param KEY=VALUE``."""

    def describe(self) -> str:
        """What is allowed."""
        return "an object of knob = number"

    def check(self, value: Any, where: str) -> dict[str, float]:
        """A mapping of string keys to numbers (ranges are the reward's, checked later)."""
        if not isinstance(value, Mapping):
            raise ValidationError(where, f"must be an object of numbers, got {shown(value)}")
        out: dict[str, float] = {}
        for key, x in value.items():
            if not isinstance(key, str):
                raise ValidationError(where, f"keys must be strings, got {shown(key)}")
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise ValidationError(f"{where}.{key}", f"must be a number, got {shown(x)}")
            out[key] = x
        return out

    def parse(self, text: str, where: str) -> tuple[str, float]:
        """``KEY=VALUE`` with a numeric value; dashes in the key become underscores."""
        key, sep, value = text.partition("=")
        if not sep or not key.strip():
            raise ValidationError(where, f"must be KEY=VALUE, got {text!r}")
        try:
            number = float(value)
        except ValueError:
            raise ValidationError(key.strip(), f"must be a number, got {value!r}") from None
        return key.strip().replace("-", "_"), number

    def schema(self) -> dict[str, Any]:
        """No keywords."""
        return {}


@dataclass(frozen=True)
class SpawnKey:
    """A list of at most ``longest`` integers in ``0..2**63-1``."""

    longest: int = 8

    def describe(self) -> str:
        """What is allowed."""
        return f"a list of at most {self.longest} integers >= 0"

    def check(self, value: Any, where: str) -> tuple[int, ...]:
        """The key as a tuple."""
        if not isinstance(value, tuple | list) or len(value) > self.longest:
            raise ValidationError(where, f"must be {self.describe()}")
        item = Integer(0, 2**63 - 1)
        return tuple(item.check(k, f"{where}[{i}]") for i, k in enumerate(value))

    def parse(self, text: str, where: str) -> tuple[int, ...]:
        """Comma-separated integers."""
        parts = [p for p in text.split(",") if p.strip()]
        item = Integer(0, 2**63 - 1)
        return self.check([item.parse(p.strip(), where) for p in parts], where)

    def schema(self) -> dict[str, Any]:
        """``maxItems``."""
        return {"maxItems": self.longest}


@dataclass(frozen=True)
class ValuesSpec:
    """A session's value functions: an expression (:mod:`apomdp.problem.expressions`), ``S``
    numbers, or ``{"functions": [[...], ...], "weights": [...]}`` (checked against the scenario
    later)."""

    def describe(self) -> str:
        """What is allowed."""
        return 'an expression, a list of numbers, or {"functions": [[...]], "weights": [...]}'

    def check(self, value: Any, where: str) -> Any:
        """Structure only: a non-empty expression, non-empty list of finite numbers, or tables."""
        if isinstance(value, Mapping):
            return ValueTables.from_json(value, where).to_json()
        if isinstance(value, tuple | list):
            if len(value) == 0:
                raise ValidationError(where, "must not be an empty list")
            number = Real(-math.inf, math.inf, lo_open=True, hi_open=True)
            for i, x in enumerate(value):
                if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                    raise ValidationError(
                        f"{where}[{i}]", f"must be a finite number, got {shown(x)}"
                    )
                number.check(x, f"{where}[{i}]")
            return [float(x) for x in value]
        if isinstance(value, str):
            if not value.strip():
                raise ValidationError(where, "must not be an empty expression")
            return value
        raise ValidationError(where, f"must be {self.describe()}")

    def parse(self, text: str, where: str) -> str:
        """An expression."""
        return self.check(text, where)  # type: ignore[no-any-return]

    def schema(self) -> dict[str, Any]:
        """No keywords."""
        return {}
