"""The session service: one αPOMDP model per user, persisted, re-planned in the background.

This is the domain layer of the robot side; it knows nothing about HTTP. A robot reports the
user's observed state (a tuple of 1-based levels) and gets the next action:

1. the transition ``(previous state, previous action, this state)`` is integrated into the
   counts and the rewards are refreshed;
2. every ``t_c`` integrated samples (:meth:`AlphaPOMDPAgent.replan_due`) the POMDP is re-solved:
   with ``replan="sync"`` before answering (exactly reproducible), with ``"background"`` on a
   worker thread while the current policy keeps answering; the new policy is swapped in
   atomically (:meth:`~AlphaPOMDPAgent.install`) between two steps;
3. the action for this state is selected, and the step is committed to the store *before* the
   reply.

Background re-planning runs at most one solve per session at a time and coalesces: a re-plan
that becomes due while one is running is done once afterwards, from the newest snapshot.
Every installed plan is logged as "snapshot after step ``k``, installed after step ``j``", so
that :meth:`SessionService.restore` replays the step log through a fresh agent, re-plans at
the same snapshots and installs at the same points: a restored session has the same counts,
the same policy and gives the same next action.

Value functions: a session's ``V(s)`` are the scenario's, or ``values`` when given. When the
scenario has none (``reduced``, ``full``) and none are given, they are drawn like the
simulator's (:func:`~apomdp.simulation.episode.draw_values`: integers 1..100, MSVR three
functions with weights ``rand(3)`` normalised) from
``Generator(PCG64(SeedSequence(seed, spawn_key)))``; a missing ``seed`` is drawn at random
and recorded in the configuration. The effective functions are stored with the session, so a
restart never re-draws them.

Rewards: any registry reward except the oracle (the service has no true model), with its knobs
in ``params`` (:data:`apomdp.config.registry.PARAMS`); the tuned defaults
(:data:`~apomdp.config.registry.TUNED_DEFAULTS`) of knobs left out are written into the stored
configuration (:func:`pin_defaults`), so a restart keeps them even if they are re-tuned.
Learning: the paper's counts, or forgetting (``forgetting``, ``forgetting_mode``), a sliding
``window`` or a ``factored`` model (:class:`~apomdp.core.learning.Learning`); the replay
records the logged transitions one step at a time, as the live session did, so decayed counts
and the window's contents are rebuilt exactly.

Randomness: a session's seed sequence is ``SeedSequence(seed, spawn_key)``. Random value
functions are drawn from it; strategies that draw at random (``psrl``, ``egreedy``) draw from
its child ``spawn_key + (0,)`` — the stream trial ``i`` of ``apomdp simulate --seed seed``
uses when ``spawn_key = [i]``. A missing ``seed`` is drawn and recorded when anything needs
it. Every draw happens in a step or in a re-plan, so the replay of the step log redraws the
same numbers and a restored session continues the same random streams.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import os
import secrets
import threading
import time
import uuid
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.agent import AlphaPOMDPAgent, Planner, PlanResult
from apomdp.agent.schedule import ReplanSchedule
from apomdp.config import registry
from apomdp.core.exploration import BatchRandom, ModelShaping
from apomdp.core.factored import FactoredCounts
from apomdp.core.learning import (
    DEFAULT_PRIOR,
    FORGETTING_MODES,
    Learning,
    TransitionCounts,
    TransitionLearner,
)
from apomdp.core.rewards import RewardFamily, RewardScheme, StateValueFamily
from apomdp.core.values import ValueFunction, state_ranks
from apomdp.errors import ApomdpError, ValidationError
from apomdp.server.store import PlanRow, StepRow, Store, StoredSession, StoreError
from apomdp.simulation.episode import draw_values, strategy_generator
from apomdp.simulation.scenarios import BUILTIN, Scenario, builtin, scenario_from_mapping

FloatArray = NDArray[np.float64]

logger = logging.getLogger(__name__)

#: Re-planning modes.
REPLAN_MODES = ("background", "sync")
#: Largest state space a session may use (the paper's biggest has 243 states).
DEFAULT_MAX_STATES = 20_000
#: Most sessions one service keeps.
DEFAULT_MAX_SESSIONS = 10_000
#: Seeds are integers in ``0..MAX_SEED``.
MAX_SEED = 2**63 - 1
#: Largest magnitude of a value ``V(s)`` (keeps rewards and solves far from overflow).
MAX_VALUE = 1e9
#: Upper bound of ``info_weight`` and ``prior`` (as on the command line).
MAX_PARAMETER = 1e6
#: Default discount when the configuration leaves it out (the paper's).
DEFAULT_DISCOUNT = 0.95
#: Rewards a session may use: every registered one but those needing the true dynamics.
SESSION_REWARDS = tuple(r for r in registry.REWARDS if r != "oracle")
#: Longest ``spawn_key``.
MAX_SPAWN_KEY = 8

_CONFIG_KEYS = (
    "scenario",
    "reward",
    "solver",
    "replan_every",
    "values",
    "replan",
    "seed",
    "info_weight",
    "discount",
    "prior",
    "params",
    "forgetting",
    "forgetting_mode",
    "window",
    "factored",
    "spawn_key",
)


class NotFound(ApomdpError):
    """No such session (HTTP 404).

    Parameters
    ----------
    field
        What was looked up (``"session"``).
    message
        Which one was missing.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")


class Unavailable(ApomdpError):
    """The service is shutting down or a session's storage failed (HTTP 503)."""


