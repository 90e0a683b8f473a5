"""Exploration strategies: bonuses on hand-computed counts, R-MAX, PSRL, epsilon-greedy."""

import math

import numpy as np
import pytest
from scipy import stats
from scipy.special import digamma

from apomdp.agent.agent import AlphaPOMDPAgent
from apomdp.agent.schedule import Every
from apomdp.core.bonuses import BEBBonus, MBIEBonus, ShapedReward
from apomdp.core.counts import TransitionCounts
from apomdp.core.exploration import (
    EpsilonGreedy,
    PosteriorSamplingReward,
    TrueModelReward,
    reward_units,
    v_units,
)
from apomdp.core.factored import FactoredCounts
from apomdp.core.optimistic import OptimisticModel, RMaxReward
from apomdp.core.rewards import SVR, FixedReward, StateValueFamily
from apomdp.core.spaces import StateSpace
from apomdp.core.strategies import (
    CountBonusFamily,
    EpsilonGreedyFamily,
    InformationGainFamily,
    OracleFamily,
    PosteriorSamplingFamily,
    RMaxFamily,
)
from apomdp.core.streams import BatchRandom
from apomdp.core.transitions import DenseTransitions
from apomdp.errors import ValidationError
from apomdp.experiments.runner import trial_seeds
from apomdp.simulation.episode import run_episodes
from apomdp.simulation.scenarios import builtin
from apomdp.simulation.setup import agent_setup
from apomdp.solvers.mdp import PolicyIteration, ValueIteration
from apomdp.solvers.qmdp import QMDPSolver
from tests.core.operator_checks import check_operator_against_dense


def value_iteration(t, r, gamma, tol=1e-13):
    """Independent Q-value iteration: ``t[a, s, s']`` (rows may be sub-stochastic), ``r[s, a]``."""
    q = np.zeros_like(r)
    for _ in range(100_000):
        new = r + gamma * np.einsum("ast,t->sa", t, q.max(axis=1))
        if np.abs(new - q).max() < tol:
            return new
        q = new
    raise AssertionError("value iteration did not converge")


# A small learned model: 3 states, 2 actions, prior 1e-3.
# Samples: (s=0, a=0) -> 1, 1, 2, 1 (n = 4), (s=1, a=1) -> 0 (n = 1); other pairs unvisited.
V = np.array([1.0, 2.0, 4.0])
PRIOR = 1e-3


def small_counts():
    c = TransitionCounts(3, 2, prior=PRIOR)
    c.record([0, 0, 0, 0, 1], [0, 0, 0, 0, 1], [1, 1, 2, 1, 0])
    return c


def hand_svr():
    """``sum_s' P(s'|s,a) V(s') - V(s)`` with ``P = (prior + N) / (3 prior + n)``, by hand."""
    n = np.zeros((3, 2, 3))
    n[0, 0] = [0, 3, 1]
    n[1, 1] = [1, 0, 0]
    p = (PRIOR + n) / (3 * PRIOR + n.sum(-1, keepdims=True))
    return p @ V - V[:, None]


def test_reward_units_convert_v_units_by_one_minus_gamma():
    assert reward_units(20.0, 0.95) == pytest.approx(1.0)
    assert reward_units(10.0, 0.9) == pytest.approx(1.0)
    assert v_units(1.0, 0.95) == pytest.approx(20.0)
    assert v_units(reward_units(7.5, 0.8), 0.8) == pytest.approx(7.5)


def test_hand_svr_matches_the_learned_model():
    c = small_counts()
    np.testing.assert_allclose(c.visits(), [[4, 0], [0, 1], [0, 0]])
    # (0, 0): P = (1e-3 + [0, 3, 1]) / 4.003 -> E[V] = (1e-3*7 + 3*2 + 4) / 4.003
    assert hand_svr()[0, 0] == pytest.approx((0.007 + 10.0) / 4.003 - 1.0)
    np.testing.assert_allclose(SVR(V).matrix(c), hand_svr(), rtol=1e-12)


