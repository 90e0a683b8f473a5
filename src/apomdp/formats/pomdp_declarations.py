"""The ``.pomdp`` declarations: the preamble, and the states, actions and observations it declares.

Internal to :mod:`apomdp.formats.pomdp_reader`. A first pass over the entries collects the
declarations (:class:`_Preamble`); each declared space becomes a :class:`_Space`, which resolves
the names, indices and wildcards of the entries' fields.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

from apomdp.errors import ParseError
from apomdp.formats.pomdp_limits import _MAX_COUNT_DIGITS
from apomdp.formats.pomdp_syntax import (
    ALL,
    DECLARATIONS,
    RESERVED,
    TOKEN_RE,
    Entry,
    plain_body,
    quote,
    scalar,
    shorten,
)

Index = int | slice


# --------------------------------------------------------------------------------------------
# States, actions and observations
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Space:
    """A declared set of states, actions or observations.

    ``lookup`` maps every name, every index written in decimal and the wildcard ``*`` to an
    index (``*`` to ``slice(None)``); names take precedence over indices.
    """

    kind: str
    size: int
    names: tuple[str, ...] | None
    lookup: dict[str, Index]

    @classmethod
    def create(cls, kind: str, size: int, names: tuple[str, ...] | None = None) -> _Space:
        """A space of ``size`` elements, optionally named."""
        lookup: dict[str, Index] = {str(i): i for i in range(size)}
        if names is not None:
            lookup.update((name, i) for i, name in enumerate(names))
        lookup["*"] = ALL
        return cls(kind, size, names, lookup)

    def label(self, i: int) -> str:
        """How to name element ``i`` in a message."""
        return quote(self.names[i]) if self.names is not None else str(i)

    def index(self, tok: str, entry: Entry, pos: int, wildcard: bool = True) -> Index:
        """Resolve a name, a 0-based index or (if allowed) ``*``; ``pos`` is for errors.

        A negative ``pos`` means "field ``-pos - 1`` of the entry" (located only on error).
        """
        where = pos if pos >= 0 else entry.field_pos(-pos - 1)
        if tok == "*":
            if wildcard:
                return ALL
            raise entry.error("the wildcard '*' is not allowed here", where)
        found = self.lookup.get(tok)
        if found is not None:
            return found
        if tok.isascii() and tok.isdigit():
            digits = tok.lstrip("0") or "0"
            if len(digits) <= len(str(self.size)) and int(digits) < self.size:
                return int(digits)
            message = f"{self.kind} index {shorten(tok)} out of range (0..{self.size - 1})"
            raise entry.error(message, where)
        hint = ""
        if self.names is not None:
            shown = ", ".join(map(shorten, self.names[:6])) + (", ..." if self.size > 6 else "")
            hint = f" (declared: {shown})"
        raise entry.error(f"unknown {self.kind} {quote(tok)}{hint}", where)


def _resolve(
    entry: Entry,
    spaces: Sequence[_Space],
    lookups: Sequence[dict[str, Index]],
    fields: list[str],
) -> list[Index]:
    """Resolve the fields of an entry (``spaces`` and their ``lookups`` may be longer)."""
    found = list(map(dict.get, lookups, fields))
    if None not in found:
        return cast(list[Index], found)  # the common case: every field known
    pairs = enumerate(zip(spaces, fields, strict=False))
    return [sp.index(tok, entry, -k - 1) for k, (sp, tok) in pairs]


@dataclass(frozen=True)
class _Declared:
    """A ``states:`` / ``actions:`` / ``observations:`` declaration, before it is built."""

    kind: str
    size: int
    names: tuple[str, ...] | None
    line: int


def _declare_space(entry: Entry, kind: str) -> _Declared:
    """Parse ``states: <N> | <names>`` (and the same for actions and observations)."""
    body = plain_body(entry)
    toks = [(m.group(), m.start()) for m in TOKEN_RE.finditer(body)]
    if not toks:
        raise entry.error(f"expected a number of {kind}s or a list of names")
    first = toks[0][0]
    if len(toks) == 1 and first.isascii() and first.isdigit():
        digits = first.lstrip("0") or "0"
        if len(digits) > _MAX_COUNT_DIGITS:
            message = (
                f"{quote(first)} {kind}s: a count of more than {_MAX_COUNT_DIGITS} digits is "
                f"far over the reader's memory limit"
            )
            raise entry.error(message, toks[0][1])
        n = int(digits)
        if n < 1:
            raise entry.error(f"need at least one {kind}, got {n}", toks[0][1])
        return _Declared(kind, n, None, entry.line)
    seen: set[str] = set()
    for name, pos in toks:
        if name in RESERVED:
            raise entry.error(f"the reserved word {quote(name)} cannot be a {kind} name", pos)
        if name in seen:
            raise entry.error(f"duplicate {kind} name {quote(name)}", pos)
        seen.add(name)
    return _Declared(kind, len(toks), tuple(t for t, _ in toks), entry.line)


# --------------------------------------------------------------------------------------------
# The preamble
# --------------------------------------------------------------------------------------------


@dataclass
class _Preamble:
    """The declarations, collected in a first pass over the entries."""

    source: str
    discount: float | None = None
    values_kind: str = "reward"
    spaces: dict[str, _Declared] = field(default_factory=dict)
    seen: dict[str, int] = field(default_factory=dict)

    def read(self, entries: list[Entry]) -> None:
        """Take every declaration from ``entries`` (a repeated one is an error)."""
        for e in entries:
            if e.keyword not in DECLARATIONS:
                continue
            if e.keyword in self.seen:
                raise e.error(f"declared twice (first at line {self.seen[e.keyword]})")
            self.seen[e.keyword] = e.line
            if e.keyword == "discount":
                self.discount = _read_discount(e)
            elif e.keyword == "values":
                self.values_kind = _read_values(e)
            else:
                self.spaces[e.keyword] = _declare_space(e, e.keyword[:-1])

    def space(self, keyword: str) -> _Declared:
        """The declared space, or an error if ``keyword:`` is missing."""
        sp = self.spaces.get(keyword)
        if sp is None:
            raise ParseError(self.source, f"missing '{keyword}:' declaration")
        return sp


def _read_discount(entry: Entry) -> float:
    gamma = scalar(entry, plain_body(entry).split(), 0, "discount factor")
    if not 0.0 <= gamma <= 1.0:
        raise entry.error(f"must be in [0, 1], got {gamma:g}")
    return gamma


def _read_values(entry: Entry) -> str:
    toks = plain_body(entry).split()
    if len(toks) != 1 or toks[0] not in ("reward", "cost"):
        raise entry.error(f"expected 'reward' or 'cost', got {quote(' '.join(toks))}")
    return toks[0]
