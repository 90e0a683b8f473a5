"""A POMDP laid out for point-based solvers (shared by SARSOP and PBVI).

Holds ``T``, ``Z`` and ``R`` and the products the solvers need, using scipy sparse matrices
for ``T[a]`` when they are sparse (RockSample-like problems) and dense arrays otherwise.
Beliefs passed in are dense vectors; their supports are exploited where it pays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from apomdp.core.model import TabularPOMDP
from apomdp.errors import ValidationError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Use sparse ``T[a]`` when the share of non-zeros is below this and ``S`` is large enough.
SPARSE_DENSITY = 0.1
SPARSE_MIN_STATES = 64


@dataclass(frozen=True, eq=False)
class CompiledPOMDP:
    """Arrays of a discounted POMDP in the layout the solvers use.

    Parameters
    ----------
    T
        ``T[a, s, s']``.
    Z
        ``Z[a, s', o]``.
    R
        ``R[s, a]``.
    discount
        ``gamma < 1``.
    b0
        Initial belief.
    """

    T: FloatArray
    Z: FloatArray
    R: FloatArray
    discount: float
    b0: FloatArray
    _sparse: list[sp.csr_matrix] | None = field(init=False, repr=False)
    _sparse_t: list[sp.csr_matrix] | None = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.discount < 1.0:
            raise ValidationError(
                "discount",
                f"is {self.discount}; a discounted infinite-horizon solver needs 0 <= discount < 1",
            )
        n_a, n_s, _ = self.T.shape
        density = np.count_nonzero(self.T) / self.T.size
        use_sparse = n_s >= SPARSE_MIN_STATES and density < SPARSE_DENSITY
        if use_sparse:
            mats = [sp.csr_matrix(self.T[a]) for a in range(n_a)]
            object.__setattr__(self, "_sparse", mats)
            object.__setattr__(self, "_sparse_t", [m.T.tocsr() for m in mats])
        else:
            object.__setattr__(self, "_sparse", None)
            object.__setattr__(self, "_sparse_t", None)

    @classmethod
    def from_model(cls, model: TabularPOMDP) -> CompiledPOMDP:
        """Compile a :class:`~apomdp.core.model.TabularPOMDP`."""
        return cls(
            np.ascontiguousarray(model.transitions),
            np.ascontiguousarray(model.Z),
            np.ascontiguousarray(model.rewards),
            float(model.discount),
            np.array(model.b0),
        )

    @property
    def n_states(self) -> int:
        """``S``."""
        return int(self.T.shape[1])

    @property
    def n_actions(self) -> int:
        """``A``."""
        return int(self.T.shape[0])

    @property
    def n_observations(self) -> int:
        """``O``."""
        return int(self.Z.shape[2])

    @property
    def sparse(self) -> bool:
        """Whether ``T`` is stored sparse."""
        return self._sparse is not None

    def predict(self, belief: FloatArray) -> FloatArray:
        """``P[a, s'] = sum_s b(s) T[a, s, s']`` for every action, shape ``(A, S)``."""
        support = np.flatnonzero(belief)
        if self._sparse_t is not None:
            return np.stack([m[:, support] @ belief[support] for m in self._sparse_t])
        return np.asarray(
            np.einsum("s,ast->at", belief[support], self.T[:, support, :]), dtype=np.float64
        )

    def children(self, belief: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Unnormalised successor beliefs and observation probabilities.

        Returns
        -------
        joint
            ``joint[a, o, s'] = P(s', o | b, a)``, shape ``(A, O, S)``.
        poba
            ``P(o | b, a)``, shape ``(A, O)``.
        """
        pred = self.predict(belief)
        joint = np.ascontiguousarray(np.swapaxes(pred[:, :, None] * self.Z, 1, 2))
        return joint, joint.sum(axis=2)

    def back_project(self, action: int, h: FloatArray) -> FloatArray:
        """``sum_s' T[a, s, s'] h(s')`` for every ``s``."""
        if self._sparse is not None:
            return np.asarray(self._sparse[action] @ h, dtype=np.float64)
        return np.asarray(self.T[action] @ h, dtype=np.float64)

    def back_project_all(self, h: FloatArray) -> FloatArray:
        """``X[a, s, k] = sum_s' T[a, s, s'] h[a, s', k]`` for ``h`` of shape ``(A, S, K)``."""
        if self._sparse is not None:
            return np.stack([self._sparse[a] @ h[a] for a in range(self.n_actions)])
        return np.asarray(np.einsum("ast,atk->ask", self.T, h), dtype=np.float64)