class LimitExceeded(ApomdpError):
    """Too many sessions (HTTP 429)."""


# ------------------------------------------------------------------ validation
def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _number(value: Any, name: str) -> float:
    if not _is_number(value) or not math.isfinite(value):
        raise ValidationError(name, f"must be a finite number, got {_short(value)}")
    return float(value)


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
        out = []
        for i, f in enumerate(fns):
            if not isinstance(f, tuple | list) or len(f) == 0:
                raise ValidationError(f"values.functions[{i}]", "must be a list of numbers")
            out.append(tuple(_number(x, f"values.functions[{i}][{j}]") for j, x in enumerate(f)))
        w = self.weights
        if not isinstance(w, tuple | list) or len(w) != len(out):
            raise ValidationError(
                "values.weights", f"must be a list of {len(out)} numbers (one per function)"
            )
        ws = tuple(_number(x, f"values.weights[{i}]") for i, x in enumerate(w))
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


ValuesSpec = str | tuple[float, ...] | ValueTables | None

#: Rewards with an information term weighted by ``info_weight``.
_INFO_REWARDS = ("isvr", "msvr", "isvr-ig")


def _check_params(reward: str, params: Any) -> dict[str, float]:
    """Validated knobs of ``reward``; errors name ``params.<knob>``."""
    if params is None:
        return {}
    if not isinstance(params, Mapping):
        raise ValidationError("params", f"must be an object of numbers, got {_short(params)}")
    for key in params:
        if not isinstance(key, str):
            raise ValidationError("params", f"keys must be strings, got {_short(key)}")
    try:
        return registry.check_params(reward, params)
    except ValidationError as e:
        raise _as_param_error(e) from None


def _as_param_error(e: ValidationError) -> ValidationError:
    """The registry's error with the knob named as the request field ``params.<knob>``."""
    if e.field == "info-weight":
        return ValidationError("info_weight", e.message)
    if e.field == "reward":
        return e
    return ValidationError(f"params.{e.field}", e.message)


