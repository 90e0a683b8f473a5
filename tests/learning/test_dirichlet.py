"""The Dirichlet information gain (core/dirichlet) and the learners' gains."""

import math

import numpy as np
import pytest
from scipy.special import digamma

from apomdp.errors import ValidationError
from apomdp.learning.counts import TransitionCounts
from apomdp.learning.dirichlet import dirichlet_information_gain


def entropy_bits(p):
    p = np.asarray(p, dtype=float)
    return -(p * np.log2(p)).sum(-1)


# ------------------------------------------------------------------- information gain
@pytest.mark.parametrize("alpha", [[0.5, 1.0, 2.0, 3.0], [0.2, 0.2], [4.0, 1.0, 0.3]])
def test_dirichlet_information_gain_matches_monte_carlo(alpha):
    a = np.array(alpha)
    rng = np.random.default_rng(42)
    n = 200_000
    theta = rng.dirichlet(a, size=n)
    # Outcome x ~ theta, then I(x; theta) = E[log p(x | theta) - log p(x)], p(x) = alpha / a0.
    u = rng.random(n)
    x = np.minimum((np.cumsum(theta, axis=1) < u[:, None]).sum(axis=1), a.size - 1)
    p_pred = a / a.sum()
    terms = np.log(theta[np.arange(n), x]) - np.log(p_pred[x])
    mi = terms.mean() / math.log(2)
    se = terms.std() / math.sqrt(n) / math.log(2)
    got = float(dirichlet_information_gain(a))
    assert abs(got - mi) < 4 * se + 1e-4
    # The same as H(predictive) - E[H(theta)] estimated from the theta draws alone.
    with np.errstate(divide="ignore", invalid="ignore"):
        h_theta = -np.where(theta > 0, theta * np.log2(theta), 0.0).sum(axis=1)
    mi2 = entropy_bits(p_pred) - h_theta.mean()
    assert abs(got - mi2) < 4 * h_theta.std() / math.sqrt(n) + 1e-4


def test_information_gain_vanishes_while_the_entropy_of_a_random_row_does_not():
    gains, entropies = [], []
    for n in (3, 30, 300, 3000):
        c = TransitionCounts(3, 1)
        c.record(np.zeros(n, dtype=int), np.zeros(n, dtype=int), np.arange(n) % 3)
        gains.append(float(c.information_gain()[0, 0]))
        entropies.append(float(c.entropy()[0, 0]))
        # Asymptotically I = (K - 1) / (2 n ln 2) bits for K = 3 outcomes.
        if n == 3000:
            assert gains[-1] * n * math.log(2) == pytest.approx(1.0, rel=1e-3)
    assert gains == sorted(gains, reverse=True) and gains[-1] < 1e-3
    assert all(h > 1.58 for h in entropies)  # log2(3) = 1.585, never drops
    # A deterministic row: both vanish.
    c = TransitionCounts(3, 1)
    c.record(np.zeros(50, dtype=int), np.zeros(50, dtype=int), np.ones(50, dtype=int))
    assert c.information_gain()[0, 0] < 1e-3 and c.entropy()[0, 0] < 1e-3


def test_counts_information_gain_is_the_dirichlet_gain_of_every_row():
    rng = np.random.default_rng(0)
    c = TransitionCounts(5, 3, prior=0.01, batch=2)
    c.record(
        rng.integers(0, 5, 60),
        rng.integers(0, 3, 60),
        rng.integers(0, 5, 60),
        weight=rng.random(60),
        trial=rng.integers(0, 2, 60),
    )
    alpha = 0.01 + np.swapaxes(c.counts(), -2, -3)  # batch + (S, A, S)
    np.testing.assert_allclose(
        c.information_gain(), dirichlet_information_gain(alpha), rtol=1e-10, atol=1e-13
    )
    # One row by hand.
    a = alpha[1, 2, 0]
    a0 = a.sum()
    hand = (
        math.log(a0)
        - (a * np.log(a)).sum() / a0
        - digamma(a0 + 1)
        + (a * digamma(a + 1)).sum() / a0
    ) / math.log(2)
    assert c.information_gain()[1, 2, 0] == pytest.approx(hand, rel=1e-10)
    with pytest.raises(ValidationError, match="alpha"):
        dirichlet_information_gain([1.0, 0.0])
