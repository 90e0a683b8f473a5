"""Counts planned with a population prior (core/prior_counts): PriorCounts, MixtureCounts."""

import numpy as np
import pytest
from scipy.special import gammaln

from apomdp.errors import ValidationError
from apomdp.learning.counts import TransitionCounts
from apomdp.priors.prior_counts import MixtureCounts, PriorCounts

S, A = 3, 2


def key(s, a, s2):
    return (s * A + a) * S + s2


def dense_base(keys, values):
    """B[a, s, s'] of sparse prior cells, built independently of the class."""
    out = np.zeros((A, S, S))
    for k, v in zip(keys, values, strict=True):
        s, rem = divmod(int(k), A * S)
        a, s2 = divmod(rem, S)
        out[a, s, s2] = v
    return out


KEYS = np.array([key(0, 0, 1), key(0, 1, 2), key(2, 1, 0)])
BASE = np.array([4.0, 0.5, 2.0])
SAMPLES = [(0, 0, 1), (0, 0, 2), (1, 1, 1), (0, 0, 1), (2, 1, 2)]


def test_prior_counts_plan_with_prior_plus_own_counts_by_hand():
    c = 0.01
    L = PriorCounts(S, A, KEYS, BASE, prior=c)
    for s, a, s2 in SAMPLES:
        L.record(s, a, s2)
    n = np.zeros((A, S, S))
    for s, a, s2 in SAMPLES:
        n[a, s, s2] += 1
    cells = c + dense_base(KEYS, BASE) + n
    want = cells / cells.sum(axis=2, keepdims=True)
    np.testing.assert_allclose(L.probabilities(), want, rtol=1e-13)
    # row (s=0, a=0): cells 0.01, 4.01 + 2, 0.01 + 1 -> 6.01 / 7.03 by hand
    assert L.probabilities()[0, 0, 1] == pytest.approx(6.01 / 7.03, rel=1e-13)
    # own counts, visits and samples exclude the prior
    np.testing.assert_array_equal(L.counts(), n)
    assert L.n_samples == 5.0
    assert L.visits()[0, 0] == 3.0 and L.visits()[2, 1] == 1.0
    # entropy of the planning rows
    h = -(want * np.log2(want)).sum(axis=2).T
    np.testing.assert_allclose(L.entropy(), h, rtol=1e-12, atol=1e-14)
    x = np.array([1.0, -2.0, 5.0])
    np.testing.assert_allclose(L.expectation(x), (want @ x).T, rtol=1e-13)


def test_prior_counts_batch_incremental_equals_rebuilt():
    per = np.array([[4.0, 0.5, 2.0], [0.0, 3.0, 1.0]])
    L = PriorCounts(S, A, KEYS, per, prior=1e-3, batch=2)
    rng = np.random.default_rng(3)
    for _ in range(40):
        L.record(rng.integers(0, S, 2), rng.integers(0, A, 2), rng.integers(0, S, 2))
    copy = L.copy()
    copy._rebuild()  # from the base and own counts, from scratch
    np.testing.assert_allclose(L.row_totals(), copy.row_totals(), rtol=1e-13)
    np.testing.assert_allclose(L.entropy(), copy.entropy(), rtol=1e-10, atol=1e-12)
    for b in range(2):
        cells = 1e-3 + dense_base(KEYS, per[b]) + L.counts()[b]
        np.testing.assert_allclose(
            L.probabilities()[b], cells / cells.sum(axis=2, keepdims=True), rtol=1e-12
        )


def test_prior_counts_without_base_match_flat_counts():
    L = PriorCounts(S, A, np.zeros(0, dtype=np.int64), np.zeros(0), prior=0.1)
    flat = TransitionCounts(S, A, prior=0.1)
    for s, a, s2 in SAMPLES:
        L.record(s, a, s2)
        flat.record(s, a, s2)
    np.testing.assert_allclose(L.probabilities(), flat.probabilities(), rtol=1e-14)
    np.testing.assert_allclose(L.information_gain(), flat.information_gain(), rtol=1e-12)


def test_prior_counts_copy_is_independent():
    L = PriorCounts(S, A, KEYS, BASE)
    L.record(0, 0, 1)
    snap = L.copy()
    L.record(0, 0, 1)
    assert snap.n_samples == 1.0 and L.n_samples == 2.0
    assert snap.counts()[0, 0, 1] == 1.0


@pytest.mark.parametrize(
    ("keys", "base", "field"),
    [
        (np.array([2, 1]), np.array([1.0, 1.0]), "keys"),
        (np.array([S * A * S]), np.array([1.0]), "keys"),
        (KEYS, np.array([1.0, -1.0, 0.0]), "base"),
        (KEYS, np.array([1.0, 2.0]), "base"),
    ],
)
def test_prior_counts_refuse_bad_prior(keys, base, field):
    with pytest.raises(ValidationError) as e:
        PriorCounts(S, A, keys, base)
    assert e.value.field == field