@dataclass(frozen=True)
class SessionConfig:
    """The configuration of one session (validated on construction).

    Parameters
    ----------
    scenario
        A built-in scenario name (``"real"``, ``"reduced"``, ``"full"``) or the content of a
        scenario TOML file as a mapping (see
        :func:`~apomdp.simulation.scenarios.scenario_from_mapping`).
    reward
        A name from :data:`SESSION_REWARDS`: the paper's ``"svr"``, ``"isvr"``, ``"msvr"`` or an
        exploration strategy (``"rmax"``, ``"mbie-eb"``, ``"beb"``, ``"psrl"``, ``"isvr-ig"``,
        ``"egreedy"``).
    solver
        A name from :data:`apomdp.config.registry.SOLVERS`.
    replan_every
        ``t_c``: re-plan every that many integrated samples; 0 = never.
    values
        Overrides the scenario's ``V(s)``: a linear expression in the variables, ``S`` numbers,
        or :class:`ValueTables`. ``None`` keeps the scenario's (or draws random ones from
        ``seed`` when the scenario has none).
    replan
        ``"background"`` (replies never wait for a solve) or ``"sync"`` (exact).
    seed
        Root seed (``0..2**63-1``) of the random value functions and of the strategy's random
        stream (see the module notes).
    info_weight, discount, prior
        Model parameters; ``None`` means the paper's default (1 for isvr/msvr, 0.95, 0.001).
    params
        Knobs of the reward (:data:`apomdp.config.registry.PARAMS`, e.g. ``{"beta_v": 10}``
        for ``beb``); missing ones take the tuned defaults.
    forgetting, forgetting_mode, window, factored
        Learner options (:class:`~apomdp.core.learning.Learning`): decay ``lambda`` in
        ``(0, 1]`` (``None``: no forgetting) applied per ``"pair"`` (the default) or
        ``"global"``ly; keep only the last ``window`` steps; one factor per state variable
        (parents from the scenario).
    spawn_key
        Spawn key of the session's seed sequence ``SeedSequence(seed, spawn_key)`` (up to
        :data:`MAX_SPAWN_KEY` integers ``>= 0``); ``[i]`` gives trial ``i``'s streams.
    """

    scenario: str | dict[str, Any]
    reward: str = "isvr"
    solver: str = "qmdp"
    replan_every: int = 1
    values: ValuesSpec = None
    replan: str = "background"
    seed: int | None = None
    info_weight: float | None = None
    discount: float | None = None
    prior: float | None = None
    params: dict[str, float] = field(default_factory=dict)
    forgetting: float | None = None
    forgetting_mode: str | None = None
    window: int | None = None
    factored: bool = False
    spawn_key: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        sc = self.scenario
        if isinstance(sc, str):
            if sc not in BUILTIN:
                raise ValidationError(
                    "scenario",
                    f"unknown scenario {_short(sc)} (built-in: {', '.join(BUILTIN)}, "
                    "or a scenario object)",
                )
        elif isinstance(sc, Mapping):
            try:
                object.__setattr__(self, "scenario", json.loads(json.dumps(dict(sc))))
            except (TypeError, ValueError):
                raise ValidationError("scenario", "must contain JSON data only") from None
        else:
            raise ValidationError("scenario", "must be a scenario name or a scenario object")
        if self.reward == "oracle":
            raise ValidationError(
                "reward",
                "oracle plans on the simulated user's true dynamics, which a session does not "
                f"have (choose from {', '.join(SESSION_REWARDS)})",
            )
        if self.reward not in SESSION_REWARDS:
            raise ValidationError(
                "reward",
                f"unknown reward {_short(self.reward)} (choose from {', '.join(SESSION_REWARDS)})",
            )
        if self.solver not in registry.SOLVERS:
            raise ValidationError(
                "solver",
                f"unknown solver {_short(self.solver)} (choose from {', '.join(registry.SOLVERS)})",
            )
        if not _is_int(self.replan_every) or not 0 <= self.replan_every <= 10**9:
            raise ValidationError(
                "replan_every", f"must be an integer >= 0, got {_short(self.replan_every)}"
            )
        if self.replan not in REPLAN_MODES:
            raise ValidationError(
                "replan", f"must be one of {', '.join(REPLAN_MODES)}, got {_short(self.replan)}"
            )
        if self.seed is not None and (not _is_int(self.seed) or not 0 <= self.seed <= MAX_SEED):
            raise ValidationError(
                "seed", f"must be an integer in 0..2**63-1, got {_short(self.seed)}"
            )
        v: Any = self.values
        if isinstance(v, Mapping):
            v = ValueTables.from_json(v)
            object.__setattr__(self, "values", v)
        if isinstance(v, list):
            v = tuple(v)
            object.__setattr__(self, "values", v)
        if isinstance(v, tuple):
            if len(v) == 0:
                raise ValidationError("values", "must not be an empty list")
            object.__setattr__(
                self, "values", tuple(_number(x, f"values[{i}]") for i, x in enumerate(v))
            )
        elif isinstance(v, str):
            if not v.strip():
                raise ValidationError("values", "must not be an empty expression")
        elif v is not None and not isinstance(v, ValueTables):
            raise ValidationError(
                "values",
                "must be an expression, a list of numbers or {functions, weights}",
            )
        if self.info_weight is not None:
            w = _number(self.info_weight, "info_weight")
            if not 0 <= w <= MAX_PARAMETER:
                raise ValidationError("info_weight", f"must be in [0, 1e6], got {w}")
            if self.reward == "svr" and w != 0:
                raise ValidationError("info_weight", "svr has no information term; use isvr")
            if self.reward not in ("svr", *_INFO_REWARDS):
                raise ValidationError(
                    "info_weight", f"{self.reward} has no information term (use params)"
                )
            object.__setattr__(self, "info_weight", w)
        if self.discount is not None:
            d = _number(self.discount, "discount")
            if not 0.0 <= d < 1.0:
                raise ValidationError("discount", f"must be in [0, 1), got {d}")
            object.__setattr__(self, "discount", d)
        if self.prior is not None:
            p = _number(self.prior, "prior")
            if not 0 < p <= MAX_PARAMETER:
                raise ValidationError("prior", f"must be in (0, 1e6], got {p}")
            object.__setattr__(self, "prior", p)
        object.__setattr__(self, "params", _check_params(self.reward, self.params))
        self._check_learning()
        key = () if self.spawn_key is None else self.spawn_key
        if not isinstance(key, tuple | list) or len(key) > MAX_SPAWN_KEY:
            raise ValidationError(
                "spawn_key", f"must be a list of at most {MAX_SPAWN_KEY} integers >= 0"
            )
        for i, k in enumerate(key):
            if not _is_int(k) or not 0 <= k <= MAX_SEED:
                raise ValidationError(
                    f"spawn_key[{i}]", f"must be an integer in 0..2**63-1, got {_short(k)}"
                )
        object.__setattr__(self, "spawn_key", tuple(key))
        self.family()  # knobs that contradict each other

    def _check_learning(self) -> None:
        f = self.forgetting
        if f is not None:
            x = _number(f, "forgetting")
            if not 0.0 < x <= 1.0:
                raise ValidationError("forgetting", f"must be in (0, 1], got {_short(f)}")
            object.__setattr__(self, "forgetting", x)
        mode = self.forgetting_mode
        if mode is not None:
            if mode not in FORGETTING_MODES:
                raise ValidationError(
                    "forgetting_mode",
                    f"must be one of {', '.join(FORGETTING_MODES)}, got {_short(mode)}",
                )
            if self.forgetting is None or self.forgetting == 1.0:
                raise ValidationError("forgetting_mode", "only applies with forgetting < 1")
        w = self.window
        if w is not None and (not _is_int(w) or not 1 <= w <= 10**9):
            raise ValidationError("window", f"must be an integer >= 1, got {_short(w)}")
        if not isinstance(self.factored, bool):
            raise ValidationError("factored", f"must be true or false, got {_short(self.factored)}")
        self.learning()

    def family(self) -> RewardFamily:
        """The reward family with its knobs (converted with the session's discount).

        Raises
        ------
        ValidationError
            Naming the knob as ``params.<name>`` (or ``info_weight``).
        """
        discount = DEFAULT_DISCOUNT if self.discount is None else self.discount
        try:
            return registry.reward_family(self.reward, self.info_weight, self.params, discount)
        except ValidationError as e:
            raise _as_param_error(e) from None

    def learning(self) -> Learning:
        """The learner options (:func:`resolve` adds the scenario's parents when factored)."""
        return Learning(
            prior=DEFAULT_PRIOR if self.prior is None else self.prior,
            forgetting=1.0 if self.forgetting is None else self.forgetting,
            forgetting_mode=self.forgetting_mode or "pair",
            window=self.window,
            factored=self.factored,
        )

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> SessionConfig:
        """From a JSON object; unknown keys are rejected, naming the first one."""
        if not isinstance(data, Mapping):
            raise ValidationError("body", "must be a JSON object")
        extra = sorted(set(data) - set(_CONFIG_KEYS))
        if extra:
            raise ValidationError(
                str(extra[0]), f"unknown field (allowed: {', '.join(_CONFIG_KEYS)})"
            )
        if "scenario" not in data:
            raise ValidationError("scenario", "required field missing")
        return cls(**dict(data))

    def to_json(self) -> dict[str, Any]:
        """The JSON form (what :meth:`from_mapping` reads back)."""
        out: dict[str, Any] = {k: getattr(self, k) for k in _CONFIG_KEYS}
        v = self.values
        out["values"] = (
            v.to_json() if isinstance(v, ValueTables) else (list(v) if isinstance(v, tuple) else v)
        )
        out["params"] = dict(self.params)
        out["spawn_key"] = list(self.spawn_key)
        return out


