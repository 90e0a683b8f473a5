"""A tabular POMDP ``<S, A, T, R, Z, gamma, b0>`` (paper Sec. 2.2), validated and immutable."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.problem.transitions import DenseTransitions, check_stochastic

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def identity_observations(n_states: int, n_actions: int) -> FloatArray:
    """``Z[a, s', o] = 1`` iff ``o == s'``: the fully observable case."""
    return np.broadcast_to(np.eye(n_states), (n_actions, n_states, n_states)).copy()


def csr_rows(t: FloatArray) -> tuple[IntArray, IntArray, FloatArray]:
    """The CSR rows ``(a, s)`` of a dense ``T[a, s, s']``: ``(t_ptr, t_idx, t_val)``, the
    successors of ``s`` under ``a`` being ``t_idx[t_ptr[row]:t_ptr[row + 1]]``, ``row = a * S +
    s`` (see :class:`~apomdp.problem.sparse_model.SparsePOMDP`)."""
    n_a, n_s, _ = t.shape
    flat = t.reshape(n_a * n_s, n_s)
    rows, cols = np.nonzero(flat)
    ptr = np.zeros(n_a * n_s + 1, dtype=np.int64)
    np.add.at(ptr, rows + 1, 1)
    return np.cumsum(ptr), cols.astype(np.int64), flat[rows, cols].astype(np.float64)


def checked_parts(
    observations: ArrayLike | None,
    discount: float,
    initial_belief: ArrayLike | None,
    n_states: int,
    n_actions: int,
) -> tuple[FloatArray, float, FloatArray]:
    """``Z`` (identity if ``None``), ``gamma`` and ``b0`` (uniform if ``None``) of a POMDP of
    these sizes, checked (shapes, distributions, ``0 <= gamma <= 1``).

    Raises
    ------
    ValidationError
        Naming ``Z``, ``discount`` or ``initial_belief``.
    """
    n_s, n_a = n_states, n_actions
    z = (
        identity_observations(n_s, n_a)
        if observations is None
        else np.array(observations, dtype=np.float64)
    )
    if z.ndim != 3 or z.shape[:2] != (n_a, n_s):
        raise ValidationError(
            "Z", f"must have shape (A, S, O) with A={n_a}, S={n_s}, got {z.shape}"
        )
    check_stochastic(z, "Z")
    gamma, b0 = checked_discount_and_start(discount, initial_belief, n_s)
    return z, gamma, b0


def checked_discount_and_start(
    discount: float, initial_belief: ArrayLike | None, n_states: int
) -> tuple[float, FloatArray]:
    """``gamma`` (in ``[0, 1]``) and ``b0`` (uniform if ``None``; a distribution on
    ``n_states`` states), checked.

    Raises
    ------
    ValidationError
        Naming ``discount`` or ``initial_belief``.
    """
    n_s = n_states
    gamma = float(discount)
    if not 0.0 <= gamma <= 1.0:
        raise ValidationError("discount", f"must be in [0, 1], got {gamma}")
    b0 = (
        np.full(n_s, 1.0 / n_s)
        if initial_belief is None
        else np.array(initial_belief, dtype=np.float64)
    )
    if b0.shape != (n_s,):
        raise ValidationError("initial_belief", f"must have {n_s} entries, got {b0.shape}")
    check_stochastic(b0, "initial_belief")
    return gamma, b0


def _names(names: tuple[str, ...] | None, n: int, what: str) -> tuple[str, ...] | None:
    if names is None:
        return None
    out = tuple(str(x) for x in names)
    if len(out) != n:
        raise ValidationError(f"{what}_names", f"{len(out)} names given for {n} {what}s")
    if len(set(out)) != n:
        raise ValidationError(f"{what}_names", "names must be unique")
    return out


class ObservedParts:
    """What both POMDP types share: ``Z``, ``b0`` and their sizes (a mixin; the dataclasses
    hold the fields)."""

    observations: FloatArray | None
    initial_belief: FloatArray | None

    @property
    def n_observations(self) -> int:
        """Number of observations ``O``."""
        return int(self.Z.shape[2])

    @property
    def Z(self) -> FloatArray:
        """The observation tensor ``Z[a, s', o]``."""
        z = self.observations
        assert z is not None
        return z

    @property
    def b0(self) -> FloatArray:
        """The initial belief."""
        b = self.initial_belief
        assert b is not None
        return b


@dataclass(frozen=True, eq=False)
class TabularPOMDP(ObservedParts):
    """A finite POMDP with dense arrays.

    Parameters
    ----------
    transitions
        ``T[a, s, s'] = P(s' | s, a)``, shape ``(A, S, S)``.
    rewards
        ``R[s, a]``, shape ``(S, A)``.
    observations
        ``Z[a, s', o] = P(o | s', a)``, shape ``(A, S, O)``; identity (fully observable) if
        omitted.
    discount
        ``gamma`` in ``[0, 1]``; discounted solvers require ``gamma < 1``.
    initial_belief
        ``b0``, shape ``(S,)``; uniform if omitted.
    state_names, action_names, observation_names
        Optional labels (kept by the ``.pomdp`` reader and writer).

    Raises
    ------
    ValidationError
        If a shape disagrees or a distribution does not sum to one.
    """

    transitions: FloatArray
    rewards: FloatArray
    observations: FloatArray | None = None
    discount: float = 0.95
    initial_belief: FloatArray | None = None
    state_names: tuple[str, ...] | None = None
    action_names: tuple[str, ...] | None = None
    observation_names: tuple[str, ...] | None = None
    _operator: DenseTransitions = field(init=False, repr=False)

    def __post_init__(self) -> None:
        t = np.array(self.transitions, dtype=np.float64)
        if t.ndim != 3 or t.shape[1] != t.shape[2]:
            raise ValidationError("T", f"must have shape (A, S, S), got {t.shape}")
        n_a, n_s = t.shape[0], t.shape[1]
        check_stochastic(t, "T")
        r = np.array(self.rewards, dtype=np.float64)
        if r.shape != (n_s, n_a):
            raise ValidationError("R", f"must have shape (S, A) = {(n_s, n_a)}, got {r.shape}")
        if not np.all(np.isfinite(r)):
            raise ValidationError("R", "contains NaN or infinite entries")
        z, gamma, b0 = checked_parts(
            self.observations, self.discount, self.initial_belief, n_s, n_a
        )
        for arr in (t, r, z, b0):
            arr.setflags(write=False)
        object.__setattr__(self, "transitions", t)
        object.__setattr__(self, "rewards", r)
        object.__setattr__(self, "observations", z)
        object.__setattr__(self, "discount", gamma)
        object.__setattr__(self, "initial_belief", b0)
        object.__setattr__(self, "state_names", _names(self.state_names, n_s, "state"))
        object.__setattr__(self, "action_names", _names(self.action_names, n_a, "action"))
        object.__setattr__(
            self, "observation_names", _names(self.observation_names, z.shape[2], "observation")
        )
        object.__setattr__(self, "_operator", DenseTransitions(t))

    @classmethod
    def trusted(
        cls,
        transitions: FloatArray,
        rewards: FloatArray,
        observations: FloatArray,
        discount: float,
        initial_belief: FloatArray | None = None,
    ) -> TabularPOMDP:
        """Build without re-validating arrays that are stochastic by construction.

        For solvers that build many models from an already validated learner (the αPOMDP loop
        re-plans every step); the arrays are used as given (and should not be modified).
        """
        new = object.__new__(cls)
        n_s = int(transitions.shape[1])
        b0 = np.full(n_s, 1.0 / n_s) if initial_belief is None else initial_belief
        for name, value in (
            ("transitions", transitions),
            ("rewards", rewards),
            ("observations", observations),
            ("discount", float(discount)),
            ("initial_belief", b0),
            ("state_names", None),
            ("action_names", None),
            ("observation_names", None),
            ("_operator", DenseTransitions.trusted(transitions)),
        ):
            object.__setattr__(new, name, value)
        return new

    @property
    def n_states(self) -> int:
        """Number of states ``S``."""
        return int(self.transitions.shape[1])

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return int(self.transitions.shape[0])

    def csr(self) -> tuple[IntArray, IntArray, FloatArray]:
        """``(t_ptr, t_idx, t_val)``: the CSR rows ``(a, s)`` of ``T`` (:func:`csr_rows`)."""
        return csr_rows(np.asarray(self.transitions))

    @property
    def operator(self) -> DenseTransitions:
        """``T`` as a :class:`~apomdp.problem.transitions.TransitionOperator`."""
        return self._operator

    def with_rewards(self, rewards: ArrayLike) -> TabularPOMDP:
        """A copy with a different reward matrix."""
        return TabularPOMDP(
            self.transitions,
            np.asarray(rewards, dtype=np.float64),
            self.observations,
            self.discount,
            self.initial_belief,
            self.state_names,
            self.action_names,
            self.observation_names,
        )
