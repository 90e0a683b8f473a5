"""The one policy type: a set of alpha vectors (paper Eq. 2).

Every offline solver returns an :class:`AlphaVectorPolicy`; agents, the server and plots never
branch on the solver that produced it. A QMDP policy has one vector per action (the columns of
``Q``); SARSOP's has many.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Most bytes of the elementwise products the exact scores of many beliefs form at once.
SCORE_BLOCK_BYTES = 64 * 2**20
#: Fewest ``beliefs x vectors`` for which :meth:`AlphaVectorPolicy.best_vector` scores by a
#: matrix product first (below, the elementwise scores cost less than the product's checks).
FAST_SCORES_MIN = 4096
_UNIT = 2.0**-53  # the unit roundoff of float64
_TINY = 2.0**-1000  # (underflowing products: a lead of exactly 0 is never certain)


@dataclass(frozen=True, eq=False)
class AlphaVectorPolicy:
    """A piecewise-linear convex value function ``V(b) = max_k alpha_k . b``.

    Parameters
    ----------
    alphas
        Vectors with shape ``batch + (K, S)``.
    actions
        The action of each vector, shape ``batch + (K,)``.

    Notes
    -----
    Ties between vectors are broken towards the lowest vector index; solvers order vectors so
    that this is the lowest action index (QMDP's vector ``k`` is action ``k``). A batch of
    policies whose sets differ in size is padded by repeating a vector, which never changes
    the maximum or the tie-break.
    """

    alphas: FloatArray
    actions: IntArray

    def __post_init__(self) -> None:
        al = np.array(self.alphas, dtype=np.float64)
        ac = np.array(self.actions, dtype=np.int64)
        if al.ndim < 2 or al.shape[-2] == 0:
            raise ValidationError(
                "alphas", f"must have shape (..., K, S) with K >= 1, got {al.shape}"
            )
        if ac.shape != al.shape[:-1]:
            raise ValidationError("actions", f"must have shape {al.shape[:-1]}, got {ac.shape}")
        if np.any(np.isnan(al)):
            raise ValidationError("alphas", "contains NaN")
        if np.any(ac < 0):
            raise ValidationError("actions", "must be >= 0")
        al.setflags(write=False)
        ac.setflags(write=False)
        object.__setattr__(self, "alphas", al)
        object.__setattr__(self, "actions", ac)

    @classmethod
    def from_q(cls, q: ArrayLike) -> AlphaVectorPolicy:
        """QMDP-style policy from ``Q[..., s, a]``: vector ``a`` is column ``a`` of ``Q``."""
        qa = np.asarray(q, dtype=np.float64)
        alphas = np.swapaxes(qa, -1, -2)
        acts = np.broadcast_to(np.arange(qa.shape[-1], dtype=np.int64), alphas.shape[:-1])
        return cls(np.ascontiguousarray(alphas), np.array(acts))

    @property
    def n_states(self) -> int:
        """Length ``S`` of each vector."""
        return int(self.alphas.shape[-1])

    @property
    def n_vectors(self) -> int:
        """Number ``K`` of vectors (per policy in a batch)."""
        return int(self.alphas.shape[-2])

    def _belief(self, belief: ArrayLike) -> FloatArray:
        b = np.asarray(belief, dtype=np.float64)
        if b.shape[-1] != self.n_states:
            raise ValidationError("belief", f"must have {self.n_states} entries, got {b.shape[-1]}")
        return b

    def _scores(self, belief: ArrayLike) -> FloatArray:
        return self._exact_scores(self._belief(belief))

    def _exact_scores(self, b: FloatArray) -> FloatArray:
        """``alpha_k . b`` by an elementwise product and a last-axis sum (not BLAS), so that
        every policy of a batch gets bit-identical scores whatever the batch size; formed in
        blocks of beliefs of at most :data:`SCORE_BLOCK_BYTES` (the product has ``K x S``
        entries per belief: 1,000 beliefs of a 2,000-vector policy on 800 states would be
        13 GB at once)."""
        al = self.alphas
        per_belief = al.shape[-2] * al.shape[-1] * 8
        if al.ndim == 2 and b.ndim >= 2 and b[..., 0].size * per_belief > SCORE_BLOCK_BYTES:
            flat = b.reshape(-1, b.shape[-1])
            out = np.empty((flat.shape[0], al.shape[0]))
            step = max(1, SCORE_BLOCK_BYTES // per_belief)
            for i in range(0, flat.shape[0], step):
                out[i : i + step] = (al * flat[i : i + step, None, :]).sum(axis=-1)
            return out.reshape(*b.shape[:-1], al.shape[0])
        return np.asarray((al * b[..., None, :]).sum(axis=-1), dtype=np.float64)

    def best_vector(self, belief: ArrayLike) -> IntArray:
        """Index of the maximising vector at ``belief`` (lowest index on ties).

        Many beliefs of one policy are scored by a matrix product (BLAS), and a belief's
        choice is kept only where it is certain: where the best vector leads the others by
        more than twice the bound on both computations' rounding errors (``gamma_S max|alpha|
        sum|b|`` each, ``gamma_S = S u / (1 - S u)``). The other beliefs — near-ties, exact
        ties — are scored again exactly as :meth:`value` scores them. The choice is therefore
        the same, bit for bit, as the elementwise scores', at the cost of a product.
        """
        b = self._belief(belief)
        al = self.alphas
        if al.ndim != 2 or b.ndim < 2 or b[..., 0].size * al.shape[0] < FAST_SCORES_MIN:
            return np.asarray(np.argmax(self._exact_scores(b), axis=-1), dtype=np.int64)
        flat = b.reshape(-1, b.shape[-1])
        scores = flat @ al.T
        best = np.argmax(scores, axis=-1)
        rows = np.arange(flat.shape[0])
        lead = scores[rows, best].copy()
        scores[rows, best] = -np.inf
        second = scores.max(axis=-1) if al.shape[0] > 1 else np.full(flat.shape[0], -np.inf)
        n = al.shape[1]
        gamma = n * _UNIT / (1.0 - n * _UNIT)
        bound = gamma * float(np.abs(al).max()) * np.abs(flat).sum(axis=-1)
        unsure = np.flatnonzero(~(lead - second > 4.0 * bound + _TINY))
        if unsure.size:
            best[unsure] = np.argmax(self._exact_scores(flat[unsure]), axis=-1)
        return np.asarray(best.reshape(b.shape[:-1]), dtype=np.int64)

    def action(self, belief: ArrayLike) -> IntArray:
        """Action of the maximising vector at ``belief`` (``batch + ()``)."""
        k = self.best_vector(belief)
        if self.actions.ndim == 1:  # one policy, any number of beliefs
            return np.asarray(self.actions[k], dtype=np.int64)
        return np.asarray(np.take_along_axis(self.actions, k[..., None], axis=-1)[..., 0])

    def value(self, belief: ArrayLike) -> FloatArray:
        """``max_k alpha_k . b``."""
        return np.asarray(self._scores(belief).max(axis=-1), dtype=np.float64)

    def one_per_action(self, n_actions: int) -> bool:
        """Whether vector ``k`` is the vector of action ``k`` for every action (a QMDP policy):
        then the greedy vector's action is the action of the highest value, ties to the lower."""
        ac = self.actions
        return ac.ndim == 1 and ac.size == n_actions and ac.tolist() == list(range(n_actions))

    def action_values(self, belief: ArrayLike, n_actions: int) -> FloatArray:
        """The value of each action at one policy's belief: ``Q(b, a) = max_{k: action_k = a}
        alpha_k . b``, ``-inf`` for an action no vector has (shape ``(n_actions,)``).

        The greedy action (:meth:`action`) is the first action of the highest value.

        Raises
        ------
        ValidationError
            For a batch of policies, or a vector's action outside ``0..n_actions-1``.
        """
        if self.actions.ndim != 1:
            raise ValidationError("belief", "action values are for one policy, not a batch")
        if n_actions < 1 or int(self.actions.max()) >= n_actions:
            raise ValidationError(
                "n_actions", f"must exceed every vector's action, got {n_actions}"
            )
        scores = self._scores(belief)
        if self.one_per_action(n_actions):
            return scores
        out = np.full(n_actions, -np.inf)
        np.maximum.at(out, self.actions, scores)
        return out
