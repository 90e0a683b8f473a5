"""The ``.pomdp`` reader proper: declarations, the arrays they imply, the entries that fill them.

Internal to :mod:`apomdp.formats.pomdp_file`, which documents the format and re-exports
:class:`PomdpFile`, :func:`parse_pomdp` and :func:`read_pomdp`. The syntax (entries, fields,
numbers) is :mod:`apomdp.formats.pomdp_syntax`.
"""

from __future__ import annotations

import logging
import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ParseError, ValidationError
from apomdp.formats.files import open_input
from apomdp.formats.pomdp_syntax import (
    ALL,
    DECLARATIONS,
    RESERVED,
    TOKEN_RE,
    Entry,
    block,
    clean,
    is_number,
    numbers,
    plain_body,
    quote,
    scalar,
    shorten,
    split_entries,
    split_fields,
)
from apomdp.problem.model import TabularPOMDP
from apomdp.problem.transitions import ROW_SUM_TOLERANCE

__all__ = [
    "MAX_BYTES",
    "RENORMALISE_TOLERANCE",
    "ROW_SUM_TOLERANCE",
    "PomdpFile",
    "parse_pomdp",
    "read_pomdp",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Index = int | slice
Value = float | FloatArray

#: The reader logs under the name of the public module.
logger = logging.getLogger("apomdp.formats.pomdp_file")

#: A row whose sum is off by more than :data:`ROW_SUM_TOLERANCE` but at most this is renormalised.
RENORMALISE_TOLERANCE = 1e-4

#: Default memory limit of one read (the ``max_bytes`` of :func:`parse_pomdp`): 2 GiB. The
#: declarations' arrays and the text's working memory must fit in it (see :func:`read_cost`).
MAX_BYTES = 2 * 1024**3
#: Working memory per character of text (the tokens of an entry; measured at most ~26).
TEXT_BYTES_PER_CHAR = 32

# Peak bytes per entry while reading: T is held by the reader, the model and the model's
# transition operator (3 x 8) plus a boolean mask; Z by the reader and the model (2 x 8) plus
# a mask. Per (action, state): the lines of T and O rows, the base and the expected rewards.
# Per element of a space: its name/index lookup. Per entry of a dense R(a, s, ., .) table:
# the table (8), and once the product and comparison temporaries of the expectation (9).
_T_ENTRY_BYTES = 25
_Z_ENTRY_BYTES = 17
_ROW_BYTES = 32
_ELEMENT_BYTES = 160
_R_ENTRY_BYTES = 8
_R_TEMP_BYTES = 9
#: A count with more digits is refused before it becomes an ``int`` (Python refuses strings of
#: over 4,300 digits; no memory limit allows 10^18 states).
_MAX_COUNT_DIGITS = 18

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


def read_cost(n_states: int, n_actions: int, n_observations: int) -> int:
    """Bytes a model of these sizes needs while it is read (before any dense reward table).

    The dense ``T`` (``A x S x S`` numbers) and ``Z`` (``A x S x O``) as held at the peak by the
    reader, the model and its transition operator, the per-row bookkeeping and the lookups of
    the names and indices. A reward that depends on the end state or the observation adds an
    ``S x S x O`` table per action, counted when its ``R:`` entry is read.
    """
    s, a, o = n_states, n_actions, n_observations
    return (
        _T_ENTRY_BYTES * a * s * s
        + _Z_ENTRY_BYTES * a * s * o
        + _ROW_BYTES * a * s
        + _ELEMENT_BYTES * (s + a + o)
    )


def _size(n: int) -> str:
    """``n`` bytes for a message: ``2 GiB``, ``13.4 GiB``, ``512 KiB``."""
    for unit, shift in (("TiB", 40), ("GiB", 30), ("MiB", 20), ("KiB", 10)):
        if n >= 1 << shift:
            return f"{n / (1 << shift):.3g} {unit}"
    return f"{n} bytes"


def _check_max_bytes(max_bytes: int) -> None:
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 1:
        raise ValidationError("max_bytes", f"must be an integer >= 1, got {max_bytes!r}")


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


# --------------------------------------------------------------------------------------------
# Rewards R(a, s, s', o)
# --------------------------------------------------------------------------------------------


class _RewardTable:
    """``R(a, s, s', o)`` with later entries overriding earlier ones.

    Kept as ``base[a, s]`` while an action's reward does not depend on ``s'`` or ``o``; an action
    gets a full ``(S, S, O)`` table only once an entry makes it depend on them, and only while
    the tables fit in ``budget`` bytes (what the read's memory limit ``max_bytes`` leaves).
    """

    def __init__(self, n_actions: int, n_states: int, n_obs: int, budget: int, limit: int) -> None:
        self.base = np.zeros((n_actions, n_states))
        self.full: dict[int, FloatArray] = {}
        self.shape = (n_states, n_states, n_obs)
        self.budget = budget
        self.limit = limit

    def _reserve(self, new: int, entry: Entry) -> None:
        """Count ``new`` more dense tables against the budget, or raise at ``entry``."""
        per_table = math.prod(self.shape)
        cost = new * per_table * _R_ENTRY_BYTES + (0 if self.full else per_table * _R_TEMP_BYTES)
        if cost > self.budget:
            shape = " x ".join(map(str, self.shape))
            n = len(self.full) + new
            raise entry.error(
                f"a reward that depends on the end state or observation needs a dense "
                f"{shape} table per action ({n} action(s) here, about "
                f"{_size(n * per_table * _R_ENTRY_BYTES)}), over the reader's memory limit of "
                f"{_size(self.limit)}"
            )
        self.budget -= cost

    def assign(self, a: Index, s: Index, sp: Index, o: Index, value: Value, entry: Entry) -> None:
        """``R[a, s, sp, o] = value`` (with broadcasting and wildcards); ``entry`` for errors."""
        if sp is ALL and o is ALL and isinstance(value, float):
            self.base[a, s] = value
            for act, table in self.full.items():
                if a is ALL or act == a:
                    table[s] = value
            return
        actions = range(self.base.shape[0]) if isinstance(a, slice) else (a,)
        new = sum(act not in self.full for act in actions)
        if new:
            self._reserve(new, entry)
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

    def __init__(self, pre: _Preamble, budget: int, limit: int) -> None:
        self.source = pre.source
        declared = (pre.space("states"), pre.space("actions"), pre.space("observations"))
        n_s, n_a, n_o = (d.size for d in declared)
        need = read_cost(n_s, n_a, n_o)
        if need > budget:
            biggest = max(declared, key=lambda d: d.size)  # ties: states
            raise ParseError(
                self.source,
                f"{biggest.kind}s: {n_s} states x {n_a} actions x {n_o} observations need about "
                f"{_size(need)} to read (T has {n_a * n_s * n_s:,} numbers, O "
                f"{n_a * n_s * n_o:,}), over the reader's memory limit of {_size(limit)}",
                biggest.line,
            )
        self.states, self.actions, self.obs = (
            _Space.create(d.kind, d.size, d.names) for d in declared
        )
        self.t = np.zeros((n_a, n_s, n_s))
        self.t_line = np.zeros((n_a, n_s), dtype=np.int64)
        self.z = np.zeros((n_a, n_s, n_o))
        self.z_line = np.zeros((n_a, n_s), dtype=np.int64)
        self.rewards = _RewardTable(n_a, n_s, n_o, budget - need, limit)
        gamma = pre.discount if pre.discount is not None else 0.0
        self.discount = gamma
        self.r_line: int | None = None  # the last R: entry
        # the value bound |R| / (1 - discount) must be a finite float
        self.reward_limit = sys.float_info.max * (1.0 - gamma) if gamma < 1.0 else math.inf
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

    def run(self, entries: list[Entry]) -> None:
        """Apply every non-declaration entry in order."""
        handlers: dict[str, Callable[[Entry], None]] = {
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
        e: Entry,
        arr: FloatArray,
        lines: IntArray,
        spaces: tuple[_Space, _Space, _Space],
        names: tuple[str, str, str],
    ) -> None:
        fields, data = split_fields(e, names)
        n = len(fields)
        idx = _resolve(e, spaces, self.lookups[e.keyword], fields)
        a = idx[0]
        s = idx[1] if n > 1 else ALL
        if n == 3:
            arr[a, s, idx[2]] = scalar(e, data, 3, "probability")
        elif n == 2:
            arr[a, s] = block(e, data, 2, (spaces[2].size,), self.row_specials[e.keyword])
        else:
            shape = (spaces[1].size, spaces[2].size)
            arr[a] = block(e, data, 1, shape, self.matrix_specials[e.keyword])
        lines[a, s] = e.line
        self.last_line[e.keyword] = e.line

    def on_transition(self, e: Entry) -> None:
        """``T: a [: s [: s']] data``."""
        self._distribution(e, self.t, self.t_line, self.t_spaces, _T_FIELDS)

    def on_observation(self, e: Entry) -> None:
        """``O: a [: s' [: o]] data``."""
        self._distribution(e, self.z, self.z_line, self.z_spaces, _O_FIELDS)

    # -- R -------------------------------------------------------------------------------

    def on_reward(self, e: Entry) -> None:
        """``R: a : s [: s' [: o]] data``."""
        fields, data = split_fields(e, _R_FIELDS)
        n = len(fields)
        if n < 2:
            raise e.error("expected 'R: <action> : <start state> ...'")
        idx = _resolve(e, self.r_spaces, self.lookups["R"], fields)
        n_s, n_o = self.states.size, self.obs.size
        value: Value
        if n == 4:
            value = scalar(e, data, 4, "value")
        elif n == 3:
            value = block(e, data, 3, (n_o,), {})
        else:
            value = block(e, data, 2, (n_s, n_o), {})
        self._check_value_bound(e, value, n)
        idx += [ALL] * (4 - n)
        self.rewards.assign(idx[0], idx[1], idx[2], idx[3], value, e)
        self.r_line = e.line

    def _check_value_bound(self, e: Entry, value: Value, n_fields: int) -> None:
        """Refuse a reward whose value bound ``|R| / (1 - discount)`` overflows a float."""
        flat = np.abs(np.atleast_1d(value)).ravel()
        k = int(np.argmax(flat))
        if not flat[k] > self.reward_limit:
            return
        toks = TOKEN_RE.finditer(e.body, e.data_pos(n_fields))
        m = next(m for i, m in enumerate(toks) if i == k)
        raise e.error(
            f"reward {quote(m.group())} is too large for discount {self.discount:g}: the value "
            f"bound |R| / (1 - discount) overflows (|R| must be at most {self.reward_limit:.4g})",
            m.start(),
        )

    # -- start ---------------------------------------------------------------------------

    def _start_states(self, e: Entry, toks: list[tuple[str, int]]) -> list[int]:
        out: list[int] = []
        for tok, pos in toks:
            i = self.states.index(tok, e, pos, wildcard=False)
            assert isinstance(i, int)
            out.append(i)
        return out

    def on_start(self, e: Entry) -> None:
        """``start: <S probabilities> | uniform | <state> ...``."""
        body = plain_body(e)
        toks = [(m.group(), m.start()) for m in TOKEN_RE.finditer(body)]
        n_s = self.states.size
        if not toks:
            raise e.error(f"expected {n_s} probabilities, 'uniform' or a state")
        words = [t for t, _ in toks]
        numeric = all(is_number(t) for t in words)
        single_index = len(words) == 1 and words[0].isascii() and words[0].isdigit()
        if words == ["uniform"]:
            self.start = np.full(n_s, 1.0 / n_s)
        elif numeric and len(words) == n_s:
            self.start = numbers(e, words, 0, "a probability")
        elif numeric and not single_index:
            hint = " (use 'start include:' for a set of states)" if len(words) < n_s else ""
            raise e.error(f"expected {n_s} probabilities, got {len(words)}{hint}")
        else:  # one state (name or index), or several names: uniform over them
            self.start = _uniform_over(n_s, self._start_states(e, toks))
        self.start_line = e.line

    def on_start_subset(self, e: Entry) -> None:
        """``start include: <states>`` / ``start exclude: <states>``."""
        body = plain_body(e)
        toks = [(m.group(), m.start()) for m in TOKEN_RE.finditer(body)]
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


def parse_pomdp(text: str, source: str = "<string>", max_bytes: int = MAX_BYTES) -> PomdpFile:
    """Parse the text of a ``.pomdp`` file.

    Parameters
    ----------
    text
        The whole file.
    source
        Name used in error messages and warnings (normally the file name).
    max_bytes
        Memory limit of the read (default :data:`MAX_BYTES`, 2 GiB). The text may have at most
        ``max_bytes / 32`` characters (its tokens take up to 32 bytes per character); the arrays
        its declarations imply (:func:`read_cost`, plus a dense ``S x S x O`` reward table per
        action whose rewards depend on the end state or observation) must fit in what is left.
        Both are checked before anything is allocated.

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
        declaration, sizes over the memory limit ``max_bytes`` (at the line of the declaration
        or the ``R:`` entry), a reward whose value bound ``|R| / (1 - discount)`` is not a
        finite float (at its line), ... The error carries ``source`` and the 1-based line.
    ValidationError
        If ``max_bytes`` is not a positive integer.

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
    _check_max_bytes(max_bytes)
    text_cost = TEXT_BYTES_PER_CHAR * len(text)
    if text_cost > max_bytes:
        raise ParseError(source, _text_too_long(len(text), "characters", max_bytes))
    entries = split_entries(clean(text), source)
    pre = _Preamble(source)
    pre.read(entries)
    if pre.discount is None:
        raise ParseError(source, "missing 'discount:' declaration")
    builder = _Builder(pre, max_bytes - text_cost, max_bytes)
    builder.run(entries)
    notes: list[str] = []
    start = _check_start(builder, notes)
    _check_rows(builder, builder.t, builder.t_line, _T_KIND, notes)
    _check_rows(builder, builder.z, builder.z_line, _O_KIND, notes)
    with np.errstate(over="ignore", invalid="ignore"):
        rewards = builder.rewards.expected(builder.t, builder.z)
    if not np.all(np.isfinite(rewards)):
        s, a = (int(i) for i in np.argwhere(~np.isfinite(rewards))[0])
        where = f"action {builder.actions.label(a)}, state {builder.states.label(s)}"
        raise ParseError(source, f"R: the expected reward of {where} overflows", builder.r_line)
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


def _text_too_long(n: int | None, unit: str, max_bytes: int) -> str:
    """The message for a text over ``max_bytes / 32`` characters (``n`` if known)."""
    allowed = max_bytes // TEXT_BYTES_PER_CHAR
    has = f"has {n:,} {unit}" if n is not None else "is longer"
    return (
        f"the text {has}, over the limit of {allowed:,} {unit} ({_size(allowed)}: the reader's "
        f"memory limit of {_size(max_bytes)} at {TEXT_BYTES_PER_CHAR} bytes per character)"
    )


_CHUNK = 1 << 20


def _read_capped(path: str | os.PathLike[str], source: str, max_bytes: int) -> bytes:
    """The file's bytes, refusing past ``max_bytes / 32`` bytes and non-text (NUL) content.

    Reads in chunks, so a device or pipe without end (``/dev/zero``) costs at most the cap.
    """
    cap = max_bytes // TEXT_BYTES_PER_CHAR
    try:
        with open_input(path) as f:
            size = os.fstat(f.fileno()).st_size
            if size > cap:  # a regular file: known up front
                raise ParseError(source, _text_too_long(size, "bytes", max_bytes))
            chunks: list[bytes] = []
            total = 0
            while chunk := f.read(min(_CHUNK, cap + 1 - total)):
                if not chunks and b"\0" in chunk:
                    at = chunk.index(b"\0")
                    raise ParseError(source, f"not a text file (a NUL byte at offset {at})")
                chunks.append(chunk)
                total += len(chunk)
                if total > cap:
                    raise ParseError(source, _text_too_long(None, "bytes", max_bytes))
    except OSError as exc:
        raise ParseError(source, f"cannot read the file: {exc.strerror or exc}") from exc
    return b"".join(chunks)


def read_pomdp(path: str | os.PathLike[str], max_bytes: int = MAX_BYTES) -> PomdpFile:
    """Read and parse a ``.pomdp`` file (UTF-8, falling back to Latin-1).

    Parameters
    ----------
    path
        The file.
    max_bytes
        Memory limit of the read, as for :func:`parse_pomdp`: a file of more than
        ``max_bytes / 32`` bytes (64 MiB by default) is refused before it is read whole.

    Returns
    -------
    PomdpFile
        As :func:`parse_pomdp`, with ``source`` the file name.

    Raises
    ------
    ParseError
        If the file cannot be read, is not text, is too large or is malformed (see
        :func:`parse_pomdp`).
    """
    source = os.fspath(path)
    _check_max_bytes(max_bytes)
    raw = _read_capped(path, source, max_bytes)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    del raw
    return parse_pomdp(text, source, max_bytes)
