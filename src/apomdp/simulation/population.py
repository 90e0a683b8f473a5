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

Structured types
----------------
With a :class:`PopulationStructure` (a scenario that declares its actions' ``effects``, see
:attr:`~apomdp.scenarios.Scenario.effects`), a type's reaction to ``(s, a)`` keeps
every variable outside ``effects(a)`` at its level, and sets each variable ``v`` in
``effects(a)`` from the levels of ``v``'s parents in ``s`` alone (``parents(v)``, by default
``(v,)``; a parent configuration is numbered in C order over the sorted parents, the first
parent slowest, as in :mod:`apomdp.learning.factored`). Write ``L_v`` for ``v``'s number of
levels and ``C_v`` for the product of its parents' ``L``. The population stream then draws,
type 0 first, for every action ``a`` in order and every ``v`` in ``effects(a)`` in increasing
order:

- deterministic types: ``rng.integers(0, L_v, size=C_v)``, the 0-based next level of ``v``
  for every parent configuration;
- stochastic types: ``dirichlet_rows(rng, (C_v,), L_v, min(support, L_v), concentration)``,
  a distribution over ``v``'s next levels for every parent configuration (so ``support``
  counts next levels per affected variable); the next state's distribution is the product
  over the affected variables (the others keep their level with probability 1).

A pair ``(s, a)`` *can differ* from its type when ``K_a``, the product of ``L_v`` over
``effects(a)``, exceeds 1 (never when ``effects(a)`` is empty). Each user draws from its own
generator, in this order:

1. its type, ``g.integers(0, types)``;
2. its re-drawn pairs: with ``E`` the flat indices ``s * A + a`` of the pairs that can
   differ, increasing, the first ``round(type_noise * len(E))`` entries of
   ``E[g.permutation(len(E))]`` (so ``type_noise`` is a share of the pairs that can differ,
   and exactly that many pairs do for deterministic types);
3. their reactions, which change only the affected variables:
   deterministic types, one call ``g.integers(0, K - 1)`` with ``K`` the array of the chosen
   pairs' ``K_a``: the pair's affected levels, numbered ``c`` in C order over ``effects(a)``
   in the type's destination, become configuration ``(c + 1 + r) % K_a`` (uniform over the
   other ``K_a - 1``); stochastic types, for every variable ``v`` in index order,
   ``dirichlet_rows(g, (n_v,), L_v, min(support, L_v), concentration)`` for the ``n_v``
   chosen pairs whose action affects ``v``, in their chosen order (nothing is drawn when
   ``n_v = 0``), the pair's row being the product of its fresh factors;
4. stochastic types only: ``g.random(n_steps)``.

A re-drawn pair's affected levels are the user's own for that pair only: they are no longer a
function of the parents' levels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.simulation.users import (
    DeterministicUser,
    SimulatedUser,
    StochasticUser,
    dirichlet_rows,
)

if TYPE_CHECKING:
    from apomdp.scenarios import Scenario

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


def _index_tuples(
    value: Any, n: int, count: int | None, field: str, what: str
) -> tuple[tuple[int, ...], ...]:
    """Sorted, deduplicated tuples of indices in ``0..n-1``, ``count`` of them unless ``None``
    (or a ValidationError)."""
    try:
        entries = [list(e) for e in value]
    except TypeError:
        raise ValidationError(field, f"must be one list of variable indices per {what}") from None
    if count is not None and len(entries) != count:
        raise ValidationError(field, f"need one entry per {what} ({count}), got {len(entries)}")
    out = []
    for e in entries:
        for q in e:
            if isinstance(q, bool) or not isinstance(q, int | np.integer) or not 0 <= q < n:
                raise ValidationError(field, f"variable indices must be in 0..{n - 1}, got {q!r}")
        out.append(tuple(sorted({int(q) for q in e})))
    return tuple(out)


