"""Observation models for a user's state estimated through noise.

The robot rarely knows the user's state exactly: each variable is estimated (from speech, vision,
a questionnaire) and may be misread. :class:`FactoredObservationModel` gives every variable a
confusion matrix ``M_v[true level, observed level]``; the observation of a whole state is the
tuple of per-variable readings, so ``Z[s', o] = prod_v M_v[s'_v, o_v]`` and the observation space
is the state space itself (the Kronecker product of the ``M_v`` in the space's row-major order).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.problem.spaces import StateSpace

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def accuracy_matrix(n_levels: int, accuracy: float) -> FloatArray:
    """Read the true level with probability ``accuracy``, any other one uniformly otherwise."""
    if not 0.0 < accuracy <= 1.0:
        raise ValidationError("observation_accuracy", f"must be in (0, 1], got {accuracy}")
    if n_levels == 1:
        return np.ones((1, 1))
    off = (1.0 - accuracy) / (n_levels - 1)
    out: FloatArray = np.full((n_levels, n_levels), off) + (accuracy - off) * np.eye(n_levels)
    return out


@dataclass(frozen=True, eq=False)
class FactoredObservationModel:
    """Independent per-variable misreadings of a factored state.

    Parameters
    ----------
    space
        The state space (also the observation space).
    matrices
        One row-stochastic matrix per variable, ``M_v[true, observed]`` of shape ``(n_v, n_v)``.
    """

    space: StateSpace
    matrices: tuple[FloatArray, ...]
    _z: FloatArray | None = field(init=False, repr=False, default=None)
    _cdf: FloatArray | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        if len(self.matrices) != self.space.n_variables:
            raise ValidationError(
                "observation",
                f"{len(self.matrices)} matrices for {self.space.n_variables} variables",
            )
        mats = []
        for name, n, m in zip(self.space.variables, self.space.levels, self.matrices, strict=True):
            arr = np.array(m, dtype=np.float64)
            if arr.shape != (n, n):
                raise ValidationError(f"observation.{name}", f"must be {n}x{n}, got {arr.shape}")
            if np.any(arr < 0) or np.any(np.abs(arr.sum(axis=1) - 1) > 1e-9):
                raise ValidationError(f"observation.{name}", "rows must be distributions")
            arr.setflags(write=False)
            mats.append(arr)
        object.__setattr__(self, "matrices", tuple(mats))

    def _dense(self) -> tuple[FloatArray, FloatArray]:
        """``Z`` and its row CDFs (``S x S`` each), built on first use: a setup can be
        described, and its memory estimated, without them."""
        if self._z is None or self._cdf is None:
            z: FloatArray = np.ones((1, 1))
            for m in self.matrices:
                z = np.asarray(np.kron(z, m), dtype=np.float64)
            z.setflags(write=False)
            cdf = np.cumsum(z, axis=1)
            cdf[:, -1] = 1.0
            object.__setattr__(self, "_z", z)
            object.__setattr__(self, "_cdf", cdf)
        assert self._z is not None and self._cdf is not None
        return self._z, self._cdf

    @classmethod
    def from_accuracy(
        cls, space: StateSpace, accuracy: float | Sequence[float]
    ) -> FactoredObservationModel:
        """Each variable read correctly with probability ``accuracy`` (one or one per variable)."""
        if isinstance(accuracy, int | float):
            acc = [float(accuracy)] * space.n_variables
        else:
            acc = [float(a) for a in accuracy]
        if len(acc) != space.n_variables:
            raise ValidationError("observation_accuracy", f"needs {space.n_variables} values")
        return cls(
            space, tuple(accuracy_matrix(n, a) for n, a in zip(space.levels, acc, strict=True))
        )

    def matrix(self) -> FloatArray:
        """``Z[s', o]``, shape ``(S, S)`` (the same for every action)."""
        return self._dense()[0]

    def tensor(self, n_actions: int) -> FloatArray:
        """``Z[a, s', o]`` for a :class:`~apomdp.problem.model.TabularPOMDP`."""
        return np.broadcast_to(self.matrix(), (n_actions, *self.matrix().shape)).copy()

    def sample(self, state: ArrayLike, uniforms: ArrayLike) -> IntArray:
        """Observations of flat ``state`` (shape ``(B,)``) from uniforms in ``[0, 1)``."""
        s = np.asarray(state, dtype=np.int64)
        u = np.asarray(uniforms, dtype=np.float64)
        rows = self._dense()[1][s]
        return np.asarray((rows <= u[..., None]).sum(axis=-1), dtype=np.int64).clip(
            0, rows.shape[-1] - 1
        )
