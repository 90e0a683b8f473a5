"""The oracle: exact planning on the true dynamics, and the regret / t_3-ratio statistics."""

import dataclasses
import math

import numpy as np
import pytest

from apomdp.agent.agent import AlphaPOMDPAgent
from apomdp.agent.schedule import Every
from apomdp.config import registry
from apomdp.errors import ValidationError
from apomdp.experiments.condition import Condition
from apomdp.experiments.grid import condition_params
from apomdp.experiments.oracle import (
    Z95,
    compare,
    mean_interval,
    oracle_condition,
    oracle_key,
    ratio_interval,
    regret_band,
    regret_curves,
)
from apomdp.experiments.runner import run_chunk
from apomdp.exploration.schemes import TrueModelReward
from apomdp.exploration.strategies import OracleFamily
from apomdp.learning.learners import Learning
from apomdp.rewards.state_value import SVR, StateValueReward
from apomdp.simulation.users import ChangingUsers, DeterministicUsers, StochasticUsers
from apomdp.solvers.mdp import PolicyIteration
from apomdp.solvers.qmdp import QMDPSolver


def q_iteration(t, r, gamma, tol=1e-12):
    """Independent value iteration on ``t[a, s, s']`` and ``r[s, a]``."""
    q = np.zeros_like(r)
    while True:
        new = r + gamma * np.einsum("ast,t->sa", t, q.max(axis=1))
        if np.abs(new - q).max() < tol:
            return new
        q = new


def gens(seed, n):
    return [np.random.default_rng([seed, i]) for i in range(n)]


@pytest.mark.parametrize(
    "users", [DeterministicUsers(), StochasticUsers(support=3, concentration=0.5)]
)
def test_the_oracle_is_value_iteration_on_the_true_model(users):
    b, s_n, a_n, gamma = 4, 7, 3, 0.9
    user = users.build(gens(1, b), s_n, a_n, 20)
    values = np.stack([g.integers(1, 101, s_n) for g in gens(2, b)]).astype(float)
    scheme = TrueModelReward(SVR(values)).with_truth(user.true_model)
    agent = AlphaPOMDPAgent(
        s_n, a_n, scheme, QMDPSolver(PolicyIteration()), discount=gamma, batch=b
    )
    t = user.transition_tensor()  # (B, A, S, S)
    for i in range(b):
        r = np.einsum("ast,t->sa", t[i], values[i]) - values[i][:, None]  # SVR on the truth
        q = q_iteration(t[i], r, gamma)
        np.testing.assert_allclose(agent.plan_result.mdp.q[i], q, atol=1e-8)
        # SVR is potential shaping of the reward V(s'): Q = (1 - gamma) Q_{V(s')} - V(s).
        q_v = q_iteration(t[i], np.einsum("ast,t->sa", t[i], values[i]), gamma)
        np.testing.assert_allclose(q, (1 - gamma) * q_v - values[i][:, None], atol=1e-8)
        # The policy acts greedily on it, state by state (exact beliefs).
        acts = [
            agent.plan_result.policy.action(np.tile(np.eye(s_n)[s], (b, 1)))[i] for s in range(s_n)
        ]
        np.testing.assert_array_equal(acts, q.argmax(1))


def test_the_oracle_replans_only_when_the_dynamics_change():
    b, s_n, a_n, gamma = 3, 5, 2, 0.9
    user = ChangingUsers(change_at=4).build(gens(3, b), s_n, a_n, 10)
    values = np.tile(np.arange(1.0, s_n + 1), (b, 1))
    scheme = TrueModelReward(SVR(values)).with_truth(user.true_model)
    agent = AlphaPOMDPAgent(s_n, a_n, scheme, QMDPSolver(), Every(1), discount=gamma, batch=b)
    state = np.zeros(b, dtype=int)
    versions = []
    agent.start(state)
    for _ in range(8):
        action = agent.act()
        nxt = user.step(state, action)
        agent.observe(action, nxt)
        versions.append(agent.policy_version)
        state = nxt
    # The first re-plan after the change (after reaction 4) is the only one.
    assert versions == [1, 1, 1, 2, 2, 2, 2, 2]
    t = user.transition_tensor()
    for i in range(b):
        r = np.einsum("ast,t->sa", t[i], values[i]) - values[i][:, None]
        np.testing.assert_allclose(
            agent.plan_result.mdp.q[i], q_iteration(t[i], r, gamma), atol=1e-6
        )


def test_oracle_condition_keeps_users_and_seeds_and_plans_on_the_truth():
    cond = Condition(
        scenario=registry.scenario("reduced"),
        reward=registry.reward_family("beb", params={"beta_v": 5}),
        trials=4,
        iterations=12,
        seed=9,
        users=registry.users("noisy"),
        learning=Learning(forgetting=0.9),
        value_period=5,
    )
    o = oracle_condition(cond)
    assert o.reward.name == "oracle" and isinstance(o.planner, QMDPSolver)
    assert o.schedule == Every(1) and o.learning == Learning() and o.solver_name == "qmdp"
    for f in ("scenario", "users", "seed", "trials", "iterations", "value_period", "discount"):
        assert getattr(o, f) == getattr(cond, f)
    assert oracle_key(condition_params(o)) == oracle_key(condition_params(cond))
    other = dataclasses.replace(cond, seed=10)
    assert oracle_key(condition_params(other)) != oracle_key(condition_params(cond))
    a = run_chunk(cond, 0, 4, lambda n: None)
    b = run_chunk(o, 0, 4, lambda n: None)
    # Same users, start states and value functions (the strategy's draws are separate).
    np.testing.assert_array_equal(a.states[:, 0], b.states[:, 0])
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(
        b.true_values[:, :5], b.values[np.arange(4)[:, None], 0, b.states[:, :5]]
    )