@dataclass(frozen=True, eq=False)
class SessionSetup:
    """The library objects a configuration resolves to.

    Attributes
    ----------
    scenario, family, planner, schedule, tables
        Spaces, reward family, solver, ``t_c`` and the effective value functions.
    learning
        The learner options (prior included; a factored model has the scenario's parents).
    discount
        ``gamma``.
    random
        Whether the strategy draws at random (an action rule or a sampled planning model).
    seeds
        The session's seed sequence ``SeedSequence(seed, spawn_key)`` (``None`` without seed).
    """

    scenario: Scenario
    family: RewardFamily
    planner: Planner
    schedule: ReplanSchedule
    tables: ValueTables
    learning: Learning = field(default_factory=Learning)
    discount: float = DEFAULT_DISCOUNT
    random: bool = False
    seeds: np.random.SeedSequence | None = None

    def scheme(self) -> RewardScheme:
        """The reward scheme on the effective value functions."""
        return self.family.build(*self.tables.arrays())

    def strategy_rng(self) -> list[np.random.Generator] | None:
        """The strategy's random stream (child ``spawn_key + (0,)``), if it draws at random."""
        if not self.random:
            return None
        assert self.seeds is not None
        return [strategy_generator(self.seeds)]

    def reward_params(self) -> dict[str, Any]:
        """The effective knobs of the reward (defaults and derived values included)."""
        out = dict(self.family.params())
        if isinstance(self.family, StateValueFamily) and self.family.name != "svr":
            out["info_weight"] = self.family.info_weight
        return out

    def learning_options(self) -> dict[str, Any]:
        """The effective learner options as plain data."""
        lr = self.learning
        return {
            "prior": lr.prior,
            "forgetting": lr.forgetting,
            "forgetting_mode": lr.forgetting_mode,
            "window": lr.window,
            "factored": lr.factored,
        }


def _random_draws(family: RewardFamily, n_states: int) -> tuple[bool, bool]:
    """Whether the family's strategy draws random numbers when acting, and when planning."""
    scheme = family.build(np.zeros((1, n_states)), np.ones(1))
    plans = isinstance(scheme, ModelShaping) and bool(scheme.stochastic)
    return family.action_rule() is not None, plans


def pin_defaults(config: SessionConfig) -> SessionConfig:
    """``config`` with the tuned default of every knob it leaves out written into ``params``.

    A stored session then keeps its knobs even if a later version re-tunes the defaults. A
    default is only pinned where it gives the same reward family (``isvr-ig`` given an
    ``info_weight`` keeps it).
    """
    family = config.family()
    params = dict(config.params)
    for key, value in registry.TUNED_DEFAULTS.get(config.reward, {}).items():
        if key in params:
            continue
        try:
            same = replace(config, params={**params, key: value}).family() == family
        except ValidationError:
            same = False
        if same:
            params[key] = value
    return config if params == config.params else replace(config, params=params)


def _needs_seed(config: SessionConfig, sc: Scenario) -> bool:
    """Whether the session draws anything from its seed."""
    if config.values is None and sc.random_values:
        return True
    return any(_random_draws(config.family(), sc.n_states))


def _scenario(config: SessionConfig) -> Scenario:
    if isinstance(config.scenario, str):
        sc = builtin(config.scenario)
    else:
        sc = scenario_from_mapping(config.scenario, source="scenario")
    if sc.is_mdp:
        raise ValidationError(
            "scenario",
            f"{sc.name!r} is a benchmark MDP with a known reward R(s, a); sessions need value "
            "functions V(s) (use it with 'apomdp simulate')",
        )
    return sc


def _seeds(config: SessionConfig) -> np.random.SeedSequence | None:
    if config.seed is None:
        return None
    return np.random.SeedSequence(config.seed, spawn_key=config.spawn_key)


def _resolve_values(config: SessionConfig, sc: Scenario, family: RewardFamily) -> ValueTables:
    n = sc.n_states
    v = config.values
    if v is None:
        if sc.random_values:
            seeds = _seeds(config)
            if seeds is None:
                raise ValidationError("seed", "is required when the values are drawn at random")
            g = np.random.Generator(np.random.PCG64(seeds))
            vals, w = draw_values([g], sc, family.n_functions)
            return ValueTables.from_arrays(vals[0], w[0])
        return ValueTables.from_arrays(sc.value_array(), np.asarray(sc.weights, np.float64))
    if isinstance(v, str):
        fn = ValueFunction.from_expression(sc.space, v, "values")
        return ValueTables.from_arrays(fn.values[None, :], np.ones(1))
    if isinstance(v, tuple):
        if len(v) != n:
            raise ValidationError("values", f"must have {n} numbers (one per state), got {len(v)}")
        return ValueTables((v,), (1.0,))
    for i, f in enumerate(v.functions):
        if len(f) != n:
            raise ValidationError(
                f"values.functions[{i}]", f"must have {n} numbers (one per state), got {len(f)}"
            )
    return v


