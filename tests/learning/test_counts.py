import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apomdp.errors import ValidationError
from apomdp.learning.counts import TransitionCounts
from apomdp.problem.transitions import entropy_bits


def h_bits(ps):
    return -sum(p * math.log2(p) for p in ps if p > 0)


def test_prior_only_model_is_uniform():
    c = TransitionCounts(9, 3)
    np.testing.assert_allclose(c.probabilities(), 1 / 9)
    np.testing.assert_allclose(c.entropy(), math.log2(9))
    assert c.mean_entropy() == pytest.approx(math.log2(9))
    assert c.n_samples == 0


def test_one_sample_hand_computed():
    # Eq. 13 with the original's prior 1e-3 on a 4-state space: one sample s=0, a=1 -> s'=3.
    c = TransitionCounts(4, 2, prior=1e-3)
    c.record(0, 1, 3)
    tot = 1 + 4e-3
    row = [1e-3 / tot, 1e-3 / tot, 1e-3 / tot, 1.001 / tot]
    np.testing.assert_allclose(c.probabilities()[1, 0], row, rtol=1e-14)
    np.testing.assert_allclose(c.probabilities()[0, 0], 0.25)
    assert c.entropy()[0, 1] == pytest.approx(h_bits(row), abs=1e-12)
    assert c.entropy()[0, 1] == pytest.approx(0.0340998437, abs=1e-9)
    # Eq. 16: mean over the 8 rows, 7 of which are uniform (2 bits).
    assert c.mean_entropy() == pytest.approx((7 * 2 + h_bits(row)) / 8, abs=1e-12)
    np.testing.assert_array_equal(c.counts()[1, 0], [0, 0, 0, 1])
    assert c.row_totals()[0, 1] == pytest.approx(tot)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 6), st.integers(1, 3), st.integers(1, 60))