# ------------------------------------------------------------------------- mixture
def mixture_inputs():
    block = S * A * S
    alpha = np.full((2, block), 0.2)
    alpha[0, key(0, 0, 1)] = 5.0
    alpha[1, key(0, 0, 2)] = 5.0
    alpha[1, key(1, 1, 1)] = 3.0
    keys = np.array([key(0, 0, 1), key(0, 0, 2), key(1, 1, 1)])
    type_base = alpha[:, keys] - 0.2
    return keys, type_base, alpha, np.array([0.5, 0.5])


def log_dm_by_hand(n_row, alpha_row):
    """log DM up to the type-independent multinomial coefficient."""
    return (
        gammaln(alpha_row.sum())
        - gammaln(alpha_row.sum() + n_row.sum())
        + (gammaln(n_row + alpha_row) - gammaln(alpha_row)).sum()
    )


def test_mixture_posterior_is_the_exact_dirichlet_multinomial_posterior():
    keys, type_base, alpha, w = mixture_inputs()
    L = MixtureCounts(S, A, keys, type_base, alpha, w, prior=1e-3)
    np.testing.assert_allclose(L.type_posterior(), w)
    for s, a, s2 in SAMPLES:
        L.record(s, a, s2)
    n = np.zeros((S, A, S))
    for s, a, s2 in SAMPLES:
        n[s, a, s2] += 1
    al = alpha.reshape(2, S, A, S)
    log_p = np.log(w) + np.array(
        [
            sum(log_dm_by_hand(n[s, a], al[k, s, a]) for s in range(S) for a in range(A))
            for k in (0, 1)
        ]
    )
    want = np.exp(log_p - log_p.max())
    want /= want.sum()
    np.testing.assert_allclose(L.type_posterior(), want, rtol=1e-12)
    # planning cells: c + sum_k P(k) B_k + own counts
    cells = 1e-3 + (want[:, None] * type_base).sum(axis=0)
    pb = dense_base(keys, cells - 1e-3) + 1e-3 + np.swapaxes(n, 0, 1)
    np.testing.assert_allclose(L.probabilities(), pb / pb.sum(axis=2, keepdims=True), rtol=1e-12)


def test_mixture_posterior_order_and_batching_do_not_matter():
    keys, type_base, alpha, w = mixture_inputs()
    one = MixtureCounts(S, A, keys, type_base, alpha, w)
    for s, a, s2 in SAMPLES:
        one.record(s, a, s2)
    rev = MixtureCounts(S, A, keys, type_base, alpha, w)
    for s, a, s2 in reversed(SAMPLES):
        rev.record(s, a, s2)
    np.testing.assert_allclose(one.type_posterior(), rev.type_posterior(), rtol=1e-12)
    together = MixtureCounts(S, A, keys, type_base, alpha, w, batch=2)
    arr = np.array(SAMPLES)
    together.record(arr[:, 0], arr[:, 1], arr[:, 2], trial=np.zeros(len(SAMPLES), dtype=int))
    np.testing.assert_allclose(together.type_posterior()[0], one.type_posterior(), rtol=1e-12)
    np.testing.assert_allclose(together.type_posterior()[1], w)


def test_mixture_learns_the_type_and_stops_paying_for_exploration():
    keys, type_base, alpha, w = mixture_inputs()
    L = MixtureCounts(S, A, keys, type_base, alpha, w, prior=1e-3)
    h0 = L.entropy()[0, 0]
    for _ in range(3):
        L.record(0, 0, 2)  # type 1's reaction
    assert L.type_posterior()[1] > 0.99
    assert L.entropy()[0, 0] < h0
    # row (1, 1) was never sampled, yet it now follows type 1's prior
    assert L.probabilities()[1, 1, 1] > 0.9


def test_mixture_copy_keeps_its_posterior():
    keys, type_base, alpha, w = mixture_inputs()
    L = MixtureCounts(S, A, keys, type_base, alpha, w)
    L.record(0, 0, 2)
    snap = L.copy()
    L.record(0, 0, 1)
    assert not np.allclose(snap.type_posterior(), L.type_posterior())
    snap.record(0, 0, 1)
    np.testing.assert_allclose(snap.type_posterior(), L.type_posterior(), rtol=1e-14)


def test_mixture_refuses_bad_inputs():
    keys, type_base, alpha, w = mixture_inputs()
    with pytest.raises(ValidationError) as e:
        MixtureCounts(S, A, keys, type_base, alpha, np.array([0.5, 0.6]))
    assert e.value.field == "weights"
    with pytest.raises(ValidationError) as e:
        MixtureCounts(S, A, keys, type_base[:, :2], alpha, w)
    assert e.value.field == "type_base"
    bad = alpha.copy()
    bad[0, 0] = 0.0
    with pytest.raises(ValidationError) as e:
        MixtureCounts(S, A, keys, type_base, bad, w)
    assert e.value.field == "alpha"
