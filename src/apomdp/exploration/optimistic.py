"""R-MAX (Brafman & Tennenholtz 2002): optimism about the pairs not yet known.

A pair visited fewer than ``m`` times is *unknown* and worth the most any pair can be worth
(for SVR ``V_max - V(s)``: reach the best state and stay; for a known reward
``R_max / (1 - gamma)``); it leads to an absorbing state of value 0, so its whole value is in
its reward. :class:`OptimisticModel` is the planning model (known rows empirical, unknown rows
zero), :class:`RMaxReward` the reward scheme that plans on it
(a :class:`~apomdp.rewards.schemes.ModelShaping`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.learning.counts import TransitionCounts
from apomdp.learning.learners import TransitionLearner, VisitCounts
from apomdp.learning.streams import BatchRandom
from apomdp.problem.transitions import TransitionOperator
from apomdp.rewards.state_value import FixedReward, StateValueReward

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class OptimisticModel:
    """R-MAX's planning model: known pairs use the empirical model, unknown pairs end.

    An unknown pair leads to an absorbing state of value 0; its whole optimistic value is in
    its reward (:class:`RMaxReward`), so its row is all zeros (sub-stochastic). Known rows of
    flat counts are the maximum-likelihood estimate ``N[a, s, s'] / n(s, a)`` (the prior is
    ignored); for other learners they are the learner's own rows.

    Parameters
    ----------
    learned
        The learned model (a snapshot is taken).
    known
        ``batch + (S, A)`` mask of known pairs.
    """

    def __init__(self, learned: TransitionOperator, known: NDArray[np.bool_]) -> None:
        self._known = np.asarray(known, dtype=bool)
        self._S = learned.n_states
        self._A = learned.n_actions
        self._batch = learned.batch_shape
        if isinstance(learned, TransitionCounts):
            b, a, s, s2, n = learned.cells()
            visits = learned.visits().reshape(-1, self._S, self._A)
            keep = self._known.reshape(-1, self._S, self._A)[b, s, a]
            self._cells: tuple[IntArray, ...] | None = (b[keep], a[keep], s[keep], s2[keep])
            self._weights = n[keep] / visits[b[keep], s[keep], a[keep]]
            self._learned: TransitionOperator | None = None
        else:
            self._cells = None
            self._weights = np.zeros(0)
            self._learned = learned.copy() if isinstance(learned, TransitionLearner) else learned

    @property
    def n_states(self) -> int:
        """Number of states."""
        return self._S

    @property
    def n_actions(self) -> int:
        """Number of actions."""
        return self._A

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Batch shape of the learned model."""
        return self._batch

    @property
    def known(self) -> NDArray[np.bool_]:
        """The known pairs, ``batch + (S, A)``."""
        return self._known.copy()

    def _n_models(self) -> int:
        return int(np.prod(self._batch)) if self._batch else 1

    def _dense_rows(self) -> FloatArray:
        """``(B, S, A, S)`` rows (zero for unknown pairs)."""
        nb = self._n_models()
        if self._cells is not None:
            out = np.zeros((nb, self._S, self._A, self._S))
            b, a, s, s2 = self._cells
            np.add.at(out, (b, s, a, s2), self._weights)
            return out
        assert self._learned is not None
        t = self._learned.dense().reshape(nb, self._A, self._S, self._S)
        rows = np.swapaxes(t, 1, 2) * self._known.reshape(nb, self._S, self._A)[..., None]
        return np.asarray(rows, dtype=np.float64)

    def expectation(self, values: FloatArray) -> FloatArray:
        """``E[X(s') | s, a]`` on known rows, 0 on unknown ones, ``batch + (S, A)``."""
        nb = self._n_models()
        x = np.asarray(values, dtype=np.float64).reshape(nb, self._S)
        if self._cells is not None:
            b, a, s, s2 = self._cells
            ev = np.asarray(
                np.bincount(
                    (b * self._S + s) * self._A + a,
                    weights=self._weights * x[b, s2],
                    minlength=nb * self._S * self._A,
                ),
                dtype=np.float64,
            ).reshape(nb, self._S, self._A)
        else:
            assert self._learned is not None
            ev = self._learned.expectation(x.reshape(*self._batch, self._S)).reshape(
                nb, self._S, self._A
            )
            ev = np.where(self._known.reshape(nb, self._S, self._A), ev, 0.0)
        return np.asarray(ev.reshape(*self._batch, self._S, self._A), dtype=np.float64)

    def entropy(self) -> FloatArray:
        """Entropy in bits of the known rows (0 for unknown rows)."""
        rows = self._dense_rows()
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = np.where(rows > 0, rows * np.log2(np.where(rows > 0, rows, 1.0)), 0.0)
        return np.asarray(-terms.sum(axis=-1).reshape(*self._batch, self._S, self._A))

    def policy_matrix(self, policy: IntArray) -> FloatArray:
        """Rows selected by a deterministic policy (zero rows where the pair is unknown)."""
        nb = self._n_models()
        pi = np.asarray(policy, dtype=np.int64).reshape(nb, self._S)
        rows = self._dense_rows()
        out = np.take_along_axis(rows, pi[:, :, None, None], axis=2)[:, :, 0, :]
        return np.asarray(out.reshape(*self._batch, self._S, self._S), dtype=np.float64)

    def predict(self, belief: FloatArray, action: IntArray) -> FloatArray:
        """``sum_s b(s) P(s' | s, a)`` (sub-stochastic where unknown pairs are likely)."""
        nb = self._n_models()
        bel = np.asarray(belief, dtype=np.float64).reshape(nb, self._S)
        act = np.asarray(action, dtype=np.int64).reshape(nb)
        rows = self.policy_matrix(np.broadcast_to(act[:, None], (nb, self._S))).reshape(
            nb, self._S, self._S
        )
        return np.asarray(((bel[:, :, None] * rows).sum(axis=1)).reshape(*self._batch, self._S))

    def dense(self) -> FloatArray:
        """``T[..., a, s, s']`` with zero rows for unknown pairs."""
        t = np.swapaxes(self._dense_rows(), 1, 2)
        return np.ascontiguousarray(t.reshape(*self._batch, self._A, self._S, self._S))

    def subset(self, trials: IntArray) -> OptimisticModel:
        """The models ``trials`` of a batch."""
        idx = np.asarray(trials, dtype=np.int64).reshape(-1)
        new = OptimisticModel.__new__(OptimisticModel)
        new._S, new._A = self._S, self._A
        new._batch = (int(idx.size),)
        new._known = self._known.reshape(-1, self._S, self._A)[idx]
        if self._cells is not None:
            b, a, s, s2 = self._cells
            pos = np.full(self._n_models(), -1, dtype=np.int64)
            pos[idx] = np.arange(idx.size)
            sel = np.flatnonzero(pos[b] >= 0)
            order = np.argsort(pos[b[sel]], kind="stable")
            sel = sel[order]
            new._cells = (pos[b[sel]], a[sel], s[sel], s2[sel])
            new._weights = self._weights[sel]
            new._learned = None
        else:
            assert self._learned is not None
            new._cells = None
            new._weights = np.zeros(0)
            new._learned = self._learned.subset(idx)
        return new


