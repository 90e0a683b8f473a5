"""The syntax of value expressions (:mod:`apomdp.problem.expressions`): tokens, tree, parser.

The text of an expression is split into tokens lazily and parsed by recursive descent, one
method per rule of the grammar in :mod:`apomdp.problem.expressions`, into a tree of frozen
nodes; labels are resolved to levels and names checked against the state space while parsing.
Evaluating a tree is :mod:`apomdp.problem.expressions`' job.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from apomdp.errors import ParseError
from apomdp.problem.spaces import StateSpace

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