def test_mbie_eb_bonus_is_beta_over_sqrt_n_with_beta_in_v_units():
    c = small_counts()
    fam = CountBonusFamily(MBIEBonus(), beta_v=10.0, discount=0.9)
    assert fam.name == "mbie-eb"
    assert fam.beta == pytest.approx(1.0)  # 10 V points * (1 - 0.9)
    assert fam.params() == {"beta_v": 10.0, "beta": fam.beta}
    r = fam.build(V[None, :], np.ones(1)).matrix(c)
    # n = 4 -> 1/2; n = 1 -> 1; n = 0 counts as a single visit -> 1.
    bonus = np.array([[0.5, 1.0], [1.0, 1.0], [1.0, 1.0]])
    np.testing.assert_allclose(r, hand_svr() + fam.beta * bonus, rtol=1e-12)
    # beta_v = 40 at gamma = 0.95 is 2 reward units: (0, 0) gets 2 / sqrt(4) = 1.
    fam2 = CountBonusFamily(MBIEBonus(), beta_v=40.0, discount=0.95)
    r2 = fam2.build(V[None, :], np.ones(1)).matrix(c)
    assert r2[0, 0] - hand_svr()[0, 0] == pytest.approx(1.0)


def test_beb_bonus_is_beta_over_one_plus_n():
    c = small_counts()
    fam = CountBonusFamily(BEBBonus(), beta_v=20.0, discount=0.95)
    assert fam.beta == pytest.approx(1.0)
    r = fam.build(V[None, :], np.ones(1)).matrix(c)
    bonus = np.array([[1 / 5, 1.0], [1.0, 1 / 2], [1.0, 1.0]])
    np.testing.assert_allclose(r, hand_svr() + bonus, rtol=1e-9)
    # The bonus alone, on a batch of two learners.
    b = TransitionCounts(3, 2, batch=2)
    b.record([0, 0, 2], [1, 1, 0], [2, 2, 2], trial=[0, 0, 1])
    np.testing.assert_allclose(
        BEBBonus().values(b)[:, [0, 2], [1, 0]], [[1 / 3, 1.0], [1.0, 1 / 2]]
    )


def test_count_bonus_on_a_known_reward_and_zero_beta_is_the_base():
    c = small_counts()
    rew = np.arange(6.0).reshape(3, 2)
    r = CountBonusFamily(MBIEBonus(), 20.0, 0.95).build_fixed(rew).matrix(c)
    np.testing.assert_allclose(r, rew + np.array([[0.5, 1.0], [1.0, 1.0], [1.0, 1.0]]))
    r0 = CountBonusFamily(BEBBonus(), 0.0).build(V[None, :], np.ones(1)).matrix(c)
    np.testing.assert_allclose(r0, hand_svr(), rtol=1e-12)
    with pytest.raises(ValidationError, match="bonus: must be a count bonus"):
        CountBonusFamily("ucb")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="beta_v"):
        CountBonusFamily(BEBBonus(), beta_v=-1.0)
    with pytest.raises(ValidationError, match="needs a learned model"):
        BEBBonus().values(DenseTransitions(np.full((2, 3, 3), 1 / 3)))


def dirichlet_gain_bits(alpha):
    """``H(E theta) - E[H(theta)]`` for ``Dir(alpha)``, written out independently (bits)."""
    a = np.asarray(alpha, dtype=float)
    a0 = a.sum()
    p = a / a0
    h_pred = -(p * np.log(p)).sum()
    e_h = digamma(a0 + 1) - (p * digamma(a + 1)).sum()
    return (h_pred - e_h) / math.log(2)


