"""Transition learning from samples (paper Eq. 12-13): the flat count model.

Each sample ``(s, a, s')`` adds one to a count ``N[a, s, s']``. Every cell starts at a prior
pseudo-count (``1e-3`` in the original code), so

``P(s' | s, a) = (prior + N[a, s, s']) / (S * prior + sum_s'' N[a, s, s''])``.

The count tensor is stored the way it is used: dense per-row totals and entropies, and the
observed cells as a sorted sparse list. Expectations therefore cost ``O(S*A + observed cells)``
instead of ``O(A*S**2)``, and recording a sample updates the row's entropy in ``O(1)``.

A leading batch of independent learners (one per simulated user) is supported; all public
arrays then carry that leading axis.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.learning.dirichlet import sample_dirichlet_rows, xlog2x
from apomdp.learning.samples import check_samples
from apomdp.problem.transitions import DenseTransitions

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The original code's pseudo-count per cell.
DEFAULT_PRIOR = 1e-3


@dataclass(frozen=True)
class _Cells:
    """Observed cells: flat row into ``(B, S, A)``, flat column into ``(B, S)``, and parts."""

    rows: IntArray
    cols: IntArray
    trial: IntArray
    state: IntArray
    action: IntArray
    next_state: IntArray


def _inserted(arr: NDArray[Any], pos: int, value: float | int) -> NDArray[Any]:
    """``np.insert(arr, pos, value)`` of one value into a 1-D array, without its generality."""
    out = np.empty(arr.size + 1, dtype=arr.dtype)
    out[:pos] = arr[:pos]
    out[pos] = value
    out[pos + 1 :] = arr[pos:]
    return out


class TransitionCounts:
    """Learned transition model ``N[a, s, s']`` with a uniform prior pseudo-count.

    Parameters
    ----------
    n_states
        Number of states ``S``.
    n_actions
        Number of actions ``A``.
    prior
        Pseudo-count of every cell (``> 0``); the default is the original's ``1e-3``.
    batch
        ``None`` for one learner (arrays without batch axis) or ``B`` for ``B`` independent
        learners (arrays with a leading axis of length ``B``).

    Notes
    -----
    This object is deliberately mutable (it *is* the learning state); take a :meth:`copy` to
    freeze a snapshot, e.g. for a background re-plan.
    """

    _STATE_KEYS = frozenset(
        (
            *("_S", "_A", "_prior", "_batched", "_B", "_tot", "_xlogx", "_keys", "_counts"),
            *("_samples", "_visits", "_derived", "_h"),
        )
    )

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        prior: float = DEFAULT_PRIOR,
        batch: int | None = None,
    ) -> None:
        if n_states < 1:
            raise ValidationError("n_states", f"must be >= 1, got {n_states}")
        if n_actions < 1:
            raise ValidationError("n_actions", f"must be >= 1, got {n_actions}")
        if not (np.isfinite(prior) and prior > 0):
            raise ValidationError("prior", f"must be a finite number > 0, got {prior!r}")
        if batch is not None and batch < 1:
            raise ValidationError("batch", f"must be >= 1, got {batch}")
        self._S = int(n_states)
        self._A = int(n_actions)
        self._prior = float(prior)
        self._batched = batch is not None
        self._B = int(batch) if batch is not None else 1
        shape = (self._B, self._S, self._A)
        self._tot = np.full(shape, self._S * self._prior)
        self._xlogx = np.full(shape, self._S * float(xlog2x(np.array(self._prior))))
        self._keys: IntArray = np.zeros(0, dtype=np.int64)
        self._counts: FloatArray = np.zeros(0, dtype=np.float64)
        self._samples = np.zeros(self._B, dtype=np.float64)
        self._visits = np.zeros(shape)
        self._derived: _Cells | None = None
        self._h: FloatArray | None = None

    # ------------------------------------------------------------------ shape
    @property
    def n_states(self) -> int:
        """Number of states ``S``."""
        return self._S

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return self._A

    @property
    def prior(self) -> float:
        """Pseudo-count per cell."""
        return self._prior

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """``()`` for a single learner, ``(B,)`` for a batch."""
        return (self._B,) if self._batched else ()

    def _out(self, arr: NDArray[Any]) -> NDArray[Any]:
        return arr if self._batched else arr[0]

    def _inp(self, arr: ArrayLike, name: str, trailing: tuple[int, ...]) -> FloatArray:
        a = np.asarray(arr, dtype=np.float64)
        want = (*self.batch_shape, *trailing)
        if a.shape != want:
            raise ValidationError(name, f"must have shape {want}, got {a.shape}")
        return a.reshape(self._B, *trailing)

    # --------------------------------------------------------------- learning
    def record(
        self,
        state: ArrayLike,
        action: ArrayLike,
        next_state: ArrayLike,
        weight: ArrayLike = 1.0,
        trial: ArrayLike | None = None,
    ) -> None:
        """Integrate samples ``(s, a, s')`` (Eq. 12): ``N[a, s, s'] += weight``.

        Parameters
        ----------
        state, action, next_state
            Flat indices. For a single learner, scalars or 1-D arrays of samples; for a batch
            without ``trial``, one sample per learner (shape ``(B,)``).
        weight
            Count added per sample (``>= 0``; fractional weights give expected counts).
        trial
            For a batch: the learner of each sample (then any number of samples may be given,
            several per learner allowed).

        Raises
        ------
        ValidationError
            On an out-of-range index or a negative weight; nothing is recorded then.
        """
        one = None if trial is not None or self._batched else self._one_sample(
            state, action, next_state, weight
        )
        if one is not None:  # one sample of a single learner (a live session's step)
            if one[3] == 0.0:
                return
            b, s, a, s2 = (np.array([v], dtype=np.int64) for v in (0, *one[:3]))
            w = np.array([one[3]], dtype=np.float64)
            self._before_record(b, s, a)
            self._apply_one(*one)
            self._after_record(b, s, a, s2, w)
            return
        b, s, a, s2, w = check_samples(
            state, action, next_state, weight, trial, self._B, self._batched, self._S, self._A
        )
        if b.size == 0:
            return
        self._before_record(b, s, a)
        self._apply(b, s, a, s2, w)
        self._after_record(b, s, a, s2, w)

    def _one_sample(
        self, state: ArrayLike, action: ArrayLike, next_state: ArrayLike, weight: ArrayLike
    ) -> tuple[int, int, int, float] | None:
        """``(s, a, s', w)`` if the arguments are one valid sample, else ``None`` (then
        :func:`check_samples` takes them, and names what is wrong)."""
        idx: list[int] = []
        given: tuple[tuple[object, int], ...] = (
            (state, self._S),
            (action, self._A),
            (next_state, self._S),
        )
        for v, hi in given:
            if isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "iu":
                v = int(v)
            if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v < hi:
                return None
            idx.append(v)
        wt: object = weight
        if type(wt) is not float and type(wt) is not int:
            return None
        w = float(wt)  # an int or a float, checked above
        if not (w >= 0.0 and np.isfinite(w)):
            return None
        return idx[0], idx[1], idx[2], w

    def _apply_one(self, s: int, a: int, s2: int, w: float) -> None:
        """:meth:`_apply` of one sample ``(s, a, s', w > 0)`` of a single learner, with the same
        arithmetic (hence the same bits) and none of the batch machinery."""
        row = s * self._A + a
        key = row * self._S + s2
        pos = int(np.searchsorted(self._keys, key))
        found = pos < self._keys.size and int(self._keys[pos]) == key
        old = float(self._counts[pos]) if found else 0.0
        new = old + w
        c = self._prior
        delta = xlog2x(np.array([c + new])) - xlog2x(np.array([c + old]))
        flat_x = self._xlogx.reshape(-1)
        flat_t = self._tot.reshape(-1)
        flat_v = self._visits.reshape(-1)
        flat_x[row] = flat_x[row] + delta[0]
        flat_t[row] = flat_t[row] + w
        flat_v[row] = flat_v[row] + w
        if found:
            self._counts[pos] = new
        else:
            self._keys = _inserted(self._keys, pos, key)
            self._counts = _inserted(self._counts, pos, new)
        self._samples[0] = self._samples[0] + w
        d = self._derived
        if d is not None and not found:  # a new cell: its parts go where its key went
            self._derived = _Cells(
                _inserted(d.rows, pos, row),
                _inserted(d.cols, pos, s2),  # b * S + s', b = 0
                _inserted(d.trial, pos, 0),
                _inserted(d.state, pos, s),
                _inserted(d.action, pos, a),
                _inserted(d.next_state, pos, s2),
            )
        self._h = None  # (the cells' parts depend on the keys only)

    def _before_record(self, b: IntArray, s: IntArray, a: IntArray) -> None:
        """Hook for subclasses, called with validated samples before they are added."""

    def _after_record(
        self, b: IntArray, s: IntArray, a: IntArray, s2: IntArray, w: FloatArray
    ) -> None:
        """Hook for subclasses, called after the samples were added."""

    def _apply(self, b: IntArray, s: IntArray, a: IntArray, s2: IntArray, w: FloatArray) -> None:
        """``N[a, s, s'] += w`` for validated samples (``w`` may be negative: removal)."""
        rows = (b * self._S + s) * self._A + a
        keys = rows * self._S + s2
        ukeys, inverse = np.unique(keys, return_inverse=True)
        uw = np.bincount(inverse, weights=w, minlength=ukeys.size)
        pos = np.asarray(np.searchsorted(self._keys, ukeys), dtype=np.int64)
        found = np.zeros(ukeys.size, dtype=bool)
        inside = pos < self._keys.size
        found[inside] = self._keys[pos[inside]] == ukeys[inside]
        old = np.zeros(ukeys.size)
        old[found] = self._counts[pos[found]]
        new = np.asarray(old + uw, dtype=np.float64)
        urows = ukeys // self._S
        c = self._prior
        flat_x = self._xlogx.reshape(-1)
        flat_t = self._tot.reshape(-1)
        np.add.at(flat_x, urows, xlog2x(c + new) - xlog2x(c + old))
        np.add.at(flat_t, urows, uw)
        np.add.at(self._visits.reshape(-1), urows, uw)
        self._counts[pos[found]] = new[found]
        if not np.all(found):
            ins = pos[~found]
            self._keys = np.insert(self._keys, ins, ukeys[~found])
            self._counts = np.insert(self._counts, ins, new[~found])
        np.add.at(self._samples, b, w)
        if np.any(w < 0):
            self._drop_empty_cells()
        self._changed()

    def _drop_empty_cells(self) -> None:
        """Remove cells whose count fell to (about) zero after a removal."""
        empty = self._counts <= 1e-12
        if np.any(empty):
            self._keys = self._keys[~empty]
            self._counts = self._counts[~empty]

    def _rescale(self, trials: IntArray, rows: IntArray | None, factor: float) -> None:
        """Multiply the counts of ``rows`` (flat ``(B, S, A)`` indices; ``None``: every row of
        ``trials``) by ``factor``, recomputing their totals and entropy sums from the cells."""
        block = self._S * self._A
        if rows is None:
            rows = (trials[:, None] * block + np.arange(block, dtype=np.int64)[None, :]).reshape(-1)
        rows = np.unique(rows)
        starts = np.searchsorted(self._keys, rows * self._S)
        ends = np.searchsorted(self._keys, (rows + 1) * self._S)
        lengths = ends - starts
        total = int(lengths.sum())
        seg = np.repeat(np.arange(rows.size), lengths)
        idx = np.repeat(starts - np.concatenate(([0], np.cumsum(lengths)[:-1])), lengths)
        idx = idx + np.arange(total, dtype=np.int64)
        self._counts[idx] *= factor
        c = self._prior
        n = self._counts[idx]
        sums = np.bincount(seg, weights=n, minlength=rows.size)
        xl = np.bincount(seg, weights=xlog2x(c + n), minlength=rows.size)
        unseen = self._S - lengths
        self._tot.reshape(-1)[rows] = self._S * c + sums
        self._xlogx.reshape(-1)[rows] = xl + unseen * float(xlog2x(np.array(c)))
        self._visits.reshape(-1)[rows] *= factor
        self._samples[:] = self._visits.reshape(self._B, -1).sum(axis=1)
        self._changed()

    def _changed(self) -> None:
        """Forget what is derived from the counts (after any change to them)."""
        self._derived = None
        self._h = None

    def _cells(self) -> _Cells:
        """The observed cells, decomposed (cached until the next :meth:`record`)."""
        if self._derived is None:
            rows = self._keys // self._S
            b, rem = np.divmod(rows, self._S * self._A)
            s, a = np.divmod(rem, self._A)
            s2 = self._keys % self._S
            self._derived = _Cells(rows, b * self._S + s2, b, s, a, s2)
        return self._derived

    # ------------------------------------------------------------ inspection
    @property
    def n_samples(self) -> NDArray[np.float64] | float:
        """Total count recorded (per learner for a batch)."""
        return self._samples.copy() if self._batched else float(self._samples[0])

    @property
    def n_observed_cells(self) -> int:
        """Number of cells with a non-zero count (over the whole batch)."""
        return int(self._keys.size)

    def row_totals(self) -> FloatArray:
        """``S * prior + sum_s' N[a, s, s']``, shape ``batch + (S, A)``."""
        return np.array(self._out(self._tot))

    def _cell_tensor(self) -> FloatArray:
        """Dense cell values above the uniform pseudo-count, ``batch + (A, S, S)`` (the
        samples' counts; a :class:`~apomdp.priors.prior_counts.PriorCounts` adds its prior)."""
        out = np.zeros((self._B, self._S, self._A, self._S))
        out.reshape(-1)[self._keys] = self._counts
        return np.ascontiguousarray(self._out(np.swapaxes(out, 1, 2)))

    def counts(self) -> FloatArray:
        """Dense ``N[a, s, s']`` without the prior, shape ``batch + (A, S, S)``."""
        return self._cell_tensor()

    def probabilities(self) -> FloatArray:
        """Dense ``T[a, s, s'] = P(s' | s, a)`` (Eq. 13 with the prior), ``batch + (A, S, S)``."""
        n = self._cell_tensor()
        tot = np.swapaxes(self._out(self._tot), -1, -2)[..., None]
        return np.asarray((n + self._prior) / tot, dtype=np.float64)

    def dense(self) -> FloatArray:
        """Same as :meth:`probabilities` (the :class:`TransitionOperator` interface)."""
        return self.probabilities()

    def _entropy(self) -> FloatArray:
        """The row entropies ``(B, S, A)``, cached until the counts change (read-only)."""
        if self._h is None:
            # H = log2(tot) - sum_j (c + n_j) log2(c + n_j) / tot; clipped at 0 (rounding).
            h = np.maximum(np.log2(self._tot) - self._xlogx / self._tot, 0.0)
            h.setflags(write=False)
            self._h = h
        return self._h

    def entropy(self) -> FloatArray:
        """Entropy in bits of every row ``P(. | s, a)`` (Eq. 9), shape ``batch + (S, A)``."""
        return np.array(self._out(self._entropy()), dtype=np.float64)

    def row_entropy(self, state: int) -> FloatArray:
        """The entropies ``H(P(. | state, a))`` of one state's rows of a single learner,
        ``(A,)`` (what :meth:`entropy` holds at ``[state]``, without copying the rest).

        Raises
        ------
        ValidationError
            For a batch of learners.
        """
        if self._batched:
            raise ValidationError("state", "row_entropy is for a single learner, not a batch")
        return np.array(self._entropy()[0, int(state)], dtype=np.float64)

    def mean_entropy(self) -> FloatArray | float:
        """Mean row entropy ``H(T)`` over all ``(s, a)`` (Eq. 16)."""
        h = self._entropy().reshape(self._B, -1).mean(axis=1)
        return h if self._batched else float(h[0])

    def visits(self) -> FloatArray:
        """Visit count ``n(s, a) = sum_s' N[a, s, s']`` of every row, ``batch + (S, A)``.

        This is ``row_totals() - S * prior``, but accumulated separately so that whole numbers
        of samples stay exact (count bonuses and R-MAX compare it with thresholds).
        """
        return np.array(self._out(self._visits))

    def information_gain(self) -> FloatArray:
        """Expected information gain of one more sample of every row, in bits, ``batch + (S, A)``.

        Row ``(s, a)`` has the Dirichlet posterior ``Dir(alpha)``, ``alpha = prior + N[a, s, .]``.
        The gain is the mutual information between the next outcome and the row's parameters
        (see :func:`~apomdp.learning.dirichlet.dirichlet_information_gain`); unlike the entropy of
        the mean row it vanishes
        as the row is sampled, whether the user is deterministic or not.
        """
        from scipy.special import digamma  # here: scipy costs ~0.2 s to import

        c = self._cells()
        n_rows = self._B * self._S * self._A
        alpha = self._prior + self._counts
        m = np.asarray(np.bincount(c.rows, minlength=n_rows), dtype=np.float64)
        a_ln_a: FloatArray = np.asarray(
            np.bincount(c.rows, weights=alpha * np.log(alpha), minlength=n_rows), dtype=np.float64
        )
        a_psi: FloatArray = np.asarray(
            np.bincount(c.rows, weights=alpha * digamma(alpha + 1.0), minlength=n_rows),
            dtype=np.float64,
        )
        unseen = np.asarray(self._S - m, dtype=np.float64)
        prior = self._prior
        a_ln_a = a_ln_a + unseen * prior * np.log(prior)
        a_psi = a_psi + unseen * prior * float(digamma(prior + 1.0))
        a0 = self._tot.reshape(-1)
        h_pred = np.log(a0) - a_ln_a / a0
        e_h = digamma(a0 + 1.0) - a_psi / a0
        ig = np.maximum(h_pred - e_h, 0.0) / np.log(2.0)
        return np.asarray(self._out(ig.reshape(self._B, self._S, self._A)), dtype=np.float64)

    def posterior_sample(
        self, pseudo_count: float, generators: Sequence[np.random.Generator]
    ) -> DenseTransitions:
        """Draw ``T`` from the posterior ``Dir(pseudo_count + N[a, s, .])`` of every row.

        Parameters
        ----------
        pseudo_count
            Prior pseudo-count per cell of the sampling posterior (``> 0``; it may differ from
            the model's own ``prior``).
        generators
            One generator per learner of the batch (one for a single learner); learner ``b``
            draws only from ``generators[b]``, always the same number of variates.

        Returns
        -------
        DenseTransitions
            Sampled models ``batch + (A, S, S)``.
        """
        sample = sample_dirichlet_rows(
            self._cell_tensor().reshape(self._B, self._A, self._S, self._S),
            pseudo_count,
            generators,
            self._B,
        )
        return DenseTransitions.trusted(self._out(sample))

    # -------------------------------------------------------------- operator
    def expectation(self, values: ArrayLike) -> FloatArray:
        """``E[X(s') | s, a]`` under the learned model.

        Parameters
        ----------
        values
            ``X`` with shape ``batch + (S,)``.

        Returns
        -------
        numpy.ndarray
            Shape ``batch + (S, A)``.
        """
        x = self._inp(values, "values", (self._S,))
        c = self._cells()
        num = np.bincount(
            c.rows,
            weights=self._counts * x.reshape(-1)[c.cols],
            minlength=self._B * self._S * self._A,
        ).reshape(self._B, self._S, self._A)
        ev = (self._prior * x.sum(axis=1)[:, None, None] + num) / self._tot
        return np.asarray(self._out(ev), dtype=np.float64)

    def policy_matrix(self, policy: ArrayLike) -> FloatArray:
        """``P_pi[s, s'] = P(s' | s, pi(s))``, shape ``batch + (S, S)``."""
        pi = np.asarray(policy, dtype=np.int64).reshape(self._B, self._S)
        if pi.size and (pi.min() < 0 or pi.max() >= self._A):
            raise ValidationError("policy", f"actions must be in 0..{self._A - 1}")
        bi = np.arange(self._B)[:, None]
        si = np.arange(self._S)[None, :]
        tot_pi = self._tot[bi, si, pi]  # (B, S)
        out = np.repeat((self._prior / tot_pi)[:, :, None], self._S, axis=2)
        c = self._cells()
        if c.rows.size:
            sel = np.flatnonzero(c.action == pi[c.trial, c.state])
            b, s = c.trial[sel], c.state[sel]
            out.reshape(-1)[(b * self._S + s) * self._S + c.next_state[sel]] += (
                self._counts[sel] / tot_pi[b, s]
            )
        return np.asarray(self._out(out), dtype=np.float64)

    def predict(self, belief: ArrayLike, action: ArrayLike) -> FloatArray:
        """``sum_s b(s) P(s' | s, a)`` for ``belief`` of shape ``batch + (S,)``."""
        bel = self._inp(belief, "belief", (self._S,))
        act = np.asarray(action, dtype=np.int64).reshape(self._B)
        if act.min() < 0 or act.max() >= self._A:
            raise ValidationError("action", f"must be in 0..{self._A - 1}")
        bi = np.arange(self._B)
        w = bel / self._tot[bi, :, act]  # b(s) / tot(s, a), (B, S)
        out = np.repeat((self._prior * w.sum(axis=1))[:, None], self._S, axis=1)
        c = self._cells()
        if c.rows.size:
            sel = np.flatnonzero(c.action == act[c.trial])
            out += np.bincount(
                c.cols[sel],
                weights=self._counts[sel] * w[c.trial[sel], c.state[sel]],
                minlength=self._B * self._S,
            ).reshape(self._B, self._S)
        return np.asarray(self._out(out), dtype=np.float64)

    # ------------------------------------------------------------------ misc
    def copy(self) -> TransitionCounts:
        """An independent snapshot of the learning state."""
        new = type(self).__new__(type(self))
        new.__dict__.update(self.__dict__)
        for name in ("_tot", "_xlogx", "_keys", "_counts", "_samples", "_visits"):
            setattr(new, name, getattr(self, name).copy())
        new._derived, new._h = None, None
        self._copy_extra(new)
        return new

    def _copy_extra(self, new: TransitionCounts) -> None:
        """Hook: subclasses copy their own mutable state into ``new``."""

    def subset(self, trials: ArrayLike) -> TransitionCounts:
        """A batched copy holding only the learners ``trials`` (in that order).

        Used by solvers to keep iterating on the models that have not converged yet; the
        arithmetic per learner is unchanged, so results do not depend on the subset.
        """
        idx = np.asarray(trials, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= self._B):
            raise ValidationError("trials", f"must be in 0..{self._B - 1}")
        block = self._S * self._A * self._S
        ptr = np.searchsorted(self._keys, np.arange(self._B + 1, dtype=np.int64) * block)
        lengths = ptr[idx + 1] - ptr[idx]
        starts = np.repeat(ptr[idx] - np.concatenate(([0], np.cumsum(lengths)[:-1])), lengths)
        take = starts + np.arange(int(lengths.sum()), dtype=np.int64)
        new_b = np.repeat(np.arange(idx.size, dtype=np.int64), lengths)
        new = TransitionCounts.__new__(TransitionCounts)
        new.__dict__.update(
            {k: v for k, v in self.__dict__.items() if k in TransitionCounts._STATE_KEYS}
        )
        new._batched = True
        new._B = int(idx.size)
        new._tot = self._tot[idx]
        new._xlogx = self._xlogx[idx]
        new._samples = self._samples[idx]
        new._visits = self._visits[idx]
        new._keys = self._keys[take] % block + new_b * block
        new._counts = self._counts[take]
        new._derived, new._h = None, None
        return new

    def cells(self) -> tuple[IntArray, IntArray, IntArray, IntArray, FloatArray]:
        """Observed cells as ``(trial, action, state, next_state, count)`` arrays."""
        c = self._cells()
        return c.trial, c.action, c.state, c.next_state, self._counts.copy()
