"""R-MAX: the optimistic model and its reward (core/optimistic)."""

import numpy as np
import pytest

from apomdp.agent.agent import AlphaPOMDPAgent
from apomdp.errors import ValidationError
from apomdp.exploration.optimistic import OptimisticModel, RMaxReward
from apomdp.exploration.strategies import (
    RMaxFamily,
)
from apomdp.learning.counts import TransitionCounts
from apomdp.learning.factored import FactoredCounts
from apomdp.problem.spaces import StateSpace
from apomdp.problem.transitions import DenseTransitions
from apomdp.rewards.state_value import SVR
from apomdp.solvers.mdp import PolicyIteration, ValueIteration
from apomdp.solvers.qmdp import QMDPSolver
from tests.learned import V, value_iteration
from tests.operator_checks import check_operator_against_dense

# ---------------------------------------------------------------------------------- R-MAX
GAMMA = 0.9
DEST = np.array([[1, 2], [3, 0], [4, 2], [0, 1], [2, 4]])  # Gamma(s, a), 5 states, 2 actions
VALUES = np.array([3.0, 10.0, 1.0, 7.0, 5.0])
VISITED = [(0, 0), (1, 0), (3, 1), (2, 1), (4, 1)]


def brafman_tennenholtz_q(reward_sas, r_max, known, gamma):
    """R-MAX as defined by Brafman & Tennenholtz (2002), on a deterministic user.

    Known pairs follow the (exact, m = 1) empirical model; every unknown pair leads to the
    fictitious absorbing state G0 in which every action earns ``r_max``.
    """
    s_n, a_n = DEST.shape
    t = np.zeros((a_n, s_n + 1, s_n + 1))
    r = np.zeros((s_n + 1, a_n))
    for s in range(s_n):
        for a in range(a_n):
            if known[s, a]:
                t[a, s, DEST[s, a]] = 1.0
                r[s, a] = reward_sas(s, a, DEST[s, a])
            else:
                t[a, s, s_n] = 1.0
                r[s, a] = r_max
    t[:, s_n, s_n] = 1.0
    r[s_n] = r_max
    return value_iteration(t, r, gamma)[:s_n]


def test_rmax_m1_on_a_deterministic_user_is_brafman_tennenholtz():
    counts = TransitionCounts(5, 2)
    for s, a in VISITED:
        counts.record(s, a, DEST[s, a])
    known = counts.visits() >= 1
    scheme = RMaxFamily(m=1, discount=GAMMA).build(VALUES[None, :], np.ones(1))
    assert isinstance(scheme, RMaxReward)
    model = scheme.planning_model(counts, GAMMA, None)
    q = PolicyIteration().solve(model, scheme.matrix(model), GAMMA).q
    # In SVR units an unknown pair is worth exactly V_max - V(s) (reach the best state, stay).
    np.testing.assert_allclose(q[~known], (VALUES.max() - VALUES[:, None].repeat(2, 1))[~known])
    # SVR is the reward V(s') shifted by a potential: Q_SVR = (1 - gamma) Q_{V(s')} - V(s).
    # R-MAX with reward V(s') and R_max = V_max values unknown pairs at V_max / (1 - gamma).
    q_bt = brafman_tennenholtz_q(lambda s, a, s2: VALUES[s2], VALUES.max(), known, GAMMA)
    np.testing.assert_allclose(q, (1 - GAMMA) * q_bt - VALUES[:, None], atol=1e-9)
    # Known pairs: the SVR reward plus the discounted best value of the destination.
    for s in range(5):
        for a in range(2):
            if known[s, a]:
                d = DEST[s, a]
                want = VALUES[d] - VALUES[s] + GAMMA * q[d].max()
                assert q[s, a] == pytest.approx(want, abs=1e-9)


def test_rmax_through_the_agent_matches_the_definition_after_every_sample():
    reward = RMaxReward(SVR(VALUES), known_after=1, discount=GAMMA)
    agent = AlphaPOMDPAgent(5, 2, reward, QMDPSolver(PolicyIteration()), discount=GAMMA)
    # Before any sample everything is unknown: Q = V_max - V(s) for every action.
    np.testing.assert_allclose(agent.plan_result.mdp.q, np.repeat(10.0 - VALUES[:, None], 2, 1))
    known = np.zeros((5, 2), dtype=bool)
    for s, a in VISITED:
        agent.start(s)  # the pairs are visited out of order: restart at s each time
        agent.observe(a, DEST[s, a])
        known[s, a] = True
        q_bt = brafman_tennenholtz_q(lambda s, a, s2: VALUES[s2], 10.0, known, GAMMA)
        np.testing.assert_allclose(
            agent.plan_result.mdp.q, (1 - GAMMA) * q_bt - VALUES[:, None], atol=1e-8
        )
    # The greedy action goes for the unexplored optimism or the best known path.
    agent.start(2)
    assert int(agent.act()) == int(np.argmax(agent.plan_result.mdp.q[2]))