def resolve(
    config: SessionConfig,
    tables: ValueTables | None = None,
    max_states: int = DEFAULT_MAX_STATES,
) -> SessionSetup:
    """Build the scenario, reward family, planner, schedule and value functions.

    Parameters
    ----------
    config
        The validated configuration.
    tables
        Stored effective value functions (a restore); otherwise they are resolved from
        ``config``.
    max_states
        Refuse scenarios with more states.
    """
    sc = _scenario(config)
    if sc.n_states > max_states:
        raise ValidationError(
            "scenario", f"has {sc.n_states} states; this service allows at most {max_states}"
        )
    family = config.family()
    planner = registry.planner(config.solver)
    schedule = registry.schedule(config.replan_every)
    learning = config.learning()
    if learning.factored and sc.parents is not None:
        learning = replace(learning, parents=sc.parents)
    acts, plans = _random_draws(family, sc.n_states)
    random = acts or plans
    seeds = _seeds(config)
    if random and seeds is None:
        raise ValidationError("seed", f"is required: {config.reward} draws at random")
    if acts and plans and config.replan == "background":
        # Steps and background solves would draw from one stream in a racy order.
        raise ValidationError(
            "replan", f"{config.reward} draws both when acting and when planning; use sync"
        )
    if tables is None:
        tables = _resolve_values(config, sc, family)
    for i, f in enumerate(tables.functions):
        if len(f) != sc.n_states:
            raise ValidationError(f"values.functions[{i}]", f"must have {sc.n_states} numbers")
        if max(abs(x) for x in f) > MAX_VALUE:
            raise ValidationError(f"values.functions[{i}]", "values must be within +-1e9")
    discount = DEFAULT_DISCOUNT if config.discount is None else config.discount
    return SessionSetup(sc, family, planner, schedule, tables, learning, discount, random, seeds)


# --------------------------------------------------------------------- results
@dataclass(frozen=True)
class StepResult:
    """The reply to one step.

    Attributes
    ----------
    action, action_name
        What the robot should do now.
    step
        Number of accepted steps, this one included (1-based).
    policy_version
        Version of the policy that chose the action (1 = the initial one).
    reward
        Model reward ``R(s, a)`` of the action at this state, at the time of acting.
    mean_entropy
        Mean transition entropy ``H(T)`` of the model at the time of acting.
    """

    action: int
    action_name: str
    step: int
    policy_version: int
    reward: float
    mean_entropy: float


@dataclass(frozen=True)
class SessionStatus:
    """What :meth:`SessionService.get` reports about a session."""

    id: str
    created: float
    config: dict[str, Any]
    scenario: str
    variables: dict[str, int]
    actions: tuple[str, ...]
    n_states: int
    steps: int
    samples: int
    mean_entropy: float
    top3_share: float | None
    policy_version: int
    policy_digest: str
    replanning: bool
    last_observation: tuple[int, ...] | None
    last_action: int | None
    replay_mismatches: int
    values: dict[str, Any] = field(repr=False, default_factory=dict)
    reward: str = "isvr"
    reward_params: dict[str, Any] = field(default_factory=dict)
    learning: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class FactorTable:
    """One variable's learned factor of a factored model.

    Attributes
    ----------
    variable
        Its name.
    parents
        The names of the variables its next level depends on.
    counts
        ``N_v[a][c][l]``: action, parent configuration (C order over ``parents``), next level.
    """

    variable: str
    parents: tuple[str, ...]
    counts: tuple[tuple[tuple[float, ...], ...], ...]


@dataclass(frozen=True)
class ModelSnapshot:
    """The learned counts.

    Attributes
    ----------
    n_states, n_actions, prior
        Sizes and the pseudo-count per cell.
    samples
        Transitions integrated.
    cells
        Flat learners: the observed cells ``(action, state, next_state, count)`` of the
        effective counts (after forgetting, inside the window); a count is an ``int`` when
        it is a whole number. Empty for a factored model.
    effective_samples
        Total effective count (equal to ``samples`` without forgetting or a window).
    factors
        A factored model's tables (empty for a flat one).
    """

    n_states: int
    n_actions: int
    prior: float
    samples: int
    cells: tuple[tuple[int, int, int, int | float], ...]
    effective_samples: float = 0.0
    factors: tuple[FactorTable, ...] = ()


# --------------------------------------------------------------------- session
@dataclass(frozen=True)
class _Checkpoint:
    """What a step may change, to undo it: the agent's attributes (a shallow copy), a copy of
    its counts, and the state of its random streams (``None`` if the step cannot draw)."""

    attributes: dict[str, Any]
    counts: TransitionLearner
    rng: tuple[dict[str, Any], list[dict[str, Any]]] | None


def _count(x: float) -> int | float:
    return int(x) if float(x).is_integer() else float(x)


