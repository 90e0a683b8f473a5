"""Value expressions: a small arithmetic and logic language over a user state's levels.

An expression such as ``10*(distance == "ok") + 3*satisfaction - abs(volume - 2)`` gives one
number per state. It is parsed by a recursive-descent parser
(:mod:`~apomdp.problem.expression_syntax`, never ``eval``) and evaluated with numpy over every
state at once, so a scenario with thousands of states costs a few array operations per operator.

Grammar (lowest precedence first; ``*`` repeats, ``?`` is optional)::

    expression := disjunction
    disjunction:= conjunction ("or" conjunction)*
    conjunction:= negation ("and" negation)*
    negation   := "not" negation | comparison
    comparison := sum (("==" | "!=" | "<" | "<=" | ">" | ">=") sum)*
    sum        := product (("+" | "-") product)*
    product    := unary (("*" | "/") unary)*
    unary      := ("-" | "+") unary | power
    power      := atom ("**" unary)?
    atom       := NUMBER | LABEL | VARIABLE | FUNCTION "(" expression ("," expression)* ")"
                | "(" expression ")"
    FUNCTION   := "abs" | "min" | "max"
    NUMBER     := 12 | 1.5 | .5 | 2e3 | 1.5E-2
    LABEL      := "text" | 'text'            (a level label, see below)
    VARIABLE   := a variable of the state space (letters, digits, "_")

Meaning:

- A variable is its level, ``1..n``. ``and``, ``or`` and ``not`` are keywords.
- Operators and precedence are Python's: ``**`` is right-associative and binds tighter than a
  unary minus on its left (``-2**2`` is ``-4``, ``2**-1`` is ``0.5``); ``/`` is true division.
- A comparison is ``1`` when true and ``0`` when false. Chained comparisons mean what they
  mean in Python: ``1 < distance <= 3`` is ``(1 < distance) and (distance <= 3)``.
- ``and``, ``or`` and ``not`` take truth values (nonzero is true) and give ``1`` or ``0``.
- A label (a quoted string) may only be compared with a labelled variable written as such:
  ``distance == "ok"`` or ``"near" < distance``; it stands for the level of that label (labels
  are ordered like their levels). Anywhere else a label is an error.
- ``abs(x)``; ``min(a, b, ...)`` and ``max(a, b, ...)`` take one or more arguments.

Every part of an expression is evaluated at every state (there is no short-circuit): a
division by zero, or a value that is not a finite number (``10**400``, ``(-1)**0.5``), at any
state is an error naming the expression and the first such state in flat order.

Errors are one line: syntax, unknown names, unknown labels and misplaced labels raise
:class:`~apomdp.errors.ParseError` with the 1-based position in the expression
(``unknown variable 'mood' at 4 (known: satisfaction, volume)``); an arithmetic failure raises
:class:`~apomdp.errors.ValidationError` with the state (``"10/(distance-2)" divides by zero at
satisfaction=1, distance=ok``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ParseError, ValidationError
from apomdp.problem.expression_syntax import COMPARISONS as COMPARISONS
from apomdp.problem.expression_syntax import FUNCTIONS as FUNCTIONS
from apomdp.problem.expression_syntax import KEYWORDS as KEYWORDS
from apomdp.problem.expression_syntax import MAX_NESTING as MAX_NESTING
from apomdp.problem.expression_syntax import (
    _Call,
    _Chain,
    _Compare,
    _Logic,
    _Neg,
    _Node,
    _Not,
    _Num,
    _Parser,
    _Pow,
    _Var,
)
from apomdp.problem.spaces import StateSpace

FloatArray = NDArray[np.float64]

#: Longest accepted expression, in characters.
MAX_EXPRESSION_LENGTH = 10_000


# ------------------------------------------------------------------ evaluation
class _Failure(Exception):
    """An arithmetic failure at the states where ``mask`` is true."""

    def __init__(self, what: str, mask: NDArray[np.bool_]) -> None:
        super().__init__(what)
        self.what = what
        self.mask = mask


def _check(result: FloatArray, what: str = "overflows (is not a finite number)") -> FloatArray:
    bad = ~np.isfinite(result)
    if np.any(bad):
        raise _Failure(what, bad)
    return result


_CMP: dict[str, Callable[[FloatArray, FloatArray], NDArray[np.bool_]]] = {
    "==": np.equal,
    "!=": np.not_equal,
    "<": np.less,
    "<=": np.less_equal,
    ">": np.greater,
    ">=": np.greater_equal,
}


def _truth(x: FloatArray) -> NDArray[np.bool_]:
    return np.asarray(x != 0.0)


def _eval(node: _Node, cols: Sequence[FloatArray]) -> FloatArray:
    """The node's value: an array over the states (or a 0-d array for a constant)."""
    if isinstance(node, _Num):
        return np.asarray(node.value, dtype=np.float64)
    if isinstance(node, _Var):
        return cols[node.index]
    if isinstance(node, _Neg):
        return np.negative(_eval(node.operand, cols))
    if isinstance(node, _Chain):
        acc = _eval(node.first, cols)
        for op, term in node.rest:
            b = _eval(term, cols)
            if op == "+":
                acc = _check(np.add(acc, b))
            elif op == "-":
                acc = _check(np.subtract(acc, b))
            elif op == "*":
                acc = _check(np.multiply(acc, b))
            else:
                zero = np.asarray(b == 0.0)
                if np.any(zero):
                    raise _Failure("divides by zero", zero)
                acc = _check(np.divide(acc, b))
        return acc
    if isinstance(node, _Pow):
        a, b = _eval(node.base, cols), _eval(node.exponent, cols)
        zero = np.asarray((a == 0.0) & (b < 0.0))
        if np.any(zero):
            raise _Failure("divides by zero (0 to a negative power)", zero)
        root = np.asarray((a < 0.0) & (b != np.floor(b)))
        if np.any(root):
            raise _Failure("raises a negative number to a fractional power", root)
        return _check(np.power(a, b))
    if isinstance(node, _Compare):
        out: NDArray[np.bool_] | None = None
        for left, op, right in node.pairs:
            r = _CMP[op](_eval(left, cols), _eval(right, cols))
            out = r if out is None else np.logical_and(out, r)
        return np.asarray(out, dtype=np.float64)
    if isinstance(node, _Logic):
        truths = [_truth(_eval(x, cols)) for x in node.operands]
        combine = np.logical_and if node.op == "and" else np.logical_or
        acc_t = truths[0]
        for t in truths[1:]:
            acc_t = combine(acc_t, t)
        return np.asarray(acc_t, dtype=np.float64)
    if isinstance(node, _Not):
        return np.asarray(~_truth(_eval(node.operand, cols)), dtype=np.float64)
    if isinstance(node, _Call):
        args = [_eval(x, cols) for x in node.args]
        if node.name == "abs":
            return np.abs(args[0])
        fold = np.minimum if node.name == "min" else np.maximum
        acc = args[0]
        for x in args[1:]:
            acc = fold(acc, x)
        return np.asarray(acc, dtype=np.float64)
    raise AssertionError(f"unreachable: {node!r}")  # a label never survives parsing


