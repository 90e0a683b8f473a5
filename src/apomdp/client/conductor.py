"""Play simulated users against a running policy service, one session per trial.

The conductor is the HTTP twin of :func:`apomdp.simulation.episode.run_episodes`: trial ``i``
draws from ``Generator(PCG64(SeedSequence(seed, spawn_key=(i,))))`` in the same order (user
profile, start state, value functions), creates a session with exactly those value functions
and weights, and then, for each iteration, reports the user's state, receives the action and
lets the simulated user react. What it observes becomes an
:class:`~apomdp.simulation.episode.EpisodeBatch` per trial, merged into the same
:class:`~apomdp.experiments.runner.ConditionResult` as an offline run.

Because the agent's arithmetic does not depend on the batch size, a ``sync`` session (a batch
of one, re-planned before every reply) reproduces the offline run bit for bit: same actions,
``R_c``, ``t_3`` and ``H(T)``. With background re-planning the actions may use a policy that is
a few samples old, so the numbers are close but not identical.

Exploration strategies travel as the reward name plus its knobs (``params``), the learner as
``forgetting`` / ``forgetting_mode`` / ``window`` / ``factored``, and each session gets
``seed = condition.seed`` and ``spawn_key = [i]``: the server then draws the random actions of
``egreedy`` and the posterior samples of ``psrl`` from the same stream as trial ``i`` offline.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.agent import Planner
from apomdp.agent.schedule import Every, Never
from apomdp.beliefs.bayes import PointBeliefSmoothing
from apomdp.client import Client, ClientError
from apomdp.client.api import StepReply
from apomdp.config import build, registry
from apomdp.config.fields import Surface
from apomdp.config.options import check_options
from apomdp.errors import ValidationError
from apomdp.experiments.condition import Condition
from apomdp.experiments.runner import ConditionResult, merge
from apomdp.problem.values import state_ranks
from apomdp.rewards.state_value import StateValueFamily
from apomdp.scenarios.draws import draw_values
from apomdp.simulation.episode import EpisodeBatch
from apomdp.solvers.mdp import PolicyIteration, ValueIteration
from apomdp.solvers.qmdp import QMDPSolver

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def reward_fields(condition: Condition) -> dict[str, Any]:
    """The session fields that rebuild the condition's reward family on the server.

    The paper's schemes send their ``info_weight`` (reward units per bit), strategies their
    knobs as ``params``.

    Raises
    ------
    ValidationError
        For the oracle (the service has no true model) and families the registry cannot
        rebuild exactly.
    """
    fam = condition.reward
    if fam.needs_true_model:
        raise ValidationError(
            "reward", f"{fam.name} plans on the users' true dynamics, which the service lacks"
        )
    if fam.name not in registry.PARAMS:
        raise ValidationError("reward", f"{fam.name!r} is not a registered reward")
    out: dict[str, Any] = {"reward": fam.name}
    info_weight: float | None = None
    params: dict[str, float] = {}
    if isinstance(fam, StateValueFamily):
        info_weight = out["info_weight"] = fam.info_weight
    else:
        knobs = registry.PARAMS[fam.name]
        params = {k: float(v) for k, v in fam.params().items() if k in knobs}
        out["params"] = params
    if registry.reward_family(fam.name, info_weight, params, condition.discount) != fam:
        raise ValidationError(
            "reward", f"{fam.name} with these settings cannot be rebuilt by the service"
        )
    return out


def learning_fields(condition: Condition) -> dict[str, Any]:
    """The session fields of the condition's learner (empty for the paper's counts).

    Raises
    ------
    ValidationError
        For a factored model whose parents are not the scenario's.
    """
    lr = condition.learning
    if lr.parents is not None and lr.parents != condition.scenario.parents:
        raise ValidationError(
            "learning", "the service takes a factored model's parents from the scenario"
        )
    out: dict[str, Any] = {}
    if lr.forgetting != 1.0:
        out["forgetting"] = lr.forgetting
        out["forgetting_mode"] = lr.forgetting_mode.value
    if lr.window is not None:
        out["window"] = lr.window
    if lr.factored:
        out["factored"] = True
    return out


def planner_fields(planner: Planner) -> dict[str, Any]:
    """The session fields that rebuild ``planner`` on the server.

    Raises
    ------
    ValidationError
        For a solver configuration the service's knobs cannot express.
    """
    out: dict[str, Any] = {
        "solver": planner.name,
        "warm_start": bool(getattr(planner, "warm_start", True)),
    }
    if isinstance(planner, QMDPSolver):
        mdp = planner.mdp_solver
        if isinstance(mdp, ValueIteration):
            out.update(
                mdp_solver="vi", vi_tolerance=mdp.tolerance, vi_max_iterations=mdp.max_iterations
            )
        elif isinstance(mdp, PolicyIteration):
            out["mdp_solver"] = "pi"
    else:
        for knob, field in build.SARSOP_FIELDS.items():
            value = getattr(planner, field, None)
            if value is not None:
                out[knob] = value
    options = check_options(out, Surface.SESSION)
    try:
        rebuilt = build.planner_of(options)
    except ValidationError:
        rebuilt = None
    if rebuilt != planner:
        raise ValidationError(
            "solver", f"this {planner.name} configuration cannot be rebuilt by the service"
        )
    return {k: v for k, v in out.items() if k != "warm_start" or v is False}


def replan_period(condition: Condition) -> int:
    """The condition's ``t_c`` as the service's ``replan_every`` (0 = never).

    Also checks that the service can reproduce everything else about the condition.

    Raises
    ------
    ValidationError
        For schedules the service does not offer, and other options it cannot reproduce.
    """
    if condition.scenario.is_mdp:
        raise ValidationError(
            "scenario",
            f"{condition.scenario.name!r} is a benchmark MDP; the service needs value functions",
        )
    reward_fields(condition)
    learning_fields(condition)
    sched = condition.schedule
    if isinstance(sched, Never):
        period = 0
    elif isinstance(sched, Every):
        period = sched.period
    else:
        raise ValidationError("replan_every", f"{sched.describe()} is not offered by the service")
    if condition.value_period:
        raise ValidationError("value_period", "changing V(s) during a session is not supported")
    if condition.observation_accuracy != 1.0:
        raise ValidationError("observation_accuracy", "the service observes states exactly")
    if condition.smoothing != PointBeliefSmoothing():
        raise ValidationError("smoothing", "the service uses the default belief smoothing")
    planner_fields(condition.planner)
    return period


def session_config(
    condition: Condition,
    scenario: str | Mapping[str, Any],
    values: np.ndarray[Any, np.dtype[np.float64]],
    weights: np.ndarray[Any, np.dtype[np.float64]],
    background: bool,
    trial: int = 0,
) -> dict[str, Any]:
    """The session request body for trial ``trial`` (value functions ``(K, S)``, weights
    ``(K,)``; its random streams are ``SeedSequence(condition.seed, spawn_key=(trial,))``'s)."""
    return {
        "scenario": scenario if isinstance(scenario, str) else dict(scenario),
        **reward_fields(condition),
        **planner_fields(condition.planner),
        "replan_every": replan_period(condition),
        "values": {"functions": values.tolist(), "weights": weights.tolist()},
        "replan": "background" if background else "sync",
        "discount": condition.discount,
        "prior": condition.learning.prior,
        **learning_fields(condition),
        "seed": condition.seed,
        "spawn_key": [trial],
    }


def run_trial(
    client: Client,
    condition: Condition,
    scenario: str | Mapping[str, Any],
    trial: int,
    background: bool = False,
    keep: bool = False,
    on_step: Callable[[int], None] | None = None,
) -> EpisodeBatch:
    """Play trial ``trial`` of ``condition`` against the server as one session.

    Parameters
    ----------
    client
        Connected client.
    condition
        What to run (its scenario object must be the one ``scenario`` names).
    scenario
        What to send as the session's scenario: a built-in name or the scenario mapping.
    trial
        Trial index ``i`` (its seed is ``SeedSequence(condition.seed, spawn_key=(i,))``).
    background
        Ask for background re-planning instead of ``sync``.
    keep
        Keep the session on the server afterwards (default: delete it).
    on_step
        Called with 1 after every step (progress).
    """
    t0 = time.perf_counter()
    sc = condition.scenario
    user, state, values, weights = _trial_user(condition, trial)
    sid = client.create_session(
        **session_config(condition, scenario, values[0], weights[0], background, trial)
    )
    log = _TrialLog(condition.iterations, values, weights)
    try:
        for i in range(condition.iterations):
            s = int(state[0])
            reply = client.step(sid, sc.space.state(s))
            nxt = user.step(state, np.array([reply.action], dtype=np.int64))
            log.record(i, s, reply, int(nxt[0]))
            state = nxt
            if on_step is not None:
                on_step(1)
    finally:
        if not keep:
            with contextlib.suppress(ClientError):
                client.delete(sid)
    return log.batch(int(state[0]), time.perf_counter() - t0)


def _trial_user(condition: Condition, trial: int) -> tuple[Any, IntArray, FloatArray, FloatArray]:
    """Trial ``trial``'s simulated user, its first state and its value functions and weights,
    drawn exactly as the simulator draws them (one stream: ``SeedSequence(seed, (trial,))``)."""
    sc = condition.scenario
    gens = [
        np.random.Generator(
            np.random.PCG64(np.random.SeedSequence(condition.seed, spawn_key=(trial,)))
        )
    ]
    user = condition.users.build(gens, sc.n_states, sc.n_actions, condition.iterations)
    state = np.array([g.integers(0, sc.n_states) for g in gens], dtype=np.int64)
    values, weights = draw_values(gens, sc, condition.reward.n_functions)
    return user, state, values, weights


class _TrialLog:
    """One trial's arrays, filled a step at a time, as an :class:`EpisodeBatch` of one."""

    def __init__(self, n: int, values: FloatArray, weights: FloatArray) -> None:
        self.values, self.weights = values, weights
        self.rank_of = state_ranks(values.sum(axis=1))[0]
        self.objective = (weights[:, :, None] * values).sum(axis=1)[0]
        self.states = np.zeros((1, n + 1), dtype=np.int64)
        self.actions = np.zeros((1, n), dtype=np.int64)
        self.rewards = np.zeros((1, n))
        self.entropy = np.zeros((1, n))
        self.ranks = np.zeros((1, n), dtype=np.int64)
        self.true_values = np.zeros((1, n))
        self.impacts = np.zeros((1, n))
        self.version = 1

    def record(self, i: int, s: int, reply: StepReply, nxt: int) -> None:
        """Step ``i``: the user was in ``s``, the service answered ``reply``, the user moved."""
        self.states[0, i] = s
        self.actions[0, i] = reply.action
        self.rewards[0, i] = reply.reward
        self.entropy[0, i] = reply.mean_entropy
        self.version = reply.policy_version
        self.ranks[0, i] = self.rank_of[s]
        self.true_values[0, i] = self.objective[s]
        self.impacts[0, i] = self.objective[nxt] - self.objective[s]

    def batch(self, last_state: int, seconds: float) -> EpisodeBatch:
        """The trial as the simulator reports one (``last_state``: the state after it)."""
        self.states[0, -1] = last_state
        return EpisodeBatch(
            self.states,
            self.actions,
            self.rewards,
            self.entropy,
            self.ranks,
            self.true_values,
            self.impacts,
            self.values,
            self.weights,
            self.version - 1,
            seconds,
        )


def conduct(
    client: Client,
    condition: Condition,
    scenario: str | Mapping[str, Any],
    background: bool = False,
    workers: int = 4,
    keep: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> ConditionResult:
    """Run every trial of ``condition`` against the server, ``workers`` sessions at a time.

    Returns
    -------
    ConditionResult
        The same result object an offline run produces (``trial_seconds`` is HTTP wall time).
    """
    if isinstance(workers, bool) or workers < 1:
        raise ValidationError("workers", f"must be >= 1, got {workers}")
    replan_period(condition)  # fail before creating anything
    t0 = time.perf_counter()
    total = condition.trials * condition.iterations
    done = 0
    lock = threading.Lock()

    def tick(k: int) -> None:
        nonlocal done
        with lock:
            done += k
            now = done
        if progress is not None:
            progress(now, total)

    with ThreadPoolExecutor(min(workers, condition.trials)) as pool:
        futures = [
            pool.submit(run_trial, client, condition, scenario, i, background, keep, tick)
            for i in range(condition.trials)
        ]
        finished, _ = wait(futures, return_when=FIRST_EXCEPTION)
        for f in finished:
            exc = f.exception()
            if exc is not None:
                for g in futures:
                    g.cancel()
                raise exc
        batches = [f.result() for f in futures]
    return merge(condition, batches, time.perf_counter() - t0)
