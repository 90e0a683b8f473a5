"""What one solve of an agent's model will cost in seconds, estimated before it runs.

A service must not accept a session whose solves cannot end in reasonable time: a create made
only of in-range values (``vi_max_iterations = 10**7``, ``discount = 0.9999999999``) can ask
for ten minutes of value iteration per solve. :func:`solve_cost` estimates one cold solve
(the first, from scratch; warm-started re-plans cost less) from the solver's knobs and the
model, timing the work it is made of on this machine in CPU time of the timing thread (so the
estimate does not grow with the machine's load; the time limit is in wall time):

- value iteration runs at most ``min(max_iterations, k)`` sweeps, where ``k`` is where the
  contraction bound ``gamma**(k - 1) * |R|max`` falls below the tolerance (a cold start has a
  first change of at most ``|R|max``); one sweep is timed on the agent's own prior model;
- policy iteration costs a few dense ``S x S`` evaluations (timed on this machine's LAPACK at
  up to :data:`TIMED_EVALUATION_STATES` states and scaled by ``S**3`` above);
- SARSOP with exact observations up to its exact-MDP size is policy iteration; otherwise its
  cost is its ``timeout`` if it has one, and not bounded by its knobs if not (the service's
  time limit, :func:`limited`, stops it).

The estimate is meant to be right within a small factor on an idle machine; it refuses what is
far out of reach, and the time limit stops what slips through.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.planning import Planner
from apomdp.agent.setup import AgentSetup
from apomdp.learning.learners import Learning
from apomdp.problem.transitions import TransitionOperator
from apomdp.rewards.schemes import RewardScheme
from apomdp.solvers.mdp import (
    MDPSolver,
    PolicyIteration,
    ValueIteration,
    default_mdp_solver,
)
from apomdp.solvers.qmdp import QMDPSolver

FloatArray = NDArray[np.float64]

#: Policy evaluations a cold policy iteration is assumed to need (the paper's scenarios need 3
#: to 6; the time limit stops the rare solve that needs many more).
EXPECTED_EVALUATIONS = 8
#: Most single sweeps timed for an estimate, and the most CPU seconds spent timing them.
TIMED_SWEEPS = 25
TIMING_SECONDS = 0.02
#: Model shapes whose sweep time is remembered (the oldest is forgotten first).
MAX_REMEMBERED = 256
_SWEEPS: dict[tuple[object, ...], float] = {}
_SWEEPS_LOCK = threading.Lock()
#: States and actions of the reference sweep of :func:`calibrate`.
REFERENCE_MODEL = (64, 4)
#: Largest model whose policy evaluation is timed directly (larger ones are scaled by ``S**3``).
TIMED_EVALUATION_STATES = 384


@dataclass(frozen=True)
class SolveCost:
    """An estimate of one cold solve.

    Attributes
    ----------
    seconds
        Estimated CPU time on this machine (``None``: not bounded by the solver's knobs).
    what
        How it was reached, e.g. ``"value iteration: up to 10000000 sweeps of 0.05 ms"``.
    limits
        The solver knobs that bound it, the most binding first (``"max_iterations"``,
        ``"tolerance"``, ``"discount"``, ``"mdp_solver"``, ``"timeout"``, ``"n_states"``).
    """

    seconds: float | None
    what: str
    limits: tuple[str, ...] = ()


def duration(s: float) -> str:
    """``s`` seconds as ``"2.5 h"``, ``"13 min"``, ``"42 s"`` or ``"0.05 ms"``."""
    if s >= 3600:
        return f"{s / 3600:.1f} h"
    if s >= 120:
        return f"{s / 60:.0f} min"
    return f"{s:.3g} s" if s >= 1 else f"{s * 1e3:.3g} ms"


def vi_sweeps(tolerance: float, max_iterations: int, discount: float, reward_bound: float) -> int:
    """The sweeps a cold value iteration may run: at most ``max_iterations``, and no more
    than where ``discount**(k - 1) * reward_bound`` falls below ``tolerance``."""
    if reward_bound < tolerance:
        return 1
    if discount <= 0.0:
        return min(max_iterations, 2)
    # sweep k changes V by at most discount**(k - 1) * reward_bound: the first k past this
    k = 1.0 + math.log(tolerance / reward_bound) / math.log(discount)
    return int(min(float(max_iterations), math.floor(k) + 1))


def _least_sweep(op: TransitionOperator, rewards: FloatArray, discount: float) -> float:
    """The least CPU seconds of single value-iteration sweeps of ``op`` (up to
    :data:`TIMED_SWEEPS` of them, at most :data:`TIMING_SECONDS` in all)."""
    vi = ValueIteration(tolerance=1e-300, max_iterations=1)
    best = math.inf
    spent = 0.0
    for _ in range(TIMED_SWEEPS):
        t0 = time.thread_time()
        vi.solve(op, rewards, discount)
        took = time.thread_time() - t0
        best = min(best, took)
        spent += took
        if spent > TIMING_SECONDS:
            break
    return best


def _reference_sweep() -> float:
    """The least CPU seconds of a sweep of a fixed model (:data:`REFERENCE_MODEL` states and
    actions, the paper's learner), timed now."""
    s, a = REFERENCE_MODEL
    op = Learning().build(s, a)
    rewards = np.linspace(-1.0, 1.0, s * a).reshape(s, a)
    return _least_sweep(op, rewards, 0.95)


@functools.lru_cache(maxsize=1)
def calibrate() -> float:
    """The reference sweep's CPU seconds on this machine, timed once (call it while the
    machine is quiet, e.g. when a service starts; estimates made under load are scaled by how
    much slower the reference sweep has become, so that load does not refuse a session)."""
    return _reference_sweep()


def _sweep_seconds(
    setup: AgentSetup, learner: TransitionOperator, rewards: FloatArray, discount: float
) -> float:
    """CPU seconds of one value-iteration sweep on the setup's prior model on a quiet machine,
    timed once per model shape (learner, states, actions, levels) and remembered.

    The least of several single sweeps is timed, with the reference sweep's beside it: a busy
    machine inflates both (cache, scheduler and lock effects: fourfold and more with 40 solves
    on 2 cores), so the model's sweep is scaled down by the reference's slow-down.
    """
    key = (repr(setup.learning), setup.n_states, setup.n_actions, setup.space.levels)
    with _SWEEPS_LOCK:  # (others wait for the first timing of a shape instead of competing)
        known = _SWEEPS.get(key)
        if known is not None:
            return known
        quiet = calibrate()
        measured = _least_sweep(learner, rewards, discount)
        slowdown = max(1.0, _reference_sweep() / quiet) if quiet > 0 else 1.0
        seconds = measured / slowdown
        if len(_SWEEPS) >= MAX_REMEMBERED:
            _SWEEPS.pop(next(iter(_SWEEPS)))
        _SWEEPS[key] = seconds
        return seconds


@functools.lru_cache(maxsize=8)
def evaluation_seconds(n_states: int) -> float:
    """Seconds of one dense policy evaluation (an ``S x S`` linear solve and its matrix) of
    ``n_states`` states on this machine: timed up to :data:`TIMED_EVALUATION_STATES`,
    scaled by ``S**3`` above."""
    if n_states > TIMED_EVALUATION_STATES:
        return (
            evaluation_seconds(TIMED_EVALUATION_STATES) * (n_states / TIMED_EVALUATION_STATES) ** 3
        )
    n = n_states
    rng = np.random.default_rng(0)
    p = rng.random((n, n))
    p /= p.sum(axis=1, keepdims=True)
    m = np.eye(n) - 0.95 * p
    rhs = rng.random((n, 1))
    best = math.inf
    for _ in range(3):
        t0 = time.thread_time()
        np.linalg.solve(m, rhs)
        np.take_along_axis(p, np.zeros((n, 1), dtype=np.int64), axis=1)
        best = min(best, time.thread_time() - t0)
    return best


def _mdp_cost(
    mdp: MDPSolver,
    setup: AgentSetup,
    learner: TransitionOperator,
    rewards: FloatArray,
    bound: float,
) -> SolveCost:
    """The cost of an MDP solver's cold solve of the prior model ``learner`` (``bound``: of
    ``|R|``)."""
    discount = setup.discount
    s = setup.n_states
    if isinstance(mdp, PolicyIteration):
        n = min(mdp.max_iterations, EXPECTED_EVALUATIONS)
        each = evaluation_seconds(s)
        return SolveCost(
            n * each,
            f"exact policy iteration on {s} states: about {n} evaluations of {duration(each)}",
            ("mdp_solver", "n_states"),
        )
    if isinstance(mdp, ValueIteration):
        k = vi_sweeps(mdp.tolerance, mdp.max_iterations, discount, bound)
        each = _sweep_seconds(setup, learner, rewards, discount)
        capped = k >= mdp.max_iterations
        limits = ("max_iterations", "tolerance", "discount") if capped else (
            "tolerance", "discount", "max_iterations")  # fmt: skip
        return SolveCost(k * each, f"value iteration: up to {k} sweeps of {duration(each)}", limits)
    return SolveCost(None, f"{type(mdp).__name__}: not estimated")


def _observed_mdp(setup: AgentSetup) -> MDPSolver | None:
    """For a :class:`~apomdp.solvers.sarsop.SARSOPSolver` when the state is observed exactly,
    the MDP solver its plans run instead of a belief tree; ``None`` otherwise. (Its module,
    and the compiler it loads, are imported already if the planner is one.)"""
    planner = setup.planner
    if type(planner).__name__ != "SARSOPSolver" or setup.observation is not None:
        return None
    from apomdp.solvers.sarsop import SARSOPSolver

    if not isinstance(planner, SARSOPSolver):
        return None
    return planner.observed_mdp_solver(setup.n_states, setup.discount)


def solve_cost(setup: AgentSetup, scheme: RewardScheme, value_span: float = 0.0) -> SolveCost:
    """The estimated cost of one cold solve of ``setup``'s planner on its prior model.

    Parameters
    ----------
    setup
        The agent's setup (its planner, model sizes, discount and learner).
    scheme
        Its reward scheme (its matrix on the prior model bounds the first sweep's change).
    value_span
        ``max V - min V`` of the value functions (weighted), which bounds the state-value
        rewards once the model has learned; the larger of it and the prior model's rewards is
        used.
    """
    planner = setup.planner
    s = setup.n_states
    observed = _observed_mdp(setup)
    if isinstance(planner, QMDPSolver) or observed is not None:
        learner = setup.learning.build(s, setup.n_actions, None, setup.space)
        rewards = np.asarray(scheme.matrix(learner), dtype=np.float64).reshape(s, setup.n_actions)
        bound = max(float(np.max(np.abs(rewards))), float(value_span))
        if isinstance(planner, QMDPSolver):
            mdp = planner.mdp_solver if planner.mdp_solver is not None else default_mdp_solver(s)
            return _mdp_cost(mdp, setup, learner, rewards, bound)
        assert observed is not None
        cost = _mdp_cost(observed, setup, learner, rewards, bound)
        if not isinstance(observed, ValueIteration):
            return cost
        # SARSOP's knobs: its precision sets the tolerance, its timeout stops the sweeps
        timeout = getattr(planner, "timeout", None)
        if timeout is not None and (cost.seconds is None or timeout < cost.seconds):
            return SolveCost(timeout, f"SARSOP observed exactly: {cost.what}, or its timeout "
                             f"of {timeout:g} s", ("timeout",))  # fmt: skip
        return SolveCost(cost.seconds, f"SARSOP observed exactly: {cost.what}",
                         ("precision", "discount", "timeout"))  # fmt: skip
    if type(planner).__name__ == "SARSOPSolver":
        timeout = getattr(planner, "timeout", None)
        if timeout is not None:
            return SolveCost(timeout, f"SARSOP: its timeout of {timeout:g} s", ("timeout",))
        return SolveCost(None, "SARSOP without a timeout: until its bounds meet or stall")
    return SolveCost(None, f"{planner.name}: not estimated")


def limited(planner: Planner, seconds: float | None) -> Planner:
    """``planner`` with a hard time limit of ``seconds`` per solve, if it takes one (a
    dataclass with a ``time_limit`` field, as :class:`~apomdp.solvers.qmdp.QMDPSolver` and
    :class:`~apomdp.solvers.sarsop.SARSOPSolver` are); otherwise unchanged."""
    fields: dict[str, object] = getattr(planner, "__dataclass_fields__", {})
    if seconds is None or "time_limit" not in fields:
        return planner
    limit = getattr(planner, "time_limit", None)
    new = float(seconds if limit is None else min(limit, seconds))
    limited_planner: Planner = dataclasses.replace(planner, time_limit=new)  # type: ignore[type-var]
    return limited_planner
