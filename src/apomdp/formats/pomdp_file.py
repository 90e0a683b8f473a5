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

A file whose dense ``T`` (``A x S x S`` numbers) would not fit in the read's memory limit is
read with ``T`` sparse (or any file, with ``sparse=True``): the model is then a
:class:`~apomdp.problem.sparse_model.SparsePOMDP` holding only the probabilities that are not
zero (RockSample(7,8)'s 12,545 states: about 160,000 of them instead of 2 billion), and the
cells the entries set count against the limit instead (:mod:`~apomdp.formats.pomdp_sparse`).
It is the dense reader's model, bit for bit: the same rows renormalised, the same errors. SARSOP,
QMDP, the policy evaluation, the writer and ``apomdp solve`` / ``info`` / ``convert`` take either.

The code is in modules by job: :mod:`~apomdp.formats.pomdp_syntax` (entries, fields, numbers),
:mod:`~apomdp.formats.pomdp_limits` (the size limits), :mod:`~apomdp.formats.pomdp_declarations`
(the preamble and the named spaces), :mod:`~apomdp.formats.pomdp_tables` (the arrays and their
checks; :mod:`~apomdp.formats.pomdp_sparse` a sparse ``T``), :mod:`~apomdp.formats.pomdp_reader`
(parsing a file) and
:mod:`~apomdp.formats.pomdp_writer`; this module is the public face of them all.
"""

from __future__ import annotations

from apomdp.formats.pomdp_reader import (
    MAX_BYTES,
    RENORMALISE_TOLERANCE,
    ROW_SUM_TOLERANCE,
    PomdpFile,
    parse_pomdp,
    read_pomdp,
)
from apomdp.formats.pomdp_writer import write_pomdp

__all__ = [
    "MAX_BYTES",
    "RENORMALISE_TOLERANCE",
    "ROW_SUM_TOLERANCE",
    "PomdpFile",
    "parse_pomdp",
    "read_pomdp",
    "write_pomdp",
]
