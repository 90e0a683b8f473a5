"""Scenarios: the state and action spaces of an interaction plus its value functions.

The built-ins follow the paper's Sec. 4.1: five user/robot/world variables with three levels each
(S1-S5) and eight robot actions (A1-A8).

- ``reduced``: satisfaction and volume (S1, S2), actions ask_question, volume_up, volume_down; a
  random ``V(s)`` per trial (the paper's Table 1 and Figs. 3-6).
- ``full``: S1-S5 and A1-A8 (243 states, 8 actions); random ``V(s)`` per trial (Fig. 7).
- ``real``: S1-S3 and A1-A5 with ``V(s) = 10 * satisfaction`` (the real-user trials, Fig. 8).

Standard exploration benchmarks are scenarios too (:func:`riverswim`, :func:`sixarms`,
:func:`chain`). They are MDPs with a known reward ``R(s, a)`` and fixed, unknown dynamics
``T``: the agent is given ``R`` and learns ``T``; evaluation uses the true expected reward per
step, and the oracle plans on the true ``T``.

User-defined scenarios come from a mapping (the content of a TOML file, see
:func:`scenario_from_mapping`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ParseError, ValidationError, did_you_mean
from apomdp.formats.toml_file import parse_toml, read_toml_text
from apomdp.problem.spaces import ActionSpace, StateSpace
from apomdp.problem.transitions import check_stochastic
from apomdp.problem.values import ValueFunction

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
    rewards
        For a benchmark MDP: the known expected reward ``R[s, a]`` (then ``values`` must be
        empty and ``dynamics`` given).
    dynamics
        For a benchmark MDP: the fixed true dynamics ``T[a, s, s']`` of its simulated user.
    start
        Start-state distribution (``None``: uniform, the paper's).
    parents
        For a factored model: the parent variable indices of every variable (``None``: each
        variable depends on itself only).
    effects
        For every action, the indices of the variables it may change (``None``: every action
        may change every variable). Structured population users
        (:class:`~apomdp.simulation.population.PopulationUsers`) keep every other variable at
        its level.
    """

    name: str
    space: StateSpace
    actions: ActionSpace
    values: tuple[ValueFunction, ...] = ()
    weights: tuple[float, ...] = ()
    description: str = ""
    rewards: FloatArray | None = None
    dynamics: FloatArray | None = None
    start: FloatArray | None = None
    parents: tuple[tuple[int, ...], ...] | None = None
    effects: tuple[tuple[int, ...], ...] | None = None

    def __post_init__(self) -> None:
        s, a = self.space.n_states, self.actions.n_actions
        if (self.rewards is None) != (self.dynamics is None):
            raise ValidationError("rewards", "a benchmark MDP needs both rewards and dynamics")
        if self.rewards is not None:
            r = np.array(self.rewards, dtype=np.float64)
            if r.shape != (s, a) or not np.all(np.isfinite(r)):
                raise ValidationError("rewards", f"must be a finite array of shape {(s, a)}")
            if self.values:
                raise ValidationError("values", "a benchmark MDP has rewards, not value functions")
            t = np.array(self.dynamics, dtype=np.float64)
            if t.shape != (a, s, s):
                raise ValidationError("dynamics", f"must have shape {(a, s, s)}, got {t.shape}")
            check_stochastic(t, "dynamics")
            for arr in (r, t):
                arr.setflags(write=False)
            object.__setattr__(self, "rewards", r)
            object.__setattr__(self, "dynamics", t)
        if self.start is not None:
            p = np.array(self.start, dtype=np.float64)
            if p.shape != (s,):
                raise ValidationError("start", f"must have {s} probabilities")
            check_stochastic(p, "start")
            p.setflags(write=False)
            object.__setattr__(self, "start", p)
        if self.parents is not None:
            n = self.space.n_variables
            if len(self.parents) != n or any(
                not 0 <= int(q) < n for ps in self.parents for q in ps
            ):
                raise ValidationError("parents", f"need parent indices in 0..{n - 1} per variable")
            object.__setattr__(
                self, "parents", tuple(tuple(sorted({int(q) for q in ps})) for ps in self.parents)
            )
        if self.effects is not None:
            object.__setattr__(self, "effects", check_effects(self.effects, self.space, a))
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
        return not self.values and self.rewards is None

    @property
    def is_mdp(self) -> bool:
        """True for a benchmark MDP (known ``R(s, a)``, fixed dynamics)."""
        return self.rewards is not None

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