def test_matches_dense_reference(seed, n_s, n_a, n):
    rng = np.random.default_rng(seed)
    prior = float(rng.choice([1e-3, 0.5, 2.0]))
    c = TransitionCounts(n_s, n_a, prior=prior)
    dense = np.full((n_a, n_s, n_s), prior)
    for _ in range(n):
        s, a, s2 = rng.integers(n_s), rng.integers(n_a), rng.integers(n_s)
        w = float(rng.choice([1.0, 0.25]))
        c.record(s, a, s2, weight=w)
        dense[a, s, s2] += w
    t = dense / dense.sum(-1, keepdims=True)
    np.testing.assert_allclose(c.probabilities(), t, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(c.entropy(), entropy_bits(t).T, atol=1e-11)
    v = rng.normal(size=n_s)
    np.testing.assert_allclose(c.expectation(v), np.einsum("ast,t->sa", t, v), atol=1e-12)
    pi = rng.integers(n_a, size=n_s)
    np.testing.assert_allclose(c.policy_matrix(pi), t[pi, np.arange(n_s)], atol=1e-14)
    b = rng.dirichlet(np.ones(n_s))
    a = int(rng.integers(n_a))
    np.testing.assert_allclose(c.predict(b, a), b @ t[a], atol=1e-14)


def test_batch_equals_individual_learners_and_subset():
    rng = np.random.default_rng(3)
    b, n_s, n_a = 4, 5, 2
    batch = TransitionCounts(n_s, n_a, batch=b)
    singles = [TransitionCounts(n_s, n_a) for _ in range(b)]
    for _ in range(40):
        s, a, s2 = rng.integers(n_s, size=b), rng.integers(n_a, size=b), rng.integers(n_s, size=b)
        batch.record(s, a, s2)
        for i in range(b):
            singles[i].record(s[i], a[i], s2[i])
    v = rng.normal(size=(b, n_s))
    for i in range(b):
        assert np.array_equal(batch.entropy()[i], singles[i].entropy())
        assert np.array_equal(batch.expectation(v)[i], singles[i].expectation(v[i]))
    sub = batch.subset([3, 1])
    assert sub.batch_shape == (2,)
    assert np.array_equal(sub.expectation(v[[3, 1]]), batch.expectation(v)[[3, 1]])
    assert np.array_equal(sub.probabilities(), batch.probabilities()[[3, 1]])
    assert np.array_equal(sub.mean_entropy(), batch.mean_entropy()[[3, 1]])


def test_record_several_samples_per_trial():
    c = TransitionCounts(3, 1, batch=2)
    c.record([0, 0, 1], [0, 0, 0], [2, 2, 1], trial=[1, 1, 0])
    np.testing.assert_array_equal(c.counts()[1, 0, 0], [0, 0, 2])
    np.testing.assert_array_equal(c.counts()[0, 0, 1], [0, 1, 0])
    np.testing.assert_array_equal(c.n_samples, [1, 2])


def test_bad_samples_change_nothing():
    c = TransitionCounts(3, 2)
    c.record(0, 0, 1)
    before = c.probabilities().copy()
    for bad in [
        dict(state=3, action=0, next_state=0),
        dict(state=0, action=2, next_state=0),
        dict(state=0, action=0, next_state=-1),
    ]:
        with pytest.raises(ValidationError):
            c.record(**bad)
    with pytest.raises(ValidationError, match="weight"):
        c.record(0, 0, 0, weight=-1)
    np.testing.assert_array_equal(c.probabilities(), before)
    with pytest.raises(ValidationError, match="prior"):
        TransitionCounts(3, 2, prior=0)


def test_copy_is_independent():
    c = TransitionCounts(3, 2)
    snap = c.copy()
    c.record(0, 0, 1)
    assert snap.n_samples == 0
    assert c.n_samples == 1


# ------------------------------------------- one sample: the fast path, bit for bit
def _state(c):
    return (
        c._keys.copy(), c._counts.copy(), c._xlogx.copy(), c._tot.copy(),
        c._visits.copy(), c._samples.copy(),
    )  # fmt: skip


@pytest.mark.parametrize("prior", [1e-3, 0.5])
def test_one_sample_at_a_time_gives_the_batch_path_bits(prior):
    rng = np.random.default_rng(11)
    S, A = 7, 3
    fast, slow = TransitionCounts(S, A, prior=prior), TransitionCounts(S, A, prior=prior)
    for _ in range(400):
        s, a, s2 = (int(x) for x in rng.integers(0, (S, A, S)))
        w = float(rng.choice([1.0, 0.25, 0.0, 3.0]))
        # 0-d arrays and ints take the fast path; 1-element arrays take check_samples
        fast.record(np.array(s), np.array(a), s2, weight=w)
        slow.record(np.array([s]), np.array([a]), np.array([s2]), weight=np.array([w]))
        for x, y in zip(_state(fast), _state(slow), strict=True):
            assert x.shape == y.shape and np.array_equal(x, y)
        # what is derived from the cells (kept, or updated in place, by the fast path)
        v = rng.normal(size=S)
        assert np.array_equal(fast.expectation(v), slow.expectation(v))
        assert np.array_equal(fast.entropy(), slow.entropy())
        assert fast.mean_entropy() == slow.mean_entropy()
        kept, fresh = fast._cells(), fast.copy()._cells()
        for name in ("rows", "cols", "trial", "state", "action", "next_state"):
            assert np.array_equal(getattr(kept, name), getattr(fresh, name)), name
    assert fast.n_observed_cells == slow.n_observed_cells > 0
    assert np.array_equal(fast.entropy(), slow.entropy())
    assert np.array_equal(
        fast.expectation(np.arange(S, dtype=float)), slow.expectation(np.arange(S, dtype=float))
    )


@pytest.mark.parametrize(
    ("args", "field"),
    [
        ((7, 0, 0), "state"),
        ((0, 3, 0), "action"),
        ((0, 0, -1), "next_state"),
    ],
)
def test_a_bad_single_sample_is_refused_like_any_other(args, field):
    c = TransitionCounts(7, 3)
    with pytest.raises(ValidationError) as e:
        c.record(*args)
    assert e.value.field == field and c.n_observed_cells == 0
    with pytest.raises(ValidationError, match="weight"):
        c.record(0, 0, 0, weight=-1.0)
    with pytest.raises(ValidationError, match="weight"):
        c.record(0, 0, 0, weight=float("nan"))
