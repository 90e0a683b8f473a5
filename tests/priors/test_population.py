"""Fitting a population prior and the learners it makes (core/population_prior)."""

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.priors.pooled import fit_pooled_prior
from apomdp.priors.population import (
    FLOOR_SHARE,
    PopulationPrior,
    check_kind,
    fit_population_prior,
)
from apomdp.priors.prior_counts import MixtureCounts, PriorCounts

A, S = 2, 3


def typed_users(rng, n_users=40):
    """Two deterministic types: type k sends (s, a) to (s + k + a + 1) % S; 40 users, each
    with 6 samples of every row."""
    types = np.arange(n_users) % 2
    n = np.zeros((n_users, A, S, S))
    for u, k in enumerate(types):
        for a in range(A):
            for s in range(S):
                n[u, a, s, (s + k + a + 1) % S] = 6
    return n, types


def test_none_is_no_prior():
    assert fit_population_prior("none", np.zeros((1, A, S, S)), np.random.default_rng(0)) is None
    with pytest.raises(ValidationError) as e:
        check_kind("flat")
    assert e.value.field == "population_prior"


def test_pooled_is_the_pooled_fit_above_its_floor():
    n, _ = typed_users(np.random.default_rng(0))
    c = 1e-3
    prior = fit_population_prior("pooled", n, np.random.default_rng(0), prior=c)
    assert isinstance(prior, PopulationPrior) and prior.n_types == 1
    floor = FLOOR_SHARE * c
    assert prior.floor == floor
    ref = fit_pooled_prior(n, fallback=floor, borrow=True).pseudo_counts  # (A, S, S)
    flat = np.swapaxes(ref, 0, 1).reshape(-1) - floor
    np.testing.assert_array_equal(prior.keys, np.flatnonzero(flat > 0))
    np.testing.assert_allclose(prior.type_base[0], flat[prior.keys])
    learner = prior.learner()
    assert isinstance(learner, PriorCounts) and not isinstance(learner, MixtureCounts)
    # every cell is the pooled pseudo-count (the floor where the pooled fit is at its floor)
    np.testing.assert_allclose(learner.probabilities(), ref / ref.sum(axis=2, keepdims=True))


def test_mixture_finds_the_types_and_a_new_user_is_recognised():
    n, _ = typed_users(np.random.default_rng(0))
    prior = fit_population_prior("mixture", n, np.random.default_rng(1))
    assert prior is not None and prior.n_types == 2
    np.testing.assert_allclose(prior.weights, [0.5, 0.5])
    learner = prior.learner(batch=2)
    assert isinstance(learner, MixtureCounts)
    # user 0 acts like type 0, user 1 like type 1: one sample each of row (s=0, a=0)
    learner.record(np.array([0, 0]), np.array([0, 0]), np.array([1, 2]))
    post = learner.type_posterior()
    assert post[0].max() > 0.99 and post[1].max() > 0.99
    assert post[0].argmax() != post[1].argmax()
    # the rows never sampled now follow the recognised type: (s=1, a=1) -> (1 + k + 2) % 3
    p = learner.probabilities()
    for b, k in ((0, 0), (1, 1)):
        assert p[b, 1, 1, (1 + k + 2) % S] > 0.95
    assert prior.describe() == {
        "kind": "mixture",
        "factored": False,
        "users": 40,
        "types": 2,
        "weights": [0.5, 0.5],
        "prior_cells": int(prior.keys.size),
    }


def test_borrow_keeps_the_mean_of_rows_whose_dispersion_is_unidentified():
    # row (a=0, s=0): 4 users with 2 samples each (fitted); row (a=1, s=2): 3 users with one
    # sample each, two at s'=0 and one at s'=1 (not fitted: one sample per user)
    n = np.zeros((4, A, S, S))
    n[:, 0, 0, 1] = 2
    n[0, 1, 2, 0] = n[1, 1, 2, 0] = n[2, 1, 2, 1] = 1
    flat = fit_pooled_prior(n)
    assert not flat.fitted[1, 2]
    np.testing.assert_allclose(flat.pseudo_counts[1, 2], 1e-3)
    lent = fit_pooled_prior(n, borrow=True)
    strength = lent.strength[0, 0]  # the only fitted row
    assert lent.strength[1, 2] == pytest.approx(strength)
    np.testing.assert_allclose(
        lent.pseudo_counts[1, 2], np.maximum(strength * np.array([2, 1, 0]) / 3, 1e-3)
    )
    np.testing.assert_allclose(lent.pseudo_counts[1, 0], 1e-3)  # no samples: flat


def test_bad_counts_are_refused():
    with pytest.raises(ValidationError) as e:
        fit_population_prior("pooled", np.zeros((A, S, S)), np.random.default_rng(0))
    assert e.value.field == "counts"
    with pytest.raises(ValidationError) as e:
        fit_population_prior("pooled", np.zeros((1, A, S, S)), np.random.default_rng(0), prior=0)
    assert e.value.field == "prior"
