"""What a session's configuration resolves to: its scenario, agent setup and value functions.

Value functions: a session's ``V(s)`` are the scenario's, or ``values`` when given. When the
scenario has none (``reduced``, ``full``) and none are given, they are drawn like the
simulator's (:func:`~apomdp.scenarios.draws.draw_values`: integers 1..100, MSVR three functions
with weights ``rand(3)`` normalised) from ``Generator(PCG64(SeedSequence(seed, spawn_key)))``;
a missing ``seed`` is drawn at random and recorded in the configuration. The effective functions
are stored with the session, so a restart never re-draws them.

Randomness: strategies that draw at random (``psrl``, ``egreedy``) draw from the child
``spawn_key + (0,)`` of the session's seed sequence — the stream trial ``i`` of
``apomdp simulate --seed seed`` uses when ``spawn_key = [i]``.
"""

from __future__ import annotations

import dataclasses
import secrets
from dataclasses import dataclass

import numpy as np

from apomdp.agent.agent import AlphaPOMDPAgent
from apomdp.agent.cost import SolveCost, duration, limited, solve_cost
from apomdp.agent.memory import agent_memory, human
from apomdp.agent.setup import AgentSetup, Draws, build_agent, draws_of
from apomdp.config import build, registry
from apomdp.config.session import SessionConfig
from apomdp.errors import ValidationError
from apomdp.problem.values import ValueFunction, ValueTables
from apomdp.rewards.schemes import RewardFamily, RewardScheme
from apomdp.rewards.state_value import StateValueFamily
from apomdp.scenarios import (
    MAX_SCENARIO_STATES,
    Scenario,
    builtin,
    scenario_from_mapping,
)
from apomdp.scenarios.draws import draw_values, strategy_generator

#: Largest state space a session may use (the paper's biggest has 243 states; a scenario file
#: may not declare more anyway).
DEFAULT_MAX_STATES = MAX_SCENARIO_STATES
#: Largest magnitude of a value ``V(s)`` (keeps rewards and solves far from overflow).
MAX_VALUE = 1e9
#: Largest estimated memory of one session (its learner, rewards and solver; see
#: :func:`~apomdp.agent.memory.agent_memory`). A 24 GB machine holds about 150 sessions this
#: large next to everything else, and thousands of the paper's full scenario (~0.2 MiB each).
DEFAULT_MAX_SESSION_BYTES = 128 << 20
#: Longest one solve of a session may take, in seconds: a service refuses a session whose
#: estimated solve is longer (:func:`~apomdp.agent.cost.solve_cost`) and stops a running solve
#: there. The paper's sessions solve in milliseconds.
DEFAULT_SOLVE_SECONDS = 30.0

#: A solver's knobs (:class:`~apomdp.agent.cost.SolveCost` ``limits``) as session options.
_KNOB_OF_LIMIT = {
    "max_iterations": "vi_max_iterations",
    "tolerance": "vi_tolerance",
    "discount": "discount",
    "mdp_solver": "mdp_solver",
    "n_states": "scenario",
    "timeout": "timeout",
    "precision": "precision",
}
#: What to change, by the most binding knob.
_ADVICE = {
    "max_iterations": "lower vi_max_iterations or discount, or raise vi_tolerance",
    "tolerance": "raise vi_tolerance or lower discount",
    "mdp_solver": 'use mdp_solver "vi" (value iteration)',
    "timeout": "lower timeout",
    "precision": "raise precision or lower discount, or set a timeout",
}


@dataclass(frozen=True, eq=False)
class SessionSetup:
    """The library objects a configuration resolves to.

    Attributes
    ----------
    scenario
        Spaces (and the scenario's own value functions).
    agent
        The agent's setup (reward family, solver, ``t_c``, ``gamma``, learner).
    tables
        The effective value functions.
    draws
        Whether the strategy draws at random when acting and when planning.
    seeds
        The session's seed sequence ``SeedSequence(seed, spawn_key)`` (``None`` without seed).
    """

    scenario: Scenario
    agent: AgentSetup
    tables: ValueTables
    draws: Draws
    seeds: np.random.SeedSequence | None = None

    def scheme(self) -> RewardScheme:
        """The reward scheme on the effective value functions."""
        return self.agent.reward.build(*self.tables.arrays())

    def build_agent(self) -> AlphaPOMDPAgent:
        """The session's agent (a batch of one), with its random stream if it draws."""
        rng = None
        if self.draws.any:
            assert self.seeds is not None
            rng = [strategy_generator(self.seeds)]
        return build_agent(self.agent, self.scheme(), None, rng)

    def reward_params(self) -> dict[str, object]:
        """The effective knobs of the reward (defaults and derived values included)."""
        family = self.agent.reward
        out = dict(family.params())
        if isinstance(family, StateValueFamily) and family.name != "svr":
            out["info_weight"] = family.info_weight
        return out

    def learning_options(self) -> dict[str, object]:
        """The effective learner options as plain data."""
        lr = self.agent.learning
        return {
            "prior": lr.prior,
            "forgetting": lr.forgetting,
            "forgetting_mode": lr.forgetting_mode.value,
            "window": lr.window,
            "factored": lr.factored,
        }


