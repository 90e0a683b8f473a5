"""Scoring many beliefs: blocked exact scores and the certified matrix-product choice."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apomdp.policies import alpha_vectors
from apomdp.policies.alpha_vectors import AlphaVectorPolicy


def exact_choice(alphas: np.ndarray, beliefs: np.ndarray) -> np.ndarray:
    """The reference: elementwise products, a last-axis sum, the first maximum."""
    return np.argmax((alphas * beliefs[:, None, :]).sum(axis=-1), axis=-1)


def beliefs_of(rng: np.random.Generator, n: int, s: int, sparse: bool = False) -> np.ndarray:
    b = rng.dirichlet(np.full(s, 0.3), size=n)
    if sparse:
        b[rng.random((n, s)) < 0.7] = 0.0
        b[:, 0] += 1e-12  # no empty row
        b /= b.sum(axis=1, keepdims=True)
    return b


def test_many_beliefs_choose_as_the_elementwise_scores_with_ties_and_near_ties():
    rng = np.random.default_rng(3)
    s, k = 40, 300
    al = rng.normal(size=(k, s)) * 10
    al[5] = al[4]  # an exact tie: the lower index must win
    al[7] = np.nextafter(al[6], np.inf)  # a near tie of one ulp per entry
    al[9] = al[8] + 1e-15
    policy = AlphaVectorPolicy(al, np.arange(k) % 7)
    b = beliefs_of(rng, 500, s)
    # beliefs where the tied pairs lead: a point mass on the state where each pair is highest
    lead = [
        int(np.argmax(al[i] - np.delete(al, [i, i + 1], axis=0).max(axis=0))) for i in (4, 6, 8)
    ]
    b[:3] = 0.0
    b[np.arange(3), lead] = 1.0
    got = policy.best_vector(b)
    np.testing.assert_array_equal(got, exact_choice(al, b))
    assert got[0] == 4  # the exact tie went to the lower index
    np.testing.assert_array_equal(policy.action(b), policy.actions[got])


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    s=st.integers(1, 30),
    k=st.integers(1, 200),
    n=st.integers(30, 200),
    duplicates=st.booleans(),
    sparse=st.booleans(),
)
def test_the_fast_choice_is_the_exact_choice(seed, s, k, n, duplicates, sparse):
    rng = np.random.default_rng(seed)
    al = np.round(rng.normal(size=(k, s)), 2)  # rounded: many exact and near ties
    if duplicates and k > 1:
        al[rng.integers(0, k, k // 2)] = al[0]
    b = beliefs_of(rng, n, s, sparse)
    policy = AlphaVectorPolicy(al, np.zeros(k, dtype=np.int64))
    np.testing.assert_array_equal(policy.best_vector(b), exact_choice(al, b))


def test_a_tiny_block_budget_gives_the_same_scores_bit_for_bit(monkeypatch):
    rng = np.random.default_rng(1)
    al = rng.normal(size=(50, 20))
    b = beliefs_of(rng, 301, 20).reshape(7, 43, 20)
    policy = AlphaVectorPolicy(al, np.arange(50))
    whole = policy.value(b)
    monkeypatch.setattr(alpha_vectors, "SCORE_BLOCK_BYTES", 50 * 20 * 8 * 3)  # 3 beliefs a block
    blocked = policy.value(b)
    assert blocked.shape == (7, 43)
    assert np.array_equal(whole, blocked)
    np.testing.assert_array_equal(
        policy.best_vector(b), exact_choice(al, b.reshape(-1, 20)).reshape(7, 43)
    )


def test_the_elementwise_products_stay_within_the_block_budget(monkeypatch):
    """1,000 beliefs of a 2,000-vector policy on 800 states: 12.8 GB formed at once before."""
    import tracemalloc

    rng = np.random.default_rng(0)
    al = rng.normal(size=(2000, 800))
    b = beliefs_of(rng, 1000, 800)
    policy = AlphaVectorPolicy(al, np.arange(2000))
    tracemalloc.start()
    try:
        values = policy.value(b)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    scores = 1000 * 2000 * 8  # the (beliefs, vectors) scores themselves: 16 MB
    assert peak < alpha_vectors.SCORE_BLOCK_BYTES + scores + 2 * 2**20
    i = 17
    assert values[i] == pytest.approx(float(np.max(al @ b[i])), rel=1e-12)


def test_batched_policies_keep_the_elementwise_scores():
    rng = np.random.default_rng(2)
    al = rng.normal(size=(64, 10, 5))
    b = beliefs_of(rng, 64, 5)
    policy = AlphaVectorPolicy(al, np.tile(np.arange(10), (64, 1)))
    want = np.argmax((al * b[:, None, :]).sum(axis=-1), axis=-1)
    np.testing.assert_array_equal(policy.best_vector(b), want)
