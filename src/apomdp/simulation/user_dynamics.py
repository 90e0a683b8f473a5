"""Simulated users: the hidden dynamics ``s' = Gamma(s, a)`` (paper Eq. 6).

Users are batched like the agent: ``B`` independent users share the spaces; each has its own
profile drawn from its own random generator, so a user never depends on its batch mates. This
module holds the users themselves (a :class:`SimulatedUser` is a batch reacting to the robot's
actions); the user models that draw them for a trial are in :mod:`apomdp.simulation.users`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.problem.transitions import SparseTransitions, TransitionOperator

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class SimulatedUser(Protocol):
    """A batch of users reacting to the robot's actions."""

    @property
    def n_users(self) -> int:
        """Batch size ``B``."""
        ...

    def step(self, state: IntArray, action: IntArray) -> IntArray:
        """Next flat states for current states and actions, all of shape ``(B,)``."""
        ...

    def transition_tensor(self) -> FloatArray:
        """The true ``T[b, a, s, s']`` (for oracles and checks)."""
        ...

    def true_model(self) -> TransitionOperator:
        """The true dynamics of the next reaction as an operator (for the oracle).

        The same object is returned until the dynamics change.
        """
        ...


@dataclass(frozen=True, eq=False)
class DeterministicUser:
    """The paper's user: a fixed random destination for every state-action pair.

    Parameters
    ----------
    table
        ``Gamma[b, s, a]``: next flat state of user ``b``, shape ``(B, S, A)``.
    """

    table: IntArray

    def __post_init__(self) -> None:
        t = np.array(self.table, dtype=np.int64)
        if t.ndim != 3:
            raise ValidationError("table", f"must have shape (B, S, A), got {t.shape}")
        if t.size and (t.min() < 0 or t.max() >= t.shape[1]):
            raise ValidationError("table", f"destinations must be in 0..{t.shape[1] - 1}")
        t.setflags(write=False)
        object.__setattr__(self, "table", t)

    @classmethod
    def random(
        cls, generators: Sequence[np.random.Generator], n_states: int, n_actions: int
    ) -> DeterministicUser:
        """One user per generator, each destination uniform over the states (the original)."""
        return cls(
            np.stack([g.integers(0, n_states, size=(n_states, n_actions)) for g in generators])
        )

    @property
    def n_users(self) -> int:
        """Batch size."""
        return int(self.table.shape[0])

    def step(self, state: IntArray, action: IntArray) -> IntArray:
        """``Gamma(s, a)`` for every user."""
        return np.asarray(self.table[np.arange(self.n_users), state, action], dtype=np.int64)

    def transition_tensor(self) -> FloatArray:
        """One-hot ``T[b, a, s, s']``."""
        b, s, a = self.table.shape
        out = np.zeros((b, a, s, s))
        bi, si, ai = np.meshgrid(np.arange(b), np.arange(s), np.arange(a), indexing="ij")
        out[bi, ai, si, self.table] = 1.0
        return out

    def true_model(self) -> SparseTransitions:
        """One-hot rows as a :class:`~apomdp.problem.transitions.SparseTransitions` (cached)."""
        cached: SparseTransitions | None = self.__dict__.get("_model")
        if cached is None:
            cached = SparseTransitions.deterministic(self.table)
            object.__setattr__(self, "_model", cached)
        return cached


class _PreDrawn:
    """Users that sample with pre-drawn uniforms ``(B, n_steps)``, one per step, in order."""

    uniforms: FloatArray
    _cdf: FloatArray
    _t: int

    @property
    def n_users(self) -> int:
        """Batch size."""
        return int(self._cdf.shape[0])

    def _next_uniforms(self) -> FloatArray:
        """Every user's uniform for this step (and advance the clock)."""
        if self._t >= self.uniforms.shape[1]:
            raise ValidationError("steps", f"only {self.uniforms.shape[1]} steps were pre-drawn")
        u = np.asarray(self.uniforms[:, self._t], dtype=np.float64)
        self._t += 1
        return u