def test_isvr_ig_bonus_is_weight_per_bit_times_the_dirichlet_gain():
    c = small_counts()
    fam = InformationGainFamily(info_weight_v=20.0, discount=0.95)
    assert fam.name == "isvr-ig" and fam.weight_per_bit == pytest.approx(1.0)
    assert fam.params() == {"info_weight_v": 20.0, "weight_per_bit": fam.weight_per_bit}
    r = fam.build(V[None, :], np.ones(1)).matrix(c)
    n = c.counts()  # (A, S, S)
    gain = np.array([[dirichlet_gain_bits(PRIOR + n[a, s]) for a in range(2)] for s in range(3)])
    # An unvisited row with a tiny prior: one sample nearly reveals theta, gain ~ log2(3).
    assert gain[2, 0] == pytest.approx(math.log2(3), abs=0.02)
    np.testing.assert_allclose(r, hand_svr() + gain, rtol=1e-9, atol=1e-12)
    r3 = InformationGainFamily(60.0, 0.95).build(V[None, :], np.ones(1)).matrix(c)
    np.testing.assert_allclose(r3 - hand_svr(), 3 * gain, rtol=1e-9, atol=1e-12)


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


# ----------------------------------------------------------------------------------- PSRL
def test_posterior_samples_are_valid_seeded_and_centred_on_the_posterior_mean():
    counts = TransitionCounts(4, 2)
    counts.record([0, 0, 0, 1, 1, 3], [0, 0, 0, 1, 1, 0], [1, 1, 2, 3, 3, 0])
    scheme = PosteriorSamplingFamily(pseudo_count=0.5).build(np.zeros((1, 1, 4)), np.ones((1, 1)))
    assert isinstance(scheme, PosteriorSamplingReward) and scheme.stochastic
    one = scheme.planning_model(counts, 0.95, BatchRandom([np.random.default_rng(11)])).dense()
    assert one.shape == (2, 4, 4)
    assert np.all(one >= 0)
    np.testing.assert_allclose(one.sum(-1), 1.0, atol=1e-12)
    again = counts.posterior_sample(0.5, [np.random.default_rng(11)]).dense()
    np.testing.assert_array_equal(one, again)  # same seed, same sample
    other = counts.posterior_sample(0.5, [np.random.default_rng(12)]).dense()
    assert np.abs(other - one).max() > 0.01  # a different seed, a different sample
    # The mean of many samples is the posterior mean (0.5 + N) / (4 * 0.5 + n).
    g = np.random.default_rng(0)
    draws = np.stack([counts.posterior_sample(0.5, [g]).dense() for _ in range(4000)])
    n = counts.counts()
    mean = (0.5 + n) / (2.0 + n.sum(-1, keepdims=True))
    var = mean * (1 - mean) / (2.0 + n.sum(-1, keepdims=True) + 1)  # Dirichlet marginal
    se = np.sqrt(var / draws.shape[0])
    assert np.all(np.abs(draws.mean(0) - mean) < 5 * se)
    np.testing.assert_allclose(draws.var(0), var, rtol=0.12)


def test_posterior_sample_marginals_are_beta_even_for_tiny_pseudo_counts():
    # 2000 rows with N = [0, 1]: theta_0 ~ Beta(0.5, 1.5) under pseudo-count 0.5.
    counts = TransitionCounts(2, 2000)
    counts.record(np.zeros(2000, dtype=int), np.arange(2000), np.ones(2000, dtype=int))
    theta = counts.posterior_sample(0.5, [np.random.default_rng(5)]).dense()[:, 0, 0]
    assert stats.kstest(theta, stats.beta(0.5, 1.5).cdf).pvalue > 1e-3
    # With pseudo-count 1e-3 an unvisited row is almost one-hot but never all zero.
    tiny = counts.posterior_sample(1e-3, [np.random.default_rng(6)]).dense()[:, 1, :]
    np.testing.assert_allclose(tiny.sum(-1), 1.0)
    assert np.mean(tiny.max(-1) > 0.99) > 0.95
    assert abs(np.mean(tiny[:, 0] > 0.5) - 0.5) < 0.05  # each side equally likely


