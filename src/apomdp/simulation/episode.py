"""Run the αPOMDP loop against simulated users: one batch of independent trials.

Each trial gets its own random generator (from its own ``SeedSequence``), which draws, in this
order: the user profile, the start state, the value functions (when the scenario does not fix
them) and the MSVR weights. A trial's whole history therefore depends only on its seed, never
on which other trials share its batch or process. Strategies that act or plan at random
(epsilon-greedy, posterior sampling) draw from a second stream per trial, the child
``SeedSequence(seed, spawn_key=(i, 0))`` of trial ``i``'s sequence, so they never shift the
draws of the users or of the value functions: the oracle and every strategy meet the same
users and the same ``V(s)``.

For a benchmark MDP scenario (known ``R(s, a)``), the true value recorded per step is the
expected reward ``R(s_i, a_i)`` of the action taken (so ``mean_value`` is the mean true
reward per step and ``true_impact`` the cumulative true reward), and states are ranked by the
optimal value ``V*`` of the true MDP.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.agent import AlphaPOMDPAgent, Planner
from apomdp.agent.schedule import ReplanSchedule
from apomdp.core.belief import PointBeliefSmoothing
from apomdp.core.exploration import ModelShaping, TrueModelReward
from apomdp.core.learning import DEFAULT_PRIOR, Learning
from apomdp.core.observation import FactoredObservationModel
from apomdp.core.rewards import RewardFamily, RewardScheme
from apomdp.core.transitions import DenseTransitions
from apomdp.core.values import state_ranks
from apomdp.errors import ValidationError
from apomdp.simulation.scenarios import Scenario
from apomdp.simulation.users import DeterministicUsers, ScenarioUsers, SimulatedUser, UserModel
from apomdp.solvers.mdp import PolicyIteration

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


def strategy_generator(seed: np.random.SeedSequence) -> np.random.Generator:
    """The second random stream of a trial: ``SeedSequence(seed, spawn_key=(i, 0))``."""
    child = np.random.SeedSequence(
        seed.entropy, spawn_key=(*seed.spawn_key, 0), pool_size=seed.pool_size
    )
    return np.random.Generator(np.random.PCG64(child))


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


def run_episodes(
    scenario: Scenario,
    reward: RewardFamily,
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
    learning: Learning | None = None,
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
    learning
        How the agent learns ``T`` (forgetting, window, factored; ``None``: flat counts, the
        paper's). ``prior`` replaces its own prior; a factored model without declared parents
        takes the scenario's.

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
    user = scenario_users(scenario, users).build(gens, n_s, n_a, iterations)
    if scenario.start is None:
        state = np.array([g.integers(0, n_s) for g in gens], dtype=np.int64)
    else:
        cdf = np.cumsum(scenario.start)
        draws = np.array([g.random() for g in gens])
        state = np.minimum(np.searchsorted(cdf, draws, side="right"), n_s - 1).astype(np.int64)
    b = len(gens)
    if scenario.is_mdp:
        assert scenario.rewards is not None
        v_star = optimal_values(scenario, discount)
        values = np.broadcast_to(v_star, (b, 1, n_s)).copy()
        weights = np.ones((b, 1))
    else:
        values, weights = draw_values(gens, scenario, reward.n_functions)
    noisy = observation_accuracy < 1.0
    sensor = FactoredObservationModel.from_accuracy(scenario.space, observation_accuracy)
    obs_uniforms = np.stack([g.random(iterations + 1) for g in gens]) if noisy else None
    scheme = build_scheme(reward, scenario, values, weights, user)
    rule = reward.action_rule()
    random_scheme = isinstance(scheme, ModelShaping) and scheme.stochastic
    rng = [strategy_generator(ss) for ss in seeds] if (rule or random_scheme) else None
    learner = None
    if learning is not None and not learning.is_default:
        learning = replace(learning, prior=prior)
        if learning.factored and learning.parents is None and scenario.parents is not None:
            learning = replace(learning, parents=scenario.parents)
        learner = learning.build(n_s, n_a, b, scenario.space)
    agent = AlphaPOMDPAgent(
        n_s,
        n_a,
        scheme,
        planner,
        schedule,
        discount=discount,
        prior=prior,
        smoothing=smoothing,
        batch=b,
        observations=sensor.matrix() if noisy else None,
        learner=learner,
        action_rule=rule,
        rng=rng,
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
    true_reward = (
        np.broadcast_to(scenario.rewards, (b, n_s, n_a)) if scenario.rewards is not None else None
    )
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
        if true_reward is None:
            true_values[:, i] = objective[rows, state]
            impacts[:, i] = objective[rows, nxt] - objective[rows, state]
        else:
            true_values[:, i] = true_reward[rows, state, action]
            impacts[:, i] = true_values[:, i]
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
            agent.set_reward(build_scheme(reward, scenario, current, weights, user))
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
