"""Factored counts planned with a population prior (core/factored_prior)."""

import numpy as np
import pytest
from scipy.special import gammaln

from apomdp.errors import ValidationError
from apomdp.learning.factored import FactoredCounts
from apomdp.priors.factored import FactoredMixtureCounts, FactoredPriorCounts, FactorLayout
from apomdp.priors.population import fit_population_prior
from apomdp.problem.spaces import StateSpace

# two variables: x with 2 levels, y with 3; y's next level depends on x and y
SPACE = StateSpace(("x", "y"), (2, 3))
PARENTS = ((0,), (0, 1))
A = 2


def layout():
    return FactorLayout(SPACE, A, PARENTS)


def test_layout_shapes_and_user_counts_by_hand():
    lay = layout()
    assert lay.shapes == [(2, 2, 2), (2, 6, 3)]
    assert lay.offsets == [0, 8] and lay.n_cells == 8 + 36
    # flat states: (x, y) -> x * 3 + y; one user: (0,0) -a1-> (1,2) -a0-> (1,2)
    states = np.array([[0, 5, 5]])
    actions = np.array([[1, 0]])
    n = lay.user_counts(states, actions)
    want = np.zeros((1, 44))
    # x: (a=1, c=x=0, l=1), then (a=0, c=1, l=1)
    want[0, (1 * 2 + 0) * 2 + 1] = 1
    want[0, (0 * 2 + 1) * 2 + 1] = 1
    # y: config c = x * 3 + y: (a=1, c=0, l=2), then (a=0, c=5, l=2)
    want[0, 8 + (1 * 6 + 0) * 3 + 2] = 1
    want[0, 8 + (0 * 6 + 5) * 3 + 2] = 1
    np.testing.assert_array_equal(n, want)


def test_square_round_trip():
    lay = layout()
    x = np.random.default_rng(0).random((4, lay.n_cells))
    sq = lay.as_square(x)
    assert sq.shape[-1] == sq.shape[-2] == 3
    np.testing.assert_array_equal(lay.from_square(sq), x)
    # the padding is empty: every value sits in a real cell
    assert sq.sum() == pytest.approx(x.sum())


def test_prior_counts_plan_with_prior_plus_own_counts():
    lay = layout()
    base = np.random.default_rng(1).random(lay.n_cells) * 3
    c = 0.01
    L = FactoredPriorCounts(lay, base, prior=c)
    plain = FactoredCounts(SPACE, A, PARENTS, prior=c)
    samples = [(0, 1, 5), (5, 0, 5), (2, 1, 3), (0, 1, 5)]
    for s, a, s2 in samples:
        L.record(s, a, s2)
        plain.record(s, a, s2)
    for f, n, b in zip(L.factors(), plain.factor_counts(), lay.split(base), strict=True):
        cells = c + b + n
        np.testing.assert_allclose(f, cells / cells.sum(axis=-1, keepdims=True), rtol=1e-13)
    # own counts and visits exclude the prior
    for n, m in zip(L.factor_counts(), plain.factor_counts(), strict=True):
        np.testing.assert_array_equal(n, m)
    np.testing.assert_array_equal(L.visits(), plain.visits())
    assert L.n_samples == 4.0
    snap = L.copy()
    L.record(0, 1, 5)
    assert snap.n_samples == 4.0 and isinstance(snap, FactoredPriorCounts)


def test_without_base_it_is_the_factored_learner_bit_for_bit():
    lay = layout()
    L = FactoredPriorCounts(lay, np.zeros(lay.n_cells), prior=1e-3)
    plain = FactoredCounts(SPACE, A, PARENTS, prior=1e-3)
    rng = np.random.default_rng(2)
    for _ in range(30):
        s, a, s2 = int(rng.integers(6)), int(rng.integers(A)), int(rng.integers(6))
        L.record(s, a, s2)
        plain.record(s, a, s2)
    np.testing.assert_array_equal(L.entropy(), plain.entropy())
    np.testing.assert_array_equal(L.expectation(np.arange(6.0)), plain.expectation(np.arange(6.0)))
    np.testing.assert_array_equal(L.information_gain(), plain.information_gain())


def test_mixture_posterior_by_hand():
    lay = layout()
    rng = np.random.default_rng(3)
    alpha = rng.random((2, lay.n_cells)) * 2 + 0.1
    type_base = alpha - 0.05
    w = np.array([0.3, 0.7])
    L = FactoredMixtureCounts(lay, type_base, alpha, w, prior=0.05)
    samples = [(0, 1, 5), (5, 0, 5), (2, 1, 3), (0, 1, 5)]
    for s, a, s2 in samples:
        L.record(s, a, s2)
    counts = np.zeros(lay.n_cells)
    for s, a, s2 in samples:
        counts += lay.user_counts(np.array([[s, s2]]), np.array([[a]]))[0]
    log_p = np.log(w).copy()
    for k in range(2):
        for n_v, a_v in zip(lay.split(counts), lay.split(alpha[k]), strict=True):
            rows_n = n_v.reshape(-1, n_v.shape[-1])
            rows_a = a_v.reshape(-1, a_v.shape[-1])
            log_p[k] += (
                gammaln(rows_a.sum(1))
                - gammaln(rows_a.sum(1) + rows_n.sum(1))
                + (gammaln(rows_n + rows_a) - gammaln(rows_a)).sum(1)
            ).sum()
    want = np.exp(log_p - log_p.max())
    want /= want.sum()
    np.testing.assert_allclose(L.type_posterior(), want, rtol=1e-12)
    base = want @ type_base
    for f, n, b in zip(L.factors(), lay.split(counts), lay.split(base), strict=True):
        cells = 0.05 + b + n
        np.testing.assert_allclose(f, cells / cells.sum(axis=-1, keepdims=True), rtol=1e-12)


def test_fitted_factored_mixture_recognises_a_type():
    lay = layout()
    # two deterministic types on the factor level: type k moves y to (y + k + 1) % 3 and flips
    # x (so every user meets both levels of x)
    users, types = [], []
    rng = np.random.default_rng(4)
    for u in range(30):
        k = u % 2
        s = rng.integers(0, 6, size=41)
        a = rng.integers(0, A, size=40)
        for i in range(40):
            x, y = divmod(int(s[i]), 3)
            s[i + 1] = (1 - x) * 3 + (y + k + 1) % 3
        users.append(lay.user_counts(s[None, :], a[None, :])[0])
        types.append(k)
    prior = fit_population_prior("mixture", np.array(users), rng, layout=lay)
    assert prior is not None and prior.n_types == 2 and prior.factored
    L = prior.learner()
    assert isinstance(L, FactoredMixtureCounts)
    L.record(0, 0, 2)  # y 0 -> 2: type 1
    assert L.type_posterior().max() > 0.99
    # a pair never sampled follows the type: (x=1, y=1) -a1-> (x=0, y=0)
    t = L.dense()
    assert t[1, 4, 0] > 0.9


def test_bad_inputs():
    lay = layout()
    with pytest.raises(ValidationError) as e:
        FactoredPriorCounts(lay, np.zeros(5))
    assert e.value.field == "base"
    with pytest.raises(ValidationError) as e:
        FactoredMixtureCounts(lay, np.zeros((2, 44)), np.ones((2, 44)), np.array([0.5, 0.6]))
    assert e.value.field == "weights"
    with pytest.raises(ValidationError) as e:
        fit_population_prior("pooled", np.zeros((2, 7)), np.random.default_rng(0), layout=lay)
    assert e.value.field == "counts"
