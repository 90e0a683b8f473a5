"""``T`` of a ``.pomdp`` file kept sparse while it is read: the entries as a log, resolved once.

Internal to :mod:`apomdp.formats.pomdp_tables`. A file's ``T:`` entries assign cells, rows or
whole matrices, later ones overriding earlier ones, with ``*`` wildcards. Instead of an
``A x S x S`` array, :class:`SparseTransitionTable` logs every assignment as flat cell keys
``(a * S + s) * S + s'`` with their values and sequence numbers, and every row or matrix
assignment as a *clear* of its rows (a row assignment replaces the whole row, zeros included).
:meth:`SparseTransitionTable.rows` then keeps, per cell, the last value written after its row's
last clear: the same table the dense reader builds, without its zeros.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from apomdp.formats.pomdp_declarations import Index
from apomdp.formats.pomdp_syntax import Entry

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Peak bytes per logged cell: its key, value and sequence number, and the sort's temporaries.
SPARSE_T_ENTRY_BYTES = 64


def _indices(i: Index, n: int) -> IntArray:
    return np.arange(n, dtype=np.int64) if isinstance(i, slice) else np.array([i], np.int64)


class SparseTransitionTable:
    """The ``T:`` assignments of a file, in order (see the module notes).

    Parameters
    ----------
    n_actions, n_states
        The declared sizes.
    budget
        Bytes the logged cells may take (:data:`SPARSE_T_ENTRY_BYTES` each); an entry that
        would exceed it raises at its line.
    limit
        The read's memory limit, for the message.
    """

    def __init__(self, n_actions: int, n_states: int, budget: int, limit: int) -> None:
        self.n_a, self.n_s = n_actions, n_states
        self.budget, self.limit = budget, limit
        self._keys: list[IntArray] = []
        self._vals: list[FloatArray] = []
        self._seqs: list[IntArray] = []
        self.cleared = np.full(n_actions * n_states, -1, dtype=np.int64)  # row -> last clear
        self._seq = 0
        self.cells = 0

    def _log(self, keys: IntArray, vals: FloatArray, entry: Entry) -> None:
        self.cells += int(keys.size)
        if self.cells * SPARSE_T_ENTRY_BYTES > self.budget:
            from apomdp.formats.pomdp_limits import _size

            raise entry.error(
                f"T: more than {self.cells:,} transition cells set, about "
                f"{_size(self.cells * SPARSE_T_ENTRY_BYTES)} to read sparse, over the reader's "
                f"memory limit of {_size(self.limit)}"
            )
        self._keys.append(keys)
        self._vals.append(vals)
        self._seqs.append(np.full(keys.size, self._seq, dtype=np.int64))
        self._seq += 1

    def _rows_of(self, a: Index, s: Index) -> IntArray:
        acts, states = _indices(a, self.n_a), _indices(s, self.n_s)
        return (acts[:, None] * self.n_s + states[None, :]).reshape(-1)

    def assign_cell(self, a: Index, s: Index, sp: Index, value: float, entry: Entry) -> None:
        """``T: a : s : s' p`` (any field a wildcard)."""
        rows = self._rows_of(a, s)
        cols = _indices(sp, self.n_s)
        keys = (rows[:, None] * self.n_s + cols[None, :]).reshape(-1)
        self._log(keys, np.full(keys.size, float(value)), entry)

    def assign_rows(self, a: Index, s: Index, row: FloatArray, entry: Entry) -> None:
        """``T: a : s`` followed by a row of ``S`` numbers (or ``uniform``): each row replaced."""
        rows = self._rows_of(a, s)
        self.cleared[rows] = self._seq
        nz = np.flatnonzero(row)
        keys = (rows[:, None] * self.n_s + nz[None, :]).reshape(-1)
        self._log(keys, np.tile(row[nz], rows.size), entry)

    def assign_matrix(self, a: Index, matrix: FloatArray | str, entry: Entry) -> None:
        """``T: a`` followed by an ``S x S`` matrix, ``identity`` or ``uniform``."""
        s = self.n_s
        acts = _indices(a, self.n_a)
        rows = (acts[:, None] * s + np.arange(s)[None, :]).reshape(-1)
        self.cleared[rows] = self._seq
        if isinstance(matrix, str) and matrix == "identity":
            keys = rows * s + np.tile(np.arange(s), acts.size)
            self._log(keys, np.ones(keys.size), entry)
            return
        if isinstance(matrix, str):  # uniform
            keys = (rows[:, None] * s + np.arange(s)[None, :]).reshape(-1)
            self._log(keys, np.full(keys.size, 1.0 / s), entry)
            return
        r, c = np.nonzero(matrix)
        keys = ((acts[:, None] * s + r[None, :]) * s + c[None, :]).reshape(-1)
        self._log(keys, np.tile(matrix[r, c], acts.size), entry)

    def rows(self) -> tuple[IntArray, IntArray, FloatArray]:
        """The table as CSR rows ``(a, s)``: ``(t_ptr, t_idx, t_val)``, zeros left out, each
        row's successors increasing."""
        n_rows = self.n_a * self.n_s
        if not self._keys:
            return np.zeros(n_rows + 1, dtype=np.int64), np.zeros(0, np.int64), np.zeros(0)
        keys = np.concatenate(self._keys)
        vals = np.concatenate(self._vals)
        seqs = np.concatenate(self._seqs)
        order = np.lexsort((seqs, keys))  # by cell, then by time
        keys, vals, seqs = keys[order], vals[order], seqs[order]
        last = np.ones(keys.size, dtype=bool)
        last[:-1] = keys[1:] != keys[:-1]
        keys, vals, seqs = keys[last], vals[last], seqs[last]
        row = keys // self.n_s
        alive = (seqs >= self.cleared[row]) & (vals != 0.0)
        keys, vals, row = keys[alive], vals[alive], row[alive]
        ptr = np.zeros(n_rows + 1, dtype=np.int64)
        np.cumsum(np.bincount(row, minlength=n_rows), out=ptr[1:])
        return ptr, keys % self.n_s, vals


__all__ = ["SPARSE_T_ENTRY_BYTES", "SparseTransitionTable"]
