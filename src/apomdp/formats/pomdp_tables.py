"""The ``.pomdp`` arrays: ``T``, ``O``, ``R`` and the start, filled from the entries and checked.

Internal to :mod:`apomdp.formats.pomdp_reader`. :class:`_Builder` applies the entries in file
order (``R`` kept by :class:`_RewardTable`, within the read's memory limit); the rows of ``T``
and ``O`` and the start are then checked and, if slightly off, renormalised.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ParseError
from apomdp.formats.pomdp_declarations import Index, _Preamble, _resolve, _Space
from apomdp.formats.pomdp_limits import (
    _R_ENTRY_BYTES,
    _R_TEMP_BYTES,
    _T_ENTRY_BYTES,
    _size,
    read_cost,
)
from apomdp.formats.pomdp_sparse import SparseTransitionTable
from apomdp.formats.pomdp_syntax import (
    ALL,
    TOKEN_RE,
    Entry,
    block,
    is_number,
    numbers,
    plain_body,
    quote,
    scalar,
    split_fields,
)
from apomdp.problem.transitions import ROW_SUM_TOLERANCE

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Value = float | FloatArray
#: ``T`` as CSR rows ``(a, s)``: ``(t_ptr, t_idx, t_val)``.
SparseRows = tuple[IntArray, IntArray, FloatArray]

#: A row whose sum is off by more than :data:`ROW_SUM_TOLERANCE` but at most this is renormalised.
RENORMALISE_TOLERANCE = 1e-4

_T_FIELDS = ("action", "start state", "end state")
_O_FIELDS = ("action", "end state", "observation")
_R_FIELDS = ("action", "start state", "end state", "observation")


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

    def expected(self, t: FloatArray | SparseRows, z: FloatArray) -> FloatArray:
        """``R[s, a] = sum_{s', o} T[a, s, s'] Z[a, s', o] R(a, s, s', o)`` (``t`` dense, or
        its CSR rows ``(t_ptr, t_idx, t_val)``)."""
        r = self.base.T.copy()
        n_s = r.shape[0]
        for a, table in self.full.items():
            constant = np.all(table == table[:, :1, :1], axis=(1, 2))
            inner = (table * z[a][None, :, :]).sum(axis=2)
            # a sparse T's rows of this action made dense: no larger than the table, and
            # summed as the dense reader sums them (the same bits)
            t_a = (
                t[a] if not isinstance(t, tuple) else _dense_rows(t, np.arange(n_s) + a * n_s, n_s)
            )
            value = (t_a * inner).sum(axis=1)
            r[:, a] = np.where(constant, table[:, 0, 0], value)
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

    def __init__(self, pre: _Preamble, budget: int, limit: int, sparse: bool | None) -> None:
        self.source = pre.source
        declared = (pre.space("states"), pre.space("actions"), pre.space("observations"))
        n_s, n_a, n_o = (d.size for d in declared)
        need = read_cost(n_s, n_a, n_o)
        #: T is kept sparse (:mod:`~apomdp.formats.pomdp_sparse`): if asked, or by default
        #: when the dense one would not fit.
        self.sparse = need > budget if sparse is None else bool(sparse)
        if self.sparse:
            need -= _T_ENTRY_BYTES * n_a * n_s * n_s  # its cells are counted as they are read
        if need > budget:
            biggest = max(declared, key=lambda d: d.size)  # ties: states
            t_part = "" if self.sparse else f"T has {n_a * n_s * n_s:,} numbers, "
            raise ParseError(
                self.source,
                f"{biggest.kind}s: {n_s} states x {n_a} actions x {n_o} observations need about "
                f"{_size(need)} to read ({t_part}O {n_a * n_s * n_o:,}), over the reader's "
                f"memory limit of {_size(limit)}",
                biggest.line,
            )
        self.states, self.actions, self.obs = (
            _Space.create(d.kind, d.size, d.names) for d in declared
        )
        left = budget - need
        self.t = np.zeros((0, n_s, n_s) if self.sparse else (n_a, n_s, n_s))
        self.t_table = SparseTransitionTable(n_a, n_s, left // 2, limit)
        self.t_line = np.zeros((n_a, n_s), dtype=np.int64)
        self.z = np.zeros((n_a, n_s, n_o))
        self.z_line = np.zeros((n_a, n_s), dtype=np.int64)
        self.rewards = _RewardTable(n_a, n_s, n_o, left - left // 2 if self.sparse else left, limit)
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
        if not self.sparse:
            self._distribution(e, self.t, self.t_line, self.t_spaces, _T_FIELDS)
            return
        fields, data = split_fields(e, _T_FIELDS)
        n = len(fields)
        idx = _resolve(e, self.t_spaces, self.lookups["T"], fields)
        a = idx[0]
        s = idx[1] if n > 1 else ALL
        table, n_s = self.t_table, self.states.size
        if n == 3:
            table.assign_cell(a, s, idx[2], scalar(e, data, 3, "probability"), e)
        elif n == 2:
            table.assign_rows(a, s, block(e, data, 2, (n_s,), self.row_specials["T"]), e)
        elif len(data) == 1 and data[0] in ("identity", "uniform"):
            table.assign_matrix(a, data[0], e)
        else:
            table.assign_matrix(a, block(e, data, 1, (n_s, n_s), self.matrix_specials["T"]), e)
        self.t_line[a, s] = e.line
        self.last_line["T"] = e.line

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
    """Raise on negative, missing or badly summed rows of a dense table; renormalise the
    slightly-off ones (see :func:`_rows_to_fix`)."""
    negative = np.asarray((arr < 0).any(axis=-1)) if arr.size and arr.min() < 0 else None
    sums = arr.sum(axis=-1)
    fix = _rows_to_fix(b, negative, sums, lines, kind, notes)
    if fix is not None:
        arr[fix] /= sums[fix][:, None]


def _dense_rows(rows: SparseRows, which: IntArray, n_s: int) -> FloatArray:
    """Rows ``which`` of the CSR ``rows`` as a dense ``(len(which), S)`` array."""
    ptr, idx, val = rows
    out = np.zeros((which.size, n_s))
    lengths = ptr[which + 1] - ptr[which]
    at = np.repeat(np.arange(which.size), lengths)
    pos = np.repeat(ptr[which], lengths) + (
        np.arange(at.size) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    )
    out[at, idx[pos]] = val[pos]
    return out


def check_sparse_rows(b: _Builder, rows: SparseRows, kind: _RowKind, notes: list[str]) -> None:
    """:func:`_check_rows` of the CSR rows ``(a, s)`` of ``T`` (values renormalised in place).

    A row's sum is the dense reader's (its entries summed in place among the zeros, in
    chunks) wherever the order of the sum could matter: for every row off by more than half
    :data:`ROW_SUM_TOLERANCE` and less than twice :data:`RENORMALISE_TOLERANCE` in a first,
    sequential sum (the orders differ by a few units in the last place, far below both). The
    same rows are then kept, renormalised or refused, to the same bits.
    """
    ptr, _, val = rows
    shape = b.t_line.shape
    n_s = shape[1]
    row = np.repeat(np.arange(ptr.size - 1), np.diff(ptr))
    negative: NDArray[np.bool_] | None = None
    if val.size and val.min() < 0:
        flags = np.zeros(ptr.size - 1, dtype=bool)
        flags[row[val < 0]] = True
        negative = flags.reshape(shape)
    total = np.asarray(np.bincount(row, weights=val, minlength=ptr.size - 1), dtype=np.float64)
    off = np.abs(total - 1.0)
    near = np.flatnonzero((off > ROW_SUM_TOLERANCE / 2) & (off < 2 * RENORMALISE_TOLERANCE))
    chunk = max(1, 2**22 // max(1, n_s))  # 32 MB of dense rows at a time
    for i in range(0, near.size, chunk):
        part = near[i : i + chunk]
        total[part] = _dense_rows(rows, part, n_s).sum(axis=1)
    sums = total.reshape(shape)
    fix = _rows_to_fix(b, negative, sums, b.t_line, kind, notes)
    if fix is not None:
        flat_fix, flat_sums = fix.reshape(-1), sums.reshape(-1)
        chosen = flat_fix[row]
        val[chosen] /= flat_sums[row[chosen]]


def _rows_to_fix(
    b: _Builder,
    negative: NDArray[np.bool_] | None,
    sums: FloatArray,
    lines: IntArray,
    kind: _RowKind,
    notes: list[str],
) -> NDArray[np.bool_] | None:
    """Raise on a row with a negative entry (``negative``), a missing row or one whose sum is
    off by more than :data:`RENORMALISE_TOLERANCE`; return the rows to renormalise (with a
    note), or ``None``.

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

    if negative is not None and negative.any():
        i = first(negative)
        raise ParseError(src, f"{kind.keyword}: negative probability for {where(i)}", line_of(i))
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
    if not fix.any():
        return None
    worst = tuple(int(x) for x in np.unravel_index(np.argmax(off), off.shape))
    notes.append(
        f"{src}:{line_of(worst)}: {kind.keyword}: {int(fix.sum())} row(s) summed to within "
        f"{RENORMALISE_TOLERANCE:g} of 1 and were renormalised (worst: {where(worst)}, "
        f"sum {sums[worst]:.9g})"
    )
    return np.asarray(fix)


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


def _expected_rewards(b: _Builder, sparse_t: SparseRows | None = None) -> FloatArray:
    """The model's ``R[s, a]`` (:meth:`_RewardTable.expected`; on the CSR rows ``sparse_t``
    of a sparse read), refusing one that overflows."""
    with np.errstate(over="ignore", invalid="ignore"):
        rewards = b.rewards.expected(b.t if sparse_t is None else sparse_t, b.z)
    if not np.all(np.isfinite(rewards)):
        s, a = (int(i) for i in np.argwhere(~np.isfinite(rewards))[0])
        where = f"action {b.actions.label(a)}, state {b.states.label(s)}"
        raise ParseError(b.source, f"R: the expected reward of {where} overflows", b.r_line)
    return rewards
