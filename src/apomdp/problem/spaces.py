"""Factored state spaces and named action spaces.

A user state is a tuple of discrete variables with 1-based levels, as in the paper
(``satisfaction`` in 1..3, ...). :class:`StateSpace` is the only place where the mapping between
such tuples and flat indices ``0..S-1`` lives. The ordering is row-major: the *last* variable
varies fastest (the first slowest), so lexicographic order of tuples equals the order of flat
indices.

A variable's levels may carry labels in the robot's words (``distance``: ``near``, ``ok``,
``far`` for levels 1, 2, 3). A label is accepted wherever a level is
(:meth:`StateSpace.validate_state`, :meth:`StateSpace.level_of`) and shown in printouts
(:meth:`StateSpace.level_label`, :meth:`StateSpace.format_state`); internally a state is
always its levels.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import product

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.text import check_text

#: A variable or action name: an identifier of at most 64 characters.
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
#: A level label: 1 to 40 characters, no surrounding blanks, no quote or control character,
#: and not a number (a number is a level).
_EDGE = r"[^\s\"'\x00-\x1f\x7f-\x9f]"
_LABEL = re.compile(rf"{_EDGE}(?:[^\"'\x00-\x1f\x7f-\x9f]{{0,38}}{_EDGE})?")
_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")

Labels = tuple[tuple[str, ...] | None, ...]

IntArray = NDArray[np.int64]


def _check_names(names: Sequence[str], what: str) -> tuple[str, ...]:
    if len(names) == 0:
        raise ValidationError(what, "at least one name is required")
    out = tuple(names)
    for n in out:
        if not isinstance(n, str) or not _NAME.fullmatch(n):
            shown = repr(n) if len(repr(n)) <= 70 else repr(n)[:66] + "..."
            raise ValidationError(
                what,
                f"{shown} is not a valid name (1 to 64 letters, digits and '_', not starting "
                "with a digit)",
            )
    seen: set[str] = set()
    for n in out:
        if n in seen:
            raise ValidationError(what, f"duplicate name {n!r}")
        seen.add(n)
    return out


def _is_label(x: object) -> bool:
    """Whether ``x`` can be a level label (see :data:`_LABEL`; no control character or lone
    surrogate either)."""
    if not isinstance(x, str) or not _LABEL.fullmatch(x) or _NUMBER.fullmatch(x):
        return False
    try:
        check_text(x, "label", 40)
    except ValidationError:
        return False
    return True


@dataclass(frozen=True)
class StateSpace:
    """A factored state space: named discrete variables, each with a number of levels.

    Parameters
    ----------
    variables
        Variable names, in order.
    levels
        Number of levels of each variable (``>= 1``); a variable with ``n`` levels takes the
        values ``1..n``.
    labels
        Optional names of the levels: per variable ``None`` (levels shown as numbers) or one
        distinct label per level, in level order (default: no labels).

    Examples
    --------
    >>> space = StateSpace.from_mapping({"satisfaction": 3, "distance": ["near", "ok", "far"]})
    >>> space.n_states
    9
    >>> space.index((2, 3))
    5
    >>> space.state(5)
    (2, 3)
    >>> space.validate_state({"distance": "ok", "satisfaction": 1})
    (1, 2)
    >>> space.format_state((1, 2))
    'satisfaction=1, distance=ok'
    """

    variables: tuple[str, ...]
    levels: tuple[int, ...]
    labels: Labels = ()
    _strides: tuple[int, ...] = field(init=False, repr=False, compare=False)
    _by_label: tuple[dict[str, int], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        names = _check_names(list(self.variables), "variables")
        lv = tuple(self.levels)
        if len(lv) != len(names):
            raise ValidationError(
                "levels", f"{len(lv)} level counts given for {len(names)} variables"
            )
        for name, n in zip(names, lv, strict=True):
            if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
                raise ValidationError(f"levels.{name}", f"must be an integer >= 1, got {n!r}")
        total = 1
        for n in lv:
            total *= int(n)
        if total > 10_000_000:
            raise ValidationError("levels", f"the state space has {total} states (max 10,000,000)")
        strides = []
        acc = 1
        for n in reversed(lv):
            strides.append(acc)
            acc *= int(n)
        labels = self._check_labels(names, lv)
        object.__setattr__(self, "variables", names)
        object.__setattr__(self, "levels", tuple(int(n) for n in lv))
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "_strides", tuple(reversed(strides)))
        object.__setattr__(
            self,
            "_by_label",
            tuple({x: k + 1 for k, x in enumerate(ls)} if ls else {} for ls in labels),
        )

    def _check_labels(self, names: tuple[str, ...], levels: tuple[int, ...]) -> Labels:
        given = tuple(self.labels)
        if not given:
            return (None,) * len(names)
        if len(given) != len(names):
            raise ValidationError(
                "labels", f"{len(given)} label lists given for {len(names)} variables"
            )
        out: list[tuple[str, ...] | None] = []
        raw: tuple[object, ...] = given  # as given by the caller, checked here
        for name, n, ls in zip(names, levels, raw, strict=True):
            if ls is None:
                out.append(None)
                continue
            if not isinstance(ls, Sequence) or isinstance(ls, str):
                raise ValidationError(f"variables.{name}", "labels must be a list of strings")
            if len(ls) != n:
                raise ValidationError(f"variables.{name}", f"{len(ls)} labels given for {n} levels")
            seen: set[str] = set()
            for x in ls:
                if not _is_label(x):
                    shown = repr(x) if len(repr(x)) <= 50 else repr(x)[:46] + "..."
                    raise ValidationError(
                        f"variables.{name}",
                        f"{shown} is not a valid level label (1 to 40 characters, no quotes, "
                        "no leading or trailing blank, not a number)",
                    )
                if x in seen:
                    raise ValidationError(f"variables.{name}", f"duplicate label {x!r}")
                seen.add(x)
            out.append(tuple(ls))
        return tuple(out)

    @classmethod
    def from_mapping(cls, variables: Mapping[str, int | Sequence[str]]) -> StateSpace:
        """Build a space from ``{name: n_levels or [labels]}`` (insertion order is the order).

        A list of labels gives the variable as many levels as labels, named in level order.
        """
        levels: list[int] = []
        labels: list[tuple[str, ...] | None] = []
        for spec in variables.values():
            if isinstance(spec, Sequence) and not isinstance(spec, str | bytes):
                levels.append(len(spec))
                labels.append(tuple(spec))
            else:
                levels.append(spec)  # type: ignore[arg-type]  # checked in __post_init__
                labels.append(None)
        has_labels = any(x is not None for x in labels)
        return cls(tuple(variables.keys()), tuple(levels), tuple(labels) if has_labels else ())

    @property
    def labelled(self) -> bool:
        """Whether any variable's levels have labels."""
        return any(x is not None for x in self.labels)

    def level_label(self, variable: int, level: int) -> str:
        """How level ``level`` (1-based) of variable number ``variable`` is shown: its label,
        or the number."""
        ls = self.labels[variable]
        return ls[level - 1] if ls is not None else str(level)

    def level_of(self, variable: int, value: int | str, field_name: str = "state") -> int:
        """The level of variable number ``variable`` given as a level or a label.

        Raises
        ------
        ValidationError
            Naming ``<field_name>.<variable>``, for an unknown label or a level out of range.
        """
        return self._level(
            self.variables[variable],
            self.levels[variable],
            value,
            field_name,
            self._by_label[variable],
        )

    def format_state(self, state: Sequence[int]) -> str:
        """``"satisfaction=2, distance=near"``: a state with its labels (1-based levels in)."""
        return ", ".join(
            f"{name}={self.level_label(v, int(level))}"
            for v, (name, level) in enumerate(zip(self.variables, state, strict=True))
        )

    @property
    def n_variables(self) -> int:
        """Number of state variables."""
        return len(self.variables)

    @property
    def n_states(self) -> int:
        """Number of flat states ``S`` (product of the level counts)."""
        total = 1
        for n in self.levels:
            total *= n
        return total

    def variable_index(self, name: str) -> int:
        """Position of the variable called ``name``."""
        try:
            return self.variables.index(name)
        except ValueError:
            raise ValidationError(
                "variable", f"unknown variable {name!r} (known: {', '.join(self.variables)})"
            ) from None

    def validate_state(
        self, state: Sequence[int | str] | Mapping[str, int | str], field_name: str = "state"
    ) -> tuple[int, ...]:
        """Check a factored state and return it as a tuple of ints, in variable order.

        Parameters
        ----------
        state
            One 1-based level (or, for a labelled variable, its label) per variable, either in
            variable order (a sequence) or by name (a mapping ``{variable: level}`` naming
            every variable once, in any order).
        field_name
            What the state is called in error messages (``"observation"``).

        Raises
        ------
        ValidationError
            If the length is wrong, a level is not an integer or is out of range; for a
            mapping, also if a variable is unknown (named first: usually the misspelling of a
            missing one) or missing. The field is ``<field_name>.<variable>`` where there is one.

        Examples
        --------
        >>> space = StateSpace.from_mapping({"satisfaction": 3, "volume": 3})
        >>> space.validate_state({"volume": 1, "satisfaction": 2})
        (2, 1)
        """
        if isinstance(state, Mapping):
            return self._validate_named(state, field_name)
        if isinstance(state, str | bytes) or not isinstance(state, Sequence | np.ndarray):
            raise ValidationError(field_name, f"must be a list of {self.n_variables} integers")
        if len(state) != self.n_variables:
            raise ValidationError(
                field_name,
                f"expected {self.n_variables} levels ({', '.join(self.variables)}), "
                f"got {len(state)}",
            )
        return tuple(
            self._level(name, n, v, field_name, by_label)
            for name, n, v, by_label in zip(
                self.variables, self.levels, state, self._by_label, strict=True
            )
        )

    @staticmethod
    def _level(name: str, n: int, v: object, field_name: str, by_label: Mapping[str, int]) -> int:
        """One variable's level, checked (an integer in ``1..n``, or one of its labels)."""
        if isinstance(v, str) and by_label:
            if v in by_label:
                return by_label[v]
            shown = repr(v) if len(repr(v)) <= 40 else repr(v)[:37] + "..."
            raise ValidationError(
                f"{field_name}.{name}",
                f"unknown label {shown} (levels: {', '.join(by_label)}, or 1..{n})",
            )
        if isinstance(v, bool) or not isinstance(v, int | np.integer):
            what = (
                f"an integer in 1..{n} or one of {', '.join(by_label)}"
                if by_label
                else "an integer"
            )
            raise ValidationError(f"{field_name}.{name}", f"must be {what}, got {v!r}")
        if not 1 <= int(v) <= n:
            raise ValidationError(f"{field_name}.{name}", f"must be in 1..{n}, got {int(v)}")
        return int(v)

    def _validate_named(self, state: Mapping[str, int | str], field_name: str) -> tuple[int, ...]:
        """:meth:`validate_state` of a mapping ``{variable: level}``."""
        known = f"(variables: {', '.join(self.variables)})"
        for key in state:
            if key not in self.variables:
                if isinstance(key, str) and _NAME.fullmatch(key):
                    raise ValidationError(f"{field_name}.{key}", f"unknown variable {known}")
                shown = repr(key) if len(repr(key)) <= 40 else repr(key)[:37] + "..."
                raise ValidationError(field_name, f"unknown variable {shown} {known}")
        out: list[int] = []
        for name, n in zip(self.variables, self.levels, strict=True):
            if name not in state:
                raise ValidationError(f"{field_name}.{name}", f"required variable missing {known}")
            out.append(self._level(name, n, state[name], field_name, self._by_label[len(out)]))
        return tuple(out)

    def index(
        self, state: Sequence[int | str] | Mapping[str, int | str], field_name: str = "state"
    ) -> int:
        """Flat index of a factored state (1-based levels, in order or by name), checked as
        :meth:`validate_state` checks it (``field_name`` names it in errors)."""
        if type(state) is list or type(state) is tuple:  # the common case, in one pass
            flat = 0
            if len(state) == len(self._strides):
                for v, n, st in zip(state, self.levels, self._strides, strict=True):
                    if type(v) is not int or not 1 <= v <= n:
                        break
                    flat += (v - 1) * st
                else:
                    return flat
        s = self.validate_state(state, field_name)
        return sum((v - 1) * st for v, st in zip(s, self._strides, strict=True))

    def state(self, index: int) -> tuple[int, ...]:
        """Factored state (1-based levels) of a flat index."""
        if isinstance(index, bool) or not isinstance(index, int | np.integer):
            raise ValidationError("index", f"must be an integer, got {index!r}")
        if not 0 <= int(index) < self.n_states:
            raise ValidationError("index", f"must be in 0..{self.n_states - 1}, got {int(index)}")
        rem = int(index)
        out = []
        for st, n in zip(self._strides, self.levels, strict=True):
            q, rem = divmod(rem, st)
            out.append(q % n + 1)
        return tuple(out)

    def indices(self, states: NDArray[np.integer]) -> IntArray:
        """Vectorised :meth:`index`: ``states`` has shape ``(..., n_variables)``, 1-based."""
        arr = np.asarray(states, dtype=np.int64)
        if arr.shape[-1:] != (self.n_variables,):
            raise ValidationError("states", f"last axis must have length {self.n_variables}")
        lv = np.asarray(self.levels)
        if np.any(arr < 1) or np.any(arr > lv):
            raise ValidationError("states", "a level is out of range")
        return np.asarray(((arr - 1) * np.asarray(self._strides)).sum(axis=-1), dtype=np.int64)

    def levels_of(self, indices: NDArray[np.integer]) -> IntArray:
        """Vectorised :meth:`state`: returns shape ``indices.shape + (n_variables,)``, 1-based."""
        idx = np.asarray(indices, dtype=np.int64)
        if np.any(idx < 0) or np.any(idx >= self.n_states):
            raise ValidationError("indices", f"must be in 0..{self.n_states - 1}")
        st = np.asarray(self._strides)
        lv = np.asarray(self.levels)
        return np.asarray((idx[..., None] // st) % lv + 1, dtype=np.int64)

    def grid(self) -> IntArray:
        """All states as an ``(S, n_variables)`` array of 1-based levels, in index order."""
        return self.levels_of(np.arange(self.n_states))

    def __iter__(self) -> Iterator[tuple[int, ...]]:
        return iter(product(*(range(1, n + 1) for n in self.levels)))

    def __len__(self) -> int:
        return self.n_states


@dataclass(frozen=True)
class ActionSpace:
    """A finite set of named actions; action ``i`` is ``names[i]``.

    Parameters
    ----------
    names
        Action names, in index order.
    """

    names: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", _check_names(list(self.names), "actions"))

    @classmethod
    def of_size(cls, n: int) -> ActionSpace:
        """Anonymous actions ``a0, a1, ...``."""
        if n < 1:
            raise ValidationError("actions", f"must be >= 1, got {n}")
        return cls(tuple(f"a{i}" for i in range(n)))

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the action called ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValidationError(
                "action", f"unknown action {name!r} (known: {', '.join(self.names)})"
            ) from None

    def name(self, index: int) -> str:
        """Name of action ``index``."""
        if not 0 <= int(index) < self.n_actions:
            raise ValidationError("action", f"must be in 0..{self.n_actions - 1}, got {index}")
        return self.names[int(index)]

    def __len__(self) -> int:
        return self.n_actions
