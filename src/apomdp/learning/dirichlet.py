"""Dirichlet helpers shared by the learners: information gain, posterior samples, ``x log2 x``,
and the Dirichlet-multinomial likelihood the population priors are fit by.

Every learned row ``P(. | s, a)`` (flat counts) or factor row (factored counts) has the
posterior ``Dir(alpha)`` with ``alpha = prior + counts``; these functions work on the last axis
of an array of such concentrations.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError

FloatArray = NDArray[np.float64]


def dirichlet_information_gain(alpha: ArrayLike) -> FloatArray:
    """Expected information gain (bits) of one observation under ``Dir(alpha)`` (last axis).

    With ``alpha_0 = sum_i alpha_i`` the gain is the mutual information between the next
    outcome ``x`` and the parameters ``theta``:
    ``I(x; theta) = H[E theta] - E[H(theta)]`` with
    ``E[H(theta)] = psi(alpha_0 + 1) - sum_i (alpha_i / alpha_0) psi(alpha_i + 1)`` (nats).

    Parameters
    ----------
    alpha
        Concentrations ``> 0``, the distribution along the last axis.

    Returns
    -------
    numpy.ndarray
        Gains in bits, with the last axis removed (never negative).
    """
    a = np.asarray(alpha, dtype=np.float64)
    if a.ndim < 1 or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValidationError("alpha", "must be finite concentrations > 0")
    from scipy.special import digamma  # imported here: scipy costs ~0.2 s

    a0 = a.sum(axis=-1)
    h_pred = np.log(a0) - (a * np.log(a)).sum(axis=-1) / a0
    e_h = digamma(a0 + 1.0) - (a * digamma(a + 1.0)).sum(axis=-1) / a0
    return np.asarray(np.maximum(h_pred - e_h, 0.0) / np.log(2.0), dtype=np.float64)


def sample_dirichlet_rows(
    counts: FloatArray,
    pseudo_count: float,
    generators: Sequence[np.random.Generator],
    batch: int,
) -> FloatArray:
    """Rows ``~ Dir(pseudo_count + counts)`` along the last axis of ``counts`` ``(B, ..., K)``.

    Uses ``Gamma(a) = Gamma(a + 1) * U**(1/a)`` in log space, so that tiny concentrations
    (``1e-3``) never underflow to an all-zero row. Learner ``b`` draws exactly two variates
    per cell from ``generators[b]``.
    """
    if not (np.isfinite(pseudo_count) and pseudo_count > 0):
        raise ValidationError("pseudo_count", f"must be a finite number > 0, got {pseudo_count!r}")
    if len(generators) != batch:
        raise ValidationError(
            "generators", f"need one per learner ({batch}), got {len(generators)}"
        )
    alpha = counts + pseudo_count
    out = np.empty_like(alpha)
    for b, g in enumerate(generators):
        a = alpha[b]
        log_g = np.log(g.standard_gamma(a + 1.0)) + np.log1p(-g.random(a.shape)) / a
        log_g -= log_g.max(axis=-1, keepdims=True)
        w = np.exp(log_g)
        out[b] = w / w.sum(axis=-1, keepdims=True)
    return out


def xlog2x(x: FloatArray) -> FloatArray:
    """``x * log2(x)`` elementwise (all inputs here are strictly positive)."""
    return np.asarray(x * np.log2(x), dtype=np.float64)


def check_population_counts(counts: ArrayLike, name: str, ndim: int) -> FloatArray:
    """``counts`` as floats, with ``ndim`` axes, the last two equal, finite and ``>= 0``."""
    n = np.asarray(counts, dtype=np.float64)
    what = "(U, A, S, S)" if ndim == 4 else "(A, S, S)"
    if n.ndim != ndim or n.shape[-1] != n.shape[-2] or 0 in n.shape:
        raise ValidationError(name, f"must have a non-empty shape {what}, got {n.shape}")
    if not np.all(np.isfinite(n)) or np.any(n < 0):
        raise ValidationError(name, "must hold finite counts >= 0")
    return n


def check_positive(value: float, name: str) -> float:
    """``value`` as a float, refused unless finite and ``> 0`` (naming ``name``)."""
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ValidationError(name, f"must be a finite number > 0, got {value!r}")
    return v


def dirichlet_multinomial_log_pmf(n: FloatArray, alpha: FloatArray) -> FloatArray:
    """``log DM(n | alpha)`` over the last axis (broadcasting); terms with ``n_j = 0`` vanish.

    ``alpha`` may hold zeros in cells where ``n`` is zero (their terms are exactly 0).
    """
    from scipy.special import gammaln  # here: scipy costs ~0.2 s to import

    n0 = n.sum(axis=-1)
    a0 = alpha.sum(axis=-1)
    seen = n > 0
    safe = np.where(seen, alpha, 1.0)
    cells = np.where(seen, gammaln(n + safe) - gammaln(safe) - gammaln(n + 1.0), 0.0)
    with np.errstate(invalid="ignore"):
        rows = np.where(n0 > 0, gammaln(n0 + 1.0) + gammaln(a0) - gammaln(n0 + a0), 0.0)
    return np.asarray(rows + cells.sum(axis=-1), dtype=np.float64)
