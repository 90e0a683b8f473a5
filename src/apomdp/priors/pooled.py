"""The pooled population prior: one empirical-Bayes Dirichlet per row, from earlier users.

Earlier users' counts are stacked as ``N[u, a, s, s']`` (shape ``(U, A, S, S)``).
:func:`fit_pooled_prior` fits, for every row ``P(. | s, a)``, a Dirichlet ``Dir(alpha * m)`` by
the Dirichlet-multinomial (Polya) marginal likelihood of the users' rows
(:func:`~apomdp.learning.dirichlet.dirichlet_multinomial_log_pmf`):

``log DM(n | alpha) = lnG(n_0 + 1) - sum_j lnG(n_j + 1)
+ lnG(alpha_0) - lnG(n_0 + alpha_0) + sum_j [lnG(n_j + alpha_j) - lnG(alpha_j)]``.

The latent-type alternative is :mod:`apomdp.priors.mixture`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.learning.counts import DEFAULT_PRIOR
from apomdp.learning.dirichlet import (
    check_population_counts,
    check_positive,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Golden-section ratio ``(sqrt(5) - 1) / 2``.
_INV_PHI = 0.6180339887498949


@dataclass(frozen=True, eq=False)
class PooledPrior:
    """Empirical-Bayes Dirichlet prior per row, from :func:`fit_pooled_prior`.

    Attributes
    ----------
    pseudo_counts
        ``alpha[a, s, s'] = max(strength[a, s] * m[a, s, s'], fallback)``, shape ``(A, S, S)``.
    strength
        Fitted ``alpha[a, s] > 0`` (before the per-cell floor), shape ``(A, S)``; for rows
        that were not fitted, ``S * fallback``.
    mean
        Prior mean ``m[a, s, s']`` (pooled frequencies; uniform where not fitted).
    users
        Number of users with at least one sample in the row, shape ``(A, S)``.
    fitted
        Whether the row was fitted (else it holds the flat fallback), shape ``(A, S)``.
    log_likelihood
        ``sum_u log DM(N[u, a, s, :] | pseudo_counts[a, s, :])`` per row, shape ``(A, S)``
        (0 for rows without samples).
    """

    pseudo_counts: FloatArray
    strength: FloatArray
    mean: FloatArray
    users: IntArray
    fitted: BoolArray
    log_likelihood: FloatArray

    @property
    def total_log_likelihood(self) -> float:
        """``sum_{a, s} log_likelihood[a, s]``: the log marginal likelihood of all counts."""
        return float(self.log_likelihood.sum())


class _Samples:
    """The users' non-zero cells and non-empty rows of ``n`` ``(U, R, S)``, for log-likelihoods
    that cost what the samples do, not ``U * R * S`` (a term with ``n = 0`` is exactly 0)."""

    def __init__(self, n: FloatArray) -> None:
        from scipy.special import gammaln  # here: scipy costs ~0.2 s to import

        self.n_rows = n.shape[1]
        _, r, j = np.nonzero(n)
        self.cell_row, self.cell_col = r, j
        self.cell_n = n[np.nonzero(n)]
        n0 = n.sum(axis=2)
        _, rr = np.nonzero(n0)
        self.row = rr
        self.row_n = n0[np.nonzero(n0)]
        self.const = np.bincount(r, gammaln(self.cell_n + 1.0), self.n_rows) - np.bincount(
            rr, gammaln(self.row_n + 1.0), self.n_rows
        )

    def log_likelihood(self, alpha_cells: FloatArray, alpha_rows: FloatArray) -> FloatArray:
        """``sum_u log DM(n_u[r] | alpha[r])`` per row ``r``, from ``alpha`` at the non-zero
        cells (aligned with them) and the rows' totals ``alpha_0`` ``(R,)``."""
        from scipy.special import gammaln

        a0 = alpha_rows[self.row]
        cells = gammaln(self.cell_n + alpha_cells) - gammaln(alpha_cells)
        rows = gammaln(a0) - gammaln(self.row_n + a0)
        out = (
            np.bincount(self.cell_row, cells, self.n_rows)
            + np.bincount(self.row, rows, self.n_rows)
            - self.const
        )
        return np.asarray(out, dtype=np.float64)


def _profile(samples: _Samples, m: FloatArray, log_s: FloatArray) -> FloatArray:
    """``L(s) = sum_u log DM(n_u | s * m)`` per row (``m`` ``(R, S)`` sums to 1 per row)."""
    s = np.exp(log_s)
    alpha = s[samples.cell_row] * m[samples.cell_row, samples.cell_col]
    return samples.log_likelihood(alpha, s)


def fit_pooled_prior(
    counts: ArrayLike,
    *,
    fallback: float = DEFAULT_PRIOR,
    min_strength: float = 1e-2,
    max_strength: float = 1e4,
    min_users: int = 2,
    grid_points: int = 49,
    refine_iterations: int = 40,
    borrow: bool = False,
) -> PooledPrior:
    r"""Empirical-Bayes Dirichlet prior ``Dir(alpha * m)`` of every row ``(a, s)``.

    Users' rows are modelled as draws ``theta_u ~ Dir(alpha * m)``, ``n_u ~ Mult(theta_u)``;
    integrating ``theta_u`` out, the row's marginal likelihood is the Polya product

    ``L(alpha, m) = prod_u DM(N[u, a, s, :] | alpha * m)``.

    The mean is the pooled frequency ``m_j = sum_u N[u, a, s, j] / sum_u sum_k N[u, a, s, k]``
    and the strength maximises the exact profile ``alpha* = argmax_alpha log L(alpha, m)`` over
    ``[min_strength, max_strength]``: a log-spaced grid of ``grid_points`` values, then
    golden-section search in ``log alpha`` around the best grid point and a final comparison
    with both bounds. Every step is vectorised over all rows.

    Parameters
    ----------
    counts
        ``N[u, a, s, s']``, shape ``(U, A, S, S)``, finite and ``>= 0``.
    fallback
        Pseudo-count of every cell of a row that is not fitted, and floor of every fitted
        cell (``> 0``; the paper's ``1e-3``).
    min_strength, max_strength
        Bounds of ``alpha`` (``0 < min_strength < max_strength``). ``alpha -> 0`` (users
        disagree: each user is near-deterministic, but differently) is floored at
        ``min_strength``; ``alpha -> inf`` (users agree perfectly, up to multinomial noise) is
        capped at ``max_strength``.
    min_users
        A row is fitted only if at least ``min_users`` (``>= 2``) users have ``>= 2`` samples
        in it; otherwise its dispersion is not identified (a single draw per user has
        likelihood ``m_j`` whatever ``alpha``; a single user's likelihood grows with ``alpha``
        towards its own frequencies), and the row gets the flat ``fallback``.
    grid_points, refine_iterations
        Search effort (``>= 3`` and ``>= 0``).
    borrow
        A row with samples whose dispersion is not identified (too few users with two
        samples) keeps its pooled mean and borrows the strength of the fitted rows (their
        geometric median; ``S * fallback`` if none is fitted), instead of the flat fallback: the
        mean is identified by single samples, only the dispersion is not. Rows without samples
        stay flat either way.

    Returns
    -------
    PooledPrior
        Pseudo-counts ``(A, S, S)``, strengths, users per row, log marginal likelihoods.

    Notes
    -----
    Why pooled frequencies rather than the joint maximum-likelihood ``m`` (Minka 2000,
    fixed-point iterations on the full Polya likelihood): the pooled frequency is unbiased
    for ``E[theta] = m`` (``E[N_j] = n_0 m_j`` for every user), needs no iterations, stays
    defined for sparse rows, and keeps the search one-dimensional, which makes the boundary
    cases exact (the cap is returned exactly when ``L`` keeps growing with ``alpha``).
    The joint maximum likelihood is more efficient when users' sample sizes differ a lot, at
    the cost of slow convergence near ``alpha -> inf``. The fit of ``alpha`` given ``m`` is
    the exact maximum of the true marginal likelihood (no moment matching).
    """
    n4 = check_population_counts(counts, "counts", 4)
    fallback = check_positive(fallback, "fallback")
    lo_s = check_positive(min_strength, "min_strength")
    hi_s = check_positive(max_strength, "max_strength")
    if lo_s >= hi_s:
        raise ValidationError("max_strength", f"must be > min_strength ({lo_s}), got {hi_s}")
    if int(min_users) < 2:
        raise ValidationError("min_users", f"must be >= 2, got {min_users}")
    if int(grid_points) < 3:
        raise ValidationError("grid_points", f"must be >= 3, got {grid_points}")
    if int(refine_iterations) < 0:
        raise ValidationError("refine_iterations", f"must be >= 0, got {refine_iterations}")
    n_users, n_a, n_s, _ = n4.shape
    n = n4.reshape(n_users, n_a * n_s, n_s)  # (U, R, S) with R = A*S rows
    n_u = n.sum(axis=2)  # (U, R)
    users = (n_u > 0).sum(axis=0)
    fitted = (n_u >= 2).sum(axis=0) >= int(min_users)
    pooled = n.sum(axis=0)  # (R, S)
    tot = pooled.sum(axis=1, keepdims=True)
    m = np.where(fitted[:, None], pooled / np.where(tot > 0, tot, 1.0), 1.0 / n_s)

    # Coarse grid in log alpha, vectorised over rows.
    grid = np.linspace(np.log(lo_s), np.log(hi_s), int(grid_points))
    n_rows = n_a * n_s
    samples = _Samples(n)
    vals = np.stack([_profile(samples, m, np.full(n_rows, g)) for g in grid])  # (G, R)
    best = np.argmax(vals, axis=0)
    a = grid[np.maximum(best - 1, 0)]
    b = grid[np.minimum(best + 1, grid.size - 1)]
    # Golden-section search on [a, b] (the maximum's bracket on the grid).
    c = b - _INV_PHI * (b - a)
    d = a + _INV_PHI * (b - a)
    fc, fd = _profile(samples, m, c), _profile(samples, m, d)
    for _ in range(int(refine_iterations)):
        left = fc >= fd  # the maximum is in [a, d]
        a, b = np.where(left, a, c), np.where(left, d, b)
        c_new = np.where(left, b - _INV_PHI * (b - a), d)
        d_new = np.where(left, c, a + _INV_PHI * (b - a))
        c, d = c_new, d_new
        f_new = _profile(samples, m, np.where(left, c, d))
        fc, fd = np.where(left, f_new, fd), np.where(left, fc, f_new)
    cand = np.stack([grid[best], c, d, np.full(n_rows, grid[0]), np.full(n_rows, grid[-1])])
    cand_f = np.stack([vals[best, np.arange(n_rows)], fc, fd, vals[0], vals[-1]])
    log_s = cand[np.argmax(cand_f, axis=0), np.arange(n_rows)]
    # Exact bounds where they win (exp(log(x)) may differ from x in the last bit).
    strength = np.exp(log_s)
    strength = np.where(log_s <= grid[0], lo_s, np.where(log_s >= grid[-1], hi_s, strength))

    informed = fitted
    if borrow:
        informed = tot[:, 0] > 0
        m = np.where(informed[:, None], pooled / np.where(tot > 0, tot, 1.0), 1.0 / n_s)
        shared = float(np.exp(np.median(np.log(strength[fitted])))) if fitted.any() else None
        strength = np.where(fitted, strength, n_s * fallback if shared is None else shared)
    strength = np.where(informed, strength, n_s * fallback)
    pseudo = np.where(informed[:, None], np.maximum(strength[:, None] * m, fallback), fallback)
    loglik = samples.log_likelihood(
        pseudo[samples.cell_row, samples.cell_col], pseudo.sum(axis=1)
    )
    shape2, shape3 = (n_a, n_s), (n_a, n_s, n_s)
    return PooledPrior(
        pseudo_counts=np.asarray(pseudo.reshape(shape3), dtype=np.float64),
        strength=np.asarray(strength.reshape(shape2), dtype=np.float64),
        mean=np.asarray(m.reshape(shape3), dtype=np.float64),
        users=np.asarray(users.reshape(shape2), dtype=np.int64),
        fitted=np.asarray(fitted.reshape(shape2), dtype=np.bool_),
        log_likelihood=np.asarray(loglik.reshape(shape2), dtype=np.float64),
    )


# --------------------------------------------------------------------------- mixture prior
