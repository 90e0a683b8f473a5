"""A tabular POMDP whose transitions are held sparse: ``T`` as compressed rows ``(a, s)``.

:class:`~apomdp.problem.model.TabularPOMDP` holds ``T[a, s, s']`` dense, ``A x S x S`` numbers:
12 GB for RockSample(7,8)'s 12,545 states, of which about one in 12,000 is not zero. A
:class:`SparsePOMDP` holds only the successors of each row, in the CSR layout SARSOP's kernels
use (:mod:`apomdp.solvers.sarsop.state`): the successors of ``s`` under ``a`` are
``t_idx[t_ptr[row]:t_ptr[row + 1]]`` with probabilities ``t_val[...]``, ``row = a * S + s``.
Rewards ``R[s, a]`` and observations ``Z[a, s', o]`` stay dense (``S x A`` and ``A x S x O``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.problem.model import ObservedParts, TabularPOMDP, _names, checked_parts, csr_rows
from apomdp.problem.transitions import ROW_SUM_TOLERANCE

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Most bytes :meth:`SparsePOMDP.to_dense` (and a dense ``policy_matrix``) may allocate.
MAX_DENSE_BYTES = 2 * 1024**3


@dataclass(frozen=True, eq=False)
class SparsePOMDP(ObservedParts):
    """A finite POMDP with sparse transitions (see the module notes).

    Parameters
    ----------
    t_ptr, t_idx, t_val
        ``T`` as CSR rows ``row = a * S + s``: ``t_ptr`` has ``A * S + 1`` non-decreasing
        entries from 0, ``t_idx`` the successor states (each row's in increasing order,
        without repeats), ``t_val`` their probabilities (each row sums to one).
    rewards
        ``R[s, a]``, shape ``(S, A)``; ``S`` and ``A`` are read from it.
    observations
        ``Z[a, s', o]``, shape ``(A, S, O)``; identity (fully observable) if omitted.
    discount, initial_belief, state_names, action_names, observation_names
        As for :class:`~apomdp.problem.model.TabularPOMDP`.

    Raises
    ------
    ValidationError
        If a shape disagrees, an index is out of range, or a distribution does not sum to one.
    """

    t_ptr: IntArray
    t_idx: IntArray
    t_val: FloatArray
    rewards: FloatArray
    observations: FloatArray | None = None
    discount: float = 0.95
    initial_belief: FloatArray | None = None
    state_names: tuple[str, ...] | None = None
    action_names: tuple[str, ...] | None = None
    observation_names: tuple[str, ...] | None = None
    _sums: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        r = np.array(self.rewards, dtype=np.float64)
        if r.ndim != 2:
            raise ValidationError("R", f"must have shape (S, A), got {r.shape}")
        n_s, n_a = r.shape
        if not np.all(np.isfinite(r)):
            raise ValidationError("R", "contains NaN or infinite entries")
        ptr = np.array(self.t_ptr, dtype=np.int64)
        idx = np.array(self.t_idx, dtype=np.int64)
        val = np.array(self.t_val, dtype=np.float64)
        if ptr.shape != (n_a * n_s + 1,) or ptr[0] != 0 or np.any(np.diff(ptr) < 0):
            raise ValidationError(
                "t_ptr", f"must be {n_a * n_s + 1} non-decreasing row offsets from 0"
            )
        if idx.shape != (int(ptr[-1]),) or val.shape != idx.shape:
            raise ValidationError("t_idx", f"t_idx and t_val must have {int(ptr[-1])} entries")
        if idx.size and (idx.min() < 0 or idx.max() >= n_s):
            raise ValidationError("t_idx", f"successor states must be in 0..{n_s - 1}")
        rows = np.repeat(np.arange(n_a * n_s), np.diff(ptr))
        if idx.size > 1 and np.any((np.diff(idx) <= 0) & (rows[1:] == rows[:-1])):
            raise ValidationError("t_idx", "each row's successors must be increasing")
        if not np.all(np.isfinite(val)) or (val.size and val.min() < 0):
            raise ValidationError("T", "probabilities must be finite and >= 0")
        sums = np.bincount(rows, weights=val, minlength=n_a * n_s)
        # (a row summed in another order, as a dense one is, may differ by n units of 2^-53)
        slack = ROW_SUM_TOLERANCE + 4.0 * np.diff(ptr) * 2.0**-53
        if np.any(np.abs(sums - 1.0) > slack):
            k = int(np.argmax(np.abs(sums - 1.0)))
            raise ValidationError(
                "T", f"row (action {k // n_s}, state {k % n_s}) sums to {sums[k]:.9g}, not 1"
            )
        z, gamma, b0 = checked_parts(
            self.observations, self.discount, self.initial_belief, n_s, n_a
        )
        for arr in (ptr, idx, val, r, z, b0):
            arr.setflags(write=False)
        for name, value in (
            ("t_ptr", ptr), ("t_idx", idx), ("t_val", val), ("rewards", r),
            ("observations", z), ("discount", gamma), ("initial_belief", b0),
            ("state_names", _names(self.state_names, n_s, "state")),
            ("action_names", _names(self.action_names, n_a, "action")),
            ("observation_names", _names(self.observation_names, z.shape[2], "observation")),
            ("_sums", sums),
        ):  # fmt: skip
            object.__setattr__(self, name, value)

    @classmethod
    def from_dense(cls, model: TabularPOMDP) -> SparsePOMDP:
        """The same POMDP with its transitions held sparse."""
        ptr, idx, val = csr_rows(np.asarray(model.transitions))
        return cls(
            ptr, idx, val, model.rewards, model.observations, model.discount,
            model.initial_belief, model.state_names, model.action_names,
            model.observation_names,
        )  # fmt: skip

    # ------------------------------------------------------------------ sizes
    @property
    def n_states(self) -> int:
        """Number of states ``S``."""
        return int(self.rewards.shape[0])

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return int(self.rewards.shape[1])

    @property
    def nnz(self) -> int:
        """Stored transition probabilities."""
        return int(self.t_idx.size)

    # -------------------------------------------------------------- transitions
    def csr(self) -> tuple[IntArray, IntArray, FloatArray]:
        """``(t_ptr, t_idx, t_val)``: the CSR rows ``(a, s)`` of ``T``."""
        return self.t_ptr, self.t_idx, self.t_val

    def action_rows(self, action: int) -> tuple[IntArray, IntArray, FloatArray]:
        """The CSR rows of ``T[action]`` alone (``S + 1`` offsets from 0, indices, values)."""
        s = self.n_states
        lo, hi = int(self.t_ptr[action * s]), int(self.t_ptr[(action + 1) * s])
        ptr = self.t_ptr[action * s : (action + 1) * s + 1] - lo
        return ptr, self.t_idx[lo:hi], self.t_val[lo:hi]

    def predict(self, beliefs: FloatArray, action: int) -> FloatArray:
        """``b T[action]`` for beliefs of shape ``(..., S)``: the next-state distributions."""
        b = np.asarray(beliefs, dtype=np.float64)
        ptr, idx, val = self.action_rows(action)
        rows = np.repeat(np.arange(self.n_states), np.diff(ptr))
        flat = b.reshape(-1, self.n_states)
        out = np.zeros_like(flat)
        for i in range(flat.shape[0]):  # one bincount per belief: O(nnz of T[action])
            out[i] = np.bincount(idx, weights=flat[i, rows] * val, minlength=self.n_states)
        return out.reshape(b.shape)

    def dense_bytes(self) -> int:
        """Bytes of the dense ``T`` (``A x S x S`` float64)."""
        return 8 * self.n_actions * self.n_states**2

    def to_dense(self, max_bytes: int = MAX_DENSE_BYTES) -> TabularPOMDP:
        """The same POMDP with dense transitions.

        Raises
        ------
        ValidationError
            If the dense ``T`` would need more than ``max_bytes``.
        """
        if self.dense_bytes() > max_bytes:
            raise ValidationError(
                "T",
                f"{self.n_actions} x {self.n_states} x {self.n_states} dense transitions need "
                f"{self.dense_bytes() / 2**30:.3g} GiB, over the {max_bytes / 2**30:.3g} GiB "
                "allowed: keep the model sparse",
            )
        t = np.zeros((self.n_actions * self.n_states, self.n_states))
        rows = np.repeat(np.arange(t.shape[0]), np.diff(self.t_ptr))
        t[rows, self.t_idx] = self.t_val
        return TabularPOMDP(
            t.reshape(self.n_actions, self.n_states, self.n_states), self.rewards,
            self.observations, self.discount, self.initial_belief, self.state_names,
            self.action_names, self.observation_names,
        )  # fmt: skip

    @property
    def operator(self) -> CSRTransitions:
        """``T`` as a :class:`~apomdp.problem.transitions.TransitionOperator` (for the MDP
        solvers: value iteration sweeps ``O(nnz)``)."""
        return CSRTransitions(self)

    def with_rewards(self, rewards: ArrayLike) -> SparsePOMDP:
        """A copy with a different reward matrix."""
        return SparsePOMDP(
            self.t_ptr, self.t_idx, self.t_val, np.asarray(rewards, dtype=np.float64),
            self.observations, self.discount, self.initial_belief, self.state_names,
            self.action_names, self.observation_names,
        )  # fmt: skip


@dataclass(frozen=True, eq=False)
class CSRTransitions:
    """A :class:`SparsePOMDP`'s transitions as a single (unbatched) transition operator."""

    model: SparsePOMDP

    @property
    def n_states(self) -> int:
        """Number of states ``S``."""
        return self.model.n_states

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return self.model.n_actions

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """``()``: one model."""
        return ()

    def _rows(self) -> IntArray:
        return np.repeat(np.arange(self.n_actions * self.n_states), np.diff(self.model.t_ptr))

    def expectation(self, values: FloatArray) -> FloatArray:
        """``E[X(s') | s, a]`` for ``values`` ``(S,)``; returns ``(S, A)``."""
        v = np.asarray(values, dtype=np.float64)
        if v.shape != (self.n_states,):
            raise ValidationError("values", f"must have shape ({self.n_states},), got {v.shape}")
        m = self.model
        ev = np.bincount(self._rows(), weights=m.t_val * v[m.t_idx], minlength=m.t_ptr.size - 1)
        return np.ascontiguousarray(ev.reshape(self.n_actions, self.n_states).T)

    def entropy(self) -> FloatArray:
        """Row entropies in bits, ``(S, A)``."""
        m = self.model
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = np.where(m.t_val > 0, -m.t_val * np.log2(m.t_val), 0.0)
        h = np.bincount(self._rows(), weights=terms, minlength=m.t_ptr.size - 1)
        return np.ascontiguousarray(np.maximum(h, 0.0).reshape(self.n_actions, self.n_states).T)

    def policy_matrix(self, policy: IntArray) -> FloatArray:
        """``P_pi[s, s']`` (dense ``S x S``, within :data:`MAX_DENSE_BYTES`)."""
        pi = np.asarray(policy, dtype=np.int64).reshape(self.n_states)
        if 8 * self.n_states**2 > MAX_DENSE_BYTES:
            raise ValidationError("policy", "a dense S x S policy matrix is over the memory cap")
        m, s = self.model, self.n_states
        out = np.zeros((s, s))
        for state in range(s):
            row = int(pi[state]) * s + state
            lo, hi = int(m.t_ptr[row]), int(m.t_ptr[row + 1])
            out[state, m.t_idx[lo:hi]] = m.t_val[lo:hi]
        return out

    def predict(self, belief: FloatArray, action: IntArray) -> FloatArray:
        """``sum_s b(s) P(s' | s, a)``, ``(S,)``."""
        return self.model.predict(np.asarray(belief, dtype=np.float64), int(action))

    def dense(self) -> FloatArray:
        """The full tensor ``T[a, s, s']`` (within :data:`MAX_DENSE_BYTES`)."""
        return np.asarray(self.model.to_dense().transitions)

    def subset(self, trials: IntArray) -> CSRTransitions:
        """One model has no batch to subset: itself."""
        return self


__all__ = ["MAX_DENSE_BYTES", "CSRTransitions", "SparsePOMDP"]
