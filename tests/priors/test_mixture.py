"""The mixture population prior (core/mixture_prior): types by EM, a new user's type."""

import math

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.priors.mixture import (
    MixturePrior,
    fit_mixture_prior,
    planning_counts,
    type_posterior,
)


# ------------------------------------------------------------------------ mixture prior
def type_models():
    """Three well-separated types, A = 2 actions, S = 3 states: theta[k, a, s, s']."""
    base = np.full((3, 2, 3, 3), 0.05)
    for k in range(3):
        for a in range(2):
            for s in range(3):
                base[k, a, s, (s + k + a) % 3] = 0.9
    return base


def draw_typed_users(rng, thetas, types, n_per_row):
    n_users = len(types)
    _, n_a, n_s, _ = thetas.shape
    counts = np.zeros((n_users, n_a, n_s, n_s))
    for u, k in enumerate(types):
        for a in range(n_a):
            for s in range(n_s):
                counts[u, a, s] = rng.multinomial(n_per_row, thetas[k, a, s])
    return counts


@pytest.fixture(scope="module")
def typed():
    rng = np.random.default_rng(7)
    types = np.repeat([0, 1, 2], [30, 20, 10])
    counts = draw_typed_users(rng, type_models(), types, 5)
    return counts, types


def test_mixture_recovers_three_types_and_chooses_k_3(typed):
    counts, types = typed
    mix = fit_mixture_prior(counts, np.random.default_rng(1), max_types=5)
    assert mix.n_types == 3
    assert int(np.argmin(mix.criterion)) == 2
    assert mix.criterion.shape == mix.log_likelihood.shape == (5,)
    assert np.all(np.isfinite(mix.criterion))
    # Each true type's users map to one fitted type, and the three fitted types differ.
    labels = mix.responsibilities.argmax(axis=1)
    mapped = []
    for k in range(3):
        got = np.unique(labels[types == k])
        assert got.size == 1
        mapped.append(int(got[0]))
    assert sorted(mapped) == [0, 1, 2]
    np.testing.assert_allclose(mix.weights[mapped], [0.5, 1 / 3, 1 / 6], atol=1e-6)
    # Rows close to the true models; pseudo-counts proportional to smoothing + type counts.
    assert np.abs(mix.probabilities[mapped] - type_models()).max() < 0.15
    for k in range(3):
        want = 0.5 + counts[types == k].sum(axis=0)
        np.testing.assert_allclose(mix.pseudo_counts[mapped[k]], want, rtol=1e-6)
    np.testing.assert_allclose(mix.probabilities.sum(axis=-1), 1.0)
    # Log-likelihoods are non-decreasing in K (nested models, best of restarts) up to EM noise.
    assert mix.log_likelihood[2] > mix.log_likelihood[1] > mix.log_likelihood[0]


def test_mixture_log_likelihood_and_bic_match_a_direct_computation(typed):
    counts, _ = typed
    mix = fit_mixture_prior(counts, np.random.default_rng(1), max_types=3)
    flat = counts.reshape(len(counts), -1)
    logp = flat @ np.log(mix.probabilities.reshape(mix.n_types, -1)).T + np.log(mix.weights)
    ll = float(np.logaddexp.reduce(logp, axis=1).sum())
    assert mix.log_likelihood[mix.n_types - 1] == pytest.approx(ll, rel=1e-9)
    rows_visited = 6  # 2 actions x 3 states
    p = (3 - 1) + 3 * rows_visited * 2
    assert mix.criterion[2] == pytest.approx(-2 * ll + p * math.log(60), rel=1e-9)


def test_mixture_chooses_one_type_when_all_users_share_it():
    rng = np.random.default_rng(3)
    counts = draw_typed_users(rng, type_models(), np.zeros(50, int), 5)
    mix = fit_mixture_prior(counts, np.random.default_rng(0), max_types=4)
    assert mix.n_types == 1
    np.testing.assert_allclose(mix.weights, [1.0])
    np.testing.assert_allclose(mix.responsibilities, 1.0)
    np.testing.assert_allclose(mix.pseudo_counts[0], 0.5 + counts.sum(axis=0))


def test_mixture_is_deterministic_given_the_seed(typed):
    counts, _ = typed
    a = fit_mixture_prior(counts, np.random.default_rng(11), max_types=4)
    b = fit_mixture_prior(counts, np.random.default_rng(11), max_types=4)
    np.testing.assert_array_equal(a.weights, b.weights)
    np.testing.assert_array_equal(a.pseudo_counts, b.pseudo_counts)
    np.testing.assert_array_equal(a.criterion, b.criterion)


