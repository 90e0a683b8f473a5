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
from apomdp.core.observation import FactoredObservationModel
from apomdp.core.rewards import StateValueFamily
from apomdp.core.values import state_ranks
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
    ranks
        Rank (0 = most valuable) of ``s_i`` under the value functions in effect at step ``i``,
        ranked by the sum of the ``V_k`` (ties towards the higher index): ``(B, n)``.
    true_values
        ``V_w(s_i) = sum_k w_k V_k(s_i)`` under the functions in effect at step ``i``: ``(B, n)``.
    impacts
        ``V_w(s_{i+1}) - V_w(s_i)`` under the functions in effect at step ``i``: ``(B, n)``.
    values
        The trial's initial value functions ``V_k``: ``(B, K, S)``.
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
    ranks: IntArray
    true_values: FloatArray
    impacts: FloatArray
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


def draw_random_functions(
    generators: Sequence[np.random.Generator], n_functions: int, n_states: int
) -> FloatArray:
    """``K`` random integer value functions per trial, ``(B, K, S)``, in ``RANDOM_VALUE_RANGE``."""
    lo, hi = RANDOM_VALUE_RANGE
    return np.stack(
        [g.integers(lo, hi + 1, size=(n_functions, n_states)) for g in generators]
    ).astype(np.float64)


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
    vals = draw_random_functions(generators, n_functions, scenario.n_states)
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
    value_period: int = 0,
    observation_accuracy: float = 1.0,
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
    value_period
        The paper's ``t_V(s)``: every that many steps each trial draws new random value
        functions (same weights); 0 keeps them. Only for scenarios with random values.
    observation_accuracy
        Below 1, the agent only sees each state variable correctly with this probability
        (:class:`~apomdp.core.observation.FactoredObservationModel`); it then acts on an exact
        belief and learns from expected counts. ``R_c`` accumulates ``sum_s b(s) R(s, a)``.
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
    if value_period < 0:
        raise ValidationError("value_period", f"must be >= 0, got {value_period}")
    if value_period and not scenario.random_values:
        raise ValidationError(
            "value_period", f"scenario {scenario.name!r} has fixed value functions to keep"
        )
    t0 = time.perf_counter()
    gens = [np.random.Generator(np.random.PCG64(ss)) for ss in seeds]
    n_s, n_a = scenario.n_states, scenario.n_actions
    user = (users if users is not None else DeterministicUsers()).build(gens, n_s, n_a, iterations)
    state = np.array([g.integers(0, n_s) for g in gens], dtype=np.int64)
    values, weights = draw_values(gens, scenario, reward.n_functions)
    b = len(gens)
    noisy = observation_accuracy < 1.0
    sensor = FactoredObservationModel.from_accuracy(scenario.space, observation_accuracy)
    obs_uniforms = np.stack([g.random(iterations + 1) for g in gens]) if noisy else None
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
        observations=sensor.matrix() if noisy else None,
    )
    if obs_uniforms is not None:
        agent.start(sensor.sample(state, obs_uniforms[:, 0]))
    states = np.zeros((b, iterations + 1), dtype=np.int64)
    actions = np.zeros((b, iterations), dtype=np.int64)
    rewards = np.zeros((b, iterations))
    entropy = np.zeros((b, iterations))
    ranks = np.zeros((b, iterations), dtype=np.int64)
    true_values = np.zeros((b, iterations))
    impacts = np.zeros((b, iterations))
    rows = np.arange(b)
    current = values
    rank_of = state_ranks(current.sum(axis=1))
    objective = (weights[:, :, None] * current).sum(axis=1)
    for i in range(iterations):
        states[:, i] = state
        if obs_uniforms is None:
            action = agent.select(state)
            rewards[:, i] = agent.reward_of(state, action)
        else:
            action = agent.act()
            rewards[:, i] = agent.expected_reward(action)
        actions[:, i] = action
        entropy[:, i] = agent.counts.mean_entropy()
        nxt = user.step(state, action)
        ranks[:, i] = rank_of[rows, state]
        true_values[:, i] = objective[rows, state]
        impacts[:, i] = objective[rows, nxt] - objective[rows, state]
        if obs_uniforms is None:
            agent.integrate(state, action, nxt, replan=i + 1 < iterations)
        else:
            seen = sensor.sample(nxt, obs_uniforms[:, i + 1])
            agent.observe(action, seen, replan=i + 1 < iterations)
        state = nxt
        if value_period and (i + 1) % value_period == 0 and i + 1 < iterations:
            current = draw_random_functions(gens, reward.n_functions, n_s)
            rank_of = state_ranks(current.sum(axis=1))
            objective = (weights[:, :, None] * current).sum(axis=1)
            agent.set_reward(reward.build(current, weights))
        if on_step is not None:
            on_step(b)
    states[:, iterations] = state
    return EpisodeBatch(
        states,
        actions,
        rewards,
        entropy,
        ranks,
        true_values,
        impacts,
        values,
        weights,
        agent.policy_version - 1,
        time.perf_counter() - t0,
    )
