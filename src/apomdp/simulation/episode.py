"""Run the αPOMDP loop against simulated users: one batch of independent trials.

Each trial gets its own random generator (from its own ``SeedSequence``), laid out as
:mod:`apomdp.scenarios.draws` describes: a trial's whole history depends only on its seed,
never on which other trials share its batch or process.

For a benchmark MDP scenario (known ``R(s, a)``), the true value recorded per step is the
expected reward ``R(s_i, a_i)`` of the action taken (so ``mean_value`` is the mean true
reward per step and ``true_impact`` the cumulative true reward), and states are ranked by the
optimal value ``V*`` of the true MDP.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.setup import AgentSetup, build_agent
from apomdp.errors import ValidationError
from apomdp.exploration.schemes import TrueModelReward
from apomdp.priors.population import PopulationPrior
from apomdp.problem.transitions import DenseTransitions
from apomdp.problem.values import state_ranks, top_value_mask
from apomdp.rewards.schemes import RewardFamily, RewardScheme
from apomdp.scenarios import Scenario
from apomdp.scenarios.draws import draw_random_functions, draw_values, strategy_generator
from apomdp.simulation.users import DeterministicUsers, ScenarioUsers, SimulatedUser, UserModel
from apomdp.solvers.mdp import PolicyIteration

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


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
    top_values
        Whether ``s_i``'s value (the sum of the ``V_k`` in effect at step ``i``, as for
        ``ranks``) is at least the third-largest value, ties included (:func:`top_value_mask`):
        ``(B, n)``. ``None`` for a batch that does not record it, whose value functions must
        then be ``values`` for the whole trial (never redrawn).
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
    top_values: BoolArray | None = None

    @property
    def n_trials(self) -> int:
        """Batch size."""
        return int(self.actions.shape[0])


def scenario_users(scenario: Scenario, users: UserModel | None) -> UserModel:
    """The user model of a scenario: its own dynamics for a benchmark MDP, else ``users``."""
    if not scenario.is_mdp:
        return users if users is not None else DeterministicUsers()
    if users is None or isinstance(users, DeterministicUsers | ScenarioUsers):
        assert scenario.dynamics is not None
        return ScenarioUsers(scenario.dynamics, scenario.name)
    raise ValidationError(
        "users",
        f"scenario {scenario.name!r} has its own dynamics; other users do not apply",
    )


def optimal_values(scenario: Scenario, discount: float) -> FloatArray:
    """``V*`` of a benchmark MDP's true model (exact policy iteration)."""
    assert scenario.rewards is not None and scenario.dynamics is not None
    sol = PolicyIteration().solve(DenseTransitions(scenario.dynamics), scenario.rewards, discount)
    return np.asarray(sol.values, dtype=np.float64)


def build_scheme(
    reward: RewardFamily,
    scenario: Scenario,
    values: FloatArray,
    weights: FloatArray,
    user: SimulatedUser,
) -> RewardScheme:
    """The batch's reward scheme: on the value functions, or on a benchmark's known ``R``;
    the oracle is bound to the users' true dynamics."""
    if scenario.is_mdp:
        assert scenario.rewards is not None
        r = np.broadcast_to(scenario.rewards, (values.shape[0], *scenario.rewards.shape))
        scheme = reward.build_fixed(np.array(r))
    else:
        scheme = reward.build(values, weights)
    if reward.needs_true_model:
        if not isinstance(scheme, TrueModelReward):
            raise ValidationError("reward", f"{reward.name} needs a true-model scheme")
        scheme = scheme.with_truth(user.true_model)
    return scheme


def _start_states(scenario: Scenario, gens: Sequence[np.random.Generator]) -> IntArray:
    """One start state per trial: uniform, or from the scenario's start distribution."""
    n_s = scenario.n_states
    if scenario.start is None:
        return np.array([g.integers(0, n_s) for g in gens], dtype=np.int64)
    cdf = np.cumsum(scenario.start)
    draws = np.array([g.random() for g in gens])
    return np.minimum(np.searchsorted(cdf, draws, side="right"), n_s - 1).astype(np.int64)


