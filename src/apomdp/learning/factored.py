"""Factored transition models for factored states.

A state is a tuple of variables; a factored model predicts each variable's next level from the
action and a declared set of *parent* variables of the current state,

``P(s' | s, a) = prod_v P(s'_v | parents_v(s), a)``.

By default every variable depends on itself only. For the paper's full scenario (five
variables with three levels, eight actions) that is ``5 * 8 * 3 * 3 = 360`` cells instead of
``243 * 8 * 243 = 472,392``, so the model learns from far fewer samples — provided the user's
variables really evolve like that.

:class:`FactoredTransitions` is the operator over given factor tables (used for sampled
models); :class:`FactoredCounts` learns the tables from samples with a Dirichlet prior per
factor cell, and is a :class:`~apomdp.learning.learners.TransitionLearner`. Products never build
the flat ``S x S`` rows: :meth:`FactoredTransitions.expectation` contracts one variable at a
time (``O(S * sum_v L_v)`` per action for self-parents), and the entropy of a product
distribution is the sum of the factor entropies.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.learning.counts import DEFAULT_PRIOR
from apomdp.learning.dirichlet import dirichlet_information_gain, sample_dirichlet_rows
from apomdp.learning.forgetting import ForgettingMode
from apomdp.learning.samples import check_samples
from apomdp.problem.spaces import StateSpace
from apomdp.problem.transitions import entropy_bits

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def check_parents(
    space: StateSpace, parents: Sequence[Sequence[int]] | None
) -> tuple[tuple[int, ...], ...]:
    """Parent variable indices per variable, sorted (``None``: each variable itself only)."""
    n = space.n_variables
    if parents is None:
        return tuple((v,) for v in range(n))
    if len(parents) != n:
        raise ValidationError(
            "parents", f"need one parent list per variable ({n}), got {len(parents)}"
        )
    out = []
    for v, ps in enumerate(parents):
        idx = sorted({int(p) for p in ps})
        if any(p < 0 or p >= n for p in idx):
            raise ValidationError(f"parents[{v}]", f"variable indices must be in 0..{n - 1}")
        out.append(tuple(idx))
    return tuple(out)


def parents_from_names(
    space: StateSpace, mapping: dict[str, Sequence[str]] | None
) -> tuple[tuple[int, ...], ...]:
    """Parent indices from ``{variable: [parent names]}``; unlisted variables get themselves.

    Raises
    ------
    ValidationError
        For an unknown variable name.
    """
    mapping = mapping or {}
    out: list[tuple[int, ...]] = []
    for v, name in enumerate(space.variables):
        names = mapping.get(name)
        if names is None:
            out.append((v,))
        else:
            out.append(tuple(sorted({space.variable_index(p) for p in names})))
    for name in mapping:
        space.variable_index(name)
    return tuple(out)


def _check_effects(
    space: StateSpace,
    n_actions: int,
    parents: tuple[tuple[int, ...], ...],
    effects: Sequence[Sequence[int]],
) -> tuple[tuple[int, ...], ...]:
    """Sorted variable indices per action; a variable some action keeps must be its own parent
    (its next level is then its current one, a function of the parent configuration)."""
    n = space.n_variables
    if len(effects) != n_actions:
        raise ValidationError(
            "effects", f"need one entry per action ({n_actions}), got {len(effects)}"
        )
    out = []
    for a, vs in enumerate(effects):
        idx = sorted({int(v) for v in vs})
        if any(v < 0 or v >= n for v in idx):
            raise ValidationError(f"effects[{a}]", f"variable indices must be in 0..{n - 1}")
        for v in range(n):
            if v not in idx and v not in parents[v]:
                raise ValidationError(
                    f"effects[{a}]",
                    f"action {a} keeps variable {v}, which is not among its own parents",
                )
        out.append(tuple(idx))
    return tuple(out)


def _kept_rows(
    st: _Structure, effects: tuple[tuple[int, ...], ...]
) -> list[tuple[NDArray[np.bool_], FloatArray] | None]:
    """Per variable: which rows ``(a, c)`` are known to keep the level, and those rows.

    ``None`` for a variable every action may change; else a mask ``(A, C_v)`` and the
    one-hot rows ``(C_v, L_v)`` putting all mass on the variable's level in configuration
    ``c`` (rows of configurations a mask leaves out are unused).
    """
    out: list[tuple[NDArray[np.bool_], FloatArray] | None] = []
    for v, ps in enumerate(st.parents):
        kept = np.array([v not in e for e in effects], dtype=bool)
        if not kept.any():
            out.append(None)
            continue
        inner = int(np.prod([st.levels[p] for p in ps[ps.index(v) + 1 :]], dtype=np.int64))
        level = (np.arange(st.n_configs[v]) // inner) % st.levels[v]
        mask = np.repeat(kept[:, None], st.n_configs[v], axis=1)
        out.append((mask, np.eye(st.levels[v])[level]))
    return out


class _Structure:
    """Index bookkeeping shared by a factored model and its copies."""

    def __init__(self, space: StateSpace, parents: tuple[tuple[int, ...], ...]) -> None:
        self.space = space
        self.parents = parents
        self.levels = space.levels
        grid = space.grid() - 1  # (S, V), 0-based levels
        self.grid = grid
        self.n_configs: list[int] = []
        self.config_of: list[IntArray] = []  # per variable: (S,) parent configuration
        for ps in parents:
            sizes = [self.levels[p] for p in ps]
            cfg = np.zeros(space.n_states, dtype=np.int64)
            for p, size in zip(ps, sizes, strict=True):
                cfg = cfg * size + grid[:, p]
            self.config_of.append(cfg)
            self.n_configs.append(int(np.prod(sizes)) if sizes else 1)

    @property
    def n_variables(self) -> int:
        return len(self.levels)


class FactoredTransitions:
    """``P(s' | s, a) = prod_v F_v[a, parents_v(s), s'_v]`` from given factor tables.

    Parameters
    ----------
    space
        The factored state space.
    factors
        One table per variable, shape ``batch + (A, C_v, L_v)`` (``C_v``: number of parent
        configurations, in C order over the sorted parents), each row a distribution.
    parents
        Parent variable indices per variable (``None``: itself only).
    """

    def __init__(
        self,
        space: StateSpace,
        factors: Sequence[FloatArray],
        parents: Sequence[Sequence[int]] | None = None,
    ) -> None:
        self._st = _Structure(space, check_parents(space, parents))
        tabs = [np.asarray(f, dtype=np.float64) for f in factors]
        if len(tabs) != space.n_variables:
            raise ValidationError("factors", f"need {space.n_variables} tables, got {len(tabs)}")
        batch = tabs[0].shape[:-3]
        for v, f in enumerate(tabs):
            want = (
                *batch,
                f.shape[-3] if f.ndim >= 3 else 0,
                self._st.n_configs[v],
                space.levels[v],
            )
            if f.ndim != len(batch) + 3 or f.shape != want:
                raise ValidationError(f"factors[{v}]", f"must have shape {want}, got {f.shape}")
            if np.any(f < 0) or np.any(np.abs(f.sum(axis=-1) - 1.0) > 1e-6):
                raise ValidationError(f"factors[{v}]", "rows must be distributions")
        if len(batch) > 1:
            raise ValidationError("factors", "at most one batch axis")
        self._batched = bool(batch)
        self._tabs = [f.reshape(-1, *f.shape[-3:]) for f in tabs]
        self._A = int(tabs[0].shape[-3])

    @classmethod
    def _trusted(
        cls, structure: _Structure, tabs: list[FloatArray], batched: bool
    ) -> FactoredTransitions:
        new = cls.__new__(cls)
        new._st = structure
        new._tabs = tabs
        new._batched = batched
        new._A = int(tabs[0].shape[1])
        return new

    # ------------------------------------------------------------------ shape
    @property
    def n_states(self) -> int:
        """Number of flat states ``S``."""
        return self._st.space.n_states

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return self._A

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """``()`` or ``(B,)``."""
        return (int(self._tabs[0].shape[0]),) if self._batched else ()

    @property
    def space(self) -> StateSpace:
        """The factored state space."""
        return self._st.space

    @property
    def parents(self) -> tuple[tuple[int, ...], ...]:
        """Parent variable indices of every variable."""
        return self._st.parents

    def factors(self) -> list[FloatArray]:
        """The factor tables ``batch + (A, C_v, L_v)``."""
        return [t.copy() if self._batched else t[0].copy() for t in self._tabs]

    def _out(self, arr: NDArray[Any]) -> NDArray[Any]:
        return arr if self._batched else arr[0]

    # -------------------------------------------------------------- operator
    def expectation(self, values: FloatArray) -> FloatArray:
        """``E[X(s') | s, a]`` by contracting one next-state variable at a time.

        Every contraction sums a contiguous last axis (no BLAS), so each model's result is
        bit-identical whatever the batch it is computed in.
        """
        st = self._st
        b = self._tabs[0].shape[0]
        x = np.asarray(values, dtype=np.float64)
        if x.shape != (*self.batch_shape, self.n_states):
            raise ValidationError(
                "values", f"must have shape {(*self.batch_shape, self.n_states)}, got {x.shape}"
            )
        nv = st.n_variables
        lv = st.levels
        # axes: batch, action, current c_0..c_{V-1}, next n_0..n_{V-1}
        y = x.reshape(b, 1, *([1] * nv), *lv)
        for v in reversed(range(nv)):
            cur = [lv[p] if p in st.parents[v] else 1 for p in range(nv)]
            nxt = [1] * nv
            nxt[v] = lv[v]
            f = self._tabs[v].reshape(b, self._A, *cur, *nxt)
            prod = y * f
            axis = 2 + nv + v
            summed = np.ascontiguousarray(np.moveaxis(prod, axis, -1)).sum(axis=-1)
            y = np.expand_dims(summed, axis)
        full = np.broadcast_to(y.reshape(b, self._A, *y.shape[2 : 2 + nv]), (b, self._A, *lv))
        out = np.ascontiguousarray(np.swapaxes(full.reshape(b, self._A, self.n_states), 1, 2))
        return np.asarray(self._out(out), dtype=np.float64)

    def factor_entropies(self) -> list[FloatArray]:
        """Entropy in bits of every factor row, per variable ``(B, A, C_v)``."""
        return [entropy_bits(t, axis=-1) for t in self._tabs]

    def _entropy(self) -> FloatArray:
        st = self._st
        h = np.zeros((self._tabs[0].shape[0], self._A, self.n_states))
        for v, hv in enumerate(self.factor_entropies()):
            h += hv[:, :, st.config_of[v]]
        return np.ascontiguousarray(np.swapaxes(h, 1, 2))

    def entropy(self) -> FloatArray:
        """Row entropies in bits, ``batch + (S, A)``: the sum of the factor entropies."""
        return np.asarray(self._out(self._entropy()), dtype=np.float64)

    def _rows(self, pi: IntArray) -> FloatArray:
        """Flat rows ``P(. | s, pi[b, s])`` as ``(B, S, S)`` (outer products of the factors)."""
        st = self._st
        b, s = pi.shape
        out: FloatArray | None = None
        for v in range(st.n_variables):
            tab = self._tabs[v]
            rows = tab[np.arange(b)[:, None], pi, st.config_of[v][None, :], :]  # (B, S, L_v)
            out = (
                rows if out is None else (out[..., :, None] * rows[..., None, :]).reshape(b, s, -1)
            )
        assert out is not None
        return np.asarray(out, dtype=np.float64)

    def policy_matrix(self, policy: IntArray) -> FloatArray:
        """``P_pi[s, s'] = P(s' | s, pi(s))``, ``batch + (S, S)``."""
        b = self._tabs[0].shape[0]
        pi = np.asarray(policy, dtype=np.int64).reshape(b, self.n_states)
        if pi.size and (pi.min() < 0 or pi.max() >= self._A):
            raise ValidationError("policy", f"actions must be in 0..{self._A - 1}")
        return np.asarray(self._out(self._rows(pi)), dtype=np.float64)

    def predict(self, belief: FloatArray, action: IntArray) -> FloatArray:
        """``sum_s b(s) P(s' | s, a)``, ``batch + (S,)``."""
        b = self._tabs[0].shape[0]
        bel = np.asarray(belief, dtype=np.float64).reshape(b, self.n_states)
        act = np.asarray(action, dtype=np.int64).reshape(b)
        if act.min() < 0 or act.max() >= self._A:
            raise ValidationError("action", f"must be in 0..{self._A - 1}")
        rows = self._rows(np.broadcast_to(act[:, None], (b, self.n_states)).copy())
        return np.asarray(self._out((bel[:, :, None] * rows).sum(axis=1)), dtype=np.float64)

    def dense(self) -> FloatArray:
        """The flat tensor ``T[..., a, s, s']`` (``A * S**2`` numbers: for checks only)."""
        b = self._tabs[0].shape[0]
        out = np.stack(
            [self._rows(np.full((b, self.n_states), a, dtype=np.int64)) for a in range(self._A)],
            axis=1,
        )
        return np.asarray(self._out(out), dtype=np.float64)

    def subset(self, trials: IntArray) -> FactoredTransitions:
        """The models ``trials`` of a batch."""
        if not self._batched:
            raise ValidationError("trials", "subset needs a batch of models")
        idx = np.asarray(trials, dtype=np.int64).reshape(-1)
        return FactoredTransitions._trusted(self._st, [t[idx] for t in self._tabs], True)


class FactoredCounts(FactoredTransitions):
    """A factored model learned from samples, one Dirichlet count table per variable.

    ``F_v[a, c, l] = (prior + N_v[a, c, l]) / (L_v * prior + sum_l' N_v[a, c, l'])`` where
    ``N_v[a, c, l]`` counts samples with action ``a``, parent configuration ``c`` and next
    level ``l`` of variable ``v``. With every variable depending on itself only this is
    ``A * sum_v L_v**2`` cells.

    Parameters
    ----------
    space
        The factored state space.
    n_actions
        Number of actions.
    parents
        Parent variable indices per variable (``None``: itself only).
    prior
        Pseudo-count per factor cell.
    batch
        ``None`` for one learner, ``B`` for a batch.
    forgetting, forgetting_mode, window
        As :class:`~apomdp.learning.learners.Learning` (applied to the factor rows).
    effects
        ``None`` (default): every action may change every variable. Else, for every action,
        the variables it may change (as :attr:`~apomdp.scenarios.Scenario.effects`):
        the rows ``F_v[a, c, .]`` of a variable ``a`` does not change are known to keep ``v``'s
        level (all mass on it, whatever the counts), so they need no learning: their entropy
        and information gain are 0 and their :meth:`visits` infinite, and posterior samples
        keep them. Every variable some action keeps must be among its own parents.
    """

    def __init__(
        self,
        space: StateSpace,
        n_actions: int,
        parents: Sequence[Sequence[int]] | None = None,
        prior: float = DEFAULT_PRIOR,
        batch: int | None = None,
        forgetting: float = 1.0,
        forgetting_mode: ForgettingMode | str = ForgettingMode.PAIR,
        window: int | None = None,
        effects: Sequence[Sequence[int]] | None = None,
    ) -> None:
        if n_actions < 1:
            raise ValidationError("n_actions", f"must be >= 1, got {n_actions}")
        if not (np.isfinite(prior) and prior > 0):
            raise ValidationError("prior", f"must be a finite number > 0, got {prior!r}")
        if batch is not None and batch < 1:
            raise ValidationError("batch", f"must be >= 1, got {batch}")
        if not (np.isfinite(forgetting) and 0.0 < forgetting <= 1.0):
            raise ValidationError("forgetting", f"must be in (0, 1], got {forgetting!r}")
        if window is not None and window < 1:
            raise ValidationError("window", f"must be an integer >= 1, got {window!r}")
        self._st = _Structure(space, check_parents(space, parents))
        self._effects = (
            None
            if effects is None
            else _check_effects(space, int(n_actions), self._st.parents, effects)
        )
        self._kept = None if self._effects is None else _kept_rows(self._st, self._effects)
        self._batched = batch is not None
        self._B = int(batch) if batch is not None else 1
        self._A = int(n_actions)
        self._prior = float(prior)
        self.decay = float(forgetting)
        self.mode = ForgettingMode.parse(forgetting_mode)
        self.window = window
        self._counts = [
            np.zeros((self._B, self._A, c, lv))
            for c, lv in zip(self._st.n_configs, space.levels, strict=True)
        ]
        self._samples = np.zeros(self._B)
        self._step = np.zeros(self._B, dtype=np.int64)
        self._hist: list[tuple[IntArray, IntArray, IntArray, IntArray, FloatArray, IntArray]] = []
        self._tabs_cache: list[FloatArray] | None = None

    # FactoredTransitions reads self._tabs: derive it lazily from the counts.
    @property
    def _tabs(self) -> list[FloatArray]:
        if self._tabs_cache is None:
            c = self._prior
            self._tabs_cache = self._pin(
                [
                    (n + c) / (n.sum(axis=-1, keepdims=True) + n.shape[-1] * c)
                    for n in self._evidence()
                ]
            )
        return self._tabs_cache

    @_tabs.setter
    def _tabs(self, value: list[FloatArray]) -> None:  # pragma: no cover - never assigned
        raise AttributeError("the tables of a FactoredCounts are derived from its counts")

    def _evidence(self) -> list[FloatArray]:
        """What the factor rows' Dirichlets count above the uniform pseudo-count: the samples
        (a :class:`~apomdp.priors.factored.FactoredPriorCounts` adds its prior)."""
        return self._counts

    def _pin(self, tabs: list[FloatArray]) -> list[FloatArray]:
        """``tabs`` with the rows known from the effects set to "keeps its level" (in place)."""
        for v, kept in enumerate(self._kept or ()):
            if kept is not None:
                mask, rows = kept
                tabs[v][:, mask] = rows[np.nonzero(mask)[1]]
        return tabs

    @property
    def effects(self) -> tuple[tuple[int, ...], ...] | None:
        """The variables each action may change (``None``: every variable)."""
        return self._effects

    @property
    def prior(self) -> float:
        """Pseudo-count per factor cell."""
        return self._prior

    @property
    def n_samples(self) -> FloatArray | float:
        """Total count recorded (per learner for a batch)."""
        return self._samples.copy() if self._batched else float(self._samples[0])

    @property
    def n_cells(self) -> int:
        """Number of factor cells per learner (``sum_v A * C_v * L_v``)."""
        return int(sum(n[0].size for n in self._counts))

    def factor_counts(self) -> list[FloatArray]:
        """The count tables ``N_v``, ``batch + (A, C_v, L_v)``."""
        return [n.copy() if self._batched else n[0].copy() for n in self._counts]

    # --------------------------------------------------------------- learning
    def record(
        self,
        state: ArrayLike,
        action: ArrayLike,
        next_state: ArrayLike,
        weight: ArrayLike = 1.0,
        trial: ArrayLike | None = None,
    ) -> None:
        """Integrate samples ``(s, a, s')`` into every variable's factor (see
        :meth:`~apomdp.learning.counts.TransitionCounts.record` for the arguments)."""
        b, s, a, s2, w = check_samples(
            state, action, next_state, weight, trial, self._B, self._batched, self.n_states, self._A
        )
        if b.size == 0:
            return
        trials = np.unique(b)
        if self.decay != 1.0:
            for v, n in enumerate(self._counts):
                if self.mode is ForgettingMode.PAIR:
                    cfg = self._st.config_of[v][s]
                    rows = np.unique((b * self._A + a) * n.shape[2] + cfg)
                    n.reshape(-1, n.shape[-1])[rows] *= self.decay
                else:
                    n[trials] *= self.decay
            self._samples[trials] *= self.decay
        if self.window is not None:
            self._step[trials] += 1
            kept = []
            for h in self._hist:
                hb, hs, ha, hs2, hw, hstep = h
                expired = hstep <= self._step[hb] - self.window
                if np.any(expired):
                    self._add(hb[expired], hs[expired], ha[expired], hs2[expired], -hw[expired])
                if not np.all(expired):
                    keep_h = ~expired
                    kept.append(
                        (hb[keep_h], hs[keep_h], ha[keep_h], hs2[keep_h], hw[keep_h], hstep[keep_h])
                    )
            kept.append((b, s, a, s2, np.array(w), self._step[b]))
            self._hist = kept
        self._add(b, s, a, s2, w)

    def _add(self, b: IntArray, s: IntArray, a: IntArray, s2: IntArray, w: FloatArray) -> None:
        nxt = self._st.grid[s2]
        for v, n in enumerate(self._counts):
            np.add.at(n, (b, a, self._st.config_of[v][s], nxt[:, v]), w)
            if np.any(w < 0):
                np.maximum(n, 0.0, out=n)
        np.add.at(self._samples, b, w)
        self._tabs_cache = None

    # ------------------------------------------------------------ inspection
    def mean_entropy(self) -> FloatArray | float:
        """Mean row entropy ``H(T)`` over all ``(s, a)`` (Eq. 16)."""
        h = self._entropy().reshape(self._B, -1).mean(axis=1)
        return h if self._batched else float(h[0])

    def visits(self) -> FloatArray:
        """``n(s, a)``: the smallest sample count among the factor rows that predict ``(s, a)``
        (rows known from the effects count as infinitely visited)."""
        st = self._st
        out = np.full((self._B, self._A, self.n_states), np.inf)
        for v, n in enumerate(self._counts):
            rows = n.sum(axis=-1)
            kept = self._kept[v] if self._kept is not None else None
            if kept is not None:
                rows[:, kept[0]] = np.inf
            out = np.minimum(out, rows[:, :, st.config_of[v]])
        return np.asarray(self._out(np.ascontiguousarray(np.swapaxes(out, 1, 2))))

    def information_gain(self) -> FloatArray:
        """Expected information gain (bits) of one more sample of ``(s, a)``: the sum over
        variables of the gains of their factor rows (the factors' posteriors are independent).
        """
        st = self._st
        out = np.zeros((self._B, self._A, self.n_states))
        for v, n in enumerate(self._evidence()):
            gain = dirichlet_information_gain(n + self._prior)
            kept = self._kept[v] if self._kept is not None else None
            if kept is not None:
                gain[:, kept[0]] = 0.0
            out += gain[:, :, st.config_of[v]]
        return np.asarray(self._out(np.ascontiguousarray(np.swapaxes(out, 1, 2))))

    def posterior_sample(
        self, pseudo_count: float, generators: Sequence[np.random.Generator]
    ) -> FactoredTransitions:
        """Factor tables drawn from ``Dir(pseudo_count + N_v[a, c, .])`` (one generator per
        learner; variables in order)."""
        if len(generators) != self._B:
            raise ValidationError(
                "generators", f"need one per learner ({self._B}), got {len(generators)}"
            )
        evidence = self._evidence()
        tabs: list[FloatArray] = [np.empty_like(n) for n in evidence]
        for b, g in enumerate(generators):
            for v, n in enumerate(evidence):
                tabs[v][b] = sample_dirichlet_rows(n[b : b + 1], pseudo_count, [g], 1)[0]
        return FactoredTransitions._trusted(self._st, self._pin(tabs), self._batched)

    # ------------------------------------------------------------------ misc
    def copy(self) -> FactoredCounts:
        """An independent snapshot of the learning state."""
        new = type(self).__new__(type(self))
        new.__dict__.update(self.__dict__)
        new._counts = [n.copy() for n in self._counts]
        new._samples = self._samples.copy()
        new._step = self._step.copy()
        new._hist = list(self._hist)
        new._tabs_cache = None
        self._copy_extra(new)
        return new

    def _copy_extra(self, new: FactoredCounts) -> None:
        """Hook: subclasses copy their own mutable state into ``new``."""

    def subset(self, trials: IntArray) -> FactoredTransitions:
        """The current models of ``trials`` (as fixed tables)."""
        idx = np.asarray(trials, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= self._B):
            raise ValidationError("trials", f"must be in 0..{self._B - 1}")
        return FactoredTransitions._trusted(self._st, [t[idx] for t in self._tabs], True)