@dataclass(frozen=True, eq=False)
class RMaxReward:
    """R-MAX (Brafman & Tennenholtz 2002) on a base reward (SVR or a known ``R(s, a)``).

    A pair with fewer than ``m`` visits is unknown: it gets the most any pair can be worth —
    for SVR ``Q = V_max - V(s)`` (reach the best state and stay), for a known reward
    ``R_max / (1 - gamma)`` — and ends there (:class:`OptimisticModel`); known pairs get the
    base reward on the empirical model.

    Parameters
    ----------
    base
        :class:`~apomdp.rewards.state_value.StateValueReward` (no information term) or
        :class:`~apomdp.rewards.state_value.FixedReward`.
    known_after
        ``m``: visits after which a pair is known (``>= 1``).
    discount
        ``gamma`` of the plans (to value the unknown pairs).
    """

    base: StateValueReward | FixedReward
    known_after: float
    discount: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.known_after) and self.known_after >= 1):
            raise ValidationError("m", f"must be >= 1, got {self.known_after!r}")
        if not 0.0 <= self.discount < 1.0:
            raise ValidationError("discount", f"must be in [0, 1), got {self.discount}")

    stochastic = False
    cold_start = False

    def planning_model(
        self, learned: TransitionOperator, discount: float, rng: BatchRandom | None
    ) -> OptimisticModel:
        """The optimistic model for the current visits."""
        if not isinstance(learned, VisitCounts):
            raise ValidationError("reward", "rmax needs a learned model (visit counts)")
        return OptimisticModel(learned, np.asarray(learned.visits()) >= self.known_after)

    def matrix(self, transitions: TransitionOperator) -> FloatArray:
        """Base reward on known pairs, the optimistic value on unknown ones."""
        r_opt, cont = self.base.optimistic(transitions.n_actions, self.discount)
        q_opt = r_opt + self.discount * np.asarray(cont)[..., None, None]
        if isinstance(transitions, OptimisticModel):
            r = self.base.matrix(transitions)
            known = transitions.known
        else:  # a plain learned model: classify it first
            model = self.planning_model(transitions, self.discount, None)
            r = self.base.matrix(model)
            known = model.known
        want = (*transitions.batch_shape, transitions.n_states, transitions.n_actions)
        q_opt = np.broadcast_to(q_opt, want)
        return np.asarray(np.where(known, r, q_opt), dtype=np.float64)
