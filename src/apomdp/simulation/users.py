"""Simulated users: the hidden dynamics ``s' = Gamma(s, a)`` (paper Eq. 6).

Users are batched like the agent: ``B`` independent users share the spaces; each has its own
profile drawn from its own random generator, so a user never depends on its batch mates.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError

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


@dataclass(eq=False)
class StochasticUser:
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
        probs = []
        for g in generators:
            w = g.dirichlet(np.full(k, concentration), size=(n_states, n_actions))
            p = np.zeros((n_states, n_actions, n_states))
            if k == n_states:
                p[:] = w
            else:
                idx = np.argsort(g.random((n_states, n_actions, n_states)), axis=-1)[..., :k]
                np.put_along_axis(p, idx, w, axis=-1)
            probs.append(p)
        uniforms = np.stack([g.random(n_steps) for g in generators])
        return cls(np.stack(probs), uniforms)

    @property
    def n_users(self) -> int:
        """Batch size."""
        return int(self._cdf.shape[0])

    def step(self, state: IntArray, action: IntArray) -> IntArray:
        """Sample ``s' ~ P(. | s, a)`` for every user with its next pre-drawn uniform."""
        if self._t >= self.uniforms.shape[1]:
            raise ValidationError("steps", f"only {self.uniforms.shape[1]} steps were pre-drawn")
        u = np.asarray(self.uniforms, dtype=np.float64)[:, self._t]
        self._t += 1
        rows = self._cdf[np.arange(self.n_users), state, action]  # (B, S)
        return np.asarray((rows <= u[:, None]).sum(axis=-1), dtype=np.int64).clip(
            0, rows.shape[1] - 1
        )

    def transition_tensor(self) -> FloatArray:
        """``T[b, a, s, s']``."""
        return np.ascontiguousarray(np.swapaxes(np.asarray(self.probabilities), 1, 2))


class UserModel(Protocol):
    """A recipe for drawing a batch of simulated users, one per random generator."""

    def build(
        self,
        generators: Sequence[np.random.Generator],
        n_states: int,
        n_actions: int,
        n_steps: int,
    ) -> SimulatedUser:
        """Draw the users."""
        ...

    def describe(self) -> str:
        """Short label."""
        ...


@dataclass(frozen=True)
class DeterministicUsers:
    """The paper's users: a uniformly random destination per state-action pair."""

    def build(
        self,
        generators: Sequence[np.random.Generator],
        n_states: int,
        n_actions: int,
        n_steps: int,
    ) -> SimulatedUser:
        """Draw :class:`DeterministicUser` profiles."""
        return DeterministicUser.random(generators, n_states, n_actions)

    def describe(self) -> str:
        """``"deterministic"``."""
        return "deterministic"


@dataclass(frozen=True)
class StochasticUsers:
    """Users whose reactions are random distributions (see :meth:`StochasticUser.random`)."""

    support: int | None = None
    concentration: float = 1.0

    def build(
        self,
        generators: Sequence[np.random.Generator],
        n_states: int,
        n_actions: int,
        n_steps: int,
    ) -> SimulatedUser:
        """Draw :class:`StochasticUser` profiles."""
        return StochasticUser.random(
            generators, n_states, n_actions, n_steps, self.support, self.concentration
        )

    def describe(self) -> str:
        """``"stochastic"`` plus parameters."""
        sup = "all" if self.support is None else str(self.support)
        return f"stochastic(support={sup}, concentration={self.concentration:g})"
