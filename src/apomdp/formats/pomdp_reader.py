"""The ``.pomdp`` reader proper: declarations, the arrays they imply, the entries that fill them.

Internal to :mod:`apomdp.formats.pomdp_file`, which documents the format and re-exports
:class:`PomdpFile`, :func:`parse_pomdp` and :func:`read_pomdp`. The syntax (entries, fields,
numbers) is :mod:`apomdp.formats.pomdp_syntax`; the declarations are read by
:mod:`~apomdp.formats.pomdp_declarations`, the arrays filled and checked by
:mod:`~apomdp.formats.pomdp_tables`, within the memory limit of :mod:`~apomdp.formats.pomdp_limits`.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

from apomdp.errors import ParseError
from apomdp.formats.pomdp_declarations import _Preamble
from apomdp.formats.pomdp_limits import MAX_BYTES, _check_max_bytes, _read_capped, _text_cost
from apomdp.formats.pomdp_limits import TEXT_BYTES_PER_CHAR as TEXT_BYTES_PER_CHAR
from apomdp.formats.pomdp_limits import read_cost as read_cost
from apomdp.formats.pomdp_syntax import clean, split_entries
from apomdp.formats.pomdp_tables import (
    _O_KIND,
    _T_KIND,
    RENORMALISE_TOLERANCE,
    _Builder,
    _check_rows,
    _check_start,
    _expected_rewards,
    check_sparse_rows,
)
from apomdp.problem.model import TabularPOMDP
from apomdp.problem.sparse_model import SparsePOMDP
from apomdp.problem.transitions import ROW_SUM_TOLERANCE

__all__ = [
    "MAX_BYTES",
    "RENORMALISE_TOLERANCE",
    "ROW_SUM_TOLERANCE",
    "PomdpFile",
    "parse_pomdp",
    "read_pomdp",
]

#: The reader logs under the name of the public module.
logger = logging.getLogger("apomdp.formats.pomdp_file")


# --------------------------------------------------------------------------------------------
# Public result type
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PomdpFile:
    """The result of reading a ``.pomdp`` file.

    Parameters
    ----------
    model
        The POMDP; its rewards are rewards (costs are negated) reduced to ``R[s, a]``. A
        :class:`~apomdp.problem.model.TabularPOMDP`, or a
        :class:`~apomdp.problem.sparse_model.SparsePOMDP` when ``T`` was read sparse.
    warnings
        Human-readable notes about repairs made while reading (e.g. renormalised rows).
    values_kind
        ``"reward"`` or ``"cost"``, as declared by the file's ``values:`` line.
    source
        The name the text was read from (file name, or ``"<string>"``).
    """

    model: TabularPOMDP | SparsePOMDP
    warnings: tuple[str, ...] = ()
    values_kind: str = "reward"
    source: str = "<string>"


# --------------------------------------------------------------------------------------------
# Public reader
# --------------------------------------------------------------------------------------------


def parse_pomdp(
    text: str, source: str = "<string>", max_bytes: int = MAX_BYTES, *, sparse: bool | None = None
) -> PomdpFile:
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
    sparse
        Hold ``T`` sparse (:class:`~apomdp.problem.sparse_model.SparsePOMDP`; the cells set
        count against ``max_bytes``, 64 bytes each, instead of the dense ``A x S x S``):
        ``True``, ``False``, or ``None`` (default) for sparse exactly when the dense ``T``
        would not fit. Both give the same probabilities; a reward that depends on the end
        state or the observation is summed in another order (the last bits may differ).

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
    text_cost = _text_cost(text, source, max_bytes)
    entries = split_entries(clean(text), source)
    pre = _Preamble(source)
    pre.read(entries)
    if pre.discount is None:
        raise ParseError(source, "missing 'discount:' declaration")
    builder = _Builder(pre, max_bytes - text_cost, max_bytes, sparse)
    builder.run(entries)
    del entries
    notes: list[str] = []
    start = _check_start(builder, notes)
    rows = builder.t_table.rows() if builder.sparse else None
    if rows is None:
        _check_rows(builder, builder.t, builder.t_line, _T_KIND, notes)
    else:
        check_sparse_rows(builder, rows, _T_KIND, notes)
    _check_rows(builder, builder.z, builder.z_line, _O_KIND, notes)
    rewards = _expected_rewards(builder, rows)
    if pre.values_kind == "cost":
        rewards = -rewards
    names = (builder.states.names, builder.actions.names, builder.obs.names)
    model: TabularPOMDP | SparsePOMDP
    if rows is None:
        model = TabularPOMDP(builder.t, rewards, builder.z, pre.discount, start, *names)
    else:
        model = SparsePOMDP(*rows, rewards, builder.z, pre.discount, start, *names)
    for note in notes:
        logger.warning("%s", note)
    return PomdpFile(model, tuple(notes), pre.values_kind, source)


def read_pomdp(
    path: str | os.PathLike[str], max_bytes: int = MAX_BYTES, *, sparse: bool | None = None
) -> PomdpFile:
    """Read and parse a ``.pomdp`` file (UTF-8, falling back to Latin-1).

    Parameters
    ----------
    path
        The file.
    max_bytes
        Memory limit of the read, as for :func:`parse_pomdp`: a file of more than
        ``max_bytes / 32`` bytes (64 MiB by default) is refused before it is read whole.
    sparse
        Hold ``T`` sparse, as for :func:`parse_pomdp`.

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
    return parse_pomdp(text, source, max_bytes, sparse=sparse)