def quoted(text: str) -> str:
    """An expression as error messages show it: stripped, in double quotes, at most 60
    characters (longer ones are cut with ``...``)."""
    t = text.strip()
    return '"' + (t if len(t) <= 60 else t[:57] + "...") + '"'


@dataclass(frozen=True, eq=False)
class Expression:
    """A parsed value expression over the variables of one state space.

    Build it with :func:`parse_expression`; :meth:`evaluate` gives its value at every state.

    Attributes
    ----------
    text
        The expression as written.
    space
        The state space whose variables (and labels) it names.
    field
        What the expression is called in error messages (``"values"``).
    """

    text: str
    space: StateSpace
    field: str
    _root: _Node

    def evaluate(self, states: NDArray[np.integer] | None = None) -> FloatArray:
        """The value at each state.

        Parameters
        ----------
        states
            ``(N, n_variables)`` 1-based levels (default: every state, ``space.grid()``, so
            that the result is in flat index order).

        Returns
        -------
        numpy.ndarray
            ``(N,)`` finite floats.

        Raises
        ------
        ValidationError
            Naming :attr:`field`, the expression and the first state (in the order of
            ``states``) where it divides by zero or is not a finite number.
        """
        grid = self.space.grid() if states is None else np.asarray(states, dtype=np.int64)
        n = grid.shape[0]
        cols = [np.ascontiguousarray(grid[:, k], dtype=np.float64) for k in range(grid.shape[1])]
        try:
            with np.errstate(all="ignore"):
                out = _eval(self._root, cols)
        except _Failure as f:
            first = int(np.flatnonzero(np.broadcast_to(f.mask, (n,)))[0])
            where = self.space.format_state(tuple(int(x) for x in grid[first]))
            message = f"{quoted(self.text)} {f.what} at {where}"
            raise ValidationError(self.field, message) from None
        return np.array(np.broadcast_to(out, (n,)), dtype=np.float64)


def parse_expression(text: str, space: StateSpace, field: str = "values") -> Expression:
    """Parse a value expression (see the module's grammar) over ``space``'s variables.

    Parameters
    ----------
    text
        The expression, e.g. ``'10*(distance == "ok") + 3*satisfaction - abs(volume - 2)'``.
    space
        The state space: its variable names, level counts and labels.
    field
        What the expression is called in error messages.

    Returns
    -------
    Expression
        The parsed expression; names and labels are already checked.

    Raises
    ------
    ParseError
        One line naming ``field``, with the 1-based position: a syntax error, an unknown
        variable or function, a label the variable does not have, a label compared with an
        unlabelled variable or used as a number, or nesting deeper than
        :data:`MAX_NESTING`.

    Examples
    --------
    >>> space = StateSpace.from_mapping({"satisfaction": 3, "distance": ["near", "ok", "far"]})
    >>> parse_expression('10*(distance == "ok") + satisfaction', space).evaluate().tolist()
    [1.0, 11.0, 1.0, 2.0, 12.0, 2.0, 3.0, 13.0, 3.0]
    """
    check_expression_text(text, field)
    return Expression(text, space, field, _Parser(text, space, field).parse())


def check_expression_text(text: object, field: str = "values") -> str:
    """``text`` if it can be an expression: a non-empty string of at most
    :data:`MAX_EXPRESSION_LENGTH` characters (the one limit of every expression form, linear
    or not).

    Raises
    ------
    ParseError
        Naming ``field``.
    """
    if not isinstance(text, str) or not text.strip():
        raise ParseError(field, "expression is empty")
    if len(text) > MAX_EXPRESSION_LENGTH:
        raise ParseError(
            field,
            f"expression is {len(text):,} characters long (at most {MAX_EXPRESSION_LENGTH:,})",
        )
    return text


def evaluate_expression(text: str, space: StateSpace, field: str = "values") -> FloatArray:
    """:func:`parse_expression` then :meth:`Expression.evaluate` at every state (flat order)."""
    return parse_expression(text, space, field).evaluate()