def test_rmax_on_a_known_reward_values_unknown_pairs_at_rmax_over_one_minus_gamma():
    rew = np.array([[0.0, 1.0], [2.0, 0.5], [0.0, 0.0], [3.0, 1.0], [0.0, 4.0]])
    scheme = RMaxFamily(m=1, discount=GAMMA).build_fixed(rew)
    counts = TransitionCounts(5, 2)
    model = scheme.planning_model(counts, GAMMA, None)
    q = PolicyIteration().solve(model, scheme.matrix(model), GAMMA).q
    np.testing.assert_allclose(q, np.full((5, 2), 4.0 / (1 - GAMMA)))  # R_max / (1 - gamma)
    for s, a in VISITED:
        counts.record(s, a, DEST[s, a])
    known = counts.visits() >= 1
    model = scheme.planning_model(counts, GAMMA, None)
    q = PolicyIteration().solve(model, scheme.matrix(model), GAMMA).q
    q_bt = brafman_tennenholtz_q(lambda s, a, s2: rew[s, a], 4.0, known, GAMMA)
    np.testing.assert_allclose(q, q_bt, atol=1e-8)


def test_rmax_known_rows_are_the_maximum_likelihood_estimate_and_m_counts():
    counts = TransitionCounts(3, 2, prior=0.5)  # a big prior, which R-MAX ignores
    counts.record([0, 0, 0, 1], [1, 1, 1, 0], [2, 2, 0, 1])
    scheme = RMaxReward(SVR(V), known_after=2, discount=0.5)
    model = scheme.planning_model(counts, 0.5, None)
    assert isinstance(model, OptimisticModel)
    np.testing.assert_array_equal(model.known, [[False, True], [False, False], [False, False]])
    t = model.dense()
    np.testing.assert_allclose(t[1, 0], [1 / 3, 0, 2 / 3])  # (s=0, a=1): N = [1, 0, 2], n = 3
    assert t.sum() == pytest.approx(1.0)  # every other row is unknown: all zeros
    r = scheme.matrix(model)
    assert r[0, 1] == pytest.approx((1 * 1 + 2 * 4) / 3 - 1)
    np.testing.assert_allclose(r[1:], V.max() - np.repeat(V[1:, None], 2, 1))
    # A plain learned model is classified on the fly (same rewards).
    np.testing.assert_allclose(scheme.matrix(counts), r)
    with pytest.raises(ValidationError, match="m: must be >= 1"):
        RMaxFamily(m=0.5)
    with pytest.raises(ValidationError, match="needs a learned model"):
        scheme.planning_model(DenseTransitions(np.full((2, 3, 3), 1 / 3)), 0.5, None)


def test_optimistic_model_operator_is_consistent_for_flat_and_factored_learners():
    rng = np.random.default_rng(3)
    flat = TransitionCounts(4, 3, batch=2)
    flat.record(
        rng.integers(0, 4, 30),
        rng.integers(0, 3, 30),
        rng.integers(0, 4, 30),
        trial=rng.integers(0, 2, 30),
    )
    model = OptimisticModel(flat, flat.visits() >= 2)
    check_operator_against_dense(model, rng)
    t = model.dense()
    n = flat.counts()
    known = np.swapaxes(flat.visits() >= 2, -1, -2)[..., None]  # batch + (A, S, 1)
    np.testing.assert_allclose(t, np.where(known, n / np.maximum(n.sum(-1, keepdims=True), 1), 0))
    sub = model.subset(np.array([1]))
    np.testing.assert_allclose(sub.dense()[0], t[1])
    np.testing.assert_array_equal(sub.known[0], model.known[1])
    space = StateSpace(("x", "y"), (2, 2))
    fac = FactoredCounts(space, 3, batch=2)
    fac.record(
        rng.integers(0, 4, 30),
        rng.integers(0, 3, 30),
        rng.integers(0, 4, 30),
        trial=rng.integers(0, 2, 30),
    )
    known_f = fac.visits() >= 1
    fmodel = OptimisticModel(fac, known_f)
    check_operator_against_dense(fmodel, rng)
    np.testing.assert_allclose(
        fmodel.dense(), np.where(np.swapaxes(known_f, -1, -2)[..., None], fac.dense(), 0)
    )
    np.testing.assert_allclose(fmodel.subset(np.array([0])).dense()[0], fmodel.dense()[0])


def test_rmax_batches_solve_the_same_by_value_and_policy_iteration():
    # Value iteration drops converged models from the batch (OptimisticModel.subset).
    rng = np.random.default_rng(2)
    b, s_n = 8, 4
    space = StateSpace(("x", "y"), (2, 2))
    for learner in (TransitionCounts(s_n, 2, batch=b), FactoredCounts(space, 2, batch=b)):
        n = rng.integers(0, 25, b)  # very different amounts of data per learner
        trial = np.repeat(np.arange(b), n)
        learner.record(
            rng.integers(0, s_n, trial.size),
            rng.integers(0, 2, trial.size),
            rng.integers(0, s_n, trial.size),
            trial=trial,
        )
        values = rng.integers(1, 101, (b, 1, s_n)).astype(float)
        scheme = RMaxFamily(m=2, discount=GAMMA).build(values, np.ones((b, 1)))
        model = scheme.planning_model(learner, GAMMA, None)
        r = scheme.matrix(model)
        exact = PolicyIteration().solve(model, r, GAMMA).q
        vi = ValueIteration(tolerance=1e-11, max_iterations=10_000).solve(model, r, GAMMA)
        assert len(set(vi.iterations.tolist())) > 1  # the batch really shrank
        np.testing.assert_allclose(vi.q, exact, atol=1e-8)
        for i in range(b):
            t = model.dense()[i]
            np.testing.assert_allclose(exact[i], value_iteration(t, r[i], GAMMA), atol=1e-8)