@dataclass(eq=False)
class StochasticUser(_PreDrawn):
    """Users whose reaction ``Gamma(s, a)`` is a random distribution over next states.

    Parameters
    ----------
    probabilities
        ``P[b, s, a, s']``, shape ``(B, S, A, S)``.
    uniforms
        Pre-drawn uniforms ``(B, n_steps)``, one per step and user, consumed in order (so a
        user's draws come from its own generator only).
    """

    probabilities: FloatArray
    uniforms: FloatArray

    def __post_init__(self) -> None:
        p = np.asarray(self.probabilities, dtype=np.float64)
        if p.ndim != 4 or p.shape[1] != p.shape[3]:
            raise ValidationError("probabilities", f"must have shape (B, S, A, S), got {p.shape}")
        if np.any(p < 0) or np.any(np.abs(p.sum(-1) - 1) > 1e-9):
            raise ValidationError("probabilities", "rows must be distributions")
        self._cdf = np.cumsum(p, axis=-1)
        self._cdf[..., -1] = 1.0
        self._t = 0

    @classmethod
    def random(
        cls,
        generators: Sequence[np.random.Generator],
        n_states: int,
        n_actions: int,
        n_steps: int,
        support: int | None = None,
        concentration: float = 1.0,
    ) -> StochasticUser:
        """Each ``Gamma(s, a)`` a Dirichlet(``concentration``) draw over ``support`` random states.

        Parameters
        ----------
        generators
            One generator per user.
        n_states, n_actions
            Space sizes.
        n_steps
            Steps to pre-draw uniforms for.
        support
            Number of possible next states per pair (``None``: all states).
        concentration
            Dirichlet parameter (small values give peaked, nearly deterministic rows).
        """
        k = n_states if support is None else int(support)
        if not 1 <= k <= n_states:
            raise ValidationError("support", f"must be in 1..{n_states}, got {support}")
        if not concentration > 0:
            raise ValidationError("concentration", f"must be > 0, got {concentration}")
        probs = [
            dirichlet_rows(g, (n_states, n_actions), n_states, k, concentration) for g in generators
        ]
        uniforms = np.stack([g.random(n_steps) for g in generators])
        return cls(np.stack(probs), uniforms)

    def step(self, state: IntArray, action: IntArray) -> IntArray:
        """Sample ``s' ~ P(. | s, a)`` for every user with its next pre-drawn uniform."""
        u = self._next_uniforms()
        rows = self._cdf[np.arange(self.n_users), state, action]  # (B, S)
        return np.asarray((rows <= u[:, None]).sum(axis=-1), dtype=np.int64).clip(
            0, rows.shape[1] - 1
        )

    def transition_tensor(self) -> FloatArray:
        """``T[b, a, s, s']``."""
        return np.ascontiguousarray(np.swapaxes(np.asarray(self.probabilities), 1, 2))

    def true_model(self) -> SparseTransitions:
        """The distributions as a :class:`~apomdp.problem.transitions.SparseTransitions` over
        each row's support (cached)."""
        cached: SparseTransitions | None = self.__dict__.get("_model")
        if cached is None:
            cached = _sparse_rows(np.asarray(self.probabilities, dtype=np.float64))
            self._model = cached
        return cached


def dirichlet_rows(
    g: np.random.Generator,
    shape: tuple[int, ...],
    n_states: int,
    support: int,
    concentration: float,
) -> FloatArray:
    """Random reaction distributions, as :meth:`StochasticUser.random` draws them.

    Each row is a Dirichlet(``concentration``) draw over ``support`` distinct random states
    (all states when ``support == n_states``): first every row's weights, then (unless all
    states) the random keys that choose every row's states.

    Parameters
    ----------
    g
        The generator to draw from.
    shape
        Shape of the rows (``(S, A)`` for a user's table).
    n_states
        Number of next states ``S``.
    support
        Next states per row, in ``1..n_states`` (not checked here).
    concentration
        Dirichlet parameter, ``> 0`` (not checked here).

    Returns
    -------
    ndarray
        ``P[..., s']``, shape ``(*shape, n_states)``.
    """
    w = g.dirichlet(np.full(support, concentration), size=shape)
    p = np.zeros((*shape, n_states))
    if support == n_states:
        p[:] = w
    else:
        idx = np.argsort(g.random((*shape, n_states)), axis=-1)[..., :support]
        np.put_along_axis(p, idx, w, axis=-1)
    return p


def _sparse_rows(p: FloatArray) -> SparseTransitions:
    """``P[b, s, a, s']`` as sparse rows over the support (``K`` = the widest row)."""
    k = max(int((p > 0).sum(axis=-1).max()), 1)
    order = np.argsort((p <= 0).astype(np.int8), axis=-1, kind="stable")[..., :k]
    probs = np.take_along_axis(p, order, axis=-1)
    return SparseTransitions(order, probs / probs.sum(axis=-1, keepdims=True))


