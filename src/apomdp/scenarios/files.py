"""Scenario files: a scenario from a mapping (a TOML file's content), and loading one by name
or path (see docs/scenarios.md for the format)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from apomdp.errors import ParseError, ValidationError, did_you_mean
from apomdp.formats.toml_file import parse_toml, read_toml_text
from apomdp.problem.spaces import ActionSpace, StateSpace
from apomdp.problem.values import MAX_VALUE_FUNCTIONS, ValueFunction
from apomdp.scenarios.catalog import BUILTIN, builtin
from apomdp.scenarios.scenario import Scenario
from apomdp.text import MAX_NAME, MAX_TEXT, check_text

#: Most flat states a scenario file may declare (the product of its variables' levels; the
#: largest built-in has 243): one action's dense model then fits in 2 GiB. What a run or a
#: session of the scenario needs beyond that depends on its solver, users and sensor, and is
#: checked against their memory budgets (:mod:`apomdp.experiments.budget`,
#: ``--max-session-bytes``) before anything is built.
MAX_SCENARIO_STATES = 2**14
#: Most actions a scenario file may declare (the largest built-in has 8).
MAX_SCENARIO_ACTIONS = 1_000
#: Most levels of one variable in a scenario file.
MAX_LEVELS = 1_000


_TOP_KEYS = {"name", "description", "variables", "actions", "values", "parents", "effects"}
_VALUE_KEYS = {"expression", "table", "weight"}


def _shown(value: object) -> str:
    """A value from the file as messages quote it (at most 40 characters)."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _require(cond: bool, field: str, message: str) -> None:
    if not cond:
        raise ParseError(field, message)


def _text(value: object, field: str, max_chars: int, multiline: bool = False) -> None:
    """A name or a text the scenario stores (:func:`~apomdp.text.check_text`)."""
    try:
        check_text(value, field, max_chars, multiline=multiline)
    except ValidationError as e:
        raise ParseError(e.field, e.message) from None


def _weight_ok(w: object) -> bool:
    """Whether ``w`` is a finite number >= 0 (an integer too large for a float is not)."""
    if not isinstance(w, int | float) or isinstance(w, bool):
        return False
    try:
        return math.isfinite(float(w)) and w >= 0
    except OverflowError:
        return False