def strategy_draws(family: RewardFamily, n_states: int) -> Draws:
    """Whether a reward family's strategy draws at random when acting and when planning."""
    return draws_of(family, family.build(np.zeros((1, n_states)), np.ones(1)))


def pin_defaults(config: SessionConfig) -> SessionConfig:
    """``config`` with the tuned default of every knob it leaves out written into ``params``
    (which is then always recorded, ``{}`` for a reward without knobs).

    A stored session then keeps its knobs even if a later version re-tunes the defaults. A
    default is only pinned where it gives the same reward family (``isvr-ig`` given an
    ``info_weight`` keeps it).
    """
    family = config.family()
    params = config.params
    for key, value in registry.TUNED_DEFAULTS.get(config.reward, {}).items():
        if key in params:
            continue
        try:
            same = config.replace(params={**params, key: value}).family() == family
        except ValidationError:
            same = False
        if same:
            params[key] = value
    return config.replace(params=params)


def scenario_of(config: SessionConfig) -> Scenario:
    """The session's scenario (a built-in name or a scenario object); benchmark MDPs refused."""
    sc = config["scenario"]
    scenario = builtin(sc) if isinstance(sc, str) else scenario_from_mapping(sc, source="scenario")
    if scenario.is_mdp:
        raise ValidationError(
            "scenario",
            f"{scenario.name!r} is a benchmark MDP with a known reward R(s, a); sessions need "
            "value functions V(s) (use it with 'apomdp simulate')",
        )
    return scenario


def with_seed(config: SessionConfig) -> SessionConfig:
    """``config``, with a seed drawn at random and recorded if it needs one and has none."""
    if config.seed is not None:
        return config
    sc = scenario_of(config)
    random_values = config["values"] is None and sc.random_values
    needs = random_values or strategy_draws(config.family(), sc.n_states).any
    return config.replace(seed=secrets.randbits(63)) if needs else config


def _seeds(config: SessionConfig) -> np.random.SeedSequence | None:
    if config.seed is None:
        return None
    return np.random.SeedSequence(config.seed, spawn_key=tuple(config["spawn_key"]))


def _resolve_values(config: SessionConfig, sc: Scenario, n_functions: int) -> ValueTables:
    n = sc.n_states
    v = config["values"]
    if v is None:
        if sc.random_values:
            seeds = _seeds(config)
            if seeds is None:
                raise ValidationError("seed", "is required when the values are drawn at random")
            g = np.random.Generator(np.random.PCG64(seeds))
            vals, w = draw_values([g], sc, n_functions)
            return ValueTables.from_arrays(vals[0], w[0])
        return ValueTables.from_arrays(sc.value_array(), np.asarray(sc.weights, np.float64))
    if isinstance(v, str):
        fn = ValueFunction.from_expression(sc.space, v, "values")
        return ValueTables.from_arrays(fn.values[None, :], np.ones(1))
    if isinstance(v, list):
        if len(v) != n:
            raise ValidationError("values", f"must have {n} numbers (one per state), got {len(v)}")
        return ValueTables((tuple(v),), (1.0,))
    tables = ValueTables.from_json(v)
    for i, f in enumerate(tables.functions):
        if len(f) != n:
            raise ValidationError(
                f"values.functions[{i}]", f"must have {n} numbers (one per state), got {len(f)}"
            )
    return tables


