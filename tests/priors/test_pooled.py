"""The pooled population prior (core/pooled_prior): recovery, limits, the likelihood."""

import math

import numpy as np
import pytest
from scipy import integrate, optimize
from scipy.special import gammaln
from scipy.stats import binom, dirichlet_multinomial

from apomdp.errors import ValidationError
from apomdp.priors.pooled import fit_pooled_prior


def draw_users(rng, n_users, alpha, m, n_samples):
    """Rows ``n_u ~ Mult(n_samples, theta_u)``, ``theta_u ~ Dir(alpha * m)``: ``(U, S)``."""
    theta = rng.dirichlet(alpha * np.asarray(m), size=n_users)
    return np.stack([rng.multinomial(n_samples, t) for t in theta]).astype(float)


def dm_brute(n, alpha):
    """``log DM(n | alpha)`` written out term by term with gammaln (independent of the code)."""
    n = np.asarray(n, float)
    alpha = np.asarray(alpha, float)
    n0, a0 = n.sum(), alpha.sum()
    out = gammaln(n0 + 1) - sum(gammaln(x + 1) for x in n)
    out += gammaln(a0) - gammaln(n0 + a0)
    out += sum(gammaln(x + a) - gammaln(a) for x, a in zip(n, alpha, strict=True))
    return float(out)


# ------------------------------------------------------------------------ pooled prior
M_TRUE = np.array([0.4, 0.3, 0.2, 0.1])
M_TRUE_2 = np.array([0.1, 0.1, 0.7, 0.1])


@pytest.fixture(scope="module")
def synthetic():
    rng = np.random.default_rng(20261215)
    n_users, n_a, n_s = 400, 2, 4
    counts = np.zeros((n_users, n_a, n_s, n_s))
    counts[:, 0, 0, :] = draw_users(rng, n_users, 5.0, M_TRUE, 20)
    counts[:, 0, 2, :] = draw_users(rng, n_users, 20.0, M_TRUE_2, 20)
    return counts


def test_pooled_prior_recovers_a_known_dirichlet(synthetic):
    prior = fit_pooled_prior(synthetic)
    assert prior.pseudo_counts.shape == (2, 4, 4)
    assert prior.strength.shape == prior.users.shape == prior.fitted.shape == (2, 4)
    assert abs(prior.strength[0, 0] - 5.0) <= 0.25 * 5.0
    assert np.abs(prior.mean[0, 0] - M_TRUE).max() <= 0.05
    assert abs(prior.strength[0, 2] - 20.0) <= 0.25 * 20.0
    assert np.abs(prior.mean[0, 2] - M_TRUE_2).max() <= 0.05
    np.testing.assert_allclose(
        prior.pseudo_counts[0, 0], np.maximum(prior.strength[0, 0] * prior.mean[0, 0], 1e-3)
    )
    assert prior.users[0, 0] == prior.users[0, 2] == 400
    # Every other row was never visited: flat fallback, not fitted, no likelihood.
    others = np.ones((2, 4), bool)
    others[0, 0] = others[0, 2] = False
    assert not prior.fitted[others].any() and prior.fitted[~others].all()
    assert np.all(prior.pseudo_counts[others] == 1e-3)
    np.testing.assert_allclose(prior.strength[others], 4e-3)
    assert np.all(prior.users[others] == 0)
    assert np.all(prior.log_likelihood[others] == 0)


def test_pooled_strength_is_the_exact_profile_maximum(synthetic):
    """The strength maximises sum_u log DM (scipy's pmf) over alpha, for the pooled mean."""
    prior = fit_pooled_prior(synthetic)
    for s in (0, 2):
        rows = synthetic[:, 0, s, :]
        m = prior.mean[0, s]

        def neg(log_a, rows=rows, m=m):
            alpha = np.exp(log_a) * m
            return -dirichlet_multinomial.logpmf(rows, alpha, rows.sum(axis=1)).sum()

        res = optimize.minimize_scalar(
            neg, bounds=(np.log(1e-2), np.log(1e4)), method="bounded", options={"xatol": 1e-10}
        )
        assert prior.strength[0, s] == pytest.approx(math.exp(res.x), rel=1e-4)
        assert prior.log_likelihood[0, s] == pytest.approx(-res.fun, abs=1e-6)


def test_identical_users_hit_the_cap_and_disagreeing_users_the_floor():
    counts = np.zeros((5, 1, 3, 3))
    counts[:, 0, 0] = [3.0, 1.0, 0.0]  # five identical users
    counts[:, 0, 1] = [[10, 0, 0], [0, 10, 0], [0, 0, 10], [10, 0, 0], [0, 10, 0]]  # disagree
    prior = fit_pooled_prior(counts, max_strength=1e4, min_strength=1e-2)
    assert prior.strength[0, 0] == 1e4
    np.testing.assert_allclose(prior.mean[0, 0], [0.75, 0.25, 0.0])
    np.testing.assert_allclose(prior.pseudo_counts[0, 0], [7500.0, 2500.0, 1e-3])
    assert prior.strength[0, 1] == 1e-2
    # The caps are parameters.
    assert fit_pooled_prior(counts, max_strength=50.0).strength[0, 0] == 50.0
    assert fit_pooled_prior(counts, min_strength=0.5).strength[0, 1] == 0.5


