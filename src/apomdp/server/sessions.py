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
``Generator(PCG64(SeedSequence(seed)))``; a missing ``seed`` is drawn at random and recorded
in the configuration. The effective functions are stored with the session, so a restart never
re-draws them.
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
from apomdp.core.learning import DEFAULT_PRIOR, TransitionCounts
from apomdp.core.rewards import StateValueFamily
from apomdp.core.values import ValueFunction, state_ranks
from apomdp.errors import ApomdpError, ValidationError
from apomdp.server.store import PlanRow, StepRow, Store, StoredSession, StoreError
from apomdp.simulation.episode import draw_values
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
        ``"svr"``, ``"isvr"`` or ``"msvr"``.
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
        Seed of the random value functions (``0..2**63-1``).
    info_weight, discount, prior
        Model parameters; ``None`` means the paper's default (1 for isvr/msvr, 0.95, 0.001).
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
        if self.reward not in registry.REWARDS:
            raise ValidationError(
                "reward",
                f"unknown reward {_short(self.reward)} (choose from {', '.join(registry.REWARDS)})",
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
        return out


@dataclass(frozen=True, eq=False)
class SessionSetup:
    """The library objects a configuration resolves to."""

    scenario: Scenario
    family: StateValueFamily
    planner: Planner
    schedule: ReplanSchedule
    tables: ValueTables


def _scenario(config: SessionConfig) -> Scenario:
    if isinstance(config.scenario, str):
        return builtin(config.scenario)
    return scenario_from_mapping(config.scenario, source="scenario")


def _resolve_values(config: SessionConfig, sc: Scenario, family: StateValueFamily) -> ValueTables:
    n = sc.n_states
    v = config.values
    if v is None:
        if sc.random_values:
            if config.seed is None:
                raise ValidationError("seed", "is required when the values are drawn at random")
            g = np.random.Generator(np.random.PCG64(np.random.SeedSequence(config.seed)))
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
    family = registry.reward_family(config.reward, None)
    if config.info_weight is not None:
        family = replace(family, info_weight=config.info_weight)
    planner = registry.planner(config.solver)
    schedule = registry.schedule(config.replan_every)
    if tables is None:
        tables = _resolve_values(config, sc, family)
    for i, f in enumerate(tables.functions):
        if len(f) != sc.n_states:
            raise ValidationError(f"values.functions[{i}]", f"must have {sc.n_states} numbers")
        if max(abs(x) for x in f) > MAX_VALUE:
            raise ValidationError(f"values.functions[{i}]", "values must be within +-1e9")
    return SessionSetup(sc, family, planner, schedule, tables)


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


@dataclass(frozen=True)
class ModelSnapshot:
    """The learned counts: observed cells ``(action, state, next_state, count)``."""

    n_states: int
    n_actions: int
    prior: float
    samples: int
    cells: tuple[tuple[int, int, int, int], ...]


# --------------------------------------------------------------------- session
_Checkpoint = tuple[TransitionCounts, FloatArray, PlanResult, int, int]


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
        values, weights = setup.tables.arrays()
        self.agent = AlphaPOMDPAgent(
            self.scenario.n_states,
            self.scenario.n_actions,
            setup.family.build(values, weights),
            setup.planner,
            setup.schedule,
            discount=DEFAULT_DISCOUNT if config.discount is None else config.discount,
            prior=DEFAULT_PRIOR if config.prior is None else config.prior,
            batch=None,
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
        a = self.agent
        return a.counts.copy(), a.rewards, a.plan_result, a.policy_version, a.steps

    def _rollback(self, cp: _Checkpoint) -> None:
        a = self.agent
        a.counts, a.rewards, a.plan_result, a.policy_version, a.steps = cp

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
        self, snapshot: tuple[TransitionCounts, FloatArray, PlanResult], snapshot_step: int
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
            )

    def model(self) -> ModelSnapshot:
        """The learned counts."""
        with self._lock:
            self._check_open()
            c = self.agent.counts
            _, a, s, s2, n = c.cells()
            cells = tuple(
                (int(x), int(y), int(z), round(float(m)))
                for x, y, z, m in zip(a, s, s2, n, strict=True)
            )
            return ModelSnapshot(c.n_states, c.n_actions, c.prior, int(self.agent.steps), cells)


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
        if cfg.seed is None and cfg.values is None and _scenario(cfg).random_values:
            cfg = replace(cfg, seed=secrets.randbits(63))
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
