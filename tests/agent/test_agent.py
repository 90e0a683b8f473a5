import numpy as np
import pytest

from apomdp.agent.agent import AlphaPOMDPAgent
from apomdp.agent.schedule import Every, Never
from apomdp.beliefs.updaters import NoisyObservation
from apomdp.errors import ValidationError
from apomdp.learning.counts import TransitionCounts
from apomdp.rewards.state_value import ISVR, SVR
from apomdp.solvers.qmdp import QMDPSolver


def two_state_agent(reward, schedule=None, **kw):
    return AlphaPOMDPAgent(2, 2, reward, QMDPSolver(), schedule or Every(1), **kw)


def test_hand_traced_svr_run():
    # V = (0, 10); the user goes to state 1 after action 0 and to state 0 after action 1.
    agent = two_state_agent(SVR([0.0, 10.0]))
    np.testing.assert_allclose(agent.rewards, [[5.0, 5.0], [-5.0, -5.0]])  # 5 - V(s), uniform rows
    s, trace = 0, []
    agent.start(s)
    for _ in range(5):
        a = int(agent.act())  # all ties at first: lowest action
        assert float(agent.reward_of(a)) == agent.rewards[s, a]
        trace.append((s, a))
        s2 = 1 if a == 0 else 0
        agent.observe(a, s2)
        s = s2
    assert trace == [(0, 0), (1, 0), (1, 0), (1, 0), (1, 0)]
    assert agent.rewards[0, 0] == pytest.approx(10 * 1.001 / 1.002)
    assert agent.rewards[1, 0] == pytest.approx(10 * 4.001 / 4.002 - 10)
    np.testing.assert_array_equal(agent.counts.counts()[0], [[0, 1], [0, 4]])
    assert agent.steps == 5 and agent.policy_version == 6
    # The policy sees the original's smoothed point belief on the last observed state.
    np.testing.assert_allclose(agent.belief, np.array([1e-3, 1000.0]) / 1000.001)


def test_never_replanning_keeps_the_first_policy():
    agent = two_state_agent(ISVR([0.0, 10.0]), Never())
    first = agent.policy
    agent.start(0)
    for _ in range(3):
        agent.observe(0, 0)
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
    batch.start(s)
    for i in range(b):
        singles[i].start(s[i])
    for _ in range(30):
        a = batch.act()
        for i in range(b):
            assert int(singles[i].act()) == int(a[i])
            assert float(singles[i].reward_of(a[i])) == float(batch.reward_of(a)[i])
        s2 = user[np.arange(b), s, a]
        batch.observe(a, s2)
        for i in range(b):
            singles[i].observe(a[i], s2[i])
        s = s2
    for i in range(b):
        assert np.array_equal(singles[i].policy.alphas, batch.policy.alphas[i])


def test_bad_input_is_rejected_without_learning():
    agent = two_state_agent(SVR([0.0, 10.0]))
    with pytest.raises(ValidationError, match="call start"):
        agent.observe(0, 1)
    with pytest.raises(ValidationError, match=r"observation: must be in 0\.\.1"):
        agent.start(2)
    agent.start(0)
    with pytest.raises(ValidationError, match="observation"):
        agent.observe(0, 2)
    with pytest.raises(ValidationError, match="action"):
        agent.observe(5, 1)
    assert agent.steps == 0 and agent.counts.n_samples == 0
    with pytest.raises(ValidationError, match="discount"):
        AlphaPOMDPAgent(2, 2, SVR([0.0, 1.0]), QMDPSolver(), discount=1.0)
    with pytest.raises(ValidationError, match="prior: give the prior to the learner"):
        two_state_agent(SVR([0.0, 1.0]), learner=TransitionCounts(2, 2), prior=0.1)


def test_checkpoint_and_restore_undo_a_step_completely():
    agent = two_state_agent(ISVR([0.0, 10.0]))
    agent.start(0)
    agent.observe(int(agent.act()), 1)
    before = dict(vars(agent))
    counts = agent.counts.counts().copy()
    cp = agent.checkpoint()
    agent.observe(int(agent.act()), 0)
    assert agent.steps == 2 and agent.policy_version == 3
    agent.restore(cp)
    after = vars(agent)
    assert set(after) == set(before)
    for key, value in before.items():
        if key == "counts":  # the checkpoint's copy, with the same numbers
            np.testing.assert_array_equal(after[key].counts(), counts)
        else:
            assert after[key] is value, key
    # ... and the next step is exactly what it would have been.
    twin = two_state_agent(ISVR([0.0, 10.0]))
    twin.start(0)
    twin.observe(int(twin.act()), 1)
    for a in (agent, twin):
        a.observe(int(a.act()), 1)
    np.testing.assert_array_equal(agent.policy.alphas, twin.policy.alphas)
    np.testing.assert_array_equal(agent.counts.counts(), twin.counts.counts())


def test_noisy_observation_learns_the_pair_posterior():
    # Two states, one action that keeps the state; the sensor reads it right with p = 0.8.
    z = np.array([[[0.8, 0.2], [0.2, 0.8]]])
    agent = AlphaPOMDPAgent(
        2, 1, SVR([0.0, 1.0]), QMDPSolver(), Never(), updater=NoisyObservation(z, min_weight=0)
    )
    agent.start(0)
    np.testing.assert_allclose(agent.belief, [0.8, 0.2])  # uniform prior, one reading
    agent.observe(0, 0)
    # T is uniform under the prior: P(s, s' | o) ∝ b(s) * 1/2 * Z(o | s').
    joint = np.array([[0.8 * 0.8, 0.8 * 0.2], [0.2 * 0.8, 0.2 * 0.2]])
    joint /= joint.sum()
    np.testing.assert_allclose(agent.counts.counts()[0], joint, atol=1e-12)
    np.testing.assert_allclose(agent.belief, joint.sum(axis=0))
    # The model reward at acting time is its expectation under the belief.
    r = agent.rewards[:, 0]
    assert float(agent.reward_of(0)) == pytest.approx(float(agent.belief @ r))
    with pytest.raises(ValidationError, match=r"observation: must be in 0\.\.1"):
        agent.observe(0, 2)
