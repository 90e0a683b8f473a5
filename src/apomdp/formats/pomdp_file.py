"""Reader and writer for Cassandra's ``.pomdp`` file format.

The format (http://pomdp.org/code/pomdp-file-spec.html) is a preamble followed by entries:

- preamble, in any order: ``discount: <x>``, ``values: reward|cost``, ``states: <N>|<names>``,
  ``actions: ...``, ``observations: ...``, ``start: ...`` (see below);
- ``T: <a> : <s> : <s'> <p>``, ``T: <a> : <s>`` + a row of ``S`` numbers or ``uniform``,
  ``T: <a>`` + an ``S x S`` matrix, ``uniform`` or ``identity``;
- ``O: <a> : <s'> : <o> <p>``, ``O: <a> : <s'>`` + a row of ``O`` numbers or ``uniform``,
  ``O: <a>`` + an ``S x O`` matrix, ``uniform`` or (when ``O == S``) ``identity``;
- ``R: <a> : <s> : <s'> : <o> <x>``, ``R: <a> : <s> : <s'>`` + a row of ``O`` numbers,
  ``R: <a> : <s>`` + an ``S x O`` matrix.

``#`` starts a comment, tokens are separated by white space (entries may span lines), ``*`` is a
wildcard for any field, states, actions and observations are given by name or 0-based index, and a
later entry overrides an earlier one. ``start`` is ``start: <S probabilities>``,
``start: uniform``, ``start: <state>`` (or several states: uniform over them),
``start include: <states>`` or ``start exclude: <states>``; without it the start is uniform.

As in Cassandra's own parser, the keywords (``T``, ``O``, ``R``, ``discount``, ``start``, ...) are
reserved and cannot be used as names.

The model's reward is the expected immediate reward
``R[s, a] = sum_{s'} T[a, s, s'] sum_o Z[a, s', o] R(a, s, s', o)``; where ``R(a, s, ., .)``
does not depend on ``s'`` and ``o`` its value is taken as is (no rounding through the sum).
With ``values: cost`` the model's rewards are the negated costs.

Rows of ``T``, ``O`` and ``start`` that sum to one within :data:`ROW_SUM_TOLERANCE` are kept as
they are; rows within :data:`RENORMALISE_TOLERANCE` are renormalised with a warning (returned in
:attr:`PomdpFile.warnings` and logged); anything else is a :class:`~apomdp.errors.ParseError` naming
the line of the entry that last set the row.
"""

from __future__ import annotations

import logging
import math
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np
from numpy.typing import NDArray

from apomdp.core.model import TabularPOMDP
from apomdp.core.transitions import ROW_SUM_TOLERANCE
from apomdp.errors import ParseError, ValidationError