def test_mixture_caps_the_type_strength(typed):
    counts, _ = typed
    mix = fit_mixture_prior(counts, np.random.default_rng(1), max_types=3, max_strength=10.0)
    assert mix.pseudo_counts.sum(axis=-1).max() == pytest.approx(10.0)
    np.testing.assert_allclose(
        mix.pseudo_counts / mix.pseudo_counts.sum(axis=-1, keepdims=True), mix.probabilities
    )


def test_mixture_rejects_bad_input(typed):
    counts, _ = typed
    rng = np.random.default_rng(0)
    with pytest.raises(ValidationError, match="max_types"):
        fit_mixture_prior(counts, rng, max_types=0)
    with pytest.raises(ValidationError, match="smoothing"):
        fit_mixture_prior(counts, rng, smoothing=-1.0)
    with pytest.raises(ValidationError, match="rng"):
        fit_mixture_prior(counts, 0)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="counts"):
        fit_mixture_prior(counts[0], rng)


# ------------------------------------------------------------------------ a new user
def test_type_posterior_concentrates_on_the_new_users_type(typed):
    counts, types = typed
    mix = fit_mixture_prior(counts, np.random.default_rng(1), max_types=4)
    labels = mix.responsibilities.argmax(axis=1)
    rng = np.random.default_rng(99)
    thetas = type_models()
    np.testing.assert_allclose(type_posterior(mix, np.zeros((2, 3, 3))), mix.weights)
    for k in range(3):
        fitted_k = int(labels[types == k][0])
        new = np.zeros((2, 3, 3))
        for _ in range(6):  # a handful of transitions, from random rows
            a, s = int(rng.integers(2)), int(rng.integers(3))
            new[a, s, rng.choice(3, p=thetas[k, a, s])] += 1
        post = type_posterior(mix, new)
        assert post.shape == (mix.n_types,) and post.sum() == pytest.approx(1.0)
        assert post[fitted_k] > 0.95


def test_type_posterior_is_stable_for_many_counts(typed):
    counts, types = typed
    mix = fit_mixture_prior(counts, np.random.default_rng(1), max_types=3)
    post = type_posterior(mix, counts[types == 2].sum(axis=0) * 100)  # ~1e5 transitions
    assert np.all(np.isfinite(post)) and post.max() == pytest.approx(1.0)


def hand_mixture():
    """Two types, one action, two states; type 0 favours s'=0 from s=0, type 1 s'=1."""
    pseudo = np.array([[[[2.0, 1.0], [1.0, 1.0]]], [[[1.0, 2.0], [1.0, 1.0]]]])
    return MixturePrior(
        weights=np.array([0.5, 0.5]),
        probabilities=pseudo / pseudo.sum(axis=-1, keepdims=True),
        pseudo_counts=pseudo,
        responsibilities=np.eye(2),
        n_types=2,
        criterion=np.array([0.0, 0.0]),
        log_likelihood=np.array([0.0, 0.0]),
    )


def test_planning_counts_hand_example():
    mix = hand_mixture()
    user = np.array([[[1.0, 0.0], [0.0, 0.0]]])  # one transition 0 -> 0
    # P(k | N) ∝ 0.5 * alpha_k[0] / alpha_k0: type 0 2/3, type 1 1/3.
    post = type_posterior(mix, user)
    np.testing.assert_allclose(post, [2 / 3, 1 / 3])
    # 2/3 [2, 1] + 1/3 [1, 2] + [1, 0] = [8/3, 4/3]; row 1: [1, 1].
    want = np.array([[[8 / 3, 4 / 3], [1.0, 1.0]]])
    np.testing.assert_allclose(planning_counts(mix, user, post), want)
    np.testing.assert_allclose(planning_counts(mix, user), want)
    # With a given posterior (0.25, 0.75): [0.5 + 0.75 + 1, 0.25 + 1.5] = [2.25, 1.75].
    np.testing.assert_allclose(
        planning_counts(mix, user, [0.25, 0.75]), [[[2.25, 1.75], [1.0, 1.0]]]
    )
    # Two transitions 0 -> 1: DM([0, 2] | [2, 1]) = 1*2/(3*4) = 1/6, | [1, 2] = 2*3/12 = 1/2.
    user2 = np.array([[[0.0, 2.0], [0.0, 0.0]]])
    np.testing.assert_allclose(type_posterior(mix, user2), [0.25, 0.75])


def test_new_user_functions_reject_bad_input():
    mix = hand_mixture()
    with pytest.raises(ValidationError, match="user_counts"):
        type_posterior(mix, np.zeros((1, 3, 3)))
    with pytest.raises(ValidationError, match="posterior"):
        planning_counts(mix, np.zeros((1, 2, 2)), [0.5, 0.6])
    with pytest.raises(ValidationError, match="posterior"):
        planning_counts(mix, np.zeros((1, 2, 2)), [1.0])
