import numpy as np
import pytest

from apomdp.agent.agent import AlphaPOMDPAgent
from apomdp.agent.schedule import Every, Never
from apomdp.core.rewards import ISVR, SVR
from apomdp.errors import ValidationError
from apomdp.solvers.qmdp import QMDPSolver


def two_state_agent(reward, schedule=None):
    return AlphaPOMDPAgent(2, 2, reward, QMDPSolver(), schedule or Every(1))


def test_hand_traced_svr_run():
    # V = (0, 10); the user goes to state 1 after action 0 and to state 0 after action 1.
    agent = two_state_agent(SVR([0.0, 10.0]))
    np.testing.assert_allclose(agent.rewards, [[5.0, 5.0], [-5.0, -5.0]])  # 5 - V(s), uniform rows
    s, trace = 0, []
    for _ in range(5):
        a = int(agent.select(s))  # all ties at first: lowest action
        trace.append((s, a))
        s2 = 1 if a == 0 else 0
        agent.integrate(s, a, s2)
        s = s2
    assert trace == [(0, 0), (1, 0), (1, 0), (1, 0), (1, 0)]
    assert agent.rewards[0, 0] == pytest.approx(10 * 1.001 / 1.002)
    assert agent.rewards[1, 0] == pytest.approx(10 * 4.001 / 4.002 - 10)
    np.testing.assert_array_equal(agent.counts.counts()[0], [[0, 1], [0, 4]])
    assert agent.steps == 5 and agent.policy_version == 6


def test_never_replanning_keeps_the_first_policy():
    agent = two_state_agent(ISVR([0.0, 10.0]), Never())
    first = agent.policy
    for _ in range(3):
        agent.integrate(0, 0, 1)
    assert agent.policy is first and agent.policy_version == 1
    agent.replan()
    assert agent.policy is not first and agent.policy_version == 2


def test_batched_agent_equals_single_agents():
    rng = np.random.default_rng(0)
    b, n_s, n_a = 4, 9, 3
    values = rng.integers(1, 101, size=(b, n_s)).astype(float)
    user = rng.integers(0, n_s, size=(b, n_s, n_a))
    batch = AlphaPOMDPAgent(n_s, n_a, ISVR(values), QMDPSolver(), batch=b)
    singles = [AlphaPOMDPAgent(n_s, n_a, ISVR(values[i]), QMDPSolver()) for i in range(b)]
    s = rng.integers(0, n_s, size=b)
    for _ in range(30):
        a = batch.select(s)
        for i in range(b):
            assert int(singles[i].select(s[i])) == int(a[i])
            assert float(singles[i].reward_of(s[i], a[i])) == float(batch.reward_of(s, a)[i])
        s2 = user[np.arange(b), s, a]
        batch.integrate(s, a, s2)
        for i in range(b):
            singles[i].integrate(s[i], a[i], s2[i])
        s = s2
    for i in range(b):
        assert np.array_equal(singles[i].policy.alphas, batch.policy.alphas[i])


def test_bad_input_is_rejected_without_learning():
    agent = two_state_agent(SVR([0.0, 10.0]))
    with pytest.raises(ValidationError, match="state"):
        agent.integrate(2, 0, 1)
    with pytest.raises(ValidationError, match="action"):
        agent.integrate(0, 5, 1)
    assert agent.steps == 0 and agent.counts.n_samples == 0
    with pytest.raises(ValidationError, match="discount"):
        AlphaPOMDPAgent(2, 2, SVR([0.0, 1.0]), QMDPSolver(), discount=1.0)