__all__ = [
    "RENORMALISE_TOLERANCE",
    "ROW_SUM_TOLERANCE",
    "PomdpFile",
    "parse_pomdp",
    "read_pomdp",
    "write_pomdp",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Index = int | slice
Value = float | FloatArray

logger = logging.getLogger(__name__)

#: A row whose sum is off by more than :data:`ROW_SUM_TOLERANCE` but at most this is renormalised.
RENORMALISE_TOLERANCE = 1e-4

_DECLARATIONS = ("discount", "values", "states", "actions", "observations")
_RESERVED = frozenset(
    {*_DECLARATIONS, "start", "T", "O", "R", "include", "exclude", "uniform", "identity"}
    | {"reward", "cost", "*"}
)
_ENTRY_RE = re.compile(
    r"(\s(?=[TORdvsao])([TOR]|discount|values|states|actions|observations"
    r"|start(?:\s+(?:include|exclude))?)\s*:)"
)
_COMMENT_RE = re.compile(r"#[^\n]*")
_TOKEN_RE = re.compile(r"\S+")
_ALL = slice(None)
_COLONS = [[":"] * n for n in range(4)]

_T_FIELDS = ("action", "start state", "end state")
_O_FIELDS = ("action", "end state", "observation")
_R_FIELDS = ("action", "start state", "end state", "observation")


# --------------------------------------------------------------------------------------------
# Public result type
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PomdpFile:
    """The result of reading a ``.pomdp`` file.

    Parameters
    ----------
    model
        The POMDP; its rewards are rewards (costs are negated) reduced to ``R[s, a]``.
    warnings
        Human-readable notes about repairs made while reading (e.g. renormalised rows).
    values_kind
        ``"reward"`` or ``"cost"``, as declared by the file's ``values:`` line.
    source
        The name the text was read from (file name, or ``"<string>"``).
    """

    model: TabularPOMDP
    warnings: tuple[str, ...] = ()
    values_kind: str = "reward"
    source: str = "<string>"


# --------------------------------------------------------------------------------------------
# Splitting the text into entries
# --------------------------------------------------------------------------------------------


@dataclass(slots=True)
class _Entry:
    """One ``keyword: body`` entry; ``line`` is the keyword's line, ``body_line`` the colon's."""

    keyword: str
    body: str
    line: int
    body_line: int
    source: str

    def line_at(self, pos: int) -> int:
        """The line of character ``pos`` of the body."""
        return self.body_line + self.body.count("\n", 0, pos)

    def error(self, message: str, pos: int | None = None) -> ParseError:
        """A :class:`ParseError` at the entry's line, or at body position ``pos``."""
        line = self.line if pos is None else self.line_at(pos)
        return ParseError(self.source, f"{self.keyword}: {message}", line)

    def field_pos(self, k: int) -> int:
        """Body position of field ``k`` of a well-formed ``f0 : f1 : ... data`` body."""
        parts = self.body.split(":")
        pos = sum(len(p) + 1 for p in parts[:k])
        m = _TOKEN_RE.search(parts[k])
        return pos + (m.start() if m is not None else 0)

    def data_pos(self, n_fields: int) -> int:
        """Body position where the data after ``n_fields`` fields starts."""
        if n_fields == 0:
            return 0
        parts = self.body.split(":")
        pos = sum(len(p) + 1 for p in parts[: n_fields - 1])
        m = _TOKEN_RE.search(parts[n_fields - 1])
        return pos + (m.end() if m is not None else 0)


def _clean(text: str) -> str:
    """Drop a byte-order mark, unify line ends and blank out comments (keeping line numbers)."""
    text = text.removeprefix("\ufeff")
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    if "#" in text:
        text = _COMMENT_RE.sub("", text)
    return text


def _split_entries(text: str, source: str) -> list[_Entry]:
    """Cut comment-free ``text`` at every keyword that follows white space and precedes ``:``."""
    pieces = _ENTRY_RE.split("\n" + text)  # the separator includes the preceding white space
    head = pieces[0]
    stray = _TOKEN_RE.search(head)
    if stray is not None:
        line = head.count("\n", 0, stray.start())
        word = stray.group()
        if word.endswith(":") or head[stray.end() :].lstrip().startswith(":"):
            message = f"unknown keyword {word.rstrip(':')!r}"
        else:
            message = f"unexpected {word!r} before the first keyword (e.g. 'discount:')"
        raise ParseError(source, message, line)
    entries: list[_Entry] = []
    line = head.count("\n")  # the line the next piece starts on (the added newline is line 0)
    for i in range(1, len(pieces), 3):
        separator, keyword, body = pieces[i], pieces[i + 1], pieces[i + 2]
        first = line + (separator[0] == "\n")
        line += separator.count("\n")
        if keyword.startswith("start") and keyword != "start":
            keyword = " ".join(keyword.split())
        entries.append(_Entry(keyword, body, first, line, source))
        line += body.count("\n")
    return entries


def _stray_colon(entry: _Entry, part: str, colon_pos: int, what: str) -> ParseError:
    """The error for a ``:`` that cannot be a field separator."""
    toks = part.split()
    if len(toks) > 1:
        return entry.error(f"unknown keyword {toks[-1]!r} (or a misplaced ':')", colon_pos)
    if not toks:
        return entry.error(f"expected {what} before ':'", colon_pos)
    return entry.error(f"too many ':' fields after {toks[0]!r}", colon_pos)


def _plain_body(entry: _Entry) -> str:
    """The body of a declaration, which must not contain ``:``."""
    colon = entry.body.find(":")
    if colon >= 0:
        raise _stray_colon(entry, entry.body[:colon], colon, "a value")
    return entry.body


def _fields_error(entry: _Entry, names: Sequence[str]) -> ParseError:
    """Why ``entry``'s body is not ``f0 : f1 : ... <data>`` with at most ``len(names)`` fields."""
    parts = entry.body.split(":")
    pos = 0
    for i, part in enumerate(parts[:-1]):
        if len(part.split()) != 1 or i >= len(names) - 1:
            return _stray_colon(entry, part, pos + len(part), names[min(i, len(names) - 1)])
        pos += len(part) + 1
    return entry.error(f"expected {names[len(parts) - 1]}", pos - 1 if pos else None)


def _split_fields(entry: _Entry, names: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``a : s : ... <data>`` into its fields and its data tokens.

    ``names`` are the fields allowed (at most ``len(names)`` of them).
    """
    body = entry.body
    toks = body.replace(":", " : ").split()
    n = body.count(":")
    if n >= len(names) or len(toks) <= 2 * n or toks[1 : 2 * n : 2] != _COLONS[n]:
        raise _fields_error(entry, names)
    return toks[0 : 2 * n + 1 : 2], toks[2 * n + 1 :]


def _resolve(
    entry: _Entry,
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


# --------------------------------------------------------------------------------------------
# Numbers
# --------------------------------------------------------------------------------------------


def _bad_number(entry: _Entry, n_fields: int, what: str) -> ParseError:
    """The error for the first data token that is not a finite number."""
    start = entry.data_pos(n_fields)
    for m in _TOKEN_RE.finditer(entry.body, start):
        try:
            ok = math.isfinite(float(m.group()))
        except ValueError:
            ok = False
        if not ok:
            return entry.error(f"expected {what}, got {m.group()!r}", m.start())
    return entry.error(f"expected {what}", start)  # pragma: no cover - defensive


def _scalar(entry: _Entry, toks: list[str], n_fields: int, what: str) -> float:
    """Exactly one finite number."""
    if len(toks) != 1:
        raise entry.error(f"expected one {what}, got {len(toks)} values")
    try:
        value = float(toks[0])
    except ValueError:
        raise _bad_number(entry, n_fields, f"a {what}") from None
    if not math.isfinite(value):
        raise _bad_number(entry, n_fields, f"a {what}")
    return value


def _numbers(entry: _Entry, toks: list[str], n_fields: int, what: str) -> FloatArray:
    """The data tokens ``toks`` as finite floats."""
    try:
        arr = np.array(toks, dtype=np.float64)
    except ValueError:
        raise _bad_number(entry, n_fields, what) from None
    if not np.all(np.isfinite(arr)):
        raise _bad_number(entry, n_fields, what)
    return arr


def _block(
    entry: _Entry,
    toks: list[str],
    n_fields: int,
    shape: tuple[int, ...],
    specials: dict[str, Callable[[], FloatArray]],
) -> FloatArray:
    """A row or matrix of ``prod(shape)`` numbers, or one of the ``specials`` keywords."""
    if len(toks) == 1 and toks[0] in specials:
        return specials[toks[0]]()
    size = math.prod(shape)
    if len(toks) != size:
        form = " x ".join(str(n) for n in shape)
        alt = "".join(f" or '{k}'" for k in specials)
        raise entry.error(f"expected {size} numbers (a {form} block){alt}, got {len(toks)}")
    return _numbers(entry, toks, n_fields, "a number").reshape(shape)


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
        lookup["*"] = _ALL
        return cls(kind, size, names, lookup)

    def label(self, i: int) -> str:
        """How to name element ``i`` in a message."""
        return repr(self.names[i]) if self.names is not None else str(i)

    def index(self, tok: str, entry: _Entry, pos: int, wildcard: bool = True) -> Index:
        """Resolve a name, a 0-based index or (if allowed) ``*``; ``pos`` is for errors.

        A negative ``pos`` means "field ``-pos - 1`` of the entry" (located only on error).
        """
        where = pos if pos >= 0 else entry.field_pos(-pos - 1)
        if tok == "*":
            if wildcard:
                return _ALL
            raise entry.error("the wildcard '*' is not allowed here", where)
        found = self.lookup.get(tok)
        if found is not None:
            return found
        if tok.isascii() and tok.isdigit():
            i = int(tok)
            if i < self.size:
                return i
            message = f"{self.kind} index {i} out of range (0..{self.size - 1})"
            raise entry.error(message, where)
        hint = ""
        if self.names is not None:
            shown = ", ".join(self.names[:6]) + (", ..." if self.size > 6 else "")
            hint = f" (declared: {shown})"
        raise entry.error(f"unknown {self.kind} {tok!r}{hint}", where)


def _declare_space(entry: _Entry, kind: str) -> _Space:
    """Parse ``states: <N> | <names>`` (and the same for actions and observations)."""
    body = _plain_body(entry)
    toks = [(m.group(), m.start()) for m in _TOKEN_RE.finditer(body)]
    if not toks:
        raise entry.error(f"expected a number of {kind}s or a list of names")
    first = toks[0][0]
    if len(toks) == 1 and first.isascii() and first.isdigit():
        n = int(first)
        if n < 1:
            raise entry.error(f"need at least one {kind}, got {n}", toks[0][1])
        return _Space.create(kind, n)
    seen: set[str] = set()
    for name, pos in toks:
        if name in _RESERVED:
            raise entry.error(f"the reserved word {name!r} cannot be a {kind} name", pos)
        if name in seen:
            raise entry.error(f"duplicate {kind} name {name!r}", pos)
        seen.add(name)
    return _Space.create(kind, len(toks), tuple(t for t, _ in toks))


# --------------------------------------------------------------------------------------------
# The preamble
# --------------------------------------------------------------------------------------------


@dataclass
class _Preamble:
    """The declarations, collected in a first pass over the entries."""

    source: str
    discount: float | None = None
    values_kind: str = "reward"
    spaces: dict[str, _Space] = field(default_factory=dict)
    seen: dict[str, int] = field(default_factory=dict)

    def read(self, entries: list[_Entry]) -> None:
        """Take every declaration from ``entries`` (a repeated one is an error)."""
        for e in entries:
            if e.keyword not in _DECLARATIONS:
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

    def space(self, keyword: str) -> _Space:
        """The declared space, or an error if ``keyword:`` is missing."""
        sp = self.spaces.get(keyword)
        if sp is None:
            raise ParseError(self.source, f"missing '{keyword}:' declaration")
        return sp


def _read_discount(entry: _Entry) -> float:
    gamma = _scalar(entry, _plain_body(entry).split(), 0, "discount factor")
    if not 0.0 <= gamma <= 1.0:
        raise entry.error(f"must be in [0, 1], got {gamma:g}")
    return gamma


def _read_values(entry: _Entry) -> str:
    toks = _plain_body(entry).split()
    if len(toks) != 1 or toks[0] not in ("reward", "cost"):
        raise entry.error(f"expected 'reward' or 'cost', got {' '.join(toks)!r}")
    return toks[0]


# --------------------------------------------------------------------------------------------
# Rewards R(a, s, s', o)
# --------------------------------------------------------------------------------------------


class _RewardTable:
    """``R(a, s, s', o)`` with later entries overriding earlier ones.

    Kept as ``base[a, s]`` while an action's reward does not depend on ``s'`` or ``o``; an action
    gets a full ``(S, S, O)`` table only once an entry makes it depend on them.
    """

    def __init__(self, n_actions: int, n_states: int, n_obs: int) -> None:
        self.base = np.zeros((n_actions, n_states))
        self.full: dict[int, FloatArray] = {}
        self.shape = (n_states, n_states, n_obs)

    def assign(self, a: Index, s: Index, sp: Index, o: Index, value: Value) -> None:
        """``R[a, s, sp, o] = value`` (with broadcasting and wildcards)."""
        if sp is _ALL and o is _ALL and isinstance(value, float):
            self.base[a, s] = value
            for act, table in self.full.items():
                if a is _ALL or act == a:
                    table[s] = value
            return
        actions = range(self.base.shape[0]) if isinstance(a, slice) else (a,)
        for act in actions:
            if act not in self.full:
                self.full[act] = np.broadcast_to(self.base[act][:, None, None], self.shape).copy()
            self.full[act][s, sp, o] = value

    def expected(self, t: FloatArray, z: FloatArray) -> FloatArray:
        """``R[s, a] = sum_{s', o} T[a, s, s'] Z[a, s', o] R(a, s, s', o)``."""
        r = self.base.T.copy()
        for a, table in self.full.items():
            constant = np.all(table == table[:, :1, :1], axis=(1, 2))
            inner = (table * z[a][None, :, :]).sum(axis=2)
            r[:, a] = np.where(constant, table[:, 0, 0], (t[a] * inner).sum(axis=1))
        return r


# --------------------------------------------------------------------------------------------
# The entries T, O, R and start
# --------------------------------------------------------------------------------------------


def _uniform(shape: tuple[int, ...]) -> Callable[[], FloatArray]:
    return lambda: np.full(shape, 1.0 / shape[-1])


def _identity(n: int) -> Callable[[], FloatArray]:
    return lambda: np.eye(n)


class _Builder:
    """Fills the arrays from the entries, in file order."""

    def __init__(self, pre: _Preamble) -> None:
        self.source = pre.source
        self.states = pre.space("states")
        self.actions = pre.space("actions")
        self.obs = pre.space("observations")
        n_s, n_a, n_o = self.states.size, self.actions.size, self.obs.size
        self.t = np.zeros((n_a, n_s, n_s))
        self.t_line = np.zeros((n_a, n_s), dtype=np.int64)
        self.z = np.zeros((n_a, n_s, n_o))
        self.z_line = np.zeros((n_a, n_s), dtype=np.int64)
        self.rewards = _RewardTable(n_a, n_s, n_o)
        self.start: FloatArray = np.full(n_s, 1.0 / n_s)
        self.start_line = 0
        self.last_line = {"T": 0, "O": 0}
        self.t_spaces = (self.actions, self.states, self.states)
        self.z_spaces = (self.actions, self.states, self.obs)
        self.r_spaces = (self.actions, self.states, self.states, self.obs)
        self.lookups = {
            key: tuple(sp.lookup for sp in spaces)
            for key, spaces in (("T", self.t_spaces), ("O", self.z_spaces), ("R", self.r_spaces))
        }
        self.row_specials = {
            "T": {"uniform": _uniform((n_s,))},
            "O": {"uniform": _uniform((n_o,))},
        }
        self.matrix_specials = {
            "T": {"uniform": _uniform((n_s, n_s)), "identity": _identity(n_s)},
            "O": {"uniform": _uniform((n_s, n_o))},
        }
        if n_o == n_s:
            self.matrix_specials["O"]["identity"] = _identity(n_s)

    def run(self, entries: list[_Entry]) -> None:
        """Apply every non-declaration entry in order."""
        handlers: dict[str, Callable[[_Entry], None]] = {
            "T": self.on_transition,
            "O": self.on_observation,
            "R": self.on_reward,
            "start": self.on_start,
            "start include": self.on_start_subset,
            "start exclude": self.on_start_subset,
        }
        for e in entries:
            handler = handlers.get(e.keyword)
            if handler is not None:
                handler(e)

    # -- T and O -------------------------------------------------------------------------

    def _distribution(
        self,
        e: _Entry,
        arr: FloatArray,
        lines: IntArray,
        spaces: tuple[_Space, _Space, _Space],
        names: tuple[str, str, str],
    ) -> None:
        fields, data = _split_fields(e, names)
        n = len(fields)
        idx = _resolve(e, spaces, self.lookups[e.keyword], fields)
        a = idx[0]
        s = idx[1] if n > 1 else _ALL
        if n == 3:
            arr[a, s, idx[2]] = _scalar(e, data, 3, "probability")
        elif n == 2:
            arr[a, s] = _block(e, data, 2, (spaces[2].size,), self.row_specials[e.keyword])
        else:
            shape = (spaces[1].size, spaces[2].size)
            arr[a] = _block(e, data, 1, shape, self.matrix_specials[e.keyword])
        lines[a, s] = e.line
        self.last_line[e.keyword] = e.line

    def on_transition(self, e: _Entry) -> None:
        """``T: a [: s [: s']] data``."""
        self._distribution(e, self.t, self.t_line, self.t_spaces, _T_FIELDS)

    def on_observation(self, e: _Entry) -> None:
        """``O: a [: s' [: o]] data``."""
        self._distribution(e, self.z, self.z_line, self.z_spaces, _O_FIELDS)

    # -- R -------------------------------------------------------------------------------

    def on_reward(self, e: _Entry) -> None:
        """``R: a : s [: s' [: o]] data``."""
        fields, data = _split_fields(e, _R_FIELDS)
        n = len(fields)
        if n < 2:
            raise e.error("expected 'R: <action> : <start state> ...'")
        idx = _resolve(e, self.r_spaces, self.lookups["R"], fields)
        n_s, n_o = self.states.size, self.obs.size
        value: Value
        if n == 4:
            value = _scalar(e, data, 4, "value")
        elif n == 3:
            value = _block(e, data, 3, (n_o,), {})
        else:
            value = _block(e, data, 2, (n_s, n_o), {})
        idx += [_ALL] * (4 - n)
        self.rewards.assign(idx[0], idx[1], idx[2], idx[3], value)

    # -- start ---------------------------------------------------------------------------

    def _start_states(self, e: _Entry, toks: list[tuple[str, int]]) -> list[int]:
        out: list[int] = []
        for tok, pos in toks:
            i = self.states.index(tok, e, pos, wildcard=False)
            assert isinstance(i, int)
            out.append(i)
        return out

    def on_start(self, e: _Entry) -> None:
        """``start: <S probabilities> | uniform | <state> ...``."""
        body = _plain_body(e)
        toks = [(m.group(), m.start()) for m in _TOKEN_RE.finditer(body)]
        n_s = self.states.size
        if not toks:
            raise e.error(f"expected {n_s} probabilities, 'uniform' or a state")
        words = [t for t, _ in toks]
        numeric = all(_is_number(t) for t in words)
        single_index = len(words) == 1 and words[0].isascii() and words[0].isdigit()
        if words == ["uniform"]:
            self.start = np.full(n_s, 1.0 / n_s)
        elif numeric and len(words) == n_s:
            self.start = _numbers(e, words, 0, "a probability")
        elif numeric and not single_index:
            hint = " (use 'start include:' for a set of states)" if len(words) < n_s else ""
            raise e.error(f"expected {n_s} probabilities, got {len(words)}{hint}")
        else:  # one state (name or index), or several names: uniform over them
            self.start = _uniform_over(n_s, self._start_states(e, toks))
        self.start_line = e.line

    def on_start_subset(self, e: _Entry) -> None:
        """``start include: <states>`` / ``start exclude: <states>``."""
        body = _plain_body(e)
        toks = [(m.group(), m.start()) for m in _TOKEN_RE.finditer(body)]
        if not toks:
            raise e.error("expected a list of states")
        chosen = self._start_states(e, toks)
        n_s = self.states.size
        if e.keyword == "start exclude":
            left = np.ones(n_s, dtype=bool)
            left[chosen] = False
            if not left.any():
                raise e.error("excludes every state")
            chosen = [int(i) for i in np.flatnonzero(left)]
        self.start, self.start_line = _uniform_over(n_s, chosen), e.line


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _uniform_over(n: int, chosen: list[int]) -> FloatArray:
    picked = np.unique(np.asarray(chosen, dtype=np.int64))
    b = np.zeros(n)
    b[picked] = 1.0 / picked.size
    return b


# --------------------------------------------------------------------------------------------
# Checking and repairing the distributions
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _RowKind:
    """How to talk about one kind of distribution in messages."""

    keyword: str
    row_space: str  # what the row index is called: "state" or "end state"
    what: str  # e.g. "transition probabilities"


_T_KIND = _RowKind("T", "state", "transition probabilities")
_O_KIND = _RowKind("O", "end state", "observation probabilities")


def _check_rows(
    b: _Builder, arr: FloatArray, lines: IntArray, kind: _RowKind, notes: list[str]
) -> None:
    """Raise on negative, missing or badly summed rows; renormalise the slightly-off ones.

    An error names the offending row that comes first in the file (rows never set: first by
    index), at the line of the entry that last set it.
    """
    src, section_line = b.source, b.last_line[kind.keyword]
    if section_line == 0:
        raise ParseError(src, f"{kind.keyword}: no {kind.what} given (no '{kind.keyword}:' entry)")

    def where(i: tuple[int, ...]) -> str:
        return f"action {b.actions.label(i[0])}, {kind.row_space} {b.states.label(i[1])}"

    def line_of(i: tuple[int, ...]) -> int:
        return int(lines[i]) or section_line

    def first(mask: NDArray[np.bool_]) -> tuple[int, ...]:
        rows = np.argwhere(mask)
        return tuple(int(x) for x in rows[np.argmin(lines[mask])])  # argmin: first of ties

    if arr.min() < 0:
        i = first(np.asarray((arr < 0).any(axis=-1)))
        raise ParseError(src, f"{kind.keyword}: negative probability for {where(i)}", line_of(i))
    sums = arr.sum(axis=-1)
    zero = sums == 0
    if zero.any():
        i = first(zero)
        n_more = int(zero.sum()) - 1
        more = f"; {n_more} more such row(s)" if n_more else ""
        state = "never given" if lines[i] == 0 else "all zero"
        msg = f"the {kind.what} of {where(i)} are missing ({state}; the row sums to 0{more})"
        raise ParseError(src, f"{kind.keyword}: {msg}", line_of(i))
    off = np.abs(sums - 1.0)
    bad = off > RENORMALISE_TOLERANCE
    if bad.any():
        i = first(bad)
        msg = f"the {kind.what} of {where(i)} sum to {sums[i]:.9g}, expected 1"
        raise ParseError(src, f"{kind.keyword}: {msg}", line_of(i))
    fix = off > ROW_SUM_TOLERANCE
    if fix.any():
        worst = tuple(int(x) for x in np.unravel_index(np.argmax(off), off.shape))
        arr[fix] /= sums[fix][:, None]
        notes.append(
            f"{src}:{line_of(worst)}: {kind.keyword}: {int(fix.sum())} row(s) summed to within "
            f"{RENORMALISE_TOLERANCE:g} of 1 and were renormalised (worst: {where(worst)}, "
            f"sum {sums[worst]:.9g})"
        )


def _check_start(b: _Builder, notes: list[str]) -> FloatArray:
    """The start distribution, checked like a row (and renormalised if slightly off)."""
    start, line = b.start, b.start_line or None
    if np.any(start < 0):
        raise ParseError(b.source, "start: negative probability", line)
    total = float(start.sum())
    if abs(total - 1.0) > RENORMALISE_TOLERANCE:
        raise ParseError(b.source, f"start: the probabilities sum to {total:.9g}, expected 1", line)
    if abs(total - 1.0) > ROW_SUM_TOLERANCE:
        start = start / total
        notes.append(f"{b.source}:{line}: start: sums to {total:.9g}; renormalised")
    return start


# --------------------------------------------------------------------------------------------
# Public reader
# --------------------------------------------------------------------------------------------


def parse_pomdp(text: str, source: str = "<string>") -> PomdpFile:
    """Parse the text of a ``.pomdp`` file.

    Parameters
    ----------
    text
        The whole file.
    source
        Name used in error messages and warnings (normally the file name).

    Returns
    -------
    PomdpFile
        The model plus any warnings (e.g. rows renormalised) and the declared ``values`` kind.

    Raises
    ------
    ParseError
        If the text is malformed: an unknown keyword, name or index, a token that is not a
        number, a row or matrix with the wrong number of entries, a probability row that is
        missing or does not sum to one (within :data:`RENORMALISE_TOLERANCE`), a missing
        declaration, ... The error carries ``source`` and the 1-based line.

    Examples
    --------
    >>> f = parse_pomdp('''
    ... discount: 0.9
    ... states: 2
    ... actions: stay
    ... observations: 1
    ... T: stay identity
    ... O: stay uniform
    ... R: stay : 1 : * : * 1.0
    ... ''')
    >>> f.model.rewards.tolist()
    [[0.0], [1.0]]
    """
    entries = _split_entries(_clean(text), source)
    pre = _Preamble(source)
    pre.read(entries)
    if pre.discount is None:
        raise ParseError(source, "missing 'discount:' declaration")
    builder = _Builder(pre)
    builder.run(entries)
    notes: list[str] = []
    start = _check_start(builder, notes)
    _check_rows(builder, builder.t, builder.t_line, _T_KIND, notes)
    _check_rows(builder, builder.z, builder.z_line, _O_KIND, notes)
    rewards = builder.rewards.expected(builder.t, builder.z)
    if pre.values_kind == "cost":
        rewards = -rewards
    model = TabularPOMDP(
        builder.t,
        rewards,
        builder.z,
        pre.discount,
        start,
        builder.states.names,
        builder.actions.names,
        builder.obs.names,
    )
    for note in notes:
        logger.warning("%s", note)
    return PomdpFile(model, tuple(notes), pre.values_kind, source)


def read_pomdp(path: str | os.PathLike[str]) -> PomdpFile:
    """Read and parse a ``.pomdp`` file (UTF-8, falling back to Latin-1).

    Parameters
    ----------
    path
        The file.

    Returns
    -------
    PomdpFile
        As :func:`parse_pomdp`, with ``source`` the file name.

    Raises
    ------
    ParseError
        If the file cannot be read or is malformed (see :func:`parse_pomdp`).
    """
    source = os.fspath(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ParseError(source, f"cannot read the file: {exc.strerror or exc}") from exc
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return parse_pomdp(text, source)


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------


def _labels(names: tuple[str, ...] | None, n: int, kind: str) -> tuple[str, list[str]]:
    """The declaration body and the per-element labels used for one space."""
    if names is None:
        return str(n), [str(i) for i in range(n)]
    for name in names:
        if not name or _TOKEN_RE.fullmatch(name) is None or ":" in name or "#" in name:
            raise ValidationError(
                f"{kind}_names", f"{name!r} cannot be written: white space, ':' or '#'"
            )
        if name in _RESERVED:
            raise ValidationError(f"{kind}_names", f"{name!r} is a reserved word of the format")
    if n == 1 and names[0].isascii() and names[0].isdigit():
        raise ValidationError(f"{kind}_names", f"a single name {names[0]!r} reads as a count")
    return " ".join(names), list(names)


def _row(values: list[float]) -> str:
    return " ".join(map(repr, values))


def write_pomdp(model: TabularPOMDP) -> str:
    """Write a model as canonical ``.pomdp`` text.

    The text has ``discount``, ``values: reward``, the ``states`` / ``actions`` /
    ``observations`` declarations (names if the model has them, else counts), the ``start``
    vector, one ``T: <a>`` and one ``O: <a>`` matrix per action and one
    ``R: <a> : <s> : * : *`` line per state and action. Numbers use the shortest repr that
    round-trips, so :func:`parse_pomdp` gives back bitwise-identical arrays.

    Parameters
    ----------
    model
        The POMDP.

    Returns
    -------
    str
        The file's text (ending with a newline).

    Raises
    ------
    ValidationError
        If a name cannot be written (white space, ``:``, ``#``, or a reserved word).
    """
    s_decl, s_lab = _labels(model.state_names, model.n_states, "state")
    a_decl, a_lab = _labels(model.action_names, model.n_actions, "action")
    o_decl, _ = _labels(model.observation_names, model.n_observations, "observation")
    out = [
        f"discount: {float(model.discount)!r}",
        "values: reward",
        f"states: {s_decl}",
        f"actions: {a_decl}",
        f"observations: {o_decl}",
        f"start: {_row(model.b0.tolist())}",
        "",
    ]
    for a, label in enumerate(a_lab):
        out.append(f"T: {label}")
        out.extend(_row(r) for r in model.transitions[a].tolist())
    out.append("")
    for a, label in enumerate(a_lab):
        out.append(f"O: {label}")
        out.extend(_row(r) for r in model.Z[a].tolist())
    out.append("")
    rewards = model.rewards.tolist()
    for a, label in enumerate(a_lab):
        out.extend(f"R: {label} : {s} : * : * {rewards[i][a]!r}" for i, s in enumerate(s_lab))
    return "\n".join(out) + "\n"