def test_rows_with_one_informative_user_fall_back():
    counts = np.zeros((3, 1, 2, 2))
    counts[0, 0, 0] = [4.0, 2.0]  # a single user: dispersion not identified
    counts[:, 0, 1] = [[1, 0], [0, 1], [1, 0]]  # three users, one sample each: same
    prior = fit_pooled_prior(counts, fallback=0.01)
    assert not prior.fitted.any()
    np.testing.assert_array_equal(prior.users, [[1, 3]])
    assert np.all(prior.pseudo_counts == 0.01)
    np.testing.assert_allclose(prior.strength, 0.02)
    # The log-likelihood is that of the fallback prior: one draw from Dir(0.01, 0.01) is 1/2.
    assert prior.log_likelihood[0, 1] == pytest.approx(3 * math.log(0.5))
    assert prior.log_likelihood[0, 0] == pytest.approx(dm_brute([4, 2], [0.01, 0.01]))


def test_log_marginal_likelihood_matches_brute_force():
    counts = np.zeros((3, 1, 3, 3))
    counts[:, 0, 0] = [[2, 1, 0], [0, 3, 1], [1, 1, 1]]
    counts[:, 0, 1, :2] = [[3, 1], [1, 2], [4, 0]]
    prior = fit_pooled_prior(counts)
    assert prior.fitted[0, 0] and prior.fitted[0, 1] and not prior.fitted[0, 2]
    for s in (0, 1):
        want = sum(dm_brute(counts[u, 0, s], prior.pseudo_counts[0, s]) for u in range(3))
        assert prior.log_likelihood[0, s] == pytest.approx(want, rel=1e-10)
    assert prior.total_log_likelihood == pytest.approx(prior.log_likelihood.sum())
    # Row 1 has two reachable states (third cell at the floor ~1e-3): compare with the
    # beta-binomial integral int Binom(n | theta) Beta(theta | a, b) d theta on [0, 1].
    a, b = prior.pseudo_counts[0, 1, :2]
    exact_ab = [a, b]
    for u in range(3):
        k, n = counts[u, 0, 1, 0], counts[u, 0, 1, :2].sum()
        log_beta = gammaln(a) + gammaln(b) - gammaln(a + b)

        def f(t, k=k, n=n, log_beta=log_beta):
            return binom.pmf(k, n, t) * math.exp(
                (a - 1) * math.log(t) + (b - 1) * math.log1p(-t) - log_beta
            )

        val, _ = integrate.quad(f, 0, 1, epsabs=1e-13, epsrel=1e-11, limit=200)
        assert math.log(val) == pytest.approx(dm_brute(counts[u, 0, 1, :2], exact_ab), rel=1e-7)


def test_pooled_prior_rejects_bad_input():
    with pytest.raises(ValidationError, match="counts"):
        fit_pooled_prior(np.zeros((2, 3, 3)))
    with pytest.raises(ValidationError, match="counts"):
        fit_pooled_prior(np.zeros((2, 1, 3, 2)))
    with pytest.raises(ValidationError, match="counts"):
        fit_pooled_prior(-np.ones((2, 1, 2, 2)))
    with pytest.raises(ValidationError, match="max_strength"):
        fit_pooled_prior(np.ones((2, 1, 2, 2)), min_strength=5.0, max_strength=1.0)
    with pytest.raises(ValidationError, match="fallback"):
        fit_pooled_prior(np.ones((2, 1, 2, 2)), fallback=0.0)
    with pytest.raises(ValidationError, match="min_users"):
        fit_pooled_prior(np.ones((2, 1, 2, 2)), min_users=1)


def test_pooled_fit_is_close_to_the_joint_maximum_likelihood(synthetic):
    """Pooled mean + profile strength vs the joint argmax over (alpha, m) by scipy."""
    prior = fit_pooled_prior(synthetic)
    rows = synthetic[:, 0, 0, :]

    def neg(x):
        logits = np.concatenate(([0.0], x[1:]))
        m = np.exp(logits - logits.max())
        m /= m.sum()
        return -dirichlet_multinomial.logpmf(rows, np.exp(x[0]) * m, rows.sum(axis=1)).sum()

    res = optimize.minimize(
        neg,
        np.zeros(4),
        method="Nelder-Mead",
        options={"xatol": 1e-8, "fatol": 1e-10, "maxiter": 20000},
    )
    logits = np.concatenate(([0.0], res.x[1:]))
    m_joint = np.exp(logits) / np.exp(logits).sum()
    assert prior.strength[0, 0] == pytest.approx(math.exp(res.x[0]), rel=0.05)
    assert np.abs(prior.mean[0, 0] - m_joint).max() < 0.01
    assert prior.log_likelihood[0, 0] <= -res.fun + 1e-6  # the joint optimum is at least as good
    assert prior.log_likelihood[0, 0] > -res.fun - 1.0