def test_the_oracle_of_msvr_pursues_the_same_weighted_values():
    cond = Condition(
        scenario=registry.scenario("reduced"),
        reward=registry.reward_family("msvr"),
        trials=3,
        iterations=6,
    )
    o = oracle_condition(cond)
    assert o.reward.n_functions == 3
    a = run_chunk(cond, 0, 3, lambda n: None)
    b = run_chunk(o, 0, 3, lambda n: None)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.weights, b.weights)
    scheme = OracleFamily(3).build(b.values, b.weights)
    assert isinstance(scheme.base, StateValueReward)
    np.testing.assert_allclose(
        scheme.base.effective_values, (b.weights[:, :, None] * b.values).sum(1)
    )
    svr = dataclasses.replace(cond, reward=registry.reward_family("svr"))
    assert oracle_key(condition_params(svr)) != oracle_key(condition_params(cond))
    with pytest.raises(ValidationError, match="n_functions"):
        OracleFamily(0)


def test_oracle_regret_against_itself_is_zero_and_positive_for_a_learner():
    base = Condition(
        scenario=registry.scenario("reduced"),
        reward=registry.reward_family("svr"),
        trials=40,
        iterations=30,
        seed=2,
    )
    learner = run_chunk(base, 0, 40, lambda n: None)
    oracle = run_chunk(oracle_condition(base), 0, 40, lambda n: None)
    zero = regret_curves(oracle.true_values, oracle.true_values)
    assert np.all(zero == 0)
    curves = regret_curves(learner.true_values, oracle.true_values)
    np.testing.assert_allclose(
        curves[:, -1], oracle.true_values.sum(1) - learner.true_values.sum(1)
    )
    m, lo, _ = regret_band(curves)
    assert m[-1] > 0 and lo[-1] > 0  # knowing the dynamics pays, significantly


def test_regret_curves_and_band_by_hand():
    agent = np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]])
    oracle = np.array([[2.0, 2.0, 5.0], [1.0, 1.0, 1.0], [9.0, 9.0, 9.0]])  # one extra trial
    curves = regret_curves(agent, oracle)
    np.testing.assert_array_equal(curves, [[1, 1, 3], [1, 2, 3]])
    m, lo, hi = regret_band(curves)
    np.testing.assert_allclose(m, [1, 1.5, 3])
    half = Z95 * np.array([0.0, math.sqrt(0.5), 0.0]) / math.sqrt(2)
    np.testing.assert_allclose(hi - m, half)
    np.testing.assert_allclose(m - lo, half)
    with pytest.raises(ValidationError, match="shapes"):
        regret_curves(agent, oracle[:, :2])
    with pytest.raises(ValidationError, match="trials"):
        regret_curves(oracle, agent)


def test_mean_and_ratio_intervals_by_hand():
    iv = mean_interval(np.array([1.0, 2.0, 3.0, 4.0]))
    assert iv.mean == 2.5 and iv.n == 4
    half = 1.959963984540054 * math.sqrt(5 / 3) / 2
    assert iv.high - iv.mean == pytest.approx(half) and iv.mean - iv.low == pytest.approx(half)
    a = np.array([10.0, 20.0, 30.0])
    o = np.array([20.0, 30.0, 50.0])
    r = ratio_interval(a, o)
    assert r.mean == pytest.approx(60 / 100)
    # Delta method: var(mean a / mean o) = (s_a^2 - 2 r s_ao + r^2 s_o^2) / (n mu_o^2).
    s_aa, s_oo, s_ao = 100.0, 233.33333333333334, 150.0
    var = (s_aa - 2 * 0.6 * s_ao + 0.36 * s_oo) / (3 * (100 / 3) ** 2)
    assert r.high - r.mean == pytest.approx(Z95 * math.sqrt(var))
    assert math.isnan(ratio_interval(a, np.zeros(3)).mean)
    assert math.isnan(ratio_interval(a[:1], o[:1]).low)


def test_the_ratio_interval_covers_the_true_ratio_95_percent_of_the_time():
    rng = np.random.default_rng(0)
    n, reps, mu_a, mu_o = 60, 2000, 30.0, 50.0
    cov = np.array([[64.0, 40.0], [40.0, 100.0]])
    hits = 0
    for _ in range(reps):
        x = rng.multivariate_normal([mu_a, mu_o], cov, size=n)
        iv = ratio_interval(x[:, 0], x[:, 1])
        hits += iv.low <= mu_a / mu_o <= iv.high
    assert abs(hits / reps - 0.95) < 4 * math.sqrt(0.95 * 0.05 / reps)


def test_compare_combines_regret_and_t3():
    agent_t3 = np.array([40.0, 60.0])
    oracle_t3 = np.array([80.0, 100.0])
    agent_v = np.array([[1.0, 1.0], [2.0, 2.0]])
    oracle_v = np.array([[3.0, 3.0], [2.0, 4.0]])
    cmp = compare(agent_t3, agent_v, oracle_t3, oracle_v)
    assert cmp.regret.mean == pytest.approx((4 + 2) / 2)
    assert cmp.top3_ratio.mean == pytest.approx(50 / 90)
    assert cmp.top3_gap.mean == pytest.approx(40.0) and cmp.oracle_top3.mean == 90.0
    d = cmp.as_dict()
    assert set(d) == {"regret", "top3_ratio", "top3_gap", "oracle_top3"}
    assert d["top3_gap"] == [40.0, 40.0, 40.0]  # identical gaps: a zero-width interval
