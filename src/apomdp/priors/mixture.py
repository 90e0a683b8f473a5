"""The mixture population prior: latent user types fit by EM over earlier users' counts.

Earlier users' counts are stacked as ``N[u, a, s, s']`` (shape ``(U, A, S, S)``).
:func:`fit_mixture_prior` fits a multinomial mixture over whole count tensors (the number of
types chosen by BIC); for a new user, :func:`type_posterior` says which type it is (each row
integrated over the type's Dirichlet,
:func:`~apomdp.learning.dirichlet.dirichlet_multinomial_log_pmf`) and :func:`planning_counts`
gives the pseudo-counts a learner would plan with.

The single-Dirichlet alternative is :mod:`apomdp.priors.pooled`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.learning.dirichlet import (
    check_population_counts,
    check_positive,
    dirichlet_multinomial_log_pmf,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class MixturePrior:
    """Mixture of user types, from :func:`fit_mixture_prior`.

    Attributes
    ----------
    weights
        Mixing weights ``w[k]`` of the chosen ``K`` types (sum 1), shape ``(K,)``.
    probabilities
        Per-type transition rows ``theta[k, a, s, s']`` (MAP under the smoothing prior),
        shape ``(K, A, S, S)``.
    pseudo_counts
        Per-type Dirichlet prior for a new user of type ``k``,
        ``alpha[k, a, s, :] = smoothing + sum_u r[u, k] N[u, a, s, :]`` (the posterior of
        ``theta_k``), each row's total capped at ``max_strength`` by scaling; shape
        ``(K, A, S, S)``.
    responsibilities
        ``r[u, k] = P(type k | N_u)`` of the training users, shape ``(U, K)``.
    n_types
        The chosen ``K``.
    criterion
        BIC of each ``K = 1..max_types`` (index ``K - 1``; lower is better), shape
        ``(max_types,)``.
    log_likelihood
        Maximised log-likelihood of each ``K``, shape ``(max_types,)``.
    """

    weights: FloatArray
    probabilities: FloatArray
    pseudo_counts: FloatArray
    responsibilities: FloatArray
    n_types: int
    criterion: FloatArray
    log_likelihood: FloatArray


def _normalise_log(log_p: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Row-wise ``softmax`` of ``log_p`` ``(U, K)`` and the log normaliser ``(U,)``."""
    top = log_p.max(axis=1, keepdims=True)
    z = np.log(np.exp(log_p - top).sum(axis=1, keepdims=True)) + top
    return np.asarray(np.exp(log_p - z), dtype=np.float64), np.asarray(z[:, 0], dtype=np.float64)


def _m_step(
    flat: FloatArray, resp: FloatArray, smoothing: float, n_s: int
) -> tuple[FloatArray, FloatArray]:
    """Weights ``w_k = (sum_u r_uk) / U`` and MAP rows ``theta_k ∝ smoothing + sum_u r_uk N_u``."""
    weights = resp.sum(axis=0) / resp.shape[0]
    acc = (resp.T @ flat).reshape(resp.shape[1], -1, n_s) + smoothing  # (K, R, S)
    theta = acc / acc.sum(axis=2, keepdims=True)
    return weights, theta.reshape(resp.shape[1], -1)


def _log_joint(flat: FloatArray, weights: FloatArray, theta: FloatArray) -> FloatArray:
    """``log w_k + sum_{a,s,s'} N_u[a,s,s'] log theta_k[a,s,s']``, shape ``(U, K)``."""
    with np.errstate(divide="ignore"):
        log_w = np.log(weights)
    return np.asarray(flat @ np.log(theta).T + log_w[None, :], dtype=np.float64)


def _kmeans_pp(features: FloatArray, k: int, rng: np.random.Generator) -> IntArray:
    """Hard initial types: k-means++ seeds on ``features`` ``(U, F)``, then nearest seed."""
    n_users = features.shape[0]
    centers = [int(rng.integers(n_users))]
    d2 = ((features - features[centers[0]]) ** 2).sum(axis=1)
    for _ in range(1, k):
        total = float(d2.sum())
        nxt = int(rng.integers(n_users)) if total <= 0 else int(rng.choice(n_users, p=d2 / total))
        centers.append(nxt)
        d2 = np.minimum(d2, ((features - features[nxt]) ** 2).sum(axis=1))
    c = features[centers]  # ||x - c||^2 up to ||x||^2, without a (U, K, F) temporary
    dist = (c**2).sum(axis=1)[None, :] - 2.0 * (features @ c.T)
    return np.asarray(np.argmin(dist, axis=1), dtype=np.int64)


def fit_mixture_prior(
    counts: ArrayLike,
    rng: np.random.Generator,
    *,
    max_types: int = 5,
    smoothing: float = 0.5,
    max_strength: float = 1e4,
    n_init: int = 3,
    max_iter: int = 200,
    tol: float = 1e-8,
) -> MixturePrior:
    r"""Fit a mixture of user types to ``N[u, a, s, s']`` by EM; ``K`` chosen by BIC.

    Model: user ``u`` has a latent type ``z_u = k`` with probability ``w_k``; given its type,
    each of its transitions from ``(s, a)`` lands in ``s'`` with probability
    ``theta_k[a, s, s']`` (a multinomial mixture over whole count tensors), with a symmetric
    ``Dir(1 + smoothing)`` prior on every row of ``theta_k`` (MAP estimates).

    * E-step: ``r[u, k] ∝ w_k prod_{a,s,s'} theta_k[a,s,s']^{N[u,a,s,s']}`` (log space);
    * M-step: ``w_k = (1/U) sum_u r[u, k]``,
      ``theta_k[a,s,s'] ∝ smoothing + sum_u r[u, k] N[u, a, s, s']``;
    * criterion: ``BIC(K) = -2 log L_K + p_K ln U`` with
      ``log L_K = sum_u log sum_k w_k prod theta_k^{N_u}`` (transition-sequence likelihood)
      and ``p_K = (K - 1) + K R (S - 1)``, ``R`` the rows visited by some user; the ``K``
      with the lowest BIC is returned.

    Parameters
    ----------
    counts
        ``N[u, a, s, s']``, shape ``(U, A, S, S)``, finite and ``>= 0``.
    rng
        Source of the k-means++ initialisations (the fit is deterministic given its state).
    max_types
        Largest ``K`` tried (``>= 1``; at most ``U`` are tried).
    smoothing
        Pseudo-count added to every cell of every type's row (``> 0``), so that no type
        forbids a transition outright.
    max_strength
        Cap on each type's row total in ``pseudo_counts`` (``> 0``).
    n_init
        EM restarts per ``K`` (``>= 1``), each from k-means++ seeds on the users' empirical
        rows; the best log-likelihood is kept.
    max_iter, tol
        EM stops after ``max_iter`` iterations or when the log-likelihood gains less than
        ``tol * |log L|``.

    Returns
    -------
    MixturePrior
        The chosen ``K``'s weights, rows, pseudo-counts and responsibilities, with every
        ``K``'s BIC and log-likelihood.

    Notes
    -----
    Why a multinomial mixture rather than a mixture of Dirichlet-multinomials: the M-step is
    closed-form (no inner fixed-point per type and row), EM increases the likelihood
    monotonically, and the between-user variation is carried by the types themselves. The
    cost is that a type's users are assumed to share one model exactly; ``max_strength``
    bounds how much a new user's prior trusts that assumption.
    """
    n4 = check_population_counts(counts, "counts", 4)
    smoothing = check_positive(smoothing, "smoothing")
    max_strength = check_positive(max_strength, "max_strength")
    if not isinstance(rng, np.random.Generator):
        raise ValidationError("rng", f"must be a numpy Generator, got {type(rng).__name__}")
    for name, value, low in (("max_types", max_types, 1), ("n_init", n_init, 1)):
        if int(value) < low:
            raise ValidationError(name, f"must be >= {low}, got {value}")
    if int(max_iter) < 1:
        raise ValidationError("max_iter", f"must be >= 1, got {max_iter}")
    if not (np.isfinite(tol) and tol >= 0):
        raise ValidationError("tol", f"must be a finite number >= 0, got {tol!r}")
    n_users, n_a, n_s, _ = n4.shape
    flat = n4.reshape(n_users, -1)
    rows = n4.reshape(n_users, n_a * n_s, n_s)
    row_tot = rows.sum(axis=2)
    visited_rows = int((row_tot.sum(axis=0) > 0).sum())
    pooled = rows.sum(axis=0)
    pooled_p = (pooled + smoothing) / (pooled + smoothing).sum(axis=1, keepdims=True)
    features = np.where(
        row_tot[:, :, None] > 0, rows / np.where(row_tot > 0, row_tot, 1.0)[:, :, None], pooled_p
    ).reshape(n_users, -1)

    k_max = min(int(max_types), n_users)
    bic = np.full(int(max_types), np.inf)
    logl = np.full(int(max_types), -np.inf)
    fits: list[tuple[FloatArray, FloatArray, FloatArray]] = []
    for k in range(1, k_max + 1):
        best: tuple[float, FloatArray, FloatArray, FloatArray] | None = None
        for _ in range(int(n_init) if k > 1 else 1):
            labels = _kmeans_pp(features, k, rng)
            resp = np.zeros((n_users, k))
            resp[np.arange(n_users), labels] = 1.0
            weights, theta = _m_step(flat, resp, smoothing, n_s)
            prev = -np.inf
            for _ in range(int(max_iter)):
                resp, z = _normalise_log(_log_joint(flat, weights, theta))
                ll = float(z.sum())
                weights, theta = _m_step(flat, resp, smoothing, n_s)
                if ll - prev <= tol * abs(ll):
                    break
                prev = ll
            resp, z = _normalise_log(_log_joint(flat, weights, theta))
            ll = float(z.sum())
            if best is None or ll > best[0]:
                best = (ll, weights, theta, resp)
        assert best is not None
        ll, weights, theta, resp = best
        n_params = (k - 1) + k * visited_rows * (n_s - 1)
        logl[k - 1] = ll
        bic[k - 1] = -2.0 * ll + n_params * np.log(n_users)
        fits.append((weights, theta, resp))
    k_best = int(np.argmin(bic)) + 1
    weights, theta, resp = fits[k_best - 1]
    acc = (resp.T @ flat).reshape(k_best, n_a * n_s, n_s) + smoothing
    total = acc.sum(axis=2, keepdims=True)
    pseudo = acc * np.minimum(1.0, max_strength / total)
    return MixturePrior(
        weights=np.asarray(weights, dtype=np.float64),
        probabilities=np.asarray(theta.reshape(k_best, n_a, n_s, n_s), dtype=np.float64),
        pseudo_counts=np.asarray(pseudo.reshape(k_best, n_a, n_s, n_s), dtype=np.float64),
        responsibilities=np.asarray(resp, dtype=np.float64),
        n_types=k_best,
        criterion=bic,
        log_likelihood=logl,
    )


# --------------------------------------------------------------------------- a new user
def _check_user(mixture: MixturePrior, user_counts: ArrayLike) -> FloatArray:
    n = check_population_counts(user_counts, "user_counts", 3)
    want = mixture.pseudo_counts.shape[1:]
    if n.shape != want:
        raise ValidationError("user_counts", f"must have shape {want}, got {n.shape}")
    return n


def type_posterior(mixture: MixturePrior, user_counts: ArrayLike) -> FloatArray:
    r"""Posterior over types of a new user with counts ``N[a, s, s']`` so far.

    ``P(k | N) ∝ w_k prod_{a,s} DM(N[a, s, :] | alpha_k[a, s, :])`` with
    ``alpha_k = mixture.pseudo_counts[k]``: the user's rows are integrated over the type's
    Dirichlet (not plugged in at ``theta_k``), so a type is not ruled out by a transition
    its training users never made. Computed in log space (log-sum-exp).

    Parameters
    ----------
    mixture
        A fitted :class:`MixturePrior`.
    user_counts
        ``N[a, s, s']``, shape ``(A, S, S)``, finite and ``>= 0``.

    Returns
    -------
    numpy.ndarray
        ``P(k | N)``, shape ``(K,)``, summing to 1 (the weights when ``N = 0``).
    """
    n = _check_user(mixture, user_counts)
    log_dm = (
        dirichlet_multinomial_log_pmf(n[None], mixture.pseudo_counts)
        .reshape(mixture.n_types, -1)
        .sum(axis=1)
    )
    post, _ = _normalise_log((_log_joint_weights(mixture.weights) + log_dm)[None, :])
    return np.asarray(post[0], dtype=np.float64)


def _log_joint_weights(weights: FloatArray) -> FloatArray:
    with np.errstate(divide="ignore"):
        return np.asarray(np.log(weights), dtype=np.float64)


def planning_counts(
    mixture: MixturePrior, user_counts: ArrayLike, posterior: ArrayLike | None = None
) -> FloatArray:
    r"""Pseudo-counts a learner plans with: ``sum_k pi_k alpha_k[a, s, s'] + N[a, s, s']``.

    ``pi`` is the type posterior (:func:`type_posterior` when not given) and
    ``alpha_k = mixture.pseudo_counts[k]``. This single Dirichlet replaces the exact
    posterior, the mixture ``sum_k pi_k Dir(alpha_k + N)``; its mean is exact when all types'
    row totals are equal, and otherwise leans towards the stronger types.

    Parameters
    ----------
    mixture
        A fitted :class:`MixturePrior`.
    user_counts
        The new user's ``N[a, s, s']``, shape ``(A, S, S)``.
    posterior
        ``pi[k]``, shape ``(K,)``, ``>= 0`` summing to 1; ``None``: computed from the counts.

    Returns
    -------
    numpy.ndarray
        Pseudo-counts, shape ``(A, S, S)``.
    """
    n = _check_user(mixture, user_counts)
    if posterior is None:
        pi = type_posterior(mixture, n)
    else:
        pi = np.asarray(posterior, dtype=np.float64)
        if pi.shape != (mixture.n_types,):
            raise ValidationError(
                "posterior", f"must have shape ({mixture.n_types},), got {pi.shape}"
            )
        if not np.all(np.isfinite(pi)) or np.any(pi < 0) or abs(float(pi.sum()) - 1.0) > 1e-9:
            raise ValidationError("posterior", "must be probabilities >= 0 summing to 1")
    prior = np.tensordot(pi, mixture.pseudo_counts, axes=1)
    return np.asarray(prior + n, dtype=np.float64)
