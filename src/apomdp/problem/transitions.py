"""Transition models as operators.

Solvers, rewards and belief updates never index a transition tensor directly; they ask a
:class:`TransitionOperator` for the few products they need. This lets a dense ``T[a, s, s']``
and the learned count model (a uniform prior plus sparse counts, see
:mod:`apomdp.learning`) share every algorithm, while the learned model answers in time
proportional to the number of observed transitions instead of ``S**2 * A``.

Axis conventions (checked on construction):

- ``T[..., a, s, s'] = P(s' | s, a)``; a leading batch of independent models is allowed;
- results indexed by state and action are ``[..., s, a]`` (the layout of ``R[s, a]``);
- value vectors and beliefs are ``[..., s]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Tolerance within which a probability row must sum to one.
ROW_SUM_TOLERANCE = 1e-6


def entropy_bits(p: NDArray[np.floating], axis: int = -1) -> FloatArray:
    """Shannon entropy in bits of distributions along ``axis`` (Eq. 9), with ``0 log 0 = 0``.

    Parameters
    ----------
    p
        Probabilities; each slice along ``axis`` should sum to one.
    axis
        Axis holding the distribution.

    Returns
    -------
    numpy.ndarray
        Entropies, with ``axis`` removed.
    """
    arr = np.asarray(p, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(arr > 0, arr * np.log2(np.where(arr > 0, arr, 1.0)), 0.0)
    return np.asarray(-terms.sum(axis=axis), dtype=np.float64)


@runtime_checkable
class TransitionOperator(Protocol):
    """What solvers, rewards and belief filters need from a transition model."""

    @property
    def n_states(self) -> int:
        """Number of states ``S``."""
        ...

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        ...

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading shape of independent models: ``()`` or ``(B,)``."""
        ...

    def expectation(self, values: FloatArray) -> FloatArray:
        """``E[X(s') | s, a]`` for ``values`` ``batch + (S,)``; returns ``batch + (S, A)``."""
        ...

    def entropy(self) -> FloatArray:
        """Entropy in bits of every row ``P(. | s, a)``; shape ``batch + (S, A)``."""
        ...

    def policy_matrix(self, policy: IntArray) -> FloatArray:
        """``P_pi[s, s'] = P(s' | s, pi(s))`` for a deterministic policy ``batch + (S,)``."""
        ...

    def predict(self, belief: FloatArray, action: IntArray) -> FloatArray:
        """``sum_s b(s) P(s' | s, a)``: the predicted next-state distribution, ``batch + (S,)``."""
        ...

    def dense(self) -> FloatArray:
        """The full tensor ``T[..., a, s, s']``."""
        ...

    def subset(self, trials: IntArray) -> TransitionOperator:
        """For a batch: the models ``trials`` only, as a batch (same arithmetic per model)."""
        ...


def check_stochastic(t: NDArray[np.floating], field: str, tol: float = ROW_SUM_TOLERANCE) -> None:
    """Raise :class:`ValidationError` unless every last-axis row of ``t`` is a distribution."""
    if not np.all(np.isfinite(t)):
        raise ValidationError(field, "contains NaN or infinite entries")
    if np.any(t < 0):
        raise ValidationError(field, "contains negative probabilities")
    sums = t.sum(axis=-1)
    bad = np.abs(sums - 1.0) > tol
    if np.any(bad):
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValidationError(
            field, f"row {where} sums to {float(sums[where]):.9g}, expected 1 (within {tol:g})"
        )