def _sample_rows(
    next_states: IntArray, cdf: FloatArray, state: IntArray, action: IntArray, u: FloatArray
) -> IntArray:
    """Next states drawn with uniforms ``u`` from sparse rows ``(B, S, A, K)``."""
    rows = np.arange(next_states.shape[0])
    c = cdf[rows, state, action]  # (B, K)
    k = np.minimum((c <= u[:, None]).sum(axis=-1), c.shape[1] - 1)
    return np.asarray(next_states[rows, state, action, k], dtype=np.int64)


class SparseUser(_PreDrawn):
    """Users with at most ``K`` possible reactions per state-action pair.

    Parameters
    ----------
    next_states, probabilities
        ``(B, S, A, K)``: the possible next states of every pair and their probabilities.
    uniforms
        Pre-drawn uniforms ``(B, n_steps)``, one per step and user, consumed in order.
    """

    def __init__(self, next_states: IntArray, probabilities: FloatArray, uniforms: FloatArray):
        self._model = SparseTransitions(next_states, probabilities)
        p = self._model.probabilities
        self._cdf = np.cumsum(p, axis=-1)
        self._cdf[..., -1] = 1.0
        self.uniforms = np.asarray(uniforms, dtype=np.float64)
        if self.uniforms.ndim != 2 or self.uniforms.shape[0] != p.shape[0]:
            raise ValidationError("uniforms", f"must have shape ({p.shape[0]}, n_steps)")
        self._t = 0

    def step(self, state: IntArray, action: IntArray) -> IntArray:
        """Sample ``s' ~ P(. | s, a)`` with each user's next pre-drawn uniform."""
        u = self._next_uniforms()
        return _sample_rows(self._model.next_states, self._cdf, state, action, u)

    def transition_tensor(self) -> FloatArray:
        """``T[b, a, s, s']``."""
        return self._model.dense()

    def true_model(self) -> SparseTransitions:
        """The sparse rows."""
        return self._model


class ChangingUser:
    """Deterministic users whose destinations change during the interaction.

    ``events`` are ``(step, user, state, action, new destination)``: after the user's
    ``step``-th reaction (1-based), ``Gamma[user, state, action]`` becomes the new destination
    (several events of one step apply in order).

    Parameters
    ----------
    table
        Initial ``Gamma[b, s, a]``, shape ``(B, S, A)``.
    events
        Five integer arrays of equal length, sorted by step.
    """

    def __init__(self, table: IntArray, events: tuple[IntArray, ...]) -> None:
        t = np.array(table, dtype=np.int64)
        if t.ndim != 3 or (t.size and (t.min() < 0 or t.max() >= t.shape[1])):
            raise ValidationError("table", f"must be (B, S, A) destinations in 0..{t.shape[1] - 1}")
        self.table = t
        step, b, s, a, d = (np.asarray(e, dtype=np.int64) for e in events)
        order = np.argsort(step, kind="stable")
        self._events = tuple(x[order] for x in (step, b, s, a, d))
        self._t = 0
        self._next = 0
        self._model: SparseTransitions | None = None
        self.changes = np.zeros(t.shape[0], dtype=np.int64)

    @property
    def n_users(self) -> int:
        """Batch size."""
        return int(self.table.shape[0])

    def step(self, state: IntArray, action: IntArray) -> IntArray:
        """``Gamma(s, a)`` now; then the changes scheduled after this reaction take effect."""
        out = np.asarray(self.table[np.arange(self.n_users), state, action], dtype=np.int64)
        self._t += 1
        step, b, s, a, d = self._events
        stop = int(np.searchsorted(step, self._t, side="right"))
        if stop > self._next:
            sl = slice(self._next, stop)
            self.table[b[sl], s[sl], a[sl]] = d[sl]
            np.add.at(self.changes, b[sl], 1)
            self._next = stop
            self._model = None
        return out

    def transition_tensor(self) -> FloatArray:
        """One-hot ``T[b, a, s, s']`` of the current destinations."""
        return DeterministicUser(self.table).transition_tensor()

    def true_model(self) -> SparseTransitions:
        """The current destinations (a new object after every change)."""
        if self._model is None:
            self._model = SparseTransitions.deterministic(self.table.copy())
        return self._model