@dataclass(frozen=True)
class PopulationStructure:
    """What structured population types obey: the variables, the actions' effects, the parents.

    Parameters
    ----------
    levels
        Number of levels of every variable (the state space's, first variable slowest).
    effects
        For every action, the indices of the variables it may change.
    parents
        For every variable, the indices of the variables whose levels decide its next level
        (``None``: itself only). Normalised to sorted, deduplicated tuples.
    """

    levels: tuple[int, ...]
    effects: tuple[tuple[int, ...], ...]
    parents: tuple[tuple[int, ...], ...] | None = None

    def __post_init__(self) -> None:
        try:
            lv = tuple(self.levels)
        except TypeError:
            raise ValidationError(
                "levels", f"must be a tuple of level counts, got {self.levels!r}"
            ) from None
        if not lv or any(
            isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1 for n in lv
        ):
            raise ValidationError("levels", f"must be one integer >= 1 per variable, got {lv!r}")
        n = len(lv)
        object.__setattr__(self, "levels", tuple(int(x) for x in lv))
        effects = _index_tuples(self.effects, n, None, "effects", "action")
        object.__setattr__(self, "effects", effects)
        parents = tuple((v,) for v in range(n)) if self.parents is None else self.parents
        object.__setattr__(self, "parents", _index_tuples(parents, n, n, "parents", "variable"))

    @classmethod
    def of(cls, scenario: Scenario) -> PopulationStructure | None:
        """The structure a scenario declares (``None`` when it declares no ``effects``)."""
        if scenario.effects is None:
            return None
        return cls(scenario.space.levels, scenario.effects, scenario.parents)

    @property
    def n_states(self) -> int:
        """Number of flat states (the product of the levels)."""
        return int(np.prod(self.levels))

    @property
    def n_actions(self) -> int:
        """Number of actions."""
        return len(self.effects)

    def check(self, n_states: int, n_actions: int) -> None:
        """Refuse spaces other than the structure's (a ValidationError naming ``structure``)."""
        if (n_states, n_actions) != (self.n_states, self.n_actions):
            raise ValidationError(
                "structure",
                f"is for {self.n_states} states and {self.n_actions} actions, got {n_states} "
                f"and {n_actions}",
            )

    def _parents(self, v: int) -> tuple[int, ...]:
        assert self.parents is not None
        return self.parents[v]

    def n_configs(self, v: int) -> int:
        """``C_v``: the number of configurations of variable ``v``'s parents."""
        return int(np.prod([self.levels[p] for p in self._parents(v)], dtype=np.int64))

    def grid(self) -> IntArray:
        """0-based levels of every flat state, ``(S, V)``, the first variable slowest."""
        idx = np.indices(self.levels, dtype=np.int64).reshape(len(self.levels), -1).T
        return np.asarray(np.ascontiguousarray(idx), dtype=np.int64)

    def strides(self) -> IntArray:
        """Flat-index stride of every variable."""
        return np.asarray(
            [int(np.prod(self.levels[v + 1 :], dtype=np.int64)) for v in range(len(self.levels))],
            dtype=np.int64,
        )

    def configs(self, v: int, grid: IntArray) -> IntArray:
        """The parent configuration of variable ``v`` at every state of ``grid``."""
        cfg = np.zeros(grid.shape[0], dtype=np.int64)
        for p in self._parents(v):
            cfg = cfg * self.levels[p] + grid[:, p]
        return cfg

    def outcomes(self, a: int) -> int:
        """``K_a``: the number of joint levels of the variables action ``a`` may change."""
        return int(np.prod([self.levels[v] for v in self.effects[a]], dtype=np.int64))

    def can_differ(self) -> IntArray:
        """Flat pair indices ``s * A + a`` whose reaction can differ (``K_a > 1``), increasing."""
        ok = np.array([self.outcomes(a) > 1 for a in range(self.n_actions)], dtype=bool)
        flat = np.arange(self.n_states * self.n_actions, dtype=np.int64)
        return np.asarray(flat[np.tile(ok, self.n_states)], dtype=np.int64)

    def table_entries(self) -> int:
        """Entries of one type's factor tables, ``sum_a sum_{v in effects(a)} C_v``."""
        return sum(self.n_configs(v) for e in self.effects for v in e)

    def table_rows(self) -> int:
        """Numbers of one stochastic type's factor tables, ``sum_a sum_v C_v * L_v``."""
        return sum(self.n_configs(v) * self.levels[v] for e in self.effects for v in e)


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
    structure
        ``None``: unstructured types (a destination, or a distribution, over all states per
        pair); else structured types that change only the variables each action affects (see
        the module docstring). Its spaces must be the ones the users are built for.
    """

    types: int = 4
    type_noise: float = 0.1
    support: int | None = None
    concentration: float = 1.0
    population_seed: int = 0
    structure: PopulationStructure | None = None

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
        if self.structure is not None and not isinstance(self.structure, PopulationStructure):
            raise ValidationError(
                "structure", f"must be a PopulationStructure or None, got {self.structure!r}"
            )

    @property
    def stochastic(self) -> bool:
        """Whether the types are stochastic (``support`` given)."""
        return self.support is not None

    def n_redrawn(self, n_states: int, n_actions: int) -> int:
        """Pairs every user re-draws: ``round(type_noise * S * A)``; structured types,
        ``round(type_noise * n)`` of the ``n`` pairs that can differ from the type."""
        if self.structure is not None:
            self.structure.check(n_states, n_actions)
            n = len(self.structure.can_differ())
            return min(round(self.type_noise * n), n)
        return min(round(self.type_noise * n_states * n_actions), n_states * n_actions)

    def type_tables(self, n_states: int, n_actions: int) -> IntArray | FloatArray:
        """The types' reactions: ``Gamma[k, s, a]`` ``(types, S, A)``, or for stochastic
        types ``P[k, s, a, s']`` ``(types, S, A, S)``."""
        if self.structure is not None:
            self.structure.check(n_states, n_actions)
            return self._structured_tables(self.structure)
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
        if self.structure is not None:
            self.structure.check(n_states, n_actions)
            return self._build_structured(self.structure, generators, n_steps)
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
        types array, and one user's pair permutation and random keys while it is drawn.

        Structured types add their factor tables, the ``(S, V)`` level grid and the flat
        indices of the pairs that can differ; stochastic ones also one ``(S, S)`` product
        while a type's tables are multiplied out.
        """
        pairs = n_states * n_actions
        st = self.structure
        if self.support is None:
            out = ((self.types + n_users + 1) * pairs + n_users) * 8
            if st is not None:
                out += (self.types * st.table_entries() + n_states * len(st.levels) + pairs) * 8
            return out
        rows = pairs * n_states
        out = ((self.types + 2 * n_users + 1) * rows + n_users * (n_steps + 1) + pairs) * 8
        if st is not None:
            extra = self.types * st.table_rows() + n_states * len(st.levels) + pairs
            out += (extra + n_states * n_states) * 8
        return out

    def describe(self) -> str:
        """``"population(types=..., type_noise=...)"`` (plus the stochastic parameters, and
        ``structured`` for structured types)."""
        text = f"population(types={self.types}, type_noise={self.type_noise:g}"
        if self.support is not None:
            text += f", support={self.support}, concentration={self.concentration:g}"
        if self.structure is not None:
            text += ", structured"
        return text + ")"

    def _factor_tables(self, st: PopulationStructure) -> list[dict[tuple[int, int], Any]]:
        """Every type's tables per ``(a, v)``, from the population stream (module docstring):
        0-based next levels ``(C_v,)``, or distributions ``(C_v, L_v)`` for stochastic types."""
        rng = population_generator(self.population_seed)
        out = []
        for _ in range(self.types):
            tabs: dict[tuple[int, int], Any] = {}
            for a, vs in enumerate(st.effects):
                for v in vs:
                    lv, cv = st.levels[v], st.n_configs(v)
                    if self.support is None:
                        tabs[a, v] = rng.integers(0, lv, size=cv)
                    else:
                        k = min(self.support, lv)
                        tabs[a, v] = dirichlet_rows(rng, (cv,), lv, k, self.concentration)
            out.append(tabs)
        return out

    def _structured_tables(self, st: PopulationStructure) -> IntArray | FloatArray:
        """The structured types' ``Gamma[k, s, a]`` or ``P[k, s, a, s']``."""
        factors = self._factor_tables(st)
        grid = st.grid()
        strides = st.strides()
        n_s, n_a = st.n_states, st.n_actions
        configs = [st.configs(v, grid) for v in range(len(st.levels))]
        if self.support is None:
            gamma = np.zeros((self.types, n_s, n_a), dtype=np.int64)
            for k, tabs in enumerate(factors):
                for a, vs in enumerate(st.effects):
                    nxt = grid.copy()
                    for v in vs:
                        nxt[:, v] = tabs[a, v][configs[v]]
                    gamma[k, :, a] = nxt @ strides
            return gamma
        probs = np.zeros((self.types, n_s, n_a, n_s))
        for k, tabs in enumerate(factors):
            for a, vs in enumerate(st.effects):
                p = np.ones((n_s, n_s))
                for v in range(len(st.levels)):
                    # (S, L_v): the factor's row at every state, or "keeps its level".
                    m = tabs[a, v][configs[v]] if v in vs else np.eye(st.levels[v])[grid[:, v]]
                    p *= m[:, grid[:, v]]
                probs[k, :, a] = p
        return probs

    def _build_structured(
        self,
        st: PopulationStructure,
        generators: Sequence[np.random.Generator],
        n_steps: int,
    ) -> SimulatedUser:
        """:meth:`build` for structured types (streams in the module docstring)."""
        base = self._structured_tables(st)
        grid = st.grid()
        strides = st.strides()
        n_a = st.n_actions
        n_vars = len(st.levels)
        candidates = st.can_differ()
        m = min(round(self.type_noise * len(candidates)), len(candidates))
        outcomes = np.array([st.outcomes(a) for a in range(n_a)], dtype=np.int64)
        # Per action: the affected variables' strides within their joint configuration.
        inner = [
            np.array([int(np.prod([st.levels[w] for w in vs[i + 1 :]])) for i in range(len(vs))])
            for vs in st.effects
        ]
        kinds = np.zeros(len(generators), dtype=np.int64)
        rows = []
        uniforms = []
        for b, g in enumerate(generators):
            k = int(g.integers(0, self.types))
            kinds[b] = k
            chosen = candidates[g.permutation(len(candidates))[:m]]
            s, a = chosen // n_a, chosen % n_a
            own = base[k].copy()
            if self.support is None:
                r = g.integers(0, outcomes[a] - 1)
                for j in range(m):
                    sj, aj, vs = int(s[j]), int(a[j]), st.effects[int(a[j])]
                    levels = grid[own[sj, aj]].copy()
                    c = int(levels[list(vs)] @ inner[aj])
                    c = (c + 1 + int(r[j])) % int(outcomes[aj])
                    levels[list(vs)] = (c // inner[aj]) % np.asarray([st.levels[v] for v in vs])
                    own[sj, aj] = int(levels @ strides)
            else:
                fresh: list[dict[int, FloatArray]] = [{} for _ in range(m)]
                for v in range(n_vars):
                    hit = [j for j in range(m) if v in st.effects[int(a[j])]]
                    if not hit:
                        continue
                    lv = st.levels[v]
                    kv = min(self.support, lv)
                    f = dirichlet_rows(g, (len(hit),), lv, kv, self.concentration)
                    for i, j in enumerate(hit):
                        fresh[j][v] = f[i]
                for j in range(m):
                    sj, aj = int(s[j]), int(a[j])
                    row = np.ones(st.n_states)
                    for v in range(n_vars):
                        if v in fresh[j]:
                            row *= fresh[j][v][grid[:, v]]
                        else:
                            row *= grid[:, v] == grid[sj, v]
                    own[sj, aj] = row
                uniforms.append(g.random(n_steps))
            rows.append(own)
        if self.support is None:
            return DeterministicPopulationUser(np.stack(rows), kinds)
        return StochasticPopulationUser(np.stack(rows), np.stack(uniforms), kinds)
