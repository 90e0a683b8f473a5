"""Generative POMDP models: ``(s, a) -> (s', o, r)`` by sampling, for online planners.

An online planner such as POMCP never needs the whole of ``T`` or ``Z``: it draws successor
states, observations and rewards. :class:`GenerativeModel` is the protocol a user's own Python
class implements (any state and observation dynamics, states and observations as ints).
:class:`TabularGenerative` is an explicit finite model stored sparse, in compressed rows that
compiled kernels sample from directly:

- transitions: for row ``a * S + s``, the entries ``t_indptr[row]:t_indptr[row + 1]`` of
  ``t_states`` (the successors ``s'`` with ``T[a, s, s'] > 0``, increasing), ``t_probs`` and
  ``t_cumulative`` (running sums, the last of a row exactly 1);
- observations: for row ``a * S + s'``, the same with ``z_indptr``, ``z_obs``, ``z_probs``,
  ``z_cumulative`` for ``Z[a, s', o] > 0``;
- ``rewards[s, a]``, and the initial belief ``b0``.

Memory is ``O(nnz(T) + nnz(Z) + S A)``: a model built from sparse matrices or triples
(:meth:`TabularGenerative.from_sparse`, :meth:`TabularGenerative.from_triples`) never holds an
``S x S`` array.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.problem.model import TabularPOMDP, checked_discount_and_start
from apomdp.problem.sparse_model import SparsePOMDP
from apomdp.problem.transitions import ROW_SUM_TOLERANCE

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@runtime_checkable
class GenerativeModel(Protocol):
    """A POMDP that can be sampled: what an online planner needs of a user's own model.

    States and observations are ints (``0 <= o < n_observations``); the model's dynamics are
    arbitrary Python. Implementations draw every random number from the ``rng`` passed in, so
    that a planner seeded once reproduces its decisions.
    """

    @property
    def n_actions(self) -> int:
        """Number of actions ``A`` (actions are ``0 .. A-1``)."""
        ...

    @property
    def n_observations(self) -> int:
        """Number of observations ``O`` (observations are ``0 .. O-1``)."""
        ...

    @property
    def discount(self) -> float:
        """``gamma`` in ``[0, 1]``."""
        ...

    def sample_initial(self, rng: np.random.Generator) -> int:
        """A state drawn from the initial belief ``b0``."""
        ...

    def step(self, state: int, action: int, rng: np.random.Generator) -> tuple[int, int, float]:
        """Draw ``s' ~ T(. | s, a)`` and ``o ~ Z(. | s', a)``; return ``(s', o, r)``."""
        ...


def _compress(
    rows: IntArray, cols: IntArray, vals: FloatArray, n_rows: int, n_cols: int, field: str
) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    """Triples -> compressed stochastic rows ``(indptr, cols, probs, cumulative)``.

    Duplicate ``(row, col)`` entries are summed, zeros dropped; every row must sum to one
    within :data:`~apomdp.problem.transitions.ROW_SUM_TOLERANCE` and is then rescaled to sum
    to one exactly.
    """
    if rows.shape != cols.shape or rows.shape != vals.shape or rows.ndim != 1:
        raise ValidationError(field, "triples must be three 1-d arrays of one length")
    if not np.all(np.isfinite(vals)):
        raise ValidationError(field, "contains NaN or infinite entries")
    if np.any(vals < 0):
        raise ValidationError(field, "contains negative probabilities")
    keep = vals > 0
    rows, cols, vals = rows[keep], cols[keep], vals[keep]
    order = np.lexsort((cols, rows))
    rows, cols, vals = rows[order], cols[order], vals[order]
    if rows.size:
        first = np.ones(rows.size, dtype=bool)
        first[1:] = (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])
        starts = np.flatnonzero(first)
        vals = np.add.reduceat(vals, starts)
        rows, cols = rows[starts], cols[starts]
    counts = np.bincount(rows, minlength=n_rows)
    indptr = np.zeros(n_rows + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    sums = np.bincount(rows, weights=vals, minlength=n_rows)
    bad = np.flatnonzero(np.abs(sums - 1.0) > ROW_SUM_TOLERANCE)
    if bad.size:
        r = int(bad[0])
        raise ValidationError(
            field,
            f"row {r} (action {r // n_cols}, state {r % n_cols}) sums to {float(sums[r]):.9g},"
            f" expected 1 (within {ROW_SUM_TOLERANCE:g})",
        )
    probs = vals / sums[rows]
    cumulative = np.cumsum(probs)
    # running sums restart at each row; the last entry of a row is exactly 1
    offsets = np.repeat(np.concatenate(([0.0], cumulative[indptr[1:-1] - 1])), counts)
    cumulative = cumulative - offsets
    cumulative[indptr[1:] - 1] = 1.0
    return indptr, cols.astype(np.int64), probs, np.minimum(cumulative, 1.0)


def _triples(
    items: Sequence[Any] | tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike],
    n_actions: int,
    n_states: int,
    n_cols: int,
    field: str,
    per_action: bool,
) -> tuple[IntArray, IntArray, FloatArray]:
    """``(a, s, col, p)`` arrays or one sparse matrix per action -> (row, col, p) triples."""
    if per_action:
        if len(items) != n_actions:
            raise ValidationError(
                field, f"needs one matrix per action ({n_actions}), got {len(items)}"
            )
        row_parts: list[IntArray] = []
        col_parts: list[IntArray] = []
        val_parts: list[FloatArray] = []
        for a, m in enumerate(items):
            if not hasattr(m, "tocoo"):
                raise ValidationError(
                    f"{field}[{a}]", "must be a scipy.sparse matrix (has .tocoo())"
                )
            coo = m.tocoo()
            if tuple(coo.shape) != (n_states, n_cols):
                raise ValidationError(
                    f"{field}[{a}]", f"must have shape {(n_states, n_cols)}, got {tuple(coo.shape)}"
                )
            row_parts.append(a * n_states + np.asarray(coo.row, dtype=np.int64))
            col_parts.append(np.asarray(coo.col, dtype=np.int64))
            val_parts.append(np.asarray(coo.data, dtype=np.float64))
        return np.concatenate(row_parts), np.concatenate(col_parts), np.concatenate(val_parts)
    if len(items) != 4:
        raise ValidationError(field, "must be four arrays (action, state, column, probability)")
    acts, states, col, p = (np.asarray(x) for x in items)
    if not (acts.shape == states.shape == col.shape == p.shape) or acts.ndim != 1:
        raise ValidationError(field, "triples must be four 1-d arrays of one length")
    for name, arr, n in (
        ("action", acts, n_actions), ("state", states, n_states), ("column", col, n_cols)
    ):  # fmt: skip
        if arr.size and (
            not np.issubdtype(arr.dtype, np.integer) or arr.min() < 0 or arr.max() >= n
        ):
            raise ValidationError(f"{field}.{name}", f"must be integers in 0..{n - 1}")
    rows = acts.astype(np.int64) * n_states + states.astype(np.int64)
    return rows, col.astype(np.int64), p.astype(np.float64)


