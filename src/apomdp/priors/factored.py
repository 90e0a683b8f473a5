"""Factored counts planned with a population prior: per-factor pseudo-counts from other users.

The factored learner (:class:`~apomdp.learning.factored.FactoredCounts`) learns one table per state
variable, ``F_v[a, c, l] = P(v' = l | a, parents_v(s) = c)``. Its population prior lives on the
same factor cells: earlier users' factor counts ``N_v[u, a, c, l]`` are tiny next to flat
counts (the full scenario: 360 cells against 472,392), so types are found and told apart from
few samples.

:class:`FactorLayout` lays every variable's factor cells end to end (variable, then action,
configuration, level) and counts users' trajectories in that order; :class:`FactoredPriorCounts`
plans with ``(c + B_v + N_v) / (L_v c + sum_l (B_v + N_v))``; :class:`FactoredMixtureCounts`
mixes one ``B_v`` per type with the user's posterior over types, updated after every sample
(each factor row of the user integrated over the type's Dirichlet, exactly, in log space).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.learning.counts import DEFAULT_PRIOR
from apomdp.learning.factored import FactoredCounts, _Structure, check_parents
from apomdp.priors.prior_counts import TypedLearner, TypePosterior
from apomdp.problem.spaces import StateSpace

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class FactorLayout:
    """Where every factor cell ``(v, a, c, l)`` sits in one flat vector.

    Parameters
    ----------
    space
        The factored state space.
    n_actions
        ``A``.
    parents
        Parent variable indices per variable (``None``: itself only).
    effects
        The variables each action may change, for a learner that assumes them (``None``:
        nothing assumed); passed on to the learners.
    """

    def __init__(
        self,
        space: StateSpace,
        n_actions: int,
        parents: Sequence[Sequence[int]] | None = None,
        effects: tuple[tuple[int, ...], ...] | None = None,
    ) -> None:
        self.structure = _Structure(space, check_parents(space, parents))
        self.n_actions = int(n_actions)
        self.effects = effects
        self.shapes = [
            (self.n_actions, c, lv)
            for c, lv in zip(self.structure.n_configs, space.levels, strict=True)
        ]
        sizes = [int(np.prod(sh)) for sh in self.shapes]
        self.offsets = [int(x) for x in np.concatenate(([0], np.cumsum(sizes)[:-1]))]
        self.n_cells = int(sum(sizes))
        self.max_levels = int(max(space.levels))
        self.n_rows = int(sum(a * c for a, c, _ in self.shapes))

    @property
    def space(self) -> StateSpace:
        """The state space."""
        return self.structure.space

    @property
    def parents(self) -> tuple[tuple[int, ...], ...]:
        """Parent variable indices per variable."""
        return self.structure.parents

    def split(self, flat: FloatArray) -> list[FloatArray]:
        """``(..., n_cells)`` -> one ``(..., A, C_v, L_v)`` array per variable (views)."""
        lead = flat.shape[:-1]
        return [
            flat[..., o : o + int(np.prod(sh))].reshape(*lead, *sh)
            for o, sh in zip(self.offsets, self.shapes, strict=True)
        ]

    def user_counts(self, states: ArrayLike, actions: ArrayLike) -> FloatArray:
        """Every user's factor counts ``(U, n_cells)`` from its trajectory (``states``
        ``(U, n + 1)``, ``actions`` ``(U, n)``)."""
        st = np.asarray(states, dtype=np.int64)
        ac = np.asarray(actions, dtype=np.int64)
        if st.ndim != 2 or ac.ndim != 2 or st.shape != (ac.shape[0], ac.shape[1] + 1):
            raise ValidationError(
                "states", f"must have shape (U, n + 1) for actions (U, n), got {st.shape}"
            )
        n_users = st.shape[0]
        u = np.repeat(np.arange(n_users, dtype=np.int64), ac.shape[1])
        s, a, s2 = st[:, :-1].reshape(-1), ac.reshape(-1), st[:, 1:].reshape(-1)
        nxt = self.structure.grid[s2]
        out = np.zeros((n_users, self.n_cells))
        for v, (o, (_, c, lv)) in enumerate(zip(self.offsets, self.shapes, strict=True)):
            cell = o + (a * c + self.structure.config_of[v][s]) * lv + nxt[:, v]
            np.add.at(out, (u, cell), 1.0)
        return out

    def as_square(self, flat: FloatArray) -> FloatArray:
        """``(..., n_cells)`` as rows of ``L = max_levels`` columns, padded with empty columns and
        rows into the ``(..., R', L, L)`` shape the population fits read (rows ``(v, a, c)`` in
        order; :meth:`from_square` undoes it)."""
        lead = flat.shape[:-1]
        n_l = self.max_levels
        r_pad = -(-self.n_rows // n_l) * n_l
        out = np.zeros((*lead, r_pad, n_l))
        r = 0
        for part, (a, c, lv) in zip(self.split(flat), self.shapes, strict=True):
            out[..., r : r + a * c, :lv] = part.reshape(*lead, a * c, lv)
            r += a * c
        return out.reshape(*lead, r_pad // n_l, n_l, n_l)

    def from_square(self, square: FloatArray) -> FloatArray:
        """The factor cells ``(..., n_cells)`` of a :meth:`as_square` tensor."""
        lead = square.shape[:-3]
        rows = square.reshape(*lead, -1, self.max_levels)
        parts = []
        r = 0
        for a, c, lv in self.shapes:
            parts.append(rows[..., r : r + a * c, :lv].reshape(*lead, -1))
            r += a * c
        return np.concatenate(parts, axis=-1)


class FactoredPriorCounts(FactoredCounts):
    """Factored counts whose factor cells start at ``c + B_v[a, c, l]`` (a population prior).

    Parameters
    ----------
    layout
        The factor layout (space, actions, parents).
    base
        Extra pseudo-counts ``B`` of every factor cell in layout order, ``(n_cells,)`` for
        every learner or ``(batch, n_cells)`` per learner (``>= 0``).
    prior
        Uniform pseudo-count ``c`` of every factor cell.
    batch
        ``None`` or the number of learners.
    """

    def __init__(
        self,
        layout: FactorLayout,
        base: ArrayLike,
        prior: float = DEFAULT_PRIOR,
        batch: int | None = None,
    ) -> None:
        super().__init__(
            layout.space, layout.n_actions, layout.parents, prior, batch, effects=layout.effects
        )
        self._layout = layout
        self._set_base(base)

    def _set_base(self, base: ArrayLike) -> None:
        b = np.asarray(base, dtype=np.float64)
        n_b = self._B
        if b.shape == (self._layout.n_cells,):
            b = np.broadcast_to(b, (n_b, b.size))
        elif b.shape != (n_b, self._layout.n_cells):
            n_c = self._layout.n_cells
            raise ValidationError("base", f"must have shape ({n_c},) or {(n_b, n_c)}")
        if not np.all(np.isfinite(b)) or np.any(b < 0):
            raise ValidationError("base", "must be finite and >= 0")
        self._base = self._layout.split(b)
        self._tabs_cache = None

    def _evidence(self) -> list[FloatArray]:
        return [n + b for n, b in zip(self._counts, self._base, strict=True)]


class FactoredMixtureCounts(TypedLearner, FactoredPriorCounts):
    """Factored counts planned with a mixture of user types, the posterior updated per sample.

    Parameters
    ----------
    layout
        The factor layout.
    type_base
        ``B_k`` of every factor cell per type, ``(K, n_cells)`` (``>= 0``).
    alpha
        Each type's Dirichlet pseudo-counts of every factor cell, ``(K, n_cells)`` (``> 0``),
        used for the type posterior.
    weights
        Mixing weights ``(K,)`` (``>= 0``, sum 1).
    prior
        Uniform pseudo-count ``c``.
    batch
        ``None`` or the number of learners.
    """

    def __init__(
        self,
        layout: FactorLayout,
        type_base: ArrayLike,
        alpha: ArrayLike,
        weights: ArrayLike,
        prior: float = DEFAULT_PRIOR,
        batch: int | None = None,
    ) -> None:
        tb = np.asarray(type_base, dtype=np.float64)
        al = np.asarray(alpha, dtype=np.float64)
        if tb.ndim != 2 or tb.shape[1] != layout.n_cells:
            raise ValidationError(
                "type_base", f"must have shape (K, {layout.n_cells}), got {tb.shape}"
            )
        if al.shape != tb.shape or not np.all(np.isfinite(al)) or np.any(al <= 0):
            raise ValidationError("alpha", f"must be {tb.shape} concentrations > 0")
        if np.asarray(weights).shape != (tb.shape[0],):
            raise ValidationError("weights", f"must be {tb.shape[0]} weights")
        self._types = TypePosterior(weights, 1 if batch is None else batch)
        self._type_base = tb
        self._alpha = layout.split(al)  # per variable (K, A, C_v, L_v)
        self._alpha_rows = [a.sum(axis=-1).reshape(a.shape[0], -1) for a in self._alpha]
        super().__init__(layout, self._types.mix(tb), prior, batch)

    def _add(self, b: IntArray, s: IntArray, a: IntArray, s2: IntArray, w: FloatArray) -> None:
        st = self._st
        nxt = st.grid[s2]
        for v, n in enumerate(self._counts):
            _, n_c, n_l = self._layout.shapes[v]
            cfg = st.config_of[v][s]
            cells = ((b * self._A + a) * n_c + cfg) * n_l + nxt[:, v]
            ucell, inv = np.unique(cells, return_inverse=True)
            uw = np.bincount(inv, weights=w, minlength=ucell.size)
            block = self._A * n_c * n_l
            alpha = self._alpha[v].reshape(self.n_types, -1)
            rows = ucell // n_l
            urow, rinv = np.unique(rows, return_inverse=True)
            rw = np.bincount(rinv, weights=uw, minlength=urow.size)
            n0 = n.reshape(-1, n_l)[urow].sum(axis=1)
            a_rows = self._alpha_rows[v]
            self._types.add(
                (ucell // block, n.reshape(-1)[ucell], uw, alpha[:, ucell % block]),
                (urow // (self._A * n_c), n0, rw, a_rows[:, urow % (self._A * n_c)]),
            )
        super()._add(b, s, a, s2, w)
        self._set_base(self._types.mix(self._type_base))

    def _copy_extra(self, new: FactoredCounts) -> None:
        assert isinstance(new, FactoredMixtureCounts)
        new._types = self._types.copy()