def run_episodes(
    setup: AgentSetup,
    scenario: Scenario,
    iterations: int,
    seeds: Sequence[np.random.SeedSequence],
    users: UserModel | None = None,
    value_period: int = 0,
    on_step: Callable[[int], None] | None = None,
    prior: PopulationPrior | None = None,
) -> EpisodeBatch:
    """Run ``len(seeds)`` independent trials of ``iterations`` steps, vectorised.

    Parameters
    ----------
    setup
        The agents' setup (reward family, solver, ``t_c``, learner, how users are observed);
        with a noisy sensor the agent acts on an exact belief, learns from expected counts,
        and ``R_c`` accumulates ``sum_s b(s) R(s, a)``.
    scenario
        Spaces and (optionally fixed) value functions; a benchmark MDP's dynamics and reward.
    iterations
        Steps per trial (``n``).
    seeds
        One seed sequence per trial.
    users
        How simulated users are drawn (default: the paper's deterministic users).
    value_period
        The paper's ``t_V(s)``: every that many steps each trial draws new random value
        functions (same weights); 0 keeps them. Only for scenarios with random values.
    on_step
        Optional callable ``f(n_trials)`` invoked after every step (progress reporting).
    prior
        A population prior every user's learner starts from (``None``: the setup's flat prior).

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
    family = setup.reward
    user = scenario_users(scenario, users).build(gens, n_s, n_a, iterations)
    state = _start_states(scenario, gens)
    b = len(gens)
    if scenario.is_mdp:
        values = np.broadcast_to(optimal_values(scenario, setup.discount), (b, 1, n_s)).copy()
        weights = np.ones((b, 1))
    else:
        values, weights = draw_values(gens, scenario, family.n_functions)
    sensor = setup.observation
    uniforms = np.stack([g.random(iterations + 1) for g in gens]) if sensor else None

    def seen(s: IntArray, i: int) -> IntArray:
        """What the agent observes of states ``s`` at step ``i``."""
        return s if sensor is None or uniforms is None else sensor.sample(s, uniforms[:, i])

    scheme = build_scheme(family, scenario, values, weights, user)
    rng = [strategy_generator(ss) for ss in seeds] if setup.draws(scheme).any else None
    agent = build_agent(setup, scheme, b, rng, prior)
    agent.start(seen(state, 0))
    states = np.zeros((b, iterations + 1), dtype=np.int64)
    actions = np.zeros((b, iterations), dtype=np.int64)
    rewards = np.zeros((b, iterations))
    entropy = np.zeros((b, iterations))
    ranks = np.zeros((b, iterations), dtype=np.int64)
    top_values = np.zeros((b, iterations), dtype=np.bool_)
    true_values = np.zeros((b, iterations))
    impacts = np.zeros((b, iterations))
    rows = np.arange(b)
    rank_of = state_ranks(values.sum(axis=1))
    top_of = top_value_mask(values.sum(axis=1))
    objective = (weights[:, :, None] * values).sum(axis=1)
    true_reward = (
        np.broadcast_to(scenario.rewards, (b, n_s, n_a)) if scenario.rewards is not None else None
    )
    for i in range(iterations):
        states[:, i] = state
        action = agent.act()
        rewards[:, i] = agent.reward_of(action)
        actions[:, i] = action
        entropy[:, i] = agent.counts.mean_entropy()
        nxt = user.step(state, action)
        ranks[:, i] = rank_of[rows, state]
        top_values[:, i] = top_of[rows, state]
        if true_reward is None:
            true_values[:, i] = objective[rows, state]
            impacts[:, i] = objective[rows, nxt] - objective[rows, state]
        else:
            true_values[:, i] = true_reward[rows, state, action]
            impacts[:, i] = true_values[:, i]
        agent.observe(action, seen(nxt, i + 1), replan=i + 1 < iterations)
        state = nxt
        if value_period and (i + 1) % value_period == 0 and i + 1 < iterations:
            current = draw_random_functions(gens, family.n_functions, n_s)
            rank_of = state_ranks(current.sum(axis=1))
            top_of = top_value_mask(current.sum(axis=1))
            objective = (weights[:, :, None] * current).sum(axis=1)
            agent.set_reward(build_scheme(family, scenario, current, weights, user))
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
        top_values,
    )
