"""Run the αPOMDP loop against simulated users: one batch of independent trials.

Each trial gets its own random generator (from its own ``SeedSequence``), which draws, in this
order: the user profile, the start state, the value functions (when the scenario does not fix
them) and the MSVR weights. A trial's whole history therefore depends only on its seed, never
on which other trials share its batch or process.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.agent import AlphaPOMDPAgent, Planner
from apomdp.agent.schedule import ReplanSchedule
from apomdp.core.belief import PointBeliefSmoothing
from apomdp.core.learning import DEFAULT_PRIOR
from apomdp.core.rewards import StateValueFamily
from apomdp.errors import ValidationError
from apomdp.simulation.scenarios import Scenario
from apomdp.simulation.users import DeterministicUsers, UserModel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Random value functions are integers drawn uniformly from this closed range (the original).
RANDOM_VALUE_RANGE = (1, 100)


@dataclass(frozen=True, eq=False)
class EpisodeBatch:
    """Time series of a batch of trials (first axis: trial).

    Attributes
    ----------
    states
        Flat state before each action, plus the final state: ``(B, n + 1)``.
    actions
        ``(B, n)``.
    rewards
        Model reward ``R(s_i, a_i)`` at the time of acting (includes any bonus): ``(B, n)``.
    entropy
        Mean transition entropy ``H(T)`` before integrating sample ``i``: ``(B, n)``.
    values
        The trial's value functions ``V_k``: ``(B, K, S)``.
    weights
        Their weights: ``(B, K)``.
    replans
        Number of re-plans per trial (same for the whole batch).
    seconds
        Wall time of the whole batch.
    """

    states: IntArray
    actions: IntArray
    rewards: FloatArray
    entropy: FloatArray
    values: FloatArray
    weights: FloatArray
    replans: int
    seconds: float

    @property
    def n_trials(self) -> int:
        """Batch size."""
        return int(self.actions.shape[0])

    @property
    def n_iterations(self) -> int:
        """Iterations per trial."""
        return int(self.actions.shape[1])


def draw_values(
    generators: Sequence[np.random.Generator], scenario: Scenario, n_functions: int
) -> tuple[FloatArray, FloatArray]:
    """Per-trial ``V_k`` ``(B, K, S)`` and weights ``(B, K)``.

    Fixed scenario values are repeated; otherwise each trial draws ``K`` integer functions in
    ``RANDOM_VALUE_RANGE`` and, for ``K > 1``, weights ``rand(K)`` normalised to sum to one.
    """
    b = len(generators)
    if not scenario.random_values:
        v = np.broadcast_to(scenario.value_array(), (b, *scenario.value_array().shape)).copy()
        w = np.broadcast_to(np.asarray(scenario.weights), (b, len(scenario.weights))).copy()
        return v.astype(np.float64), w.astype(np.float64)
    lo, hi = RANDOM_VALUE_RANGE
    vals = np.stack(
        [g.integers(lo, hi + 1, size=(n_functions, scenario.n_states)) for g in generators]
    ).astype(np.float64)
    if n_functions == 1:
        w = np.ones((b, 1))
    else:
        raw = np.stack([g.random(n_functions) for g in generators])
        w = raw / raw.sum(axis=1, keepdims=True)
    return vals, w


def run_episodes(
    scenario: Scenario,
    reward: StateValueFamily,
    planner: Planner,
    schedule: ReplanSchedule,
    iterations: int,
    seeds: Sequence[np.random.SeedSequence],
    users: UserModel | None = None,
    discount: float = 0.95,
    prior: float = DEFAULT_PRIOR,
    smoothing: PointBeliefSmoothing | None = None,
    on_step: Callable[[int], None] | None = None,
) -> EpisodeBatch:
    """Run ``len(seeds)`` independent trials of ``iterations`` steps, vectorised.

    Parameters
    ----------
    scenario
        Spaces and (optionally fixed) value functions.
    reward
        The reward family (SVR / ISVR / MSVR).
    planner
        The POMDP solver.
    schedule
        Re-plan schedule (``t_c``).
    iterations
        Steps per trial (``n``).
    seeds
        One seed sequence per trial.
    users
        How simulated users are drawn (default: the paper's deterministic users).
    discount, prior, smoothing
        Model parameters (paper defaults).
    on_step
        Optional callable ``f(n_trials)`` invoked after every step (progress reporting).

    Returns
    -------
    EpisodeBatch
        The time series.
    """
    if iterations < 1:
        raise ValidationError("iterations", f"must be >= 1, got {iterations}")
    if len(seeds) < 1:
        raise ValidationError("trials", "must be >= 1")
    t0 = time.perf_counter()
    gens = [np.random.Generator(np.random.PCG64(ss)) for ss in seeds]
    n_s, n_a = scenario.n_states, scenario.n_actions
    user = (users if users is not None else DeterministicUsers()).build(gens, n_s, n_a, iterations)
    state = np.array([g.integers(0, n_s) for g in gens], dtype=np.int64)
    values, weights = draw_values(gens, scenario, reward.n_functions)
    b = len(gens)
    agent = AlphaPOMDPAgent(
        n_s,
        n_a,
        reward.build(values, weights),
        planner,
        schedule,
        discount=discount,
        prior=prior,
        smoothing=smoothing,
        batch=b,
    )
    states = np.zeros((b, iterations + 1), dtype=np.int64)
    actions = np.zeros((b, iterations), dtype=np.int64)
    rewards = np.zeros((b, iterations))
    entropy = np.zeros((b, iterations))
    for i in range(iterations):
        states[:, i] = state
        action = agent.select(state)
        actions[:, i] = action
        rewards[:, i] = agent.reward_of(state, action)
        entropy[:, i] = agent.counts.mean_entropy()
        nxt = user.step(state, action)
        agent.integrate(state, action, nxt, replan=i + 1 < iterations)
        state = nxt
        if on_step is not None:
            on_step(b)
    states[:, iterations] = state
    return EpisodeBatch(
        states,
        actions,
        rewards,
        entropy,
        values,
        weights,
        agent.policy_version - 1,
        time.perf_counter() - t0,
    )
