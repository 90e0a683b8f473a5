"""A population prior fit from earlier users' counts, and the learners a new user plans with.

``none`` is the paper's flat prior. ``pooled`` fits one empirical-Bayes Dirichlet per row
(:func:`~apomdp.priors.pooled.fit_pooled_prior`); ``mixture`` fits latent user types
(:func:`~apomdp.priors.mixture.fit_mixture_prior`, their number chosen by BIC) and the new
user's learner tracks its posterior over them (:class:`~apomdp.priors.prior_counts.MixtureCounts`).

A :class:`PopulationPrior` is plain arrays (it pickles to worker processes and is rebuilt
exactly from the same counts and seed); :meth:`PopulationPrior.learner` makes the learner.

What a new user's learner plans with, on the cells some earlier user made (the *support*):

- ``pooled``: the fitted pseudo-counts ``alpha[a, s, s']`` plus the user's counts;
- ``mixture``: ``sum_k P(k | N) alpha_k[a, s, s']`` plus the user's counts, ``alpha_k`` the
  type's pseudo-counts (smoothing included).

Every cell also keeps a uniform floor ``c_0 = FLOOR_SHARE * c``, a hundredth of the learner's
pseudo-count ``c`` (the paper's ``1e-3``). Why smaller than ``c``: users that are each
deterministic but differ fit a small strength (``alpha -> 0`` is their maximum likelihood: one
own sample decides the row), and a floor of ``S * c`` per row would then dilute the fitted mean
(``S = 9``, ``alpha = 0.017``: the prior predictive of a 90 % destination falls to 63 %). A row
no earlier user made is as flat as the paper's; one own sample decides it either way.

A mixture type's pseudo-counts are the pooled prior of the users assigned to it (their most
probable type), so each type's strength is fit by marginal likelihood, row by row, like
``pooled``'s. The type posterior integrates the user's rows over each type's Dirichlet, so a
type is not ruled out outright by one transition its users never made.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.learning.counts import DEFAULT_PRIOR
from apomdp.priors.factored import FactoredMixtureCounts, FactoredPriorCounts, FactorLayout
from apomdp.priors.mixture import fit_mixture_prior
from apomdp.priors.pooled import fit_pooled_prior
from apomdp.priors.prior_counts import MixtureCounts, PriorCounts

#: Copies of the users' counts a population prior's fit holds at once (the stacked counts,
#: the fit's float view and row sums, the mixture's k-means features and E-step products).
FIT_COPIES = 4

#: Spawn key prefix of the prior fits' streams (``"pop"``, ``"pri"`` in ASCII); a wave's
#: index or a session's spawn key follows, so no trial ``(i,)``, strategy ``(i, 0)`` or
#: population-type stream collides.
PRIOR_SPAWN_KEY = (0x706F70, 0x707269)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The population-prior choices (``none``: the paper's flat prior).
PRIOR_KINDS = ("none", "pooled", "mixture")

#: A population prior's uniform floor per cell, as a share of the learner's pseudo-count.
FLOOR_SHARE = 0.01


def check_kind(kind: str) -> str:
    """``kind`` if it is one of :data:`PRIOR_KINDS`, else a :class:`ValidationError`."""
    if kind not in PRIOR_KINDS:
        raise ValidationError(
            "population_prior", f"unknown {kind!r} (choose from {', '.join(PRIOR_KINDS)})"
        )
    return kind


def user_counts(states: ArrayLike, actions: ArrayLike, n_states: int, n_actions: int) -> FloatArray:
    """Every user's transition counts ``N[u, a, s, s']`` from its trajectory.

    Parameters
    ----------
    states
        ``(U, n + 1)`` flat states visited (the last is where the final action led).
    actions
        ``(U, n)`` actions taken.
    n_states, n_actions
        ``S`` and ``A``.

    Returns
    -------
    numpy.ndarray
        ``(U, A, S, S)`` counts.
    """
    st = np.asarray(states, dtype=np.int64)
    ac = np.asarray(actions, dtype=np.int64)
    if st.ndim != 2 or ac.ndim != 2 or st.shape != (ac.shape[0], ac.shape[1] + 1):
        raise ValidationError(
            "states", f"must have shape (U, n + 1) for actions (U, n), got {st.shape}, {ac.shape}"
        )
    if st.size and (st.min() < 0 or st.max() >= n_states):
        raise ValidationError("states", f"must be in 0..{n_states - 1}")
    if ac.size and (ac.min() < 0 or ac.max() >= n_actions):
        raise ValidationError("actions", f"must be in 0..{n_actions - 1}")
    n_users = st.shape[0]
    u = np.repeat(np.arange(n_users, dtype=np.int64), ac.shape[1])
    flat = ((u * n_actions + ac.reshape(-1)) * n_states + st[:, :-1].reshape(-1)) * n_states + st[
        :, 1:
    ].reshape(-1)
    out = np.bincount(flat, minlength=n_users * n_actions * n_states * n_states)
    return np.asarray(out, dtype=np.float64).reshape(n_users, n_actions, n_states, n_states)


def _key_order(tensor: FloatArray) -> FloatArray:
    """``(..., A, S, S)`` -> flat ``(..., S * A * S)`` in the counts' ``(s, a, s')`` order."""
    lead = tensor.shape[:-3]
    return np.ascontiguousarray(np.swapaxes(tensor, -3, -2)).reshape(*lead, -1)


@dataclass(frozen=True, eq=False)
class PopulationPrior:
    """A fitted population prior (see the module docstring).

    Attributes
    ----------
    kind
        ``"pooled"`` or ``"mixture"``.
    n_states, n_actions
        ``S`` and ``A``.
    floor
        The learners' uniform pseudo-count per cell (``FLOOR_SHARE`` of the condition's).
    keys
        Support cells, sorted flat ``(s * A + a) * S + s'`` indices.
    type_base
        Extra pseudo-count above ``c`` of the support per type, ``(K, n)`` (``pooled``: K = 1).
    alpha
        ``mixture``: every type's pseudo-counts in flat order, ``(K, S * A * S)``; ``pooled``:
        ``None``.
    weights
        Type weights ``(K,)``.
    users
        How many earlier users it was fit from.
    layout
        ``None`` for flat counts (cells ``(s * A + a) * S + s'``); for a factored learner its
        :class:`~apomdp.priors.factored.FactorLayout`, the cells being factor cells in
        layout order.
    """

    kind: str
    n_states: int
    n_actions: int
    floor: float
    keys: IntArray
    type_base: FloatArray
    alpha: FloatArray | None
    weights: FloatArray
    users: int
    layout: FactorLayout | None = None

    @property
    def factored(self) -> bool:
        """Whether it is a prior on a factored learner's factor cells."""
        return self.layout is not None

    @property
    def n_types(self) -> int:
        """Number of types ``K`` (1 for ``pooled``)."""
        return int(self.type_base.shape[0])

    def learner(self, batch: int | None = None) -> PriorCounts | FactoredPriorCounts:
        """A fresh learner for ``batch`` new users (``None``: one)."""
        if self.layout is not None:
            dense = np.zeros((self.n_types, self.layout.n_cells))
            dense[:, self.keys] = self.type_base
            if self.alpha is None:
                return FactoredPriorCounts(self.layout, dense[0], self.floor, batch)
            return FactoredMixtureCounts(
                self.layout, dense, self.alpha, self.weights, self.floor, batch
            )
        if self.alpha is None:
            return PriorCounts(
                self.n_states, self.n_actions, self.keys, self.type_base[0], self.floor, batch
            )
        return MixtureCounts(
            self.n_states,
            self.n_actions,
            self.keys,
            self.type_base,
            self.alpha,
            self.weights,
            self.floor,
            batch,
        )

    def describe(self) -> dict[str, Any]:
        """Plain data: kind, users, types and their weights, support size."""
        return {
            "kind": self.kind,
            "factored": self.factored,
            "users": int(self.users),
            "types": self.n_types,
            "weights": [float(w) for w in self.weights],
            "prior_cells": int(self.keys.size),
        }


def fit_population_prior(
    kind: str,
    counts: ArrayLike,
    rng: np.random.Generator,
    prior: float = DEFAULT_PRIOR,
    max_types: int = 5,
    max_strength: float = 1e4,
    layout: FactorLayout | None = None,
) -> PopulationPrior | None:
    """Fit the ``kind`` prior to earlier users' counts ``N[u, a, s, s']`` (or factor counts).

    Parameters
    ----------
    kind
        One of :data:`PRIOR_KINDS`; ``"none"`` returns ``None`` (the flat prior).
    counts
        ``(U, A, S, S)`` counts of the earlier users (``U >= 1``); with ``layout``, their factor
        counts ``(U, n_cells)`` (:meth:`~apomdp.priors.factored.FactorLayout.user_counts`).
    rng
        Source of the mixture's EM initialisations (unused for ``pooled``).
    prior
        The learners' pseudo-count ``c`` (``> 0``); the prior's floor is ``FLOOR_SHARE * c``.
    max_types
        ``mixture``: largest number of types tried.
    max_strength
        Cap on a row's fitted strength (users that agree perfectly fit ``alpha -> inf``).
    layout
        For a factored learner: its factor layout (then every factor row ``(v, a, c)`` is one
        row of the fits, padded with empty columns to the most levels of any variable).

    Returns
    -------
    PopulationPrior or None
        The prior (``None`` for ``"none"``).
    """
    check_kind(kind)
    if kind == "none":
        return None
    if not (np.isfinite(prior) and prior > 0):
        raise ValidationError("prior", f"must be a finite number > 0, got {prior!r}")
    floor = FLOOR_SHARE * float(prior)
    n4 = np.asarray(counts, dtype=np.float64)
    to_cells: Callable[[FloatArray], FloatArray]
    if layout is not None:
        if n4.ndim != 2 or n4.shape[0] < 1 or n4.shape[1] != layout.n_cells:
            raise ValidationError(
                "counts", f"must have shape (U >= 1, {layout.n_cells}), got {n4.shape}"
            )
        n4 = layout.as_square(n4)
        n_s, n_a = layout.space.n_states, layout.n_actions
        to_cells = layout.from_square
    else:
        if n4.ndim != 4 or n4.shape[0] < 1:
            raise ValidationError("counts", f"must have shape (U >= 1, A, S, S), got {n4.shape}")
        n_a, n_s = n4.shape[1], n4.shape[2]
        to_cells = _key_order
    n_users = n4.shape[0]
    if kind == "pooled":
        pooled = fit_pooled_prior(n4, fallback=floor, max_strength=max_strength, borrow=True)
        extra = to_cells(pooled.pseudo_counts) - floor
        keys = np.flatnonzero(extra > 0)
        return PopulationPrior(
            "pooled", n_s, n_a, float(floor), keys.astype(np.int64),
            extra[keys][None, :], None, np.ones(1), n_users, layout,
        )  # fmt: skip
    mix = fit_mixture_prior(n4, rng, max_types=max_types)
    labels = np.argmax(mix.responsibilities, axis=1)
    members = [np.flatnonzero(labels == k) for k in range(mix.n_types)]
    members = [m for m in members if m.size]
    alpha = np.stack(
        [
            to_cells(
                fit_pooled_prior(
                    n4[m], fallback=floor, max_strength=max_strength, borrow=True
                ).pseudo_counts
            )
            for m in members
        ]
    )  # (K, cells): each type's pooled prior over its own users
    weights = np.array([m.size for m in members], dtype=np.float64) / n_users
    extra = alpha - floor
    keys = np.flatnonzero((extra > 0).any(axis=0))
    return PopulationPrior(
        "mixture", n_s, n_a, float(floor), keys.astype(np.int64),
        np.maximum(extra[:, keys], 0.0), alpha, weights, n_users, layout,
    )  # fmt: skip
