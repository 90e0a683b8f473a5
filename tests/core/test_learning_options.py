"""Information gain, posterior sampling helpers, forgetting, sliding windows, Learning options."""

import math

import numpy as np
import pytest
from scipy.special import digamma

from apomdp.core.counts import TransitionCounts
from apomdp.core.dirichlet import dirichlet_information_gain
from apomdp.core.factored import FactoredCounts
from apomdp.core.forgetting import DecayingCounts, WindowedCounts
from apomdp.core.learners import Learning
from apomdp.core.spaces import StateSpace
from apomdp.errors import ValidationError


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


# -------------------------------------------------------------------------- forgetting
def random_samples(seed, n, s=4, a=2, b=None):
    rng = np.random.default_rng(seed)
    out = [rng.integers(0, s, n), rng.integers(0, a, n), rng.integers(0, s, n)]
    if b is not None:
        out.append(rng.integers(0, b, n))
    return out


@pytest.mark.parametrize("mode", ["pair", "global"])
def test_forgetting_one_is_bit_identical_to_no_forgetting(mode):
    plain = TransitionCounts(4, 2, batch=3)
    decay = DecayingCounts(4, 2, 1.0, mode, batch=3)
    built = Learning(forgetting=1.0, forgetting_mode=mode).build(4, 2, batch=3)
    s, a, s2, b = random_samples(1, 40, b=3)
    for i in range(0, 40, 2):  # two samples per call
        for c in (plain, decay, built):
            c.record(s[i : i + 2], a[i : i + 2], s2[i : i + 2], trial=b[i : i + 2])
    for other in (decay, built):
        for what in ("counts", "probabilities", "entropy", "visits", "information_gain"):
            np.testing.assert_array_equal(getattr(other, what)(), getattr(plain, what)())
        np.testing.assert_array_equal(other.n_samples, plain.n_samples)


def test_pair_forgetting_by_hand():
    c = DecayingCounts(3, 2, 0.5, "pair", prior=1e-3)
    c.record(0, 0, 1)
    c.record(0, 0, 2)  # row (0, 0) decays first: [0, 0.5, 0] + [0, 0, 1]
    c.record(1, 1, 0)  # another row: (0, 0) untouched
    c.record(0, 0, 1)  # [0, 0.25, 0.5] + [0, 1, 0]
    n = c.counts()
    np.testing.assert_allclose(n[0, 0], [0.0, 1.25, 0.5])
    np.testing.assert_allclose(n[1, 1], [1.0, 0.0, 0.0])
    assert n.sum() == pytest.approx(2.75)
    np.testing.assert_allclose(c.visits(), [[1.75, 0], [0, 1.0], [0, 0]])
    assert c.n_samples == pytest.approx(2.75)
    p = c.probabilities()
    np.testing.assert_allclose(p[0, 0], (1e-3 + np.array([0, 1.25, 0.5])) / (3e-3 + 1.75))
    np.testing.assert_allclose(c.entropy(), np.swapaxes(entropy_bits(p), 0, 1), rtol=1e-10)


def test_global_forgetting_by_hand():
    c = DecayingCounts(3, 2, 0.5, "global", batch=2)
    c.record([0], [0], [1], trial=[0])
    c.record([1], [1], [0], trial=[0])  # learner 0 decays everything: (0,0,1) -> 0.5
    c.record([2], [0], [2], trial=[1])  # learner 1 only: learner 0 unchanged
    c.record([0], [0], [1], trial=[0])  # (0,0,1): 0.25 + 1, (1,1,0): 0.5
    n = c.counts()
    assert n[0, 0, 0, 1] == pytest.approx(1.25) and n[0, 1, 1, 0] == pytest.approx(0.5)
    assert n[1, 0, 2, 2] == pytest.approx(1.0)
    np.testing.assert_allclose(c.n_samples, [1.75, 1.0])
    p = c.probabilities()
    np.testing.assert_allclose(c.entropy(), np.swapaxes(entropy_bits(p), -1, -2), rtol=1e-10)
    alpha = 1e-3 + np.swapaxes(n, -2, -3)
    np.testing.assert_allclose(c.information_gain(), dirichlet_information_gain(alpha), rtol=1e-9)


def test_forgetting_weights_follow_lambda_powers():
    lam = 0.8
    c = DecayingCounts(2, 1, lam, "pair", prior=1e-3)
    outcomes = [0, 1, 1, 0, 1, 1, 1]
    for o in outcomes:
        c.record(0, 0, o)
    k = len(outcomes)
    want = np.zeros(2)
    for i, o in enumerate(outcomes):
        want[o] += lam ** (k - 1 - i)  # sample i has been decayed k - 1 - i times
    np.testing.assert_allclose(c.counts()[0, 0], want, rtol=1e-12)


