"""Forgetting and sliding windows (core/forgetting)."""

import numpy as np
import pytest

from apomdp.learning.counts import TransitionCounts
from apomdp.learning.dirichlet import dirichlet_information_gain
from apomdp.learning.forgetting import DecayingCounts, WindowedCounts
from apomdp.learning.learners import Learning


def entropy_bits(p):
    p = np.asarray(p, dtype=float)
    return -(p * np.log2(p)).sum(-1)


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