class Session:
    """One user's live model: agent, lock, step log and background planner.

    Built by :class:`SessionService`; every public method is thread-safe.
    """

    def __init__(
        self,
        session_id: str,
        config: SessionConfig,
        setup: SessionSetup,
        created: float,
        store: Store,
        executor: Executor,
    ) -> None:
        self.id = session_id
        self.config = config
        self.setup = setup
        self.created = created
        self.scenario = setup.scenario
        self._store = store
        self._executor = executor
        values, _ = setup.tables.arrays()
        sc = self.scenario
        learning = setup.learning
        learner = (
            None
            if learning.is_default
            else learning.build(sc.n_states, sc.n_actions, None, sc.space)
        )
        self.agent = AlphaPOMDPAgent(
            sc.n_states,
            sc.n_actions,
            setup.scheme(),
            setup.planner,
            setup.schedule,
            discount=setup.discount,
            prior=learning.prior,
            batch=None,
            learner=learner,
            action_rule=setup.family.action_rule(),
            rng=setup.strategy_rng(),
        )
        # In background mode a step draws only for an action rule; a sampled planning model
        # is drawn on the planner thread, and a rollback must not rewind that stream.
        self._step_draws = self.agent.rng is not None and (
            config.replan == "sync" or self.agent.action_rule is not None
        )
        self._top = state_ranks(values.sum(axis=0)[None, :])[0] < 3
        self._lock = threading.Condition(threading.Lock())
        self.steps = 0
        self._top3 = 0
        self._last_state: int | None = None
        self._last_action: int | None = None
        self._last_due = 0
        self._last_snapshot = 0
        self._plans = 0
        self._planning = False
        self._dirty = False
        self.closed = False
        self.replay_mismatches = 0

    @property
    def background(self) -> bool:
        """Whether re-plans run in the background."""
        return self.config.replan == "background"

    # ------------------------------------------------------------------- core
    def _advance(self, state: int) -> tuple[int, float, float, bool]:
        """Integrate the pending transition into ``state``, re-plan (sync), select.

        Returns the action, its reward, the mean entropy and whether a re-plan became due.
        """
        due = False
        if self._last_state is not None and self._last_action is not None:
            self.agent.integrate(
                self._last_state, self._last_action, state, replan=not self.background
            )
            due = self.agent.replan_due()
        action = int(self.agent.select(state))
        reward = float(self.agent.reward_of(state, action))
        entropy = float(self.agent.counts.mean_entropy())
        return action, reward, entropy, due

    def _commit(self, state: int, action: int, due: bool) -> None:
        self.steps += 1
        self._last_state = state
        self._last_action = action
        self._top3 += int(self._top[state])
        if due:
            self._last_due = self.steps

    def _checkpoint(self) -> _Checkpoint:
        """(lock held) Everything a step may change.

        The agent replaces its arrays and models rather than changing them in place, except
        the counts (copied here) and the random streams (their states saved here).
        """
        a = self.agent
        rng: tuple[dict[str, Any], list[dict[str, Any]]] | None = None
        if self._step_draws and isinstance(a.rng, BatchRandom):
            rng = (
                {k: v for k, v in vars(a.rng).items() if k != "generators"},
                [dict(g.bit_generator.state) for g in a.rng.generators],
            )
        return _Checkpoint(dict(vars(a)), a.counts.copy(), rng)

    def _rollback(self, cp: _Checkpoint) -> None:
        """(lock held) Undo everything since :meth:`_checkpoint`."""
        a = self.agent
        state = vars(a)
        for key in [k for k in state if k not in cp.attributes]:
            del state[key]
        # Key by key, never emptied: a background solve may be reading the agent meanwhile.
        state.update(cp.attributes)
        a.counts = cp.counts
        if cp.rng is not None and isinstance(a.rng, BatchRandom):
            vars(a.rng).update(cp.rng[0])
            for g, state in zip(a.rng.generators, cp.rng[1], strict=True):
                g.bit_generator.state = state

    def _check_open(self) -> None:
        if self.closed:
            raise NotFound("session", f"no session {self.id!r}")

    def step(self, observation: Sequence[int]) -> StepResult:
        """Accept the user's observed state (1-based levels) and return the next action.

        Raises
        ------
        ValidationError
            For a malformed observation (nothing is learned or recorded then).
        NotFound
            If the session was deleted meanwhile.
        StoreError
            If the step could not be committed (the model is rolled back, as after any
            failure during the step).
        """
        space = self.scenario.space
        state = space.index(space.validate_state(observation, "observation"))
        with self._lock:
            self._check_open()
            cp = self._checkpoint()
            try:
                action, reward, entropy, due = self._advance(state)
                self._store.append_step(self.id, self.steps + 1, state, action, time.time())
            except BaseException:  # a failed solve or commit leaves no trace in the model
                self._rollback(cp)
                raise
            self._commit(state, action, due)
            if due and self.background:
                self._request_plan()
            return StepResult(
                action,
                self.scenario.actions.name(action),
                self.steps,
                self.agent.policy_version,
                reward,
                entropy,
            )

    # ------------------------------------------------------- background plans
    def _request_plan(self) -> None:
        """(lock held) Start a re-plan now, or once more after the running one."""
        if self._planning:
            self._dirty = True
        else:
            self._start_plan()

    def _start_plan(self) -> None:
        """(lock held) Snapshot after the current step and solve it on the executor."""
        snapshot = self.agent.snapshot()
        self._planning = True
        self._dirty = False
        try:
            self._executor.submit(self._plan_job, snapshot, self.steps)
        except RuntimeError:  # the executor is shutting down
            self._planning = False
            self._lock.notify_all()

    def _plan_job(
        self, snapshot: tuple[TransitionLearner, FloatArray, PlanResult], snapshot_step: int
    ) -> None:
        try:
            result = self.agent.plan_from(snapshot)
        except Exception:
            logger.exception("session %s: background re-plan failed", self.id)
            with self._lock:
                self._planning = False
                self._lock.notify_all()
            return
        with self._lock:
            try:
                if self.closed:
                    self._planning = False
                    return
                seq = self._plans + 1
                try:
                    self._store.log_plan(self.id, seq, snapshot_step, self.steps)
                except StoreError:
                    logger.exception("session %s: plan not installed", self.id)
                    self._planning = False
                    return
                self.agent.install(result)
                self._plans = seq
                self._last_snapshot = snapshot_step
                if self._dirty:
                    self._start_plan()
                else:
                    self._planning = False
            finally:
                self._lock.notify_all()

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Wait until no background re-plan is running or pending; whether it is idle."""
        with self._lock:
            return self._lock.wait_for(lambda: not self._planning, timeout)

    # ----------------------------------------------------------------- replay
    def replay(self, steps: Sequence[StepRow], plans: Sequence[PlanRow]) -> None:
        """Rebuild the state from the step log (and plan log) of a fresh session.

        The logged actions are the truth for the transitions; a recomputed action that
        differs from the logged one is counted in :attr:`replay_mismatches` (and logged).

        Raises
        ------
        StoreError
            If the logs are inconsistent.
        """
        events: list[tuple[int, bool]] = []  # (after step, is_install), in the true order
        for p in plans:
            events.append((p.snapshot, False))
            events.append((p.installed, True))
        if plans and not self.background:
            raise StoreError(f"db: session {self.id} is sync but has background plans logged")
        if any(b[0] < a[0] for a, b in itertools.pairwise(events)):
            raise StoreError(f"db: session {self.id} has plans logged out of order")
        n = self.scenario.n_states
        pending: PlanResult | None = None
        ei = 0
        with self._lock:
            for k, row in enumerate(steps, start=1):
                if row.step != k or not 0 <= row.state < n:
                    raise StoreError(f"db: session {self.id} has a corrupt step {row.step}")
                if not 0 <= row.action < self.scenario.n_actions:
                    raise StoreError(f"db: session {self.id} has a corrupt step {row.step}")
                action, _, _, due = self._advance(row.state)
                if action != row.action:
                    self.replay_mismatches += 1
                self._commit(row.state, row.action, due)
                while ei < len(events) and events[ei][0] == k:
                    if events[ei][1]:
                        assert pending is not None
                        self.agent.install(pending)
                        self._plans += 1
                        pending = None
                    else:
                        pending = self.agent.plan_from(self.agent.snapshot())
                        self._last_snapshot = k
                    ei += 1
            if ei < len(events):
                raise StoreError(f"db: session {self.id} has plans logged after its last step")
            if self.replay_mismatches:
                logger.warning(
                    "session %s: %d replayed actions differ from the log",
                    self.id,
                    self.replay_mismatches,
                )
            if self.background and self._last_due > self._last_snapshot:
                self._start_plan()  # a due re-plan was lost with the previous process

    # ------------------------------------------------------------ inspection
    def status(self) -> SessionStatus:
        """A consistent report (taken under the lock)."""
        with self._lock:
            self._check_open()
            pol = self.agent.policy
            digest = hashlib.sha256(pol.alphas.tobytes() + pol.actions.tobytes()).hexdigest()
            sc = self.scenario
            return SessionStatus(
                id=self.id,
                created=self.created,
                config=self.config.to_json(),
                scenario=sc.name,
                variables=dict(zip(sc.space.variables, sc.space.levels, strict=True)),
                actions=sc.actions.names,
                n_states=sc.n_states,
                steps=self.steps,
                samples=int(self.agent.steps),
                mean_entropy=float(self.agent.counts.mean_entropy()),
                top3_share=self._top3 / self.steps if self.steps else None,
                policy_version=self.agent.policy_version,
                policy_digest=digest[:16],
                replanning=self._planning,
                last_observation=(
                    None if self._last_state is None else sc.space.state(self._last_state)
                ),
                last_action=self._last_action,
                replay_mismatches=self.replay_mismatches,
                values=self.setup.tables.to_json(),
                reward=self.config.reward,
                reward_params=self.setup.reward_params(),
                learning=self.setup.learning_options(),
            )

    def model(self) -> ModelSnapshot:
        """The learned (effective) counts: flat cells, or a factored model's tables."""
        with self._lock:
            self._check_open()
            c = self.agent.counts
            cells: tuple[tuple[int, int, int, int | float], ...] = ()
            factors: tuple[FactorTable, ...] = ()
            if isinstance(c, TransitionCounts):
                _, a, s, s2, n = c.cells()
                cells = tuple(
                    (int(x), int(y), int(z), _count(m))
                    for x, y, z, m in zip(a, s, s2, n, strict=True)
                )
            elif isinstance(c, FactoredCounts):
                names = c.space.variables
                factors = tuple(
                    FactorTable(
                        names[v],
                        tuple(names[p] for p in c.parents[v]),
                        tuple(tuple(tuple(float(x) for x in row) for row in m) for m in table),
                    )
                    for v, table in enumerate(c.factor_counts())
                )
            return ModelSnapshot(
                c.n_states,
                c.n_actions,
                c.prior,
                int(self.agent.steps),
                cells,
                float(c.n_samples),
                factors,
            )


