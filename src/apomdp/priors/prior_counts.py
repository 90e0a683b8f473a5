"""Flat counts planned with a population prior: per-cell pseudo-counts learnt from other users.

:class:`~apomdp.learning.counts.TransitionCounts` starts every cell at one pseudo-count ``c``. A
population prior (:mod:`apomdp.priors.population`) knows more: how earlier users reacted.
:class:`PriorCounts` plans with

``P(s' | s, a) = (c + B[a, s, s'] + N[a, s, s']) / (S * c + sum_s'' B[a, s, s''] + N[a, s, s''])``

where ``B >= 0`` is the prior's extra pseudo-count on the cells earlier users made (sparse) and
``N`` the user's own counts. Expectations, entropies (the ISVR/MSVR information terms), the
information gain and posterior samples all read this posterior; ``counts()``, ``visits()`` and
``n_samples`` report the user's own samples only.

:class:`MixtureCounts` holds one ``B_k`` per latent user type and updates, after every sample,
the user's posterior over types ``P(k | N)`` (each row of ``N`` integrated over the type's
Dirichlet ``alpha_k``, exactly, in log space); it plans with ``B = sum_k P(k | N) B_k``. As the
type becomes known, the rows it has data for become confident, their entropy falls, and the
information terms stop paying for exploration there.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.learning.counts import DEFAULT_PRIOR, TransitionCounts
from apomdp.learning.dirichlet import xlog2x

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _check_support(keys: ArrayLike, block: int) -> IntArray:
    k = np.asarray(keys, dtype=np.int64).reshape(-1)
    if k.size and (k.min() < 0 or k.max() >= block):
        raise ValidationError("keys", f"cells must be in 0..{block - 1}")
    if k.size > 1 and np.any(np.diff(k) <= 0):
        raise ValidationError("keys", "cells must be sorted and unique")
    return k


def _check_base(values: ArrayLike, shape: tuple[int, ...], name: str) -> FloatArray:
    v = np.asarray(values, dtype=np.float64)
    if v.shape != shape:
        raise ValidationError(name, f"must have shape {shape}, got {v.shape}")
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ValidationError(name, "must be finite and >= 0")
    return v


#: Samples per changed cell or row: ``(learner, count before, weight added, alpha (K, m))``.
Change = tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]]


class TypePosterior:
    """The posteriors of a batch of learners over ``K`` user types, in log space.

    ``log P(k | N) = log w_k + sum_rows log DM(N_row | alpha_k,row) + const`` (the multinomial
    coefficient does not depend on ``k``). A sample changes one cell and one row, so
    :meth:`add` adds ``lnG(n + w + alpha) - lnG(n + alpha)`` per changed cell and subtracts
    the same for its row's totals: exact for any order and any weights.

    Parameters
    ----------
    weights
        Mixing weights ``w_k`` (``>= 0``, sum 1), the posterior before any sample.
    n_learners
        Learners in the batch.
    """

    def __init__(self, weights: ArrayLike, n_learners: int) -> None:
        w = np.asarray(weights, dtype=np.float64)
        if w.ndim != 1 or w.size < 1 or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValidationError("weights", "must be one or more finite weights >= 0")
        if abs(float(w.sum()) - 1.0) > 1e-9:
            raise ValidationError("weights", f"must sum to 1, got {float(w.sum())!r}")
        with np.errstate(divide="ignore"):
            log_w = np.log(w)
        self.log: FloatArray = np.repeat(log_w[None, :], int(n_learners), axis=0)

    @property
    def n_types(self) -> int:
        """Number of types ``K``."""
        return int(self.log.shape[1])

    def probabilities(self) -> FloatArray:
        """``P(k | N)``, ``(B, K)``."""
        top = self.log.max(axis=1, keepdims=True)
        p = np.exp(self.log - top)
        return np.asarray(p / p.sum(axis=1, keepdims=True), dtype=np.float64)

    def add(self, cells: Change, rows: Change) -> None:
        """Integrate samples, given per changed cell and per changed row as ``(learner,
        count before, weight added, alpha of every type (K, m))``."""
        from scipy.special import gammaln  # here: scipy costs ~0.2 s to import

        for (learner, before, added, alpha), sign in ((cells, 1.0), (rows, -1.0)):
            delta = gammaln(before + added + alpha) - gammaln(before + alpha)
            np.add.at(self.log, learner, sign * delta.T)

    def mix(self, type_base: FloatArray) -> FloatArray:
        """``sum_k P(k | N)[b] * type_base[k]``, ``(B, n)``, type after type: every learner's
        row is the same whatever the batch (a matrix product's blocking depends on shapes)."""
        post = self.probabilities()
        out = post[:, :1] * type_base[0]
        for k in range(1, type_base.shape[0]):
            out = out + post[:, k : k + 1] * type_base[k]
        return np.asarray(out, dtype=np.float64)

    def copy(self) -> TypePosterior:
        """An independent copy."""
        new = TypePosterior.__new__(TypePosterior)
        new.log = self.log.copy()
        return new


class TypedLearner:
    """What a mixture learner reports of its :class:`TypePosterior` (``_types``)."""

    _types: TypePosterior
    _batched: bool

    @property
    def n_types(self) -> int:
        """Number of types ``K``."""
        return self._types.n_types

    def type_posterior(self) -> FloatArray:
        """``P(k | N)`` of every learner, ``batch + (K,)``."""
        p = self._types.probabilities()
        return p if self._batched else p[0]


class PriorCounts(TransitionCounts):
    """Flat counts whose cells start at ``c + B[a, s, s']`` (a population prior).

    Parameters
    ----------
    n_states, n_actions
        ``S`` and ``A``.
    keys
        The prior's cells, sorted flat indices ``(s * A + a) * S + s'`` of one learner.
    base
        Extra pseudo-count ``B`` of those cells (``>= 0``): shape ``(n,)`` for every learner,
        or ``(batch, n)`` per learner.
    prior
        Uniform pseudo-count ``c`` of every cell (``> 0``).
    batch
        ``None`` for one learner, else the number of learners.
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        keys: ArrayLike,
        base: ArrayLike,
        prior: float = DEFAULT_PRIOR,
        batch: int | None = None,
    ) -> None:
        super().__init__(n_states, n_actions, prior, batch)
        block = self._S * self._A * self._S
        self._base_keys = _check_support(keys, block)
        n = self._base_keys.size
        b = np.asarray(base, dtype=np.float64)
        if b.ndim == 1:
            b = np.broadcast_to(_check_base(b, (n,), "base"), (self._B, n))
        else:
            b = _check_base(b, (*self.batch_shape, n), "base").reshape(self._B, n)
        self._base: FloatArray = b
        self._own = TransitionCounts(n_states, n_actions, prior, batch)
        self._rebuild()

    # ------------------------------------------------------------ the prior
    def _rebuild(self) -> None:
        """Recompute the cells, row totals and entropy sums from the base and own counts."""
        block = self._S * self._A * self._S
        n_rows = self._B * self._S * self._A
        b_keys = (np.arange(self._B, dtype=np.int64)[:, None] * block + self._base_keys).reshape(-1)
        b_vals = self._base.reshape(-1)
        keep = b_vals > 0
        keys = np.concatenate((b_keys[keep], self._own._keys))
        vals = np.concatenate((b_vals[keep], self._own._counts))
        ukeys, inverse = np.unique(keys, return_inverse=True)
        self._keys = np.asarray(ukeys, dtype=np.int64)
        self._counts = np.asarray(np.bincount(inverse, weights=vals, minlength=ukeys.size))
        rows = self._keys // self._S
        c = self._prior
        seen = np.bincount(rows, minlength=n_rows)
        self._tot = (self._S * c + np.bincount(rows, self._counts, n_rows)).reshape(
            self._B, self._S, self._A
        )
        self._xlogx = (
            np.bincount(rows, xlog2x(c + self._counts), n_rows)
            + (self._S - seen) * float(xlog2x(np.array(c)))
        ).reshape(self._B, self._S, self._A)
        self._changed()

    def prior_cells(self) -> tuple[IntArray, FloatArray]:
        """The prior's cells and their extra pseudo-counts ``(keys, base)`` (``base`` is
        ``batch + (n,)``)."""
        base = self._base if self._batched else self._base[0]
        return self._base_keys.copy(), np.array(base)

    # ------------------------------------------------------------ learning
    def _after_record(
        self, b: IntArray, s: IntArray, a: IntArray, s2: IntArray, w: FloatArray
    ) -> None:
        self._own._apply(b, s, a, s2, w)

    # ----------------------------------------------------------- inspection
    def counts(self) -> FloatArray:
        """Dense ``N[a, s, s']`` of the user's own samples (no prior), ``batch + (A, S, S)``."""
        return self._own.counts()

    def own(self) -> TransitionCounts:
        """The user's own counts, as flat counts with the uniform prior (a copy)."""
        return self._own.copy()

    def _copy_extra(self, new: TransitionCounts) -> None:
        assert isinstance(new, PriorCounts)
        new._own = self._own.copy()


class MixtureCounts(TypedLearner, PriorCounts):
    """Counts planned with a mixture of user types, the type posterior updated every sample.

    Parameters
    ----------
    n_states, n_actions
        ``S`` and ``A``.
    keys
        The cells some type has data for, sorted flat ``(s * A + a) * S + s'`` indices.
    type_base
        ``B_k`` on those cells, shape ``(K, n)`` (``>= 0``).
    alpha
        Each type's Dirichlet pseudo-counts of every cell, ``(K, S * A * S)`` in the same
        flat order (``> 0``), used for the type posterior.
    weights
        Mixing weights ``w_k`` (``>= 0``, sum 1), the posterior before any sample.
    prior
        Uniform pseudo-count ``c`` of every cell.
    batch
        ``None`` or the number of learners.

    Notes
    -----
    ``log P(k | N) = log w_k + sum_{a, s} log DM(N[a, s, :] | alpha_k[a, s, :]) + const``;
    a sample changes one cell and one row, so the update adds
    ``lnG(n + w + alpha) - lnG(n + alpha) - [lnG(n_0 + w + alpha_0) - lnG(n_0 + alpha_0)]``
    per type (the multinomial coefficient does not depend on ``k``), which is exact for any
    order and any weights.
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        keys: ArrayLike,
        type_base: ArrayLike,
        alpha: ArrayLike,
        weights: ArrayLike,
        prior: float = DEFAULT_PRIOR,
        batch: int | None = None,
    ) -> None:
        block = n_states * n_actions * n_states
        k_keys = _check_support(keys, block)
        tb = np.asarray(type_base, dtype=np.float64)
        if tb.ndim != 2 or tb.shape[1] != k_keys.size:
            raise ValidationError(
                "type_base", f"must have shape (K, {k_keys.size}), got {tb.shape}"
            )
        n_types = tb.shape[0]
        tb = _check_base(tb, tb.shape, "type_base")
        al = _check_base(alpha, (n_types, block), "alpha")
        if np.any(al <= 0):
            raise ValidationError("alpha", "must be > 0")
        if np.asarray(weights).shape != (n_types,):
            raise ValidationError("weights", f"must be {n_types} weights")
        self._types = TypePosterior(weights, 1 if batch is None else int(batch))
        self._type_base = tb
        self._alpha = al
        self._alpha_row = al.reshape(n_types, n_states * n_actions, n_states).sum(axis=2)
        base = self._types.mix(tb)
        super().__init__(n_states, n_actions, k_keys, base if batch else base[0], prior, batch)

    def _after_record(
        self, b: IntArray, s: IntArray, a: IntArray, s2: IntArray, w: FloatArray
    ) -> None:
        n_s, n_a = self._S, self._A
        block = n_s * n_a * n_s
        cell = (s * n_a + a) * n_s + s2
        ukeys, inv = np.unique(b * block + cell, return_inverse=True)
        uw = np.bincount(inv, weights=w, minlength=ukeys.size)
        own_keys, own_counts = self._own._keys, self._own._counts
        pos = np.searchsorted(own_keys, ukeys)
        inside = pos < own_keys.size
        found = np.zeros(ukeys.size, dtype=bool)
        found[inside] = own_keys[pos[inside]] == ukeys[inside]
        n_before = np.zeros(ukeys.size)
        n_before[found] = own_counts[pos[found]]
        rows = b * (n_s * n_a) + s * n_a + a
        urows, rinv = np.unique(rows, return_inverse=True)
        rw = np.bincount(rinv, weights=w, minlength=urows.size)
        n0 = self._own._visits.reshape(-1)[urows]
        self._types.add(
            (ukeys // block, n_before, uw, self._alpha[:, ukeys % block]),
            (urows // (n_s * n_a), n0, rw, self._alpha_row[:, urows % (n_s * n_a)]),
        )
        super()._after_record(b, s, a, s2, w)
        self._base = self._types.mix(self._type_base)
        self._rebuild()

    def _copy_extra(self, new: TransitionCounts) -> None:
        super()._copy_extra(new)
        assert isinstance(new, MixtureCounts)
        new._types = self._types.copy()
