"""Populations of simulated users: a few user types, each user a noisy copy of one.

A condition's population has ``types`` user types, each a reaction table drawn as the paper's
users are (a uniform destination per ``(s, a)``), or, with ``support``, as
:class:`~apomdp.simulation.users.StochasticUser` draws its distributions. The types are common
to every user of the condition: they come from the population stream

    ``Generator(PCG64(SeedSequence(population_seed, spawn_key=POPULATION_SPAWN_KEY)))``

(the condition's ``seed``; :data:`POPULATION_SPAWN_KEY` has two entries, the second non-zero,
so it is neither a trial's stream ``(i,)`` nor a trial's strategy stream ``(i, 0)``), type 0
first, each drawn exactly as one user of that kind is drawn from its own generator. They
depend neither on the trial nor on the batch.

Each simulated user then draws from its own generator, in this order:

1. its type, ``g.integers(0, types)`` (uniform);
2. the pairs it re-draws: the first ``round(type_noise * S * A)`` (Python's ``round``) flat
   pair indices ``s * A + a`` of ``g.permutation(S * A)``, so exactly that many pairs;
3. its own reactions for those pairs, in that order: deterministic types, a destination
   uniform over the ``S - 1`` states other than the type's, ``(d + 1 + g.integers(0, S - 1))
   % S`` (so every re-drawn pair differs from the type; nothing with a single state);
   stochastic types, fresh rows from
   :func:`~apomdp.simulation.users.dirichlet_rows` (different almost surely);
4. stochastic types only: the uniforms of its ``n_steps`` reactions, ``g.random(n_steps)``.

So a user depends only on its own generator and the population seed, never on its batch mates.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.simulation.users import (
    DeterministicUser,
    SimulatedUser,
    StochasticUser,
    dirichlet_rows,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Spawn key of the population stream (``"pop"``, ``"typ"`` in ASCII).
POPULATION_SPAWN_KEY = (0x706F70, 0x747970)


def population_generator(population_seed: int) -> np.random.Generator:
    """The stream the user types are drawn from (see the module docstring)."""
    seq = np.random.SeedSequence(population_seed, spawn_key=POPULATION_SPAWN_KEY)
    return np.random.Generator(np.random.PCG64(seq))


def _check_types(types: Any, n_users: int) -> IntArray:
    """``types`` as a read-only ``(n_users,)`` integer array (or a ValidationError)."""
    t = np.array(types, dtype=np.int64)
    if t.shape != (n_users,):
        raise ValidationError("types", f"must have shape ({n_users},), got {t.shape}")
    if t.size and t.min() < 0:
        raise ValidationError("types", "must be >= 0")
    t.setflags(write=False)
    return t


@dataclass(frozen=True, eq=False)
class DeterministicPopulationUser(DeterministicUser):
    """Deterministic users of a population, knowing which type each one is.

    Parameters
    ----------
    table
        ``Gamma[b, s, a]``, shape ``(B, S, A)``.
    types
        The type of every user, shape ``(B,)``.
    """

    types: IntArray

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "types", _check_types(self.types, self.n_users))


@dataclass(eq=False)
class StochasticPopulationUser(StochasticUser):
    """Stochastic users of a population, knowing which type each one is.

    Parameters
    ----------
    probabilities
        ``P[b, s, a, s']``, shape ``(B, S, A, S)``.
    uniforms
        Pre-drawn uniforms ``(B, n_steps)``.
    types
        The type of every user, shape ``(B,)``.
    """

    types: IntArray

    def __post_init__(self) -> None:
        super().__post_init__()
        self.types = _check_types(self.types, self.n_users)


@dataclass(frozen=True)
class PopulationUsers:
    """A population of ``types`` user types; each user is one type with some own reactions.

    See the module docstring for the exact random streams.

    Parameters
    ----------
    types
        Number of user types (``>= 1``).
    type_noise
        Share of a user's ``(s, a)`` pairs that react differently from its type, in
        ``[0, 1]`` (rounded to a whole number of pairs).
    support
        ``None``: deterministic types (the paper's users); else stochastic types with that
        many next states per pair (as :class:`~apomdp.simulation.users.StochasticUsers`).
    concentration
        Dirichlet parameter of stochastic types.
    population_seed
        Seed of the types (the condition's ``seed``).
    """

    types: int = 4
    type_noise: float = 0.1
    support: int | None = None
    concentration: float = 1.0
    population_seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.types, bool) or not isinstance(self.types, int) or self.types < 1:
            raise ValidationError("types", f"must be an integer >= 1, got {self.types!r}")
        if not (np.isfinite(self.type_noise) and 0.0 <= self.type_noise <= 1.0):
            raise ValidationError("type_noise", f"must be in [0, 1], got {self.type_noise!r}")
        if self.support is not None and (
            isinstance(self.support, bool) or not isinstance(self.support, int) or self.support < 1
        ):
            raise ValidationError("support", f"must be an integer >= 1, got {self.support!r}")
        if not (np.isfinite(self.concentration) and self.concentration > 0):
            raise ValidationError("concentration", f"must be > 0, got {self.concentration!r}")
        if (
            isinstance(self.population_seed, bool)
            or not isinstance(self.population_seed, int)
            or self.population_seed < 0
        ):
            raise ValidationError(
                "population_seed", f"must be an integer >= 0, got {self.population_seed!r}"
            )

    @property
    def stochastic(self) -> bool:
        """Whether the types are stochastic (``support`` given)."""
        return self.support is not None

    def n_redrawn(self, n_states: int, n_actions: int) -> int:
        """Pairs every user re-draws: ``round(type_noise * S * A)``."""
        return min(round(self.type_noise * n_states * n_actions), n_states * n_actions)

    def type_tables(self, n_states: int, n_actions: int) -> IntArray | FloatArray:
        """The types' reactions: ``Gamma[k, s, a]`` ``(types, S, A)``, or for stochastic
        types ``P[k, s, a, s']`` ``(types, S, A, S)``."""
        rng = population_generator(self.population_seed)
        gens = [rng] * self.types  # one stream, type after type
        if self.support is None:
            return DeterministicUser.random(gens, n_states, n_actions).table
        users = StochasticUser.random(
            gens, n_states, n_actions, 0, self.support, self.concentration
        )
        return np.asarray(users.probabilities, dtype=np.float64)

    def build(
        self,
        generators: Sequence[np.random.Generator],
        n_states: int,
        n_actions: int,
        n_steps: int,
    ) -> SimulatedUser:
        """Draw one user per generator: its type, its re-drawn pairs and their reactions.

        Returns
        -------
        DeterministicPopulationUser or StochasticPopulationUser
            The users, with their ``types``.
        """
        base = self.type_tables(n_states, n_actions)
        pairs = n_states * n_actions
        m = self.n_redrawn(n_states, n_actions)
        kinds = np.zeros(len(generators), dtype=np.int64)
        rows = []
        uniforms = []
        for b, g in enumerate(generators):
            k = int(g.integers(0, self.types))
            kinds[b] = k
            chosen = g.permutation(pairs)[:m]
            s, a = chosen // n_actions, chosen % n_actions
            own = base[k].copy()
            if self.support is None:
                if n_states > 1:
                    shift = 1 + g.integers(0, n_states - 1, size=m)
                    own[s, a] = (own[s, a] + shift) % n_states
            else:
                own[s, a] = dirichlet_rows(g, (m,), n_states, self.support, self.concentration)
                uniforms.append(g.random(n_steps))
            rows.append(own)
        if self.support is None:
            return DeterministicPopulationUser(np.stack(rows), kinds)
        return StochasticPopulationUser(np.stack(rows), np.stack(uniforms), kinds)

    def memory_bytes(self, n_users: int, n_states: int, n_actions: int, n_steps: int) -> int:
        """The types' tables, the users' tables (with CDFs and uniforms when stochastic), the
        types array, and one user's pair permutation and random keys while it is drawn."""
        pairs = n_states * n_actions
        if self.support is None:
            return ((self.types + n_users + 1) * pairs + n_users) * 8
        rows = pairs * n_states
        return ((self.types + 2 * n_users + 1) * rows + n_users * (n_steps + 1) + pairs) * 8

    def describe(self) -> str:
        """``"population(types=..., type_noise=...)"`` (plus the stochastic parameters)."""
        text = f"population(types={self.types}, type_noise={self.type_noise:g}"
        if self.support is not None:
            text += f", support={self.support}, concentration={self.concentration:g}"
        return text + ")"