# --------------------------------------------------------------------- service
class SessionService:
    """Creates, steps, reports, deletes and restores sessions.

    Parameters
    ----------
    store
        Where every session and step is written (before any reply).
    planner_threads
        Size of the shared pool running background re-plans (at most one per session at a
        time); default ``min(4, cores)``.
    max_states
        Largest scenario (in flat states) a new session may use.
    max_sessions
        Most sessions kept at once.

    Notes
    -----
    Steps on one session are serialised by its lock; steps on different sessions run in
    parallel (the store serialises only the short commits).
    """

    def __init__(
        self,
        store: Store,
        planner_threads: int | None = None,
        max_states: int = DEFAULT_MAX_STATES,
        max_sessions: int = DEFAULT_MAX_SESSIONS,
    ) -> None:
        threads = planner_threads if planner_threads is not None else min(4, os.cpu_count() or 1)
        if threads < 1:
            raise ValidationError("planner_threads", f"must be >= 1, got {threads}")
        self.store = store
        self.max_states = int(max_states)
        self.max_sessions = int(max_sessions)
        self._executor = ThreadPoolExecutor(threads, thread_name_prefix="apomdp-plan")
        self._sessions: dict[str, Session] = {}
        self._lock = threading.Lock()
        self._closed = False
        self.restore_errors: dict[str, str] = {}

    # ---------------------------------------------------------------- helpers
    def _session(self, session_id: str) -> Session:
        with self._lock:
            if self._closed:
                raise Unavailable("service: shutting down")
            s = self._sessions.get(session_id)
        if s is None:
            raise NotFound("session", f"no session {_short(session_id)}")
        return s

    def _build(self, stored: StoredSession) -> Session:
        config = SessionConfig.from_mapping(stored.config)
        tables = ValueTables.from_json(stored.values)
        setup = resolve(config, tables, max_states=max(self.max_states, 10_000_000))
        session = Session(stored.id, config, setup, stored.created, self.store, self._executor)
        session.replay(stored.steps, stored.plans)
        return session

    # ------------------------------------------------------------------- API
    def restore(self, ids: Iterable[str] | None = None) -> int:
        """Load and replay stored sessions (all, or only ``ids``); returns how many.

        A session that cannot be restored is skipped, logged and listed in
        :attr:`restore_errors`.
        """
        wanted = self.store.session_ids() if ids is None else list(ids)
        done = 0
        for sid in wanted:
            with self._lock:
                if sid in self._sessions:
                    continue
            stored = self.store.load(sid)
            if stored is None:
                continue
            try:
                session = self._build(stored)
            except ApomdpError as e:
                logger.error("session %s not restored: %s", sid, e)
                self.restore_errors[sid] = str(e)
                continue
            with self._lock:
                self._sessions[sid] = session
            done += 1
        return done

    def create(self, config: SessionConfig | Mapping[str, Any]) -> str:
        """Start a session; returns its id.

        Raises
        ------
        ValidationError
            Naming the offending field (nothing is recorded then).
        """
        cfg = config if isinstance(config, SessionConfig) else SessionConfig.from_mapping(config)
        if cfg.seed is None and _needs_seed(cfg, _scenario(cfg)):
            cfg = replace(cfg, seed=secrets.randbits(63))
        cfg = pin_defaults(cfg)
        setup = resolve(cfg, max_states=self.max_states)
        with self._lock:
            if self._closed:
                raise Unavailable("service: shutting down")
            if len(self._sessions) >= self.max_sessions:
                raise LimitExceeded(f"sessions: at most {self.max_sessions} sessions at once")
        sid = uuid.uuid4().hex
        created = time.time()
        session = Session(sid, cfg, setup, created, self.store, self._executor)
        self.store.create_session(sid, cfg.to_json(), setup.tables.to_json(), created)
        with self._lock:
            self._sessions[sid] = session
        return sid

    def step(self, session_id: str, observation: Sequence[int]) -> StepResult:
        """One step of a session (see :meth:`Session.step`)."""
        return self._session(session_id).step(observation)

    def solves_in_step(self, session_id: str) -> bool:
        """Whether a step of this session may run a solve (``sync`` re-planning)."""
        return not self._session(session_id).background

    def get(self, session_id: str) -> SessionStatus:
        """A session's status."""
        return self._session(session_id).status()

    def model(self, session_id: str) -> ModelSnapshot:
        """A session's learned counts."""
        return self._session(session_id).model()

    def session(self, session_id: str) -> Session:
        """The live session object (for in-process users such as ``interact``)."""
        return self._session(session_id)

    def delete(self, session_id: str) -> None:
        """End a session and delete it from the store (it stays deleted after a restart)."""
        s = self._session(session_id)
        with s._lock:
            s._check_open()
            self.store.delete_session(session_id)
            s.closed = True
            s._lock.notify_all()
        with self._lock:
            self._sessions.pop(session_id, None)

    def list(self) -> list[SessionStatus]:
        """Every live session's status, oldest first."""
        with self._lock:
            sessions = sorted(self._sessions.values(), key=lambda s: (s.created, s.id))
        out = []
        for s in sessions:
            try:
                out.append(s.status())
            except NotFound:
                continue
        return out

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Wait for every background re-plan to finish; whether all did in time."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._lock:
            sessions = list(self._sessions.values())
        for s in sessions:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not s.wait_idle(left):
                return False
        return True

    def close(self, timeout: float = 30.0) -> None:
        """Refuse new requests, let running re-plans finish (and be logged), close the store."""
        with self._lock:
            self._closed = True
        self.wait_idle(timeout)
        self._executor.shutdown(wait=True, cancel_futures=True)
        self.store.close()
