"""Beliefs: the Bayes filter (paper Eq. 1) and the original's smoothed point belief."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.problem.transitions import TransitionOperator

FloatArray = NDArray[np.float64]


def update(
    belief: ArrayLike,
    action: ArrayLike,
    observation: ArrayLike,
    transitions: TransitionOperator,
    observations: ArrayLike,
) -> FloatArray:
    """Bayes belief update (Eq. 1).

    ``b'(s') = Z[a, s', o] * sum_s T[a, s, s'] b(s) / P(o | a, b)``.

    Parameters
    ----------
    belief
        Current belief, shape ``batch + (S,)``.
    action, observation
        Indices, shape ``batch``.
    transitions
        The transition model.
    observations
        ``Z[a, s', o] = P(o | s', a)``, shape ``(A, S, O)`` (shared by the batch) or
        ``batch + (A, S, O)``.

    Returns
    -------
    numpy.ndarray
        The posterior, shape ``batch + (S,)``, summing to one.

    Raises
    ------
    ValidationError
        If the observation has probability zero under the belief.
    """
    b = np.asarray(belief, dtype=np.float64)
    a = np.asarray(action, dtype=np.int64)
    o = np.asarray(observation, dtype=np.int64)
    z = np.asarray(observations, dtype=np.float64)
    predicted = transitions.predict(b, a)
    if z.ndim == 3:
        lik = z[a, :, o]  # batch + (S,)
    else:
        zz = np.take_along_axis(z, a[..., None, None, None], axis=-3)[..., 0, :, :]
        lik = np.take_along_axis(zz, o[..., None, None], axis=-1)[..., 0]
    post = lik * predicted
    norm = post.sum(axis=-1, keepdims=True)
    if np.any(norm <= 0):
        raise ValidationError("observation", "has probability zero under the current belief")
    return np.asarray(post / norm, dtype=np.float64)


@dataclass(frozen=True)
class PointBeliefSmoothing:
    """How an observed state is turned into the belief handed to a policy.

    The original code gives the observed state a mass of ``mass`` and every other state
    ``floor`` before normalising (1000 and 1/1000), so no state has probability exactly zero.

    Parameters
    ----------
    mass
        Unnormalised mass of the observed state.
    floor
        Unnormalised mass of every other state (``0`` gives an exact point belief).
    """

    mass: float = 1000.0
    floor: float = 1e-3

    def __post_init__(self) -> None:
        if not (self.mass > 0 and np.isfinite(self.mass)):
            raise ValidationError("smoothing.mass", f"must be > 0, got {self.mass}")
        if not (self.floor >= 0 and np.isfinite(self.floor)):
            raise ValidationError("smoothing.floor", f"must be >= 0, got {self.floor}")

    def belief(self, state: ArrayLike, n_states: int) -> FloatArray:
        """Belief(s) concentrated on flat ``state`` (shape ``batch``), ``batch + (S,)``."""
        s = np.asarray(state, dtype=np.int64)
        b = np.full((*s.shape, n_states), self.floor)
        if s.ndim == 0:  # one user: the same array, without the batch indexing
            b[int(s)] = self.mass
        else:
            np.put_along_axis(b, s[..., None], self.mass, axis=-1)
        return np.asarray(b / b.sum(axis=-1, keepdims=True), dtype=np.float64)