def check_effects(effects: Any, space: StateSpace, n_actions: int) -> tuple[tuple[int, ...], ...]:
    """``effects`` as sorted, deduplicated variable indices per action.

    Parameters
    ----------
    effects
        One sequence of variable indices per action.
    space
        The state space (its variables are the valid indices).
    n_actions
        Number of actions.

    Raises
    ------
    ValidationError
        ``effects`` (one line) for a wrong number of entries or an index out of range.
    """
    n = space.n_variables
    try:
        entries = [list(e) for e in effects]
    except TypeError:
        raise ValidationError(
            "effects", "must be one list of variable indices per action"
        ) from None
    if len(entries) != n_actions:
        raise ValidationError(
            "effects", f"need one entry per action ({n_actions}), got {len(entries)}"
        )
    out = []
    for a, e in enumerate(entries):
        for q in e:
            if isinstance(q, bool) or not isinstance(q, int | np.integer) or not 0 <= q < n:
                raise ValidationError(
                    "effects", f"action {a}: variable indices must be in 0..{n - 1}, got {q!r}"
                )
        out.append(tuple(sorted({int(q) for q in e})))
    return tuple(out)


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


#: What each of the paper's actions may change in the ``full`` scenario (:data:`PAPER_ACTIONS`
#: -> variable names of :data:`PAPER_VARIABLES`): every action but ``do_nothing`` may change the
#: user's satisfaction, and the one variable it physically acts on; no action changes the time of
#: day.
FULL_EFFECTS = {
    "ask_question": ("satisfaction",),
    "move_forward": ("satisfaction", "distance"),
    "move_back": ("satisfaction", "distance"),
    "volume_up": ("satisfaction", "volume"),
    "volume_down": ("satisfaction", "volume"),
    "give_food": ("satisfaction", "health"),
    "give_candy": ("satisfaction", "health"),
    "do_nothing": (),
}


