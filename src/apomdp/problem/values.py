"""State-value functions ``V(s)`` (paper Sec. 3.2).

A :class:`ValueFunction` is a vector over flat states. It can be built from an array, from a
mapping ``{state tuple: value}``, or from an expression in the variables' levels such as
``"10*satisfaction + 5*health"`` or ``'10*(distance == "ok") - abs(volume - 2)'`` (the language
of :mod:`apomdp.problem.expressions`, parsed by our own parser, never ``eval``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ParseError, ValidationError
from apomdp.problem.expressions import check_expression_text, parse_expression, quoted
from apomdp.problem.spaces import StateSpace

FloatArray = NDArray[np.float64]

#: A token of a linear form (ASCII only: ``\\d`` would read ``"١٠"`` as 10).
_TOKEN = re.compile(
    r"\s*(?:(?P<num>\d+(?:\.\d*)?(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?)"
    r"|(?P<name>[A-Za-z_][A-Za-z0-9_]*)|(?P<op>[-+*]))",
    re.ASCII,
)


def _tokenize(expr: str, field: str) -> list[tuple[str, str, int]]:
    tokens: list[tuple[str, str, int]] = []
    pos = 0
    text = expr.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            raise ParseError(
                field, f"unexpected character {text[pos:].lstrip()[:1]!r} at {pos + 1}"
            )
        kind = m.lastgroup or ""
        tokens.append((kind, m.group(kind), m.start(kind) + 1))
        pos = m.end()
    return tokens


def parse_linear_form(
    expr: str, variables: Sequence[str], field: str = "values"
) -> tuple[float, dict[str, float]]:
    """Parse ``c0 + c1*x1 + ...`` into a constant and per-variable coefficients.

    Accepted terms: ``number``, ``name``, ``number*name`` and ``name*number``, joined by ``+``
    or ``-`` (a leading sign is allowed). Repeated variables add up.

    Parameters
    ----------
    expr
        The expression, e.g. ``"10*satisfaction + 5*health - 3"``.
    variables
        Allowed variable names.
    field
        Name used in error messages.

    Returns
    -------
    (float, dict)
        The constant term and ``{variable: coefficient}``.

    Raises
    ------
    ParseError
        On a syntax error or an unknown variable.
    """
    check_expression_text(expr, field)
    tokens = _tokenize(expr, field)
    known = set(variables)
    const = 0.0
    coefs: dict[str, float] = {}
    i = 0
    sign = 1.0
    expect_term = True
    while i < len(tokens):
        kind, text, col = tokens[i]
        if expect_term:
            if kind == "op" and text in "+-":
                sign = -sign if text == "-" else sign
                i += 1
                continue
            factors: list[tuple[str, str, int]] = [tokens[i]]
            while i + 1 < len(tokens) and tokens[i + 1][1] == "*":
                if i + 2 >= len(tokens):
                    raise ParseError(field, f"expression ends after '*' at {tokens[i + 1][2]}")
                factors.append(tokens[i + 2])
                i += 2
            coef = sign
            name: str | None = None
            for fk, ft, fc in factors:
                if fk == "num":
                    coef *= float(ft)
                elif fk == "name":
                    if ft not in known:
                        raise ParseError(
                            field,
                            f"unknown variable {ft!r} at {fc} (known: {', '.join(variables)})",
                        )
                    if name is not None:
                        raise ParseError(
                            field, f"product of two variables at {fc}: only linear forms allowed"
                        )
                    name = ft
                else:
                    raise ParseError(field, f"unexpected {ft!r} at {fc}")
            if name is None:
                const += coef
            else:
                coefs[name] = coefs.get(name, 0.0) + coef
            sign = 1.0
            expect_term = False
            i += 1
        else:
            if kind == "op" and text in "+-":
                sign = -1.0 if text == "-" else 1.0
                expect_term = True
                i += 1
                continue
            raise ParseError(field, f"expected '+' or '-' before {text!r} at {col}")
    if expect_term:
        raise ParseError(field, "expression ends with an operator")
    return const, coefs


@dataclass(frozen=True, eq=False)
class ValueFunction:
    """A state-value function ``V(s)`` over the flat states of a space.

    Parameters
    ----------
    values
        Array of shape ``(S,)`` (finite floats), read-only once built.
    label
        Human-readable description (the expression it came from, say).
    """

    values: FloatArray
    label: str = "V"

    def __post_init__(self) -> None:
        v = np.array(self.values, dtype=np.float64)
        if v.ndim != 1 or v.size == 0:
            raise ValidationError("values", f"must be a non-empty 1-D array, got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValidationError("values", "must be finite numbers")
        v.setflags(write=False)
        object.__setattr__(self, "values", v)

    @property
    def n_states(self) -> int:
        """Number of states it is defined on."""
        return int(self.values.size)

    @classmethod
    def from_array(cls, space: StateSpace, values: ArrayLike, label: str = "V") -> ValueFunction:
        """From a flat vector of length ``S`` or an array shaped like the level grid."""
        v = np.asarray(values, dtype=np.float64)
        if v.shape == space.levels:
            v = v.reshape(-1)
        if v.shape != (space.n_states,):
            raise ValidationError(
                "values",
                f"must have {space.n_states} entries (or shape {space.levels}), got {v.shape}",
            )
        return cls(v, label)

    @classmethod
    def from_mapping(
        cls,
        space: StateSpace,
        mapping: Mapping[tuple[int, ...], float],
        default: float | None = None,
        label: str = "V",
    ) -> ValueFunction:
        """From ``{(level, ...): value}``; states not listed get ``default`` (required if any)."""
        v = np.full(space.n_states, np.nan if default is None else float(default))
        for state, value in mapping.items():
            v[space.index(state)] = float(value)
        if np.any(np.isnan(v)):
            missing = space.state(int(np.flatnonzero(np.isnan(v))[0]))
            raise ValidationError(
                "values", f"no value for state {space.format_state(missing)} and no default given"
            )
        return cls(v, label)

    @classmethod
    def from_expression(cls, space: StateSpace, expr: str, field: str = "values") -> ValueFunction:
        """From an expression in the variables' levels (and labels), evaluated at every state.

        The language is :mod:`apomdp.problem.expressions`' (``"10*satisfaction + 5*health"``,
        ``'10*(distance == "ok") + 3*satisfaction - abs(volume - 2)'``). A linear form
        (:func:`parse_linear_form`) is computed as it always was (constant first, then each
        variable's coefficient times its level, in order of first appearance), so that the
        values of such expressions stay bit for bit what they were.

        Raises
        ------
        ParseError
            For a syntax error, an unknown name or label (naming ``field``, with the position).
        ValidationError
            Naming ``field``, the expression and the first state where it divides by zero or
            is not a finite number.
        """
        try:
            const, coefs = parse_linear_form(expr, space.variables, field)
        except ParseError:
            values = parse_expression(expr, space, field).evaluate()
        else:
            grid = space.grid().astype(np.float64)
            values = np.full(space.n_states, const)
            with np.errstate(over="ignore", invalid="ignore"):
                for name, c in coefs.items():
                    values += c * grid[:, space.variable_index(name)]
            if not np.all(np.isfinite(values)):
                first = space.state(int(np.flatnonzero(~np.isfinite(values))[0]))
                raise ValidationError(
                    field,
                    f"{quoted(expr)} overflows (is not a finite number) at "
                    f"{space.format_state(first)}",
                )
        return cls(values, expr.strip())


def normalized_weights(weights: ArrayLike, field: str = "weights") -> FloatArray:
    """Validate non-negative weights and scale them to sum to one (as the original MSVR)."""
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 1 or w.size == 0:
        raise ValidationError(field, "must be a non-empty list of numbers")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValidationError(field, "must be finite, >= 0 and not all zero")
    return np.asarray(w / w.sum(), dtype=np.float64)


def top_k_mask(rank_values: NDArray[np.floating], k: int = 3) -> NDArray[np.bool_]:
    """Mark each row's ``k`` highest-valued states (ties: higher index first).

    Parameters
    ----------
    rank_values
        ``(B, S)`` values to rank by.
    k
        How many states to mark.
    """
    v = np.asarray(rank_values, dtype=np.float64)
    b, s = v.shape
    k = min(k, s)
    idx = np.broadcast_to(np.arange(s), (b, s))
    order = np.lexsort((-idx, -v), axis=1)[:, :k]
    mask = np.zeros((b, s), dtype=bool)
    np.put_along_axis(mask, order, True, axis=1)
    return mask


def top_value_mask(rank_values: NDArray[np.floating], k: int = 3) -> NDArray[np.bool_]:
    """States whose value is at least the ``k``-th largest value, ties included.

    Unlike a top-``k`` by rank, every state tied with the ``k``-th best counts, so more than
    ``k`` states can be marked (e.g. ``[5, 5, 5, 5, 1, 0]`` with ``k = 3`` marks states 0-3).

    Parameters
    ----------
    rank_values
        Values to rank states by, ``(B, S)`` (the sum of the ``V_k``, as :attr:`EpisodeBatch.
        ranks`).
    k
        Which entry of the values sorted in decreasing order is the threshold (at most ``S``).

    Returns
    -------
    numpy.ndarray
        ``(B, S)`` booleans.
    """
    v = np.asarray(rank_values, dtype=np.float64)
    k = min(k, v.shape[1])
    threshold = -np.partition(-v, k - 1, axis=1)[:, k - 1 : k]
    return v >= threshold


def state_ranks(rank_values: NDArray[np.floating]) -> NDArray[np.int64]:
    """Rank (0 = most valuable) of every state, same tie rule as :func:`top_k_mask`."""
    v = np.asarray(rank_values, dtype=np.float64)
    b, s = v.shape
    idx = np.broadcast_to(np.arange(s), (b, s))
    order = np.lexsort((-idx, -v), axis=1)
    ranks = np.empty((b, s), dtype=np.int64)
    np.put_along_axis(ranks, order, np.broadcast_to(np.arange(s), (b, s)), axis=1)
    return ranks


def _finite(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        text = repr(value)
        text = text if len(text) <= 40 else text[:37] + "..."
        raise ValidationError(name, f"must be a finite number, got {text}")
    return float(value)


#: Most value functions a session or a scenario may weigh (MSVR uses 3 in the paper).
MAX_VALUE_FUNCTIONS = 64


@dataclass(frozen=True)
class ValueTables:
    """Explicit value functions ``V_k`` (one tuple of ``S`` numbers each) and weights ``w_k``.

    Weights are used as given (not normalised), so a client can reproduce a simulation's
    normalised weights bit for bit; they must be finite, ``>= 0`` and not all zero.
    """

    functions: tuple[tuple[float, ...], ...]
    weights: tuple[float, ...]

    def __post_init__(self) -> None:
        fns = self.functions
        if not isinstance(fns, tuple | list) or len(fns) == 0:
            raise ValidationError("values.functions", "must be a non-empty list of lists")
        if len(fns) > MAX_VALUE_FUNCTIONS:
            raise ValidationError(
                "values.functions",
                f"at most {MAX_VALUE_FUNCTIONS} value functions, got {len(fns):,}",
            )
        out = []
        for i, f in enumerate(fns):
            if not isinstance(f, tuple | list) or len(f) == 0:
                raise ValidationError(f"values.functions[{i}]", "must be a list of numbers")
            out.append(tuple(_finite(x, f"values.functions[{i}][{j}]") for j, x in enumerate(f)))
        w = self.weights
        if not isinstance(w, tuple | list) or len(w) != len(out):
            raise ValidationError(
                "values.weights", f"must be a list of {len(out)} numbers (one per function)"
            )
        ws = tuple(_finite(x, f"values.weights[{i}]") for i, x in enumerate(w))
        if any(x < 0 for x in ws) or sum(ws) <= 0:
            raise ValidationError("values.weights", "must be >= 0 and not all zero")
        object.__setattr__(self, "functions", tuple(out))
        object.__setattr__(self, "weights", ws)

    @classmethod
    def from_json(cls, data: Any, name: str = "values") -> ValueTables:
        """From ``{"functions": [[...], ...], "weights": [...]}``."""
        if not isinstance(data, Mapping):
            raise ValidationError(name, "must be an object with 'functions' and 'weights'")
        extra = sorted(set(data) - {"functions", "weights"})
        if extra:
            raise ValidationError(f"{name}.{extra[0]}", "unknown field")
        for key in ("functions", "weights"):
            if key not in data:
                raise ValidationError(f"{name}.{key}", "required field missing")
        return cls(data["functions"], data["weights"])

    @classmethod
    def from_arrays(cls, values: FloatArray, weights: FloatArray) -> ValueTables:
        """From ``(K, S)`` and ``(K,)`` arrays."""
        return cls(
            tuple(tuple(float(x) for x in row) for row in np.asarray(values)),
            tuple(float(x) for x in np.asarray(weights)),
        )

    def to_json(self) -> dict[str, Any]:
        """The JSON form (floats round-trip exactly)."""
        return {"functions": [list(f) for f in self.functions], "weights": list(self.weights)}

    def arrays(self) -> tuple[FloatArray, FloatArray]:
        """``(K, S)`` values and ``(K,)`` weights."""
        return np.array(self.functions, dtype=np.float64), np.array(self.weights, np.float64)