def test_psrl_batch_users_draw_from_their_own_streams():
    counts = TransitionCounts(3, 2, batch=3)
    counts.record([0, 1, 2], [1, 1, 0], [2, 0, 1])
    gens = [np.random.default_rng([9, i]) for i in range(3)]
    batch = counts.posterior_sample(0.1, gens).dense()
    alone = TransitionCounts(3, 2, batch=1)
    alone.record([1], [1], [0])
    single = alone.posterior_sample(0.1, [np.random.default_rng([9, 1])]).dense()
    np.testing.assert_array_equal(batch[1], single[0])
    with pytest.raises(ValidationError, match="generators"):
        counts.posterior_sample(0.1, gens[:2])
    with pytest.raises(ValidationError, match="pseudo_count"):
        counts.posterior_sample(0.0, gens)
    scheme = PosteriorSamplingReward(SVR(np.zeros(3)), 0.1)
    with pytest.raises(ValidationError, match="rng"):
        scheme.planning_model(counts, 0.9, None)
    with pytest.raises(ValidationError, match="pseudo_count"):
        PosteriorSamplingFamily(pseudo_count=0.0)


# ------------------------------------------------------------------------- epsilon-greedy
def test_epsilon_greedy_reproduces_its_uniform_stream_exactly():
    n, eps, n_actions, greedy = 20_000, 0.3, 4, 2
    rule = EpsilonGreedy(eps)
    rng = BatchRandom([np.random.default_rng(5)])
    got = np.array([int(rule.choose(np.asarray(greedy), n_actions, rng)) for _ in range(n)])
    u = np.random.default_rng(5).random(2 * n).reshape(n, 2)  # two uniforms per action
    want = np.where(u[:, 0] < eps, (u[:, 1] * n_actions).astype(int), greedy)
    np.testing.assert_array_equal(got, want)
    freq = np.bincount(got, minlength=n_actions) / n
    expect = np.full(n_actions, eps / n_actions)
    expect[greedy] += 1 - eps  # 0.775 greedy, 0.075 each other action
    se = np.sqrt(expect * (1 - expect) / n)
    assert np.all(np.abs(freq - expect) < 4 * se)


def test_epsilon_greedy_batches_are_independent_and_extremes_hold():
    greedy = np.array([0, 1, 2])
    gens = [np.random.default_rng([4, i]) for i in range(3)]
    rule = EpsilonGreedy(0.5)
    rb = BatchRandom(gens, block=7)
    batch = np.stack([rule.choose(greedy, 3, rb) for _ in range(500)])
    alone = BatchRandom([np.random.default_rng([4, 1])], block=256)
    single = np.array([int(rule.choose(np.asarray(1), 3, alone)) for _ in range(500)])
    np.testing.assert_array_equal(batch[:, 1], single)
    never = BatchRandom([np.random.default_rng(1)] * 1)
    assert all(int(EpsilonGreedy(0.0).choose(np.asarray(2), 3, never)) == 2 for _ in range(200))
    always = BatchRandom([np.random.default_rng(2)])
    picks = [int(EpsilonGreedy(1.0).choose(np.asarray(2), 3, always)) for _ in range(3000)]
    assert abs(np.mean(np.array(picks) == 2) - 1 / 3) < 0.03
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValidationError, match="epsilon"):
            EpsilonGreedy(bad)
    with pytest.raises(ValidationError, match="streams"):
        rule.choose(greedy, 3, BatchRandom(gens[:2]))
    fam = EpsilonGreedyFamily(0.25)
    assert fam.name == "egreedy" and fam.params() == {"epsilon": 0.25}
    assert fam.action_rule() == EpsilonGreedy(0.25)