@dataclass(frozen=True, eq=False)
class DenseTransitions:
    """A transition model given as a dense tensor ``T[..., a, s, s']``.

    Parameters
    ----------
    tensor
        Probabilities with shape ``batch + (A, S, S)``; every row must sum to one.
    """

    tensor: FloatArray

    def __post_init__(self) -> None:
        t = np.array(self.tensor, dtype=np.float64)
        if t.ndim < 3 or t.shape[-1] != t.shape[-2]:
            raise ValidationError("T", f"must have shape (..., A, S, S), got {t.shape}")
        check_stochastic(t, "T")
        t.setflags(write=False)
        object.__setattr__(self, "tensor", t)

    @classmethod
    def trusted(cls, tensor: FloatArray) -> DenseTransitions:
        """Wrap a tensor that is stochastic by construction, without re-checking it."""
        new = object.__new__(cls)
        object.__setattr__(new, "tensor", tensor)
        return new

    @property
    def n_states(self) -> int:
        """Number of states ``S``."""
        return int(self.tensor.shape[-1])

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return int(self.tensor.shape[-3])

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch shape."""
        return tuple(self.tensor.shape[:-3])

    def expectation(self, values: FloatArray) -> FloatArray:
        """``E[X(s') | s, a]``, shape ``batch + (S, A)``."""
        v = np.asarray(values, dtype=np.float64)
        ev = np.matmul(self.tensor, v[..., None, :, None])[..., 0]  # batch, A, S (BLAS)
        return np.ascontiguousarray(np.swapaxes(ev, -1, -2))

    def entropy(self) -> FloatArray:
        """Row entropies in bits, shape ``batch + (S, A)``."""
        return np.ascontiguousarray(np.swapaxes(entropy_bits(self.tensor), -1, -2))

    def policy_matrix(self, policy: IntArray) -> FloatArray:
        """Rows of ``T`` selected by a deterministic policy, shape ``batch + (S, S)``."""
        pi = np.asarray(policy, dtype=np.int64)
        t = np.swapaxes(self.tensor, -3, -2)  # batch, S, A, S'
        return np.take_along_axis(t, pi[..., :, None, None], axis=-2)[..., 0, :]

    def predict(self, belief: FloatArray, action: IntArray) -> FloatArray:
        """Predicted next-state distribution after ``action`` from ``belief``."""
        b = np.asarray(belief, dtype=np.float64)
        a = np.asarray(action, dtype=np.int64)
        rows = np.take_along_axis(self.tensor, a[..., None, None, None], axis=-3)[..., 0, :, :]
        return np.asarray((b[..., :, None] * rows).sum(axis=-2), dtype=np.float64)

    def dense(self) -> FloatArray:
        """The tensor itself (read-only)."""
        return self.tensor

    def subset(self, trials: IntArray) -> DenseTransitions:
        """The models ``trials`` of a batch."""
        if not self.batch_shape or len(self.batch_shape) != 1:
            raise ValidationError("trials", "subset needs a 1-D batch of models")
        new = DenseTransitions.__new__(DenseTransitions)
        t = self.tensor[np.asarray(trials, dtype=np.int64)]
        t.setflags(write=False)
        object.__setattr__(new, "tensor", t)
        return new


@dataclass(frozen=True, eq=False)
class SparseTransitions:
    """A transition model with at most ``K`` possible next states per row.

    Row ``(s, a)`` of model ``b`` moves to ``next_states[b, s, a, k]`` with probability
    ``probabilities[b, s, a, k]``. Deterministic users are ``K = 1``; users with a small
    support are ``K = support``. Every product costs ``O(S * A * K)`` instead of ``O(A * S**2)``.

    Parameters
    ----------
    next_states
        Flat next states, shape ``(B, S, A, K)`` (the batch axis is required).
    probabilities
        Their probabilities, same shape; each row must sum to one. Repeated next states in a
        row are allowed (their probabilities add up).
    """

    next_states: IntArray
    probabilities: FloatArray

    def __post_init__(self) -> None:
        nxt = np.array(self.next_states, dtype=np.int64)
        p = np.array(self.probabilities, dtype=np.float64)
        if nxt.ndim != 4 or p.shape != nxt.shape:
            raise ValidationError(
                "next_states",
                f"must have shape (B, S, A, K) like the probabilities, got {nxt.shape}",
            )
        if nxt.size and (nxt.min() < 0 or nxt.max() >= nxt.shape[1]):
            raise ValidationError("next_states", f"must be in 0..{nxt.shape[1] - 1}")
        check_stochastic(p, "probabilities")
        for arr in (nxt, p):
            arr.setflags(write=False)
        object.__setattr__(self, "next_states", nxt)
        object.__setattr__(self, "probabilities", p)

    @classmethod
    def deterministic(cls, table: IntArray) -> SparseTransitions:
        """One-hot rows from a destination table ``Gamma[b, s, a]`` (shape ``(B, S, A)``)."""
        t = np.asarray(table, dtype=np.int64)[..., None]
        return cls(t, np.ones(t.shape))

    @property
    def n_states(self) -> int:
        """Number of states ``S``."""
        return int(self.next_states.shape[1])

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return int(self.next_states.shape[2])

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """``(B,)``."""
        return (int(self.next_states.shape[0]),)

    def _flat(self) -> IntArray:
        b = self.next_states.shape[0]
        offset = (np.arange(b, dtype=np.int64) * self.n_states)[:, None, None, None]
        return np.asarray(self.next_states + offset, dtype=np.int64)

    def expectation(self, values: FloatArray) -> FloatArray:
        """``E[X(s') | s, a]``, shape ``(B, S, A)``."""
        v = np.asarray(values, dtype=np.float64)
        if v.shape != (*self.batch_shape, self.n_states):
            raise ValidationError(
                "values", f"must have shape {(*self.batch_shape, self.n_states)}, got {v.shape}"
            )
        return np.asarray((self.probabilities * v.reshape(-1)[self._flat()]).sum(axis=-1))

    def entropy(self) -> FloatArray:
        """Row entropies in bits, shape ``(B, S, A)`` (repeated next states merged)."""
        return entropy_bits(self._dense_rows(), axis=-1)

    def _dense_rows(self) -> FloatArray:
        b, s, a = self.next_states.shape[:3]
        out = np.zeros((b, s, a, s))
        bi = np.arange(b)[:, None, None, None]
        si = np.arange(s)[None, :, None, None]
        ai = np.arange(a)[None, None, :, None]
        np.add.at(out, (bi, si, ai, self.next_states), self.probabilities)
        return out

    def policy_matrix(self, policy: IntArray) -> FloatArray:
        """``P_pi[s, s'] = P(s' | s, pi(s))``, shape ``(B, S, S)``."""
        pi = np.asarray(policy, dtype=np.int64).reshape(*self.batch_shape, self.n_states)
        if pi.size and (pi.min() < 0 or pi.max() >= self.n_actions):
            raise ValidationError("policy", f"actions must be in 0..{self.n_actions - 1}")
        nxt = np.take_along_axis(self.next_states, pi[..., None, None], axis=2)[:, :, 0]
        prob = np.take_along_axis(self.probabilities, pi[..., None, None], axis=2)[:, :, 0]
        b, s = pi.shape
        out = np.zeros((b, s, s))
        bi = np.arange(b)[:, None, None]
        si = np.arange(s)[None, :, None]
        np.add.at(out, (bi, si, nxt), prob)
        return out

    def predict(self, belief: FloatArray, action: IntArray) -> FloatArray:
        """``sum_s b(s) P(s' | s, a)`` for ``belief`` ``(B, S)`` and actions ``(B,)``."""
        bel = np.asarray(belief, dtype=np.float64).reshape(*self.batch_shape, self.n_states)
        act = np.asarray(action, dtype=np.int64).reshape(self.batch_shape)
        if act.min() < 0 or act.max() >= self.n_actions:
            raise ValidationError("action", f"must be in 0..{self.n_actions - 1}")
        pol = np.broadcast_to(act[:, None], bel.shape)
        return np.asarray((bel[..., :, None] * self.policy_matrix(pol)).sum(axis=-2))

    def dense(self) -> FloatArray:
        """The full tensor ``T[b, a, s, s']``."""
        return np.ascontiguousarray(np.swapaxes(self._dense_rows(), 1, 2))

    def subset(self, trials: IntArray) -> SparseTransitions:
        """The models ``trials`` of the batch."""
        idx = np.asarray(trials, dtype=np.int64).reshape(-1)
        new = object.__new__(SparseTransitions)
        nxt, p = self.next_states[idx], self.probabilities[idx]
        nxt.setflags(write=False)
        p.setflags(write=False)
        object.__setattr__(new, "next_states", nxt)
        object.__setattr__(new, "probabilities", p)
        return new