def scenario_from_mapping(data: Mapping[str, Any], source: str = "scenario") -> Scenario:
    """Build a scenario from a mapping (the parsed TOML content).

    Sizes are checked before anything is built: at most :data:`MAX_SCENARIO_STATES` flat
    states and :data:`MAX_SCENARIO_ACTIONS` actions.

    The format (``docs/scenarios.md`` describes it in full)::

        name = "my-robot"                       # optional
        description = "..."                     # optional
        actions = ["ask_question", "joke"]      # action names, in index order

        [variables]                             # in order; the first varies slowest
        satisfaction = 3                        # a number of levels (1..3)
        distance = ["near", "ok", "far"]        # or its levels' labels (levels 1, 2, 3)

        [[values]]                              # optional; omit for a random V(s) per trial
        expression = '10*(distance == "ok") + 3*satisfaction'   # apomdp.problem.expressions
        weight = 1.0                            # optional, default 1

        [[values]]                              # a second function: MSVR combines them
        table = [1, 2, 3, 4, 5, 6, 7, 8, 9]     # or one number per state, in index order

        [parents]                               # optional, for a factored model (--factored):
        satisfaction = ["satisfaction", "distance"]  # next satisfaction depends on both; others
                                                # depend on themselves only

        [effects]                               # optional: what each action may change
        joke = ["mood"]                         # joke changes mood only; an action left out
        wait = []                               # may change every variable, [] none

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
    _text(name, f"{source}.name", MAX_NAME)
    desc = data.get("description", "")
    _require(isinstance(desc, str), f"{source}.description", "must be a string")
    _text(desc, f"{source}.description", MAX_TEXT, multiline=True)

    variables = data.get("variables")
    _require(
        isinstance(variables, Mapping) and len(variables) > 0,
        f"{source}.variables",
        "must be a table of name = number of levels (or list of level labels), with at least "
        "one variable",
    )
    assert isinstance(variables, Mapping)
    n_states = 1
    for k, v in variables.items():
        where = f"{source}.variables.{k}"
        if isinstance(v, list):
            _require(
                1 <= len(v) <= MAX_LEVELS,
                where,
                f"must list 1..{MAX_LEVELS} level labels, got {len(v):,}",
            )
            for j, x in enumerate(v):
                _require(
                    isinstance(x, str),
                    f"{where}[{j}]",
                    f"must be a level label (a string), got {_shown(x)}",
                )
            n = len(v)
        else:
            _require(
                isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= MAX_LEVELS,
                where,
                f"must be an integer number of levels in 1..{MAX_LEVELS} or a list of level "
                f"labels, got {_shown(v)}",
            )
            n = v
        n_states *= n
        _require(
            n_states <= MAX_SCENARIO_STATES,
            f"{source}.variables",
            f"the levels multiply to more than {MAX_SCENARIO_STATES:,} states (at {k!r}); a "
            f"scenario file may have at most {MAX_SCENARIO_STATES:,}",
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
    _require(
        len(actions) <= MAX_SCENARIO_ACTIONS,
        f"{source}.actions",
        f"{len(actions):,} actions; a scenario file may have at most {MAX_SCENARIO_ACTIONS:,}",
    )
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
    _require(
        len(raw_values) <= MAX_VALUE_FUNCTIONS,
        f"{source}.values",
        f"at most {MAX_VALUE_FUNCTIONS} value functions, got {len(raw_values):,}",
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
                try:
                    fn = ValueFunction.from_expression(
                        space, item["expression"], f"{where}.expression"
                    )
                except ParseError:
                    raise
                except ValidationError as e:  # names the field already (a division by zero)
                    raise ParseError(e.field, e.message) from None
                functions.append(fn)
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
        _require(_weight_ok(w), f"{where}.weight", f"must be a number >= 0, got {w!r}")
        weights.append(float(w))
    if functions:
        _require(sum(weights) > 0, f"{source}.values", "weights must not all be zero")
    parents = None
    raw_parents = data.get("parents")
    if raw_parents is not None:
        _require(
            isinstance(raw_parents, Mapping),
            f"{source}.parents",
            "must be a table of variable = [parent variables]",
        )
        assert isinstance(raw_parents, Mapping)
        found: dict[str, tuple[int, ...]] = {}
        for var, plist in raw_parents.items():
            where = f"{source}.parents.{var}"
            _require(var in space.variables, where, f"unknown variable {var!r}")
            _require(
                isinstance(plist, list) and all(isinstance(x, str) for x in plist),
                where,
                "must be a list of variable names",
            )
            for x in plist:
                _require(x in space.variables, where, f"unknown parent variable {x!r}")
            found[var] = tuple(space.variable_index(x) for x in plist)
        parents = tuple(found.get(v, (i,)) for i, v in enumerate(space.variables))
    effects = _effects_from(data.get("effects"), space, action_space, source)
    return Scenario(
        name,
        space,
        action_space,
        tuple(functions),
        tuple(weights),
        desc,
        parents=parents,
        effects=effects,
    )


def _effects_from(
    raw: Any, space: StateSpace, actions: ActionSpace, source: str
) -> tuple[tuple[int, ...], ...] | None:
    """The ``[effects]`` table as variable indices per action (``None`` when absent)."""
    if raw is None:
        return None
    _require(
        isinstance(raw, Mapping),
        f"{source}.effects",
        "must be a table of action = [variables it may change]",
    )
    assert isinstance(raw, Mapping)
    found: dict[str, tuple[int, ...]] = {}
    for act, vlist in raw.items():
        where = f"{source}.effects.{act}"
        _require(
            act in actions.names,
            where,
            f"unknown action {act!r} ({did_you_mean(act, actions.names)}actions: "
            f"{', '.join(actions.names)})",
        )
        _require(
            isinstance(vlist, list) and all(isinstance(x, str) for x in vlist),
            where,
            f"must be a list of variable names, got {_shown(vlist)}",
        )
        for x in vlist:
            _require(
                x in space.variables,
                where,
                f"unknown variable {x!r} ({did_you_mean(x, space.variables)}variables: "
                f"{', '.join(space.variables)})",
            )
        found[act] = tuple(space.variable_index(x) for x in vlist)
    every = tuple(range(space.n_variables))
    return tuple(found.get(a, every) for a in actions.names)


def load_scenario(spec: str) -> Scenario:
    """A built-in scenario by name, or a scenario file (``.toml``, see
    :func:`scenario_from_mapping`) by path.

    Raises
    ------
    ValidationError
        For an unknown name or an unreadable file; :class:`~apomdp.errors.ParseError` for
        invalid TOML or content (naming the file and the field).
    """
    if spec in BUILTIN:
        return builtin(spec)
    path = Path(spec)
    if path.suffix.lower() != ".toml":
        return builtin(spec)  # raises the "unknown scenario" message
    text = read_toml_text(path, "scenario")
    return scenario_from_mapping(parse_toml(text, spec), source=path.name)
