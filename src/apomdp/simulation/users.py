"""Simulated user models: recipes that draw a batch of simulated users, one per generator.

A :class:`UserModel` (the paper's :class:`DeterministicUsers`, or :class:`StochasticUsers`,
:class:`NoisyUsers`, :class:`ChangingUsers`, a benchmark's :class:`ScenarioUsers`) draws a
trial's users, each from its own random generator, and says what they cost in memory. The users
it draws, the hidden dynamics ``s' = Gamma(s, a)`` (paper Eq. 6), are in
:mod:`apomdp.simulation.user_dynamics`; their names are importable from here too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.problem.transitions import check_stochastic
from apomdp.simulation.user_dynamics import ChangingUser as ChangingUser
from apomdp.simulation.user_dynamics import DeterministicUser as DeterministicUser
from apomdp.simulation.user_dynamics import SimulatedUser as SimulatedUser
from apomdp.simulation.user_dynamics import SparseUser as SparseUser
from apomdp.simulation.user_dynamics import StochasticUser as StochasticUser
from apomdp.simulation.user_dynamics import _sparse_rows
from apomdp.simulation.user_dynamics import dirichlet_rows as dirichlet_rows

FloatArray = NDArray[np.float64]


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

    def memory_bytes(self, n_users: int, n_states: int, n_actions: int, n_steps: int) -> int:
        """Bytes a batch of these users holds (and needs while it is drawn)."""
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

    def memory_bytes(self, n_users: int, n_states: int, n_actions: int, n_steps: int) -> int:
        """The destination table ``Gamma[b, s, a]``."""
        return n_users * n_states * n_actions * 8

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

    def memory_bytes(self, n_users: int, n_states: int, n_actions: int, n_steps: int) -> int:
        """Dense rows ``P[b, s, a, s']`` and their CDFs, and the pre-drawn uniforms."""
        return (n_users * (2 * n_states * n_actions * n_states + n_steps)) * 8

    def describe(self) -> str:
        """``"stochastic"`` plus parameters."""
        sup = "all" if self.support is None else str(self.support)
        return f"stochastic(support={sup}, concentration={self.concentration:g})"


@dataclass(frozen=True)
class NoisyUsers:
    """Deterministic users, except a share of pairs whose reaction is pure noise.

    Each pair is noisy with probability ``share``; a noisy pair's next state is uniform over
    ``support`` distinct random states, the others have a uniformly random fixed destination
    (the paper's). The entropy of a noisy pair's outcome never drops below
    ``log2(support)`` bits however often it is tried: the "noisy TV" for entropy bonuses.
    """

    share: float = 0.3
    support: int = 3

    def __post_init__(self) -> None:
        if not (np.isfinite(self.share) and 0.0 <= self.share <= 1.0):
            raise ValidationError("noise_share", f"must be in [0, 1], got {self.share!r}")
        if isinstance(self.support, bool) or self.support < 1:
            raise ValidationError("noise_support", f"must be an integer >= 1, got {self.support!r}")

    def build(
        self,
        generators: Sequence[np.random.Generator],
        n_states: int,
        n_actions: int,
        n_steps: int,
    ) -> SimulatedUser:
        """Draw :class:`SparseUser` profiles (destinations, noisy pairs, supports, uniforms)."""
        k = self.support
        if k > n_states:
            raise ValidationError("noise_support", f"must be <= {n_states}, got {k}")
        nxt, probs, unif = [], [], []
        for g in generators:
            dest = g.integers(0, n_states, size=(n_states, n_actions))
            noisy = g.random((n_states, n_actions)) < self.share
            sup = np.argsort(g.random((n_states, n_actions, n_states)), axis=-1)[..., :k]
            n = np.where(noisy[..., None], sup, dest[..., None])
            p = np.where(noisy[..., None], 1.0 / k, np.eye(1, k)[0])
            nxt.append(n)
            probs.append(p)
            unif.append(g.random(n_steps))
        return SparseUser(np.stack(nxt), np.stack(probs), np.stack(unif))

    def memory_bytes(self, n_users: int, n_states: int, n_actions: int, n_steps: int) -> int:
        """Rows over ``support`` next states, the random draws of one user's supports, and the
        pre-drawn uniforms."""
        k = self.support
        return (n_users * (3 * n_states * n_actions * k + n_steps) + 2 * n_states * n_actions
                * n_states) * 8  # fmt: skip

    def describe(self) -> str:
        """``"noisy(share=..., support=...)"``."""
        return f"noisy(share={self.share:g}, support={self.support})"


@dataclass(frozen=True)
class ChangingUsers:
    """The paper's deterministic users, whose dynamics drift or change abruptly.

    Parameters
    ----------
    drift
        After every reaction, each pair re-draws its destination with this probability.
    change_at
        After this many reactions, every pair re-draws its destination at once (a new random
        ``Gamma``); ``None``: never.
    """

    drift: float = 0.0
    change_at: int | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.drift) and 0.0 <= self.drift <= 1.0):
            raise ValidationError("drift", f"must be in [0, 1], got {self.drift!r}")
        if self.change_at is not None and (
            isinstance(self.change_at, bool)
            or not isinstance(self.change_at, int)
            or self.change_at < 1
        ):
            raise ValidationError("change_at", f"must be an integer >= 1, got {self.change_at!r}")

    def build(
        self,
        generators: Sequence[np.random.Generator],
        n_states: int,
        n_actions: int,
        n_steps: int,
    ) -> SimulatedUser:
        """Draw :class:`ChangingUser` profiles: the table, then the change events."""
        pairs = n_states * n_actions
        tables, events = [], []
        for b, g in enumerate(generators):
            tables.append(g.integers(0, n_states, size=(n_states, n_actions)))
            parts = []
            if self.change_at is not None and self.change_at < n_steps:
                new = g.integers(0, n_states, size=pairs)
                parts.append((np.full(pairs, self.change_at), np.arange(pairs), new))
            if self.drift > 0 and n_steps > 1:
                for start in range(1, n_steps, 256):  # steps 1 .. n_steps-1, in blocks
                    stop = min(start + 256, n_steps)
                    hit = g.random((stop - start, pairs)) < self.drift
                    t, pair = np.nonzero(hit)
                    parts.append((t + start, pair, g.integers(0, n_states, size=t.size)))
            if parts:
                step = np.concatenate([p[0] for p in parts])
                pair = np.concatenate([p[1] for p in parts])
                dest = np.concatenate([p[2] for p in parts])
                order = np.argsort(step, kind="stable")
                step, pair, dest = step[order], pair[order], dest[order]
            else:
                step = pair = dest = np.zeros(0, dtype=np.int64)
            events.append((step, np.full(step.size, b), pair // n_actions, pair % n_actions, dest))
        ev = tuple(np.concatenate([e[i] for e in events]) for i in range(5))
        return ChangingUser(np.stack(tables), ev)

    def memory_bytes(self, n_users: int, n_states: int, n_actions: int, n_steps: int) -> int:
        """The destination table, and the change events (five integers each)."""
        events = n_states * n_actions * (1 if self.change_at is not None else 0)
        events += int(self.drift * n_states * n_actions * n_steps) + 1
        return n_users * (n_states * n_actions + 5 * events) * 8

    def describe(self) -> str:
        """``"drifting(q=...)"``, ``"abrupt(t=...)"`` or both."""
        parts = []
        if self.drift:
            parts.append(f"drifting(q={self.drift:g})")
        if self.change_at is not None:
            parts.append(f"abrupt(t={self.change_at})")
        return "+".join(parts) or "deterministic"


@dataclass(frozen=True, eq=False)
class ScenarioUsers:
    """The fixed dynamics of a benchmark MDP (the same ``T`` for every trial).

    Parameters
    ----------
    dynamics
        ``T[a, s, s']``.
    label
        The scenario's name (for :meth:`describe`).
    """

    dynamics: FloatArray
    label: str = "scenario"

    def __post_init__(self) -> None:
        t = np.array(self.dynamics, dtype=np.float64)
        if t.ndim != 3 or t.shape[1] != t.shape[2]:
            raise ValidationError("dynamics", f"must have shape (A, S, S), got {t.shape}")
        check_stochastic(t, "dynamics")
        t.setflags(write=False)
        object.__setattr__(self, "dynamics", t)

    def build(
        self,
        generators: Sequence[np.random.Generator],
        n_states: int,
        n_actions: int,
        n_steps: int,
    ) -> SimulatedUser:
        """A :class:`SparseUser` per trial with the scenario's rows and its own uniforms."""
        if self.dynamics.shape != (n_actions, n_states, n_states):
            raise ValidationError(
                "dynamics",
                f"has shape {self.dynamics.shape}, the scenario needs "
                f"{(n_actions, n_states, n_states)}",
            )
        rows = _sparse_rows(np.swapaxes(self.dynamics, 0, 1)[None])
        b = len(generators)
        nxt = np.broadcast_to(rows.next_states, (b, *rows.next_states.shape[1:]))
        prob = np.broadcast_to(rows.probabilities, (b, *rows.probabilities.shape[1:]))
        unif = np.stack([g.random(n_steps) for g in generators])
        return SparseUser(np.array(nxt), np.array(prob), unif)

    def memory_bytes(self, n_users: int, n_states: int, n_actions: int, n_steps: int) -> int:
        """The benchmark's rows with their CDFs, copied for every user, and the uniforms."""
        return (2 * n_actions * n_states * n_states * (1 + n_users) + n_users * n_steps) * 8

    def describe(self) -> str:
        """``"scenario dynamics"``."""
        return "scenario dynamics"