def full() -> Scenario:
    """S1-S5, A1-A8 (243 states, 8 actions), random ``V(s)`` per trial.

    Its ``effects`` are :data:`FULL_EFFECTS` (they structure population users only; no
    learner reads them, so the paper's users and results are unchanged).
    """
    space = _paper_space(5)
    effects = tuple(tuple(space.variable_index(v) for v in FULL_EFFECTS[a]) for a in PAPER_ACTIONS)
    return Scenario(
        "full",
        space,
        ActionSpace(PAPER_ACTIONS),
        description="paper Sec. 4.1, Fig. 7",
        effects=effects,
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


def riverswim() -> Scenario:
    """RiverSwim (Strehl & Littman 2008), as parameterised by Osband, Russo & Van Roy (2013).

    Six states in a row (the agent starts at the left end), two actions. *left* swims with
    the current and always moves one state left (staying at the left end). *right* swims
    against it: from an inner state it moves right with probability 0.35, stays with 0.6 and
    drifts left with 0.05; at the left end it moves right with 0.6 and stays with 0.4; at the
    right end it stays with 0.6 and drifts left with 0.4. Rewards: ``R(s_1, left) = 5/1000``
    and ``R(s_6, right) = 1``, zero elsewhere. (Strehl & Littman's own numbers are 0.3 / 0.6 /
    0.1, 0.7 / 0.3 at the ends, rewards 5 and 10,000 and a start in ``s_1`` or ``s_2``; the
    normalised variant above is the one used by the posterior-sampling literature.)
    """
    n = 6
    t = np.zeros((2, n, n))
    for s in range(n):
        t[0, s, max(s - 1, 0)] = 1.0
    t[1, 0, 0], t[1, 0, 1] = 0.4, 0.6
    for s in range(1, n - 1):
        t[1, s, s - 1], t[1, s, s], t[1, s, s + 1] = 0.05, 0.6, 0.35
    t[1, n - 1, n - 2], t[1, n - 1, n - 1] = 0.4, 0.6
    r = np.zeros((n, 2))
    r[0, 0] = 5.0 / 1000.0
    r[n - 1, 1] = 1.0
    return Scenario(
        "riverswim",
        StateSpace(("position",), (n,)),
        ActionSpace(("left", "right")),
        description="RiverSwim (Strehl & Littman 2008; Osband et al. 2013 parameters)",
        rewards=r,
        dynamics=t,
        start=np.eye(n)[0],
    )


#: SixArms: probability of entering room ``i`` from the hub with arm ``i``, and the reward in it.
SIXARMS_ENTRY = (1.0, 0.15, 0.10, 0.05, 0.03, 0.01)
SIXARMS_REWARD = (50.0, 133.0, 300.0, 800.0, 1660.0, 6000.0)


def sixarms() -> Scenario:
    """SixArms (Strehl & Littman 2008): a hub and six rooms, six actions.

    From the hub (the start), arm ``i`` enters room ``i`` with probability
    ``p = (1, 0.15, 0.10, 0.05, 0.03, 0.01)[i]`` and otherwise stays in the hub (reward 0).
    In room ``i >= 2`` arm ``i`` keeps the agent there with reward
    ``(133, 300, 800, 1660, 6000)[i - 2]`` and every other arm returns it to the hub (reward
    0); room 1 keeps the agent with reward 50 under every arm but the fifth, which returns it
    to the hub. The rich rooms are the hardest to enter.
    """
    n, arms = 7, 6
    t = np.zeros((arms, n, n))
    r = np.zeros((n, arms))
    for i, p in enumerate(SIXARMS_ENTRY):
        t[i, 0, i + 1] += p
        t[i, 0, 0] += 1.0 - p
    for a in range(arms):
        if a == 4:
            t[a, 1, 0] = 1.0
        else:
            t[a, 1, 1] = 1.0
            r[1, a] = SIXARMS_REWARD[0]
        for room in range(2, n):
            if a == room - 1:
                t[a, room, room] = 1.0
                r[room, a] = SIXARMS_REWARD[room - 1]
            else:
                t[a, room, 0] = 1.0
    return Scenario(
        "sixarms",
        StateSpace(("room",), (n,)),
        ActionSpace(tuple(f"arm{i + 1}" for i in range(arms))),
        description="SixArms (Strehl & Littman 2008)",
        rewards=r,
        dynamics=t,
        start=np.eye(n)[0],
    )


def chain(slip: float = 0.2) -> Scenario:
    """Chain (Dearden, Friedman & Russell 1998): five states, actions *a* and *b*.

    *a* moves one state forward with reward 0, and at the last state stays there with reward
    10; *b* returns to the first state with reward 2. With probability ``slip`` (0.2) the
    agent slips and the other action happens (with its reward). The agent starts in the
    first state. The rewards given to the agent are the expected ones:
    ``R(s, a) = 0.8 r(s, a) + 0.2 r(s, b)`` and vice versa.
    """
    n = 5
    t = np.zeros((2, n, n))
    reward_a = np.array([0.0, 0.0, 0.0, 0.0, 10.0])
    reward_b = np.full(n, 2.0)
    forward = np.minimum(np.arange(n) + 1, n - 1)
    effect = np.zeros((2, n, n))
    effect[0, np.arange(n), forward] = 1.0
    effect[1, :, 0] = 1.0
    t[0] = (1 - slip) * effect[0] + slip * effect[1]
    t[1] = (1 - slip) * effect[1] + slip * effect[0]
    r = np.stack(
        [(1 - slip) * reward_a + slip * reward_b, (1 - slip) * reward_b + slip * reward_a],
        axis=1,
    )
    return Scenario(
        "chain",
        StateSpace(("position",), (n,)),
        ActionSpace(("a", "b")),
        description="Chain (Dearden, Friedman & Russell 1998), slip 0.2",
        rewards=r,
        dynamics=t,
        start=np.eye(n)[0],
    )


BUILTIN = {
    "reduced": reduced,
    "full": full,
    "real": real,
    "riverswim": riverswim,
    "sixarms": sixarms,
    "chain": chain,
}


def builtin(name: str) -> Scenario:
    """A built-in scenario by name."""
    try:
        return BUILTIN[name]()
    except KeyError:
        raise ValidationError(
            "scenario",
            f"unknown scenario {name!r} (built-in: {', '.join(BUILTIN)}, or a .toml file)",
        ) from None


_TOP_KEYS = {"name", "description", "variables", "actions", "values", "parents", "effects"}
_VALUE_KEYS = {"expression", "table", "weight"}


def _shown(value: object) -> str:
    """A value from the file as messages quote it (at most 40 characters)."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _require(cond: bool, field: str, message: str) -> None:
    if not cond:
        raise ParseError(field, message)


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
    desc = data.get("description", "")
    _require(isinstance(desc, str), f"{source}.description", "must be a string")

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
        _require(
            isinstance(w, int | float) and not isinstance(w, bool) and np.isfinite(w) and w >= 0,
            f"{where}.weight",
            f"must be a number >= 0, got {w!r}",
        )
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