def resolve(
    config: SessionConfig,
    tables: ValueTables | None = None,
    max_states: int = DEFAULT_MAX_STATES,
    max_bytes: int | None = DEFAULT_MAX_SESSION_BYTES,
    solve_budget: float | None = None,
    time_limit: float | None = None,
) -> SessionSetup:
    """Build the scenario, agent setup and value functions of a configuration.

    Parameters
    ----------
    config
        The checked configuration.
    tables
        Stored effective value functions (a restore); otherwise they are resolved from
        ``config``.
    max_states
        Refuse scenarios with more states.
    max_bytes
        Refuse sessions whose estimated memory is larger (``None``: no limit), before any of
        it is allocated.
    solve_budget
        Refuse sessions whose estimated cold solve (:func:`~apomdp.agent.cost.solve_cost`)
        takes longer, in seconds (``None``: no estimate).
    time_limit
        Stop every solve of the session after this many seconds (``None``: the solve budget;
        see :func:`~apomdp.agent.cost.limited`).
    """
    sc = scenario_of(config)
    if sc.n_states > max_states:
        raise ValidationError(
            "scenario", f"has {sc.n_states} states; this service allows at most {max_states}"
        )
    agent = build.setup(config.options, sc)
    if max_bytes is not None:
        need = agent_memory(agent)
        if need.total > max_bytes:
            raise ValidationError(
                "scenario",
                f"a session of {sc.name!r} ({sc.n_states} states x {sc.n_actions} actions, "
                f"solver {agent.planner.name}) needs about {need.describe()}; this service "
                f"allows {human(max_bytes)} per session (--max-session-bytes)",
            )
    draws = strategy_draws(agent.reward, sc.n_states)
    seeds = _seeds(config)
    if draws.any and seeds is None:
        raise ValidationError("seed", f"is required: {config.reward} draws at random")
    if draws.acting and draws.planning and config.background:
        # Steps and background solves would draw from one stream in a racy order.
        raise ValidationError(
            "replan", f"{config.reward} draws both when acting and when planning; use sync"
        )
    if tables is None:
        tables = _resolve_values(config, sc, agent.reward.n_functions)
    for i, f in enumerate(tables.functions):
        if len(f) != sc.n_states:
            raise ValidationError(f"values.functions[{i}]", f"must have {sc.n_states} numbers")
        if max(abs(x) for x in f) > MAX_VALUE:
            raise ValidationError(f"values.functions[{i}]", "values must be within +-1e9")
    setup = SessionSetup(sc, agent, tables, draws, seeds)
    if solve_budget is not None:
        check_solve_cost(setup, solve_budget)
    limit = solve_budget if time_limit is None else time_limit
    if limit is not None:
        agent = dataclasses.replace(agent, planner=limited(agent.planner, limit))
        setup = dataclasses.replace(setup, agent=agent)
    return setup


def check_solve_cost(setup: SessionSetup, budget: float) -> SolveCost:
    """The estimated cost of the session's cold solve, refused if above ``budget`` seconds.

    Raises
    ------
    ValidationError
        Naming the most binding knob, with the estimate, how it was reached and what to
        change (nothing is built or solved).
    """
    tables = setup.tables
    span = sum(w * (max(f) - min(f)) for f, w in zip(tables.functions, tables.weights, strict=True))
    cost = solve_cost(setup.agent, setup.scheme(), span)
    if cost.seconds is None or cost.seconds <= budget:
        return cost
    first = cost.limits[0] if cost.limits else "solver"
    knobs = [_KNOB_OF_LIMIT[k] for k in cost.limits if k in _KNOB_OF_LIMIT]
    planner = setup.agent.planner
    shown_knobs = ", ".join(
        f"{k} {_knob_value(setup, k, planner)}"
        for k in knobs
        if k not in ("scenario", "mdp_solver")
    )
    with_knobs = f" with {shown_knobs}" if shown_knobs else ""
    advice = _ADVICE.get(first, "choose a cheaper solver")
    raise ValidationError(
        _KNOB_OF_LIMIT.get(first, "solver"),
        f"one solve of this session would take about {duration(cost.seconds)} ({cost.what} on "
        f"{setup.scenario.name!r}{with_knobs}); this service allows {duration(budget)} per "
        f"solve (--solve-budget): {advice}",
    )


def _knob_value(setup: SessionSetup, knob: str, planner: object) -> str:
    """A solver knob's effective value, as shown in :func:`check_solve_cost`'s message."""
    if knob == "discount":
        return f"{setup.agent.discount:.12g}"
    mdp = getattr(planner, "mdp_solver", None)
    if knob == "vi_tolerance":
        return f"{getattr(mdp, 'tolerance', '?'):g}"
    if knob == "vi_max_iterations":
        return str(getattr(mdp, "max_iterations", "?"))
    return f"{getattr(planner, knob, '?')}"