def test_batch_random_is_independent_of_the_block_size():
    a = BatchRandom([np.random.default_rng(3)], block=5)
    b = BatchRandom([np.random.default_rng(3)], block=1000)
    xa = np.concatenate([a.uniforms(k)[0] for k in (3, 1, 7, 2, 9)])
    xb = np.concatenate([b.uniforms(k)[0] for k in (3, 1, 7, 2, 9)])
    np.testing.assert_array_equal(xa, xb)
    np.testing.assert_array_equal(xa, np.random.default_rng(3).random(22))
    with pytest.raises(ValidationError):
        BatchRandom([])


# --------------------------------------------------------------- strategies in the loop
SEEDS = trial_seeds(3, 0, 6)


def episodes(family, seeds=SEEDS, iterations=25):
    sc = builtin("reduced")
    return run_episodes(agent_setup(sc, family, QMDPSolver(), Every(1)), sc, iterations, seeds)


def test_zero_knobs_reduce_to_svr_exactly():
    svr = episodes(StateValueFamily("svr", 1, 0.0))
    for fam in (
        EpsilonGreedyFamily(0.0),
        CountBonusFamily(MBIEBonus(), 0.0),
        CountBonusFamily(BEBBonus(), 0.0),
        InformationGainFamily(0.0),
    ):
        got = episodes(fam)
        np.testing.assert_array_equal(got.actions, svr.actions, err_msg=fam.name)
        np.testing.assert_array_equal(got.states, svr.states, err_msg=fam.name)
        np.testing.assert_array_equal(got.true_values, svr.true_values)


def test_random_strategies_are_reproducible_and_batch_independent():
    for fam in (EpsilonGreedyFamily(0.3), PosteriorSamplingFamily(0.01)):
        a = episodes(fam)
        b = episodes(fam)
        np.testing.assert_array_equal(a.actions, b.actions)
        solo = episodes(fam, seeds=SEEDS[4:5])
        np.testing.assert_array_equal(a.actions[4], solo.actions[0], err_msg=fam.name)
        # The strategy's own draws do not shift the users or start states (paired with SVR).
        svr = episodes(StateValueFamily("svr", 1, 0.0))
        np.testing.assert_array_equal(a.states[:, 0], svr.states[:, 0])
        np.testing.assert_array_equal(a.values, svr.values)
    eg = episodes(EpsilonGreedyFamily(1.0), iterations=60)
    # epsilon = 1 acts uniformly at random: each of the 3 actions about a third of the time.
    freq = np.bincount(eg.actions.ravel(), minlength=3) / eg.actions.size
    np.testing.assert_allclose(freq, 1 / 3, atol=0.06)


def test_strategy_families_build_their_schemes():
    vals, w = VALUES[None, :], np.ones(1)
    assert isinstance(RMaxFamily(2.0, 0.9).build(vals, w), RMaxReward)
    assert RMaxFamily(2.0).params() == {"m": 2.0} and RMaxFamily().name == "rmax"
    assert isinstance(CountBonusFamily(BEBBonus(), 3.0).build(vals, w), ShapedReward)
    assert isinstance(
        PosteriorSamplingFamily(0.2).build_fixed(np.zeros((5, 2))), PosteriorSamplingReward
    )
    assert PosteriorSamplingFamily(0.2).params() == {"pseudo_count": 0.2}
    oracle = OracleFamily()
    assert oracle.name == "oracle" and oracle.needs_true_model
    scheme = oracle.build(vals, w)
    assert isinstance(scheme, TrueModelReward) and scheme.cold_start and not scheme.stochastic
    with pytest.raises(ValidationError, match="dynamics"):
        scheme.planning_model(TransitionCounts(5, 2), 0.9, None)
    for fam in (RMaxFamily(), CountBonusFamily(), InformationGainFamily(), EpsilonGreedyFamily()):
        assert fam.n_functions == 1 and fam.info_weight == 0.0 and not fam.needs_true_model
    assert isinstance(RMaxFamily().build_fixed(np.ones((5, 2))).base, FixedReward)