# ---------------------------------------------------------------------------- windows
def test_window_keeps_exactly_the_last_w_samples():
    w = 3
    s, a, s2 = random_samples(7, 12)
    c = WindowedCounts(4, 2, w)
    for t in range(12):
        c.record(s[t], a[t], s2[t])
        ref = TransitionCounts(4, 2)
        lo = max(0, t + 1 - w)
        ref.record(s[lo : t + 1], a[lo : t + 1], s2[lo : t + 1])
        np.testing.assert_array_equal(c.counts(), ref.counts())
        np.testing.assert_array_equal(c.visits(), ref.visits())
        np.testing.assert_allclose(c.probabilities(), ref.probabilities(), rtol=1e-12)
        np.testing.assert_allclose(c.entropy(), ref.entropy(), atol=1e-9)
        assert c.n_samples == min(t + 1, w)
        assert c.n_observed_cells == ref.n_observed_cells


def test_window_counts_steps_per_learner():
    c = WindowedCounts(3, 1, 2, batch=2)
    c.record([0], [0], [1], trial=[0])  # learner 0, step 1
    c.record([0, 1], [0, 0], [2, 2], trial=[0, 1])  # learner 0 step 2, learner 1 step 1
    c.record([1], [0], [0], trial=[1])  # learner 1 step 2: learner 0 keeps both samples
    np.testing.assert_allclose(c.n_samples, [2, 2])
    c.record([2, 2], [0, 0], [0, 1], trial=[0, 0])  # learner 0 step 3 (two samples)
    n = c.counts()
    np.testing.assert_allclose(n[0, 0, 0], [0, 0, 1])  # the step-1 sample left
    np.testing.assert_allclose(n[0, 0, 2], [1, 1, 0])
    np.testing.assert_allclose(n[1, 0, 1], [1, 0, 1])  # learner 1 is still at step 2
    np.testing.assert_allclose(c.n_samples, [3, 2])
    snap = c.copy()
    c.record([0], [0], [0], trial=[1])
    assert snap.n_samples[1] == 2 and c.counts()[1, 0, 1, 2] == 0  # the copy is independent
    assert snap.counts()[1, 0, 1, 2] == 1


# ---------------------------------------------------------------------------- Learning
def test_learning_builds_the_right_learner():
    space = StateSpace(("x", "y"), (2, 3))
    assert type(Learning().build(6, 2)) is TransitionCounts
    assert Learning().is_default and Learning().describe() == {}
    d = Learning(forgetting=0.9, forgetting_mode="global").build(6, 2, batch=2)
    assert isinstance(d, DecayingCounts) and d.decay == 0.9 and d.mode == "global"
    wdw = Learning(window=5).build(6, 2)
    assert isinstance(wdw, WindowedCounts) and wdw.window == 5
    f = Learning(factored=True, parents=((0, 1), (1,))).build(6, 2, space=space)
    assert isinstance(f, FactoredCounts) and f.parents == ((0, 1), (1,))
    assert Learning(factored=True, parents=((0, 1), (1,))).describe() == {
        "factored": True,
        "parents": [[0, 1], [1]],
    }
    assert Learning(forgetting=0.5).describe() == {"forgetting": 0.5, "forgetting_mode": "pair"}
    assert Learning(window=4).describe() == {"window": 4} and not Learning(window=4).is_default
    with pytest.raises(ValidationError, match="needs the state space"):
        Learning(factored=True).build(6, 2)
    with pytest.raises(ValidationError, match="space"):
        Learning(factored=True).build(7, 2, space=space)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"forgetting": 0.0}, "forgetting"),
        ({"forgetting": 1.5}, "forgetting"),
        ({"forgetting_mode": "row"}, "forgetting_mode"),
        ({"window": 0}, "window"),
        ({"window": True}, "window"),
        ({"window": 3, "forgetting": 0.9}, "window"),
        ({"parents": ((0,),)}, "parents"),
        ({"prior": 0.0}, "prior"),
    ],
)
def test_learning_rejects_bad_options(kwargs, field):
    with pytest.raises(ValidationError) as e:
        Learning(**kwargs)
    assert e.value.field == field


def test_decaying_and_windowed_counts_validate():
    with pytest.raises(ValidationError, match="forgetting"):
        DecayingCounts(3, 2, 0.0)
    with pytest.raises(ValidationError, match="forgetting_mode"):
        DecayingCounts(3, 2, 0.5, "row")
    with pytest.raises(ValidationError, match="window"):
        WindowedCounts(3, 2, 0)
