"""Posterior sampling, epsilon-greedy and per-user streams (core/exploration, core/streams)."""

import numpy as np
import pytest
from scipy import stats

from apomdp.errors import ValidationError
from apomdp.exploration.schemes import (
    EpsilonGreedy,
    PosteriorSamplingReward,
)
from apomdp.exploration.strategies import (
    EpsilonGreedyFamily,
    PosteriorSamplingFamily,
)
from apomdp.learning.counts import TransitionCounts
from apomdp.learning.streams import BatchRandom
from apomdp.rewards.state_value import SVR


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