def _read_only(*arrays: NDArray[Any]) -> None:
    for arr in arrays:
        arr.setflags(write=False)


@dataclass(frozen=True, eq=False)
class TabularGenerative:
    """A finite POMDP stored as sparse compressed rows, to be sampled (see the module).

    Build it with :meth:`from_model`, :meth:`from_sparse` or :meth:`from_triples`; the fields
    are the arrays the compiled planners read (read-only).

    Parameters
    ----------
    n_states, n_actions, n_observations
        ``S``, ``A``, ``O``.
    discount
        ``gamma`` in ``[0, 1]``.
    t_indptr, t_states, t_probs, t_cumulative
        ``T`` in compressed rows ``a * S + s`` (length ``A S + 1`` and ``nnz(T)``).
    z_indptr, z_obs, z_probs, z_cumulative
        ``Z`` in compressed rows ``a * S + s'``.
    rewards
        ``R[s, a]``, shape ``(S, A)``.
    initial_belief
        ``b0``, shape ``(S,)``.
    action_names, observation_names
        Optional labels.
    """

    n_states: int
    n_actions: int
    n_observations: int
    discount: float
    t_indptr: IntArray
    t_states: IntArray
    t_probs: FloatArray
    t_cumulative: FloatArray
    z_indptr: IntArray
    z_obs: IntArray
    z_probs: FloatArray
    z_cumulative: FloatArray
    rewards: FloatArray
    initial_belief: FloatArray
    action_names: tuple[str, ...] | None = None
    observation_names: tuple[str, ...] | None = None

    # ---------------------------------------------------------------------------- builders

    @classmethod
    def from_triples(
        cls,
        n_states: int,
        n_observations: int,
        transitions: tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike],
        observations: tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike],
        rewards: ArrayLike,
        discount: float,
        initial_belief: ArrayLike | None = None,
        action_names: Sequence[str] | None = None,
        observation_names: Sequence[str] | None = None,
    ) -> TabularGenerative:
        """Build from coordinate triples, never forming a dense ``S x S`` array.

        Parameters
        ----------
        n_states, n_observations
            ``S`` and ``O``; ``A`` is the number of columns of ``rewards``.
        transitions
            ``(a, s, s', p)``: four 1-d arrays, ``T[a, s, s'] = p``; duplicates are summed.
        observations
            ``(a, s', o, p)``: ``Z[a, s', o] = p``.
        rewards
            ``R[s, a]``, shape ``(S, A)``.
        discount
            ``gamma`` in ``[0, 1]``.
        initial_belief
            ``b0`` (``(S,)``); uniform if omitted.
        action_names, observation_names
            Optional labels.

        Raises
        ------
        ValidationError
            If an index is out of range, a probability negative or not finite, or a row of
            ``T`` or ``Z`` does not sum to one (the field and row are named).
        """
        r = np.array(rewards, dtype=np.float64)
        if r.ndim != 2 or r.shape[0] != n_states or r.shape[1] < 1:
            raise ValidationError("R", f"must have shape (S, A) with S={n_states}, got {r.shape}")
        n_actions = int(r.shape[1])
        t = _triples(transitions, n_actions, n_states, n_states, "T", per_action=False)
        z = _triples(observations, n_actions, n_states, n_observations, "Z", per_action=False)
        return cls._build(n_states, n_observations, t, z, r, discount, initial_belief,
                          action_names, observation_names)  # fmt: skip

    @classmethod
    def from_sparse(
        cls,
        transitions: Sequence[Any],
        observations: Sequence[Any],
        rewards: ArrayLike,
        discount: float,
        initial_belief: ArrayLike | None = None,
        action_names: Sequence[str] | None = None,
        observation_names: Sequence[str] | None = None,
    ) -> TabularGenerative:
        """Build from one sparse matrix per action (anything with ``.tocoo()``, e.g. scipy).

        Parameters
        ----------
        transitions
            ``A`` matrices of shape ``(S, S)``: ``transitions[a][s, s'] = T[a, s, s']``.
        observations
            ``A`` matrices of shape ``(S, O)``: ``observations[a][s', o] = Z[a, s', o]``.
        rewards, discount, initial_belief, action_names, observation_names
            As for :meth:`from_triples`.

        Raises
        ------
        ValidationError
            As :meth:`from_triples`, or if a matrix has the wrong shape.
        """
        r = np.array(rewards, dtype=np.float64)
        if r.ndim != 2 or r.shape[1] < 1:
            raise ValidationError("R", f"must have shape (S, A), got {r.shape}")
        n_states, n_actions = int(r.shape[0]), int(r.shape[1])
        if len(observations) != n_actions or not hasattr(observations[0], "tocoo"):
            raise ValidationError("Z", f"needs one sparse (S, O) matrix per action ({n_actions})")
        n_obs = int(observations[0].shape[1])
        t = _triples(transitions, n_actions, n_states, n_states, "T", per_action=True)
        z = _triples(observations, n_actions, n_states, n_obs, "Z", per_action=True)
        return cls._build(n_states, n_obs, t, z, r, discount, initial_belief,
                          action_names, observation_names)  # fmt: skip

    @classmethod
    def from_model(cls, model: TabularPOMDP | SparsePOMDP) -> TabularGenerative:
        """The generative form of a :class:`~apomdp.problem.model.TabularPOMDP` or of a
        :class:`~apomdp.problem.sparse_model.SparsePOMDP` (its CSR rows as they are: no
        ``S x S`` array)."""
        n_a, n_s, n_o = model.n_actions, model.n_states, model.n_observations
        if isinstance(model, TabularPOMDP):
            a, s, s2 = np.nonzero(model.transitions)
            t = (a * n_s + s, s2, model.transitions[a, s, s2])
        else:
            rows = np.repeat(np.arange(n_a * n_s), np.diff(model.t_ptr))
            t = (rows, model.t_idx, model.t_val)
        za, zs, zo = np.nonzero(model.Z)
        return cls._build(
            n_s,
            n_o,
            t,
            (za * n_s + zs, zo, model.Z[za, zs, zo]),
            np.array(model.rewards, dtype=np.float64).reshape(n_s, n_a),
            model.discount,
            model.b0,
            model.action_names,
            model.observation_names,
        )

    @classmethod
    def _build(
        cls,
        n_states: int,
        n_obs: int,
        t: tuple[IntArray, IntArray, FloatArray],
        z: tuple[IntArray, IntArray, FloatArray],
        r: FloatArray,
        discount: float,
        initial_belief: ArrayLike | None,
        action_names: Sequence[str] | None,
        observation_names: Sequence[str] | None,
    ) -> TabularGenerative:
        if n_states < 1 or n_obs < 1:
            raise ValidationError("n_states", f"S and O must be >= 1, got {n_states}, {n_obs}")
        n_actions = int(r.shape[1])
        if not np.all(np.isfinite(r)):
            raise ValidationError("R", "contains NaN or infinite entries")
        gamma, b0 = checked_discount_and_start(discount, initial_belief, n_states)
        b0 = b0 / b0.sum()
        n_rows = n_actions * n_states
        tp = _compress(*t, n_rows, n_states, "T")
        zp = _compress(*z, n_rows, n_states, "Z")
        if zp[1].size and zp[1].max() >= n_obs:
            raise ValidationError("Z", f"observation index must be in 0..{n_obs - 1}")
        if tp[1].size and tp[1].max() >= n_states:
            raise ValidationError("T", f"next state must be in 0..{n_states - 1}")
        _read_only(*tp, *zp, r, b0)
        names = None if action_names is None else tuple(str(x) for x in action_names)
        onames = None if observation_names is None else tuple(str(x) for x in observation_names)
        if names is not None and len(names) != n_actions:
            raise ValidationError("action_names", f"{len(names)} names for {n_actions} actions")
        if onames is not None and len(onames) != n_obs:
            raise ValidationError("observation_names", f"{len(onames)} names for {n_obs}")
        return cls(n_states, n_actions, n_obs, gamma, *tp, *zp, r, b0, names, onames)

    # ---------------------------------------------------------------------------- sampling

    def sample_initial(self, rng: np.random.Generator) -> int:
        """A state drawn from ``b0``."""
        return int(rng.choice(self.n_states, p=self.initial_belief))

    def sample_initial_many(self, n: int, rng: np.random.Generator) -> IntArray:
        """``n`` states drawn independently from ``b0``."""
        return np.asarray(rng.choice(self.n_states, size=n, p=self.initial_belief), np.int64)

    def step(self, state: int, action: int, rng: np.random.Generator) -> tuple[int, int, float]:
        """Draw ``s'`` and ``o`` from the compressed rows; return ``(s', o, R[s, a])``.

        The same inverse-CDF sampling as the compiled kernels (one uniform per row with
        more than one entry).
        """
        row = action * self.n_states + state
        lo, hi = int(self.t_indptr[row]), int(self.t_indptr[row + 1])
        k = (
            lo
            if hi - lo == 1
            else lo + int(np.searchsorted(self.t_cumulative[lo:hi], rng.random(), "right"))
        )
        s2 = int(self.t_states[min(k, hi - 1)])
        row = action * self.n_states + s2
        lo, hi = int(self.z_indptr[row]), int(self.z_indptr[row + 1])
        k = (
            lo
            if hi - lo == 1
            else lo + int(np.searchsorted(self.z_cumulative[lo:hi], rng.random(), "right"))
        )
        return s2, int(self.z_obs[min(k, hi - 1)]), float(self.rewards[state, action])

    # ---------------------------------------------------------------------------- beliefs

    def bayes_update(self, belief: ArrayLike, action: int, observation: int) -> FloatArray:
        """The exact posterior ``b'(s') ∝ Z[a, s', o] sum_s b(s) T[a, s, s']`` (unnormalised
        mass returned as is when it is zero everywhere: the observation is impossible).

        Costs ``O(nnz)`` of the rows of the belief's support, never ``S x S``.
        """
        b = np.asarray(belief, dtype=np.float64)
        n_s = self.n_states
        support = np.flatnonzero(b)
        rows = action * n_s + support
        starts, ends = self.t_indptr[rows], self.t_indptr[rows + 1]
        lengths = ends - starts
        idx = np.repeat(ends - lengths.cumsum(), lengths) + np.arange(lengths.sum())
        weights = np.repeat(b[support], lengths) * self.t_probs[idx]
        predicted = np.bincount(self.t_states[idx], weights=weights, minlength=n_s)
        reached = np.flatnonzero(predicted)
        zrows = action * n_s + reached
        zs, ze = self.z_indptr[zrows], self.z_indptr[zrows + 1]
        zl = ze - zs
        zidx = np.repeat(ze - zl.cumsum(), zl) + np.arange(zl.sum())
        owner = np.repeat(reached, zl)
        hit = self.z_obs[zidx] == observation
        likelihood = np.bincount(owner[hit], weights=self.z_probs[zidx][hit], minlength=n_s)
        post = predicted * likelihood
        total = post.sum()
        return np.asarray(post / total if total > 0 else post, dtype=np.float64)
