"""Scenarios: the state and action spaces of an interaction plus its value functions.

The built-ins follow the paper's Sec. 4.1: five user/robot/world variables with three levels each
(S1-S5) and eight robot actions (A1-A8).

- ``reduced``: satisfaction and volume (S1, S2), actions ask_question, volume_up, volume_down; a
  random ``V(s)`` per trial (the paper's Table 1 and Figs. 3-6).
- ``full``: S1-S5 and A1-A8 (243 states, 8 actions); random ``V(s)`` per trial (Fig. 7).
- ``real``: S1-S3 and A1-A5 with ``V(s) = 10 * satisfaction`` (the real-user trials, Fig. 8).

User-defined scenarios come from a mapping (the content of a TOML file, see
:func:`scenario_from_mapping`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.core.spaces import ActionSpace, StateSpace
from apomdp.core.values import ValueFunction
from apomdp.errors import ParseError, ValidationError

FloatArray = NDArray[np.float64]

#: The paper's variables S1..S5, each with levels 1..3.
PAPER_VARIABLES = ("satisfaction", "volume", "distance", "health", "time_of_day")
#: The paper's actions A1..A8.
PAPER_ACTIONS = (
    "ask_question",
    "move_forward",
    "move_back",
    "volume_up",
    "volume_down",
    "give_food",
    "give_candy",
    "do_nothing",
)


@dataclass(frozen=True, eq=False)
class Scenario:
    """Spaces and value functions of one interaction setting.

    Parameters
    ----------
    name
        Identifier shown in tables.
    space, actions
        State and action spaces.
    values
        Fixed value functions ``V_k``; empty means "a random ``V(s)`` per trial" (integers
        1..100, as in the paper's simulations).
    weights
        Weights ``w_k`` of the fixed value functions (same length as ``values``).
    description
        Free text.
    """

    name: str
    space: StateSpace
    actions: ActionSpace
    values: tuple[ValueFunction, ...] = ()
    weights: tuple[float, ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        if len(self.weights) != len(self.values):
            raise ValidationError(
                "weights", f"{len(self.weights)} weights for {len(self.values)} functions"
            )
        for i, v in enumerate(self.values):
            if v.n_states != self.space.n_states:
                raise ValidationError(
                    f"values[{i}]", f"has {v.n_states} entries, the space has {self.space.n_states}"
                )
        for i, w in enumerate(self.weights):
            if not (np.isfinite(w) and w >= 0):
                raise ValidationError(f"values[{i}].weight", f"must be >= 0, got {w}")

    @property
    def random_values(self) -> bool:
        """True when ``V(s)`` is drawn per trial."""
        return not self.values

    @property
    def n_states(self) -> int:
        """Number of flat states."""
        return self.space.n_states

    @property
    def n_actions(self) -> int:
        """Number of actions."""
        return self.actions.n_actions

    def value_array(self) -> FloatArray:
        """Fixed ``V_k`` stacked as ``(K, S)``."""
        return np.stack([v.values for v in self.values])


def _paper_space(n_vars: int) -> StateSpace:
    return StateSpace(PAPER_VARIABLES[:n_vars], (3,) * n_vars)


def reduced() -> Scenario:
    """S1-S2 (satisfaction, volume), 3 actions, random ``V(s)`` per trial."""
    return Scenario(
        "reduced",
        _paper_space(2),
        ActionSpace(("ask_question", "volume_up", "volume_down")),
        description="paper Sec. 4.1.1, reduced variant (Table 1, Figs. 3-6)",
    )


def full() -> Scenario:
    """S1-S5, A1-A8 (243 states, 8 actions), random ``V(s)`` per trial."""
    return Scenario(
        "full", _paper_space(5), ActionSpace(PAPER_ACTIONS), description="paper Sec. 4.1, Fig. 7"
    )


def real() -> Scenario:
    """S1-S3, A1-A5 with ``V(s) = 10 * satisfaction`` (the real-user trials)."""
    space = _paper_space(3)
    return Scenario(
        "real",
        space,
        ActionSpace(PAPER_ACTIONS[:5]),
        (ValueFunction.from_expression(space, "10*satisfaction"),),
        (1.0,),
        description="paper Sec. 4.1.2, real-user variant (Fig. 8)",
    )


BUILTIN = {"reduced": reduced, "full": full, "real": real}


def builtin(name: str) -> Scenario:
    """A built-in scenario by name."""
    try:
        return BUILTIN[name]()
    except KeyError:
        raise ValidationError(
            "scenario",
            f"unknown scenario {name!r} (built-in: {', '.join(BUILTIN)}, or a .toml file)",
        ) from None


_TOP_KEYS = {"name", "description", "variables", "actions", "values"}
_VALUE_KEYS = {"expression", "table", "weight"}


def _require(cond: bool, field: str, message: str) -> None:
    if not cond:
        raise ParseError(field, message)


def scenario_from_mapping(data: Mapping[str, Any], source: str = "scenario") -> Scenario:
    """Build a scenario from a mapping (the parsed TOML content).

    The format::

        name = "my-robot"                       # optional
        description = "..."                     # optional
        actions = ["ask_question", "joke"]      # action names, in index order

        [variables]                             # name = number of levels, in order
        satisfaction = 3
        energy = 2

        [[values]]                              # optional; omit for a random V(s) per trial
        expression = "10*satisfaction + 5*energy"
        weight = 1.0                            # optional, default 1

        [[values]]                              # a second function: MSVR combines them
        table = [1, 2, 3, 4, 5, 6]              # or one number per state, in index order

    Raises
    ------
    ParseError
        Naming the offending key (``source`` is prefixed to it).
    """
    _require(isinstance(data, Mapping), source, "must be a table")
    unknown = set(data) - _TOP_KEYS
    _require(
        not unknown,
        f"{source}.{sorted(unknown)[0] if unknown else ''}",
        f"unknown key (allowed: {', '.join(sorted(_TOP_KEYS))})",
    )
    name = data.get("name", "custom")
    _require(isinstance(name, str) and bool(name), f"{source}.name", "must be a non-empty string")
    desc = data.get("description", "")
    _require(isinstance(desc, str), f"{source}.description", "must be a string")

    variables = data.get("variables")
    _require(
        isinstance(variables, Mapping) and len(variables) > 0,
        f"{source}.variables",
        "must be a table of name = number of levels, with at least one variable",
    )
    assert isinstance(variables, Mapping)
    for k, v in variables.items():
        _require(
            isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 1000,
            f"{source}.variables.{k}",
            f"must be an integer number of levels in 1..1000, got {v!r}",
        )
    try:
        space = StateSpace.from_mapping(dict(variables))
    except ValidationError as e:
        raise ParseError(f"{source}.{e.field}", e.message) from None

    actions = data.get("actions")
    _require(
        isinstance(actions, list) and len(actions) > 0 and all(isinstance(a, str) for a in actions),
        f"{source}.actions",
        "must be a non-empty list of action names",
    )
    assert isinstance(actions, list)
    try:
        action_space = ActionSpace(tuple(actions))
    except ValidationError as e:
        raise ParseError(f"{source}.actions", e.message) from None

    raw_values = data.get("values", [])
    if isinstance(raw_values, str):
        raw_values = [{"expression": raw_values}]
    _require(
        isinstance(raw_values, list),
        f"{source}.values",
        "must be an expression or a list of [[values]] tables",
    )
    functions: list[ValueFunction] = []
    weights: list[float] = []
    for i, item in enumerate(raw_values):
        where = f"{source}.values[{i}]"
        _require(isinstance(item, Mapping), where, "must be a table with 'expression' or 'table'")
        bad = set(item) - _VALUE_KEYS
        _require(
            not bad,
            f"{where}.{sorted(bad)[0] if bad else ''}",
            f"unknown key (allowed: {', '.join(sorted(_VALUE_KEYS))})",
        )
        has_e, has_t = "expression" in item, "table" in item
        _require(has_e != has_t, where, "needs exactly one of 'expression' or 'table'")
        try:
            if has_e:
                _require(
                    isinstance(item["expression"], str), f"{where}.expression", "must be a string"
                )
                functions.append(
                    ValueFunction.from_expression(space, item["expression"], f"{where}.expression")
                )
            else:
                tbl = item["table"]
                _require(
                    isinstance(tbl, list)
                    and all(isinstance(x, int | float) and not isinstance(x, bool) for x in tbl),
                    f"{where}.table",
                    f"must be a list of {space.n_states} numbers",
                )
                functions.append(
                    ValueFunction.from_array(space, np.asarray(tbl, dtype=float), f"table {i}")
                )
        except ParseError:
            raise
        except ValidationError as e:
            raise ParseError(f"{where}.{e.field}", e.message) from None
        w = item.get("weight", 1.0)
        _require(
            isinstance(w, int | float) and not isinstance(w, bool) and np.isfinite(w) and w >= 0,
            f"{where}.weight",
            f"must be a number >= 0, got {w!r}",
        )
        weights.append(float(w))
    if functions:
        _require(sum(weights) > 0, f"{source}.values", "weights must not all be zero")
    return Scenario(name, space, action_space, tuple(functions), tuple(weights), desc)
