"""Value expressions: a small arithmetic and logic language over a user state's levels.

An expression such as ``10*(distance == "ok") + 3*satisfaction - abs(volume - 2)`` gives one
number per state. It is parsed by the recursive-descent parser below (never ``eval``) and
evaluated with numpy over every state at once, so a scenario with thousands of states costs a
few array operations per operator.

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

import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ParseError, ValidationError
from apomdp.problem.spaces import StateSpace

FloatArray = NDArray[np.float64]

#: Longest accepted expression, in characters.
MAX_EXPRESSION_LENGTH = 10_000
#: Deepest accepted nesting (parentheses, function calls, unary signs, ``not``, ``**``).
MAX_NESTING = 40

FUNCTIONS = ("abs", "min", "max")
KEYWORDS = frozenset({"and", "or", "not"})
COMPARISONS = ("==", "!=", "<", "<=", ">", ">=")

_TOKEN = re.compile(
    r"(?P<num>\d+(?:\.\d*)?(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
    r"|(?P<str>\"[^\"]*\"|'[^']*')"
    r"|(?P<op>\*\*|==|!=|<=|>=|[-+*/<>(),])",
    re.ASCII,
)


def _skip_blanks(text: str, pos: int) -> int:
    while pos < len(text) and text[pos].isspace():
        pos += 1
    return pos


@dataclass(frozen=True)
class _Token:
    kind: str  # "num", "name", "str", "op" or "end"
    text: str
    pos: int  # 1-based column


def _tokens(text: str, field: str) -> Iterator[_Token]:
    """The tokens of ``text``, then an ``"end"`` token; lazily, so that the parser reports
    the first error from the left (a bad character is found when the parser reaches it)."""
    pos = _skip_blanks(text, 0)
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:
            ch = text[pos]
            if ch in "\"'":
                raise ParseError(field, f"unterminated label {ch}...{ch} at {pos + 1}")
            hint = " (equality is '==')" if ch == "=" else ""
            raise ParseError(field, f"unexpected character {ch!r} at {pos + 1}{hint}")
        kind = m.lastgroup or ""
        yield _Token(kind, m.group(), pos + 1)
        pos = _skip_blanks(text, m.end())
    yield _Token("end", "", len(text.rstrip()) + 1)


# ------------------------------------------------------------------------ tree
@dataclass(frozen=True)
class _Num:
    value: float


@dataclass(frozen=True)
class _Var:
    index: int
    name: str
    pos: int


@dataclass(frozen=True)
class _Label:
    text: str
    pos: int


@dataclass(frozen=True)
class _Neg:
    operand: _Node


@dataclass(frozen=True)
class _Chain:
    """A left-to-right run of ``+``/``-`` or of ``*``/``/``: ``first (op term)*``."""

    first: _Node
    rest: tuple[tuple[str, _Node], ...]


@dataclass(frozen=True)
class _Pow:
    base: _Node
    exponent: _Node


@dataclass(frozen=True)
class _Compare:
    """``a op1 b op2 c ...``: the conjunction of ``(a op1 b)``, ``(b op2 c)``, ..."""

    pairs: tuple[tuple[_Node, str, _Node], ...]


@dataclass(frozen=True)
class _Logic:
    op: str  # "and" or "or"
    operands: tuple[_Node, ...]


@dataclass(frozen=True)
class _Not:
    operand: _Node


@dataclass(frozen=True)
class _Call:
    name: str
    args: tuple[_Node, ...]


_Node = _Num | _Var | _Label | _Neg | _Chain | _Pow | _Compare | _Logic | _Not | _Call


# ---------------------------------------------------------------------- parser
class _Parser:
    """Recursive descent over the tokens, one method per grammar rule."""

    def __init__(self, text: str, space: StateSpace, field: str) -> None:
        self.space = space
        self.field = field
        self._source = _tokens(text, field)
        self.tokens: list[_Token] = [next(self._source)]
        self.i = 0
        self.depth = 0

    # helpers
    @property
    def tok(self) -> _Token:
        return self.tokens[self.i]

    def take(self) -> _Token:
        t = self.tokens[self.i]
        self.i += 1
        if t.kind != "end":
            self.tokens.append(next(self._source))
        return t

    def at(self, *ops: str) -> bool:
        t = self.tok
        return (t.kind == "op" or t.kind == "name") and t.text in ops

    def fail(self, message: str) -> ParseError:
        return ParseError(self.field, message)

    def nest(self, pos: int) -> None:
        self.depth += 1
        if self.depth > MAX_NESTING:
            raise self.fail(f"nested too deeply at {pos} (at most {MAX_NESTING} levels)")

    def number(self, node: _Node) -> _Node:
        """``node`` where a number is needed: a label there is an error."""
        if isinstance(node, _Label):
            raise self.fail(
                f"label {node.text!r} at {node.pos} is not a number: a label can only be "
                'compared with a labelled variable (e.g. distance == "ok")'
            )
        return node

    def unexpected(self) -> ParseError:
        t = self.tok
        if t.kind == "end":
            before = self.tokens[self.i - 1] if self.i else None
            if before is None:
                return self.fail("expression is empty")
            return self.fail(f"expression ends after {before.text!r} at {before.pos}")
        prev = self.tokens[self.i - 1] if self.i else None
        if prev is not None and (prev.kind in ("num", "name", "str") or prev.text == ")"):
            return self.fail(f"expected an operator before {t.text!r} at {t.pos}")
        return self.fail(f"unexpected {t.text!r} at {t.pos}")

    # rules
    def parse(self) -> _Node:
        node = self.number(self.disjunction())
        if self.tok.kind != "end":
            t = self.tok
            if t.text == ")":
                raise self.fail(f"unmatched ')' at {t.pos}")
            raise self.unexpected()
        return node

    def disjunction(self) -> _Node:
        return self.logic("or", self.conjunction)

    def conjunction(self) -> _Node:
        return self.logic("and", self.negation)

    def logic(self, op: str, operand: Callable[[], _Node]) -> _Node:
        first = operand()
        if not (self.tok.kind == "name" and self.tok.text == op):
            return first
        items = [self.number(first)]
        while self.tok.kind == "name" and self.tok.text == op:
            self.take()
            items.append(self.number(operand()))
        return _Logic(op, tuple(items))

    def negation(self) -> _Node:
        if self.tok.kind == "name" and self.tok.text == "not":
            t = self.take()
            self.nest(t.pos)
            node = _Not(self.number(self.negation()))
            self.depth -= 1
            return node
        return self.comparison()

    def comparison(self) -> _Node:
        first = self.sum()
        if not (self.tok.kind == "op" and self.tok.text in COMPARISONS):
            return first
        operands = [first]
        ops: list[_Token] = []
        while self.tok.kind == "op" and self.tok.text in COMPARISONS:
            ops.append(self.take())
            operands.append(self.sum())
        pairs = tuple(self.resolve(operands[k], op, operands[k + 1]) for k, op in enumerate(ops))
        return _Compare(pairs)

    def resolve(self, left: _Node, op: _Token, right: _Node) -> tuple[_Node, str, _Node]:
        """One comparison, its label (if any) replaced by the level it names."""
        if isinstance(left, _Label) and isinstance(right, _Label):
            raise self.fail(
                f"two labels compared at {op.pos} ({left.text!r} {op.text} {right.text!r}): "
                "compare a label with a labelled variable"
            )
        if isinstance(left, _Label):
            return self.level(left, right, op), op.text, right
        if isinstance(right, _Label):
            return left, op.text, self.level(right, left, op)
        return left, op.text, right

    def level(self, label: _Label, other: _Node, op: _Token) -> _Num:
        if not isinstance(other, _Var):
            raise self.fail(
                f"label {label.text!r} at {label.pos} must be compared with a labelled "
                f"variable itself (e.g. distance == \"ok\"), not with an expression ('{op.text}' "
                f"at {op.pos})"
            )
        labels = self.space.labels[other.index]
        n = self.space.levels[other.index]
        if labels is None:
            raise self.fail(
                f"label {label.text!r} at {label.pos} compared with {other.name}, which has no "
                f"labels: compare it with a level 1..{n}"
            )
        if label.text not in labels:
            raise self.fail(
                f"unknown label {label.text!r} at {label.pos} for {other.name} "
                f"(labels: {', '.join(labels)})"
            )
        return _Num(float(labels.index(label.text) + 1))

    def sum(self) -> _Node:
        return self.chain(("+", "-"), self.product)

    def product(self) -> _Node:
        return self.chain(("*", "/"), self.unary)

    def chain(self, ops: tuple[str, ...], operand: Callable[[], _Node]) -> _Node:
        first = operand()
        if not (self.tok.kind == "op" and self.tok.text in ops):
            return first
        rest: list[tuple[str, _Node]] = []
        while self.tok.kind == "op" and self.tok.text in ops:
            op = self.take().text
            rest.append((op, self.number(operand())))
        return _Chain(self.number(first), tuple(rest))

    def unary(self) -> _Node:
        if self.tok.kind == "op" and self.tok.text in ("-", "+"):
            t = self.take()
            self.nest(t.pos)
            inner = self.number(self.unary())
            self.depth -= 1
            return _Neg(inner) if t.text == "-" else inner
        return self.power()

    def power(self) -> _Node:
        base = self.atom()
        if not (self.tok.kind == "op" and self.tok.text == "**"):
            return base
        t = self.take()
        self.nest(t.pos)
        exponent = self.number(self.unary())
        self.depth -= 1
        return _Pow(self.number(base), exponent)

    def atom(self) -> _Node:
        t = self.tok
        if t.kind == "num":
            self.take()
            return _Num(float(t.text))
        if t.kind == "str":
            self.take()
            return _Label(t.text[1:-1], t.pos)
        if t.kind == "op" and t.text == "(":
            self.take()
            self.nest(t.pos)
            inner = self.disjunction()
            self.depth -= 1
            if not self.at(")"):
                if self.tok.kind == "end":
                    raise self.fail(f"'(' at {t.pos} is never closed")
                raise self.fail(f"expected ')' before {self.tok.text!r} at {self.tok.pos}")
            self.take()
            return inner
        if t.kind == "name" and t.text not in KEYWORDS:
            self.take()
            if self.at("("):
                return self.call(t)
            if t.text not in self.space.variables:
                raise self.fail(
                    f"unknown variable {t.text!r} at {t.pos} "
                    f"(known: {', '.join(self.space.variables)})"
                )
            return _Var(self.space.variables.index(t.text), t.text, t.pos)
        raise self.unexpected()

    def call(self, name: _Token) -> _Node:
        if name.text not in FUNCTIONS:
            if name.text in self.space.variables:
                raise self.fail(
                    f"{name.text} at {name.pos} is a variable, not a function (functions: "
                    f"{', '.join(FUNCTIONS)}; a product is written with '*')"
                )
            raise self.fail(
                f"unknown function {name.text!r} at {name.pos} (functions: {', '.join(FUNCTIONS)})"
            )
        self.take()  # "("
        self.nest(name.pos)
        args: list[_Node] = []
        if not self.at(")"):
            args.append(self.number(self.disjunction()))
            while self.at(","):
                self.take()
                args.append(self.number(self.disjunction()))
        self.depth -= 1
        if not self.at(")"):
            if self.tok.kind == "end":
                raise self.fail(f"'{name.text}(' at {name.pos} is never closed")
            raise self.fail(f"expected ',' or ')' before {self.tok.text!r} at {self.tok.pos}")
        self.take()
        if name.text == "abs" and len(args) != 1:
            raise self.fail(f"abs at {name.pos} takes one argument, got {len(args)}")
        if not args:
            raise self.fail(f"{name.text} at {name.pos} needs at least one argument")
        return _Call(name.text, tuple(args))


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
    if not isinstance(text, str) or not text.strip():
        raise ParseError(field, "expression is empty")
    if len(text) > MAX_EXPRESSION_LENGTH:
        raise ParseError(
            field,
            f"expression is {len(text):,} characters long (at most {MAX_EXPRESSION_LENGTH:,})",
        )
    return Expression(text, space, field, _Parser(text, space, field).parse())


def evaluate_expression(text: str, space: StateSpace, field: str = "values") -> FloatArray:
    """:func:`parse_expression` then :meth:`Expression.evaluate` at every state (flat order)."""
    return parse_expression(text, space, field).evaluate()
