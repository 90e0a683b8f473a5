"""A scenario: the state and action spaces of an interaction plus its value functions.

A :class:`Scenario` is a problem definition: the user's state variables (with level labels),
the robot's actions, and either value functions ``V(s)`` (none: drawn per trial) or, for a
benchmark MDP, a known reward ``R(s, a)`` and fixed dynamics. The built-ins are in
:mod:`apomdp.scenarios.catalog`, scenario files in :mod:`apomdp.scenarios.files`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.problem.spaces import ActionSpace, StateSpace
from apomdp.problem.transitions import check_stochastic
from apomdp.problem.values import ValueFunction
from apomdp.text import MAX_NAME, MAX_TEXT, check_text

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Scenario:
    """Spaces and value functions of one interaction setting.

    Parameters
    ----------
    name
        Identifier shown in tables.
    space, actions
        State and action spaces.
    values
        Fixed value functions ``V_k``; empty means "a random ``V(s)`` per trial" (integers
        1..100, as in the paper's simulations).
    weights
        Weights ``w_k`` of the fixed value functions (same length as ``values``).
    description
        Free text.
    rewards
        For a benchmark MDP: the known expected reward ``R[s, a]`` (then ``values`` must be
        empty and ``dynamics`` given).
    dynamics
        For a benchmark MDP: the fixed true dynamics ``T[a, s, s']`` of its simulated user.
    start
        Start-state distribution (``None``: uniform, the paper's).
    parents
        For a factored model: the parent variable indices of every variable (``None``: each
        variable depends on itself only).
    effects
        For every action, the indices of the variables it may change (``None``: every action
        may change every variable). Structured population users
        (:class:`~apomdp.simulation.population.PopulationUsers`) keep every other variable at
        its level.
    """

    name: str
    space: StateSpace
    actions: ActionSpace
    values: tuple[ValueFunction, ...] = ()
    weights: tuple[float, ...] = ()
    description: str = ""
    rewards: FloatArray | None = None
    dynamics: FloatArray | None = None
    start: FloatArray | None = None
    parents: tuple[tuple[int, ...], ...] | None = None
    effects: tuple[tuple[int, ...], ...] | None = None

    def __post_init__(self) -> None:
        check_text(self.name, "name", MAX_NAME)
        check_text(self.description, "description", MAX_TEXT, multiline=True)
        s, a = self.space.n_states, self.actions.n_actions
        if (self.rewards is None) != (self.dynamics is None):
            raise ValidationError("rewards", "a benchmark MDP needs both rewards and dynamics")
        if self.rewards is not None:
            r = np.array(self.rewards, dtype=np.float64)
            if r.shape != (s, a) or not np.all(np.isfinite(r)):
                raise ValidationError("rewards", f"must be a finite array of shape {(s, a)}")
            if self.values:
                raise ValidationError("values", "a benchmark MDP has rewards, not value functions")
            t = np.array(self.dynamics, dtype=np.float64)
            if t.shape != (a, s, s):
                raise ValidationError("dynamics", f"must have shape {(a, s, s)}, got {t.shape}")
            check_stochastic(t, "dynamics")
            for arr in (r, t):
                arr.setflags(write=False)
            object.__setattr__(self, "rewards", r)
            object.__setattr__(self, "dynamics", t)
        if self.start is not None:
            p = np.array(self.start, dtype=np.float64)
            if p.shape != (s,):
                raise ValidationError("start", f"must have {s} probabilities")
            check_stochastic(p, "start")
            p.setflags(write=False)
            object.__setattr__(self, "start", p)
        if self.parents is not None:
            n = self.space.n_variables
            if len(self.parents) != n or any(
                not 0 <= int(q) < n for ps in self.parents for q in ps
            ):
                raise ValidationError("parents", f"need parent indices in 0..{n - 1} per variable")
            object.__setattr__(
                self, "parents", tuple(tuple(sorted({int(q) for q in ps})) for ps in self.parents)
            )
        if self.effects is not None:
            object.__setattr__(self, "effects", check_effects(self.effects, self.space, a))
        if len(self.weights) != len(self.values):
            raise ValidationError(
                "weights", f"{len(self.weights)} weights for {len(self.values)} functions"
            )
        for i, v in enumerate(self.values):
            if v.n_states != self.space.n_states:
                raise ValidationError(
                    f"values[{i}]", f"has {v.n_states} entries, the space has {self.space.n_states}"
                )
        for i, w in enumerate(self.weights):
            if not (np.isfinite(w) and w >= 0):
                raise ValidationError(f"values[{i}].weight", f"must be >= 0, got {w}")

    @property
    def random_values(self) -> bool:
        """True when ``V(s)`` is drawn per trial."""
        return not self.values and self.rewards is None

    @property
    def is_mdp(self) -> bool:
        """True for a benchmark MDP (known ``R(s, a)``, fixed dynamics)."""
        return self.rewards is not None

    @property
    def n_states(self) -> int:
        """Number of flat states."""
        return self.space.n_states

    @property
    def n_actions(self) -> int:
        """Number of actions."""
        return self.actions.n_actions

    def value_array(self) -> FloatArray:
        """Fixed ``V_k`` stacked as ``(K, S)``."""
        return np.stack([v.values for v in self.values])


def check_effects(effects: Any, space: StateSpace, n_actions: int) -> tuple[tuple[int, ...], ...]:
    """``effects`` as sorted, deduplicated variable indices per action.

    Parameters
    ----------
    effects
        One sequence of variable indices per action.
    space
        The state space (its variables are the valid indices).
    n_actions
        Number of actions.

    Raises
    ------
    ValidationError
        ``effects`` (one line) for a wrong number of entries or an index out of range.
    """
    n = space.n_variables
    try:
        entries = [list(e) for e in effects]
    except TypeError:
        raise ValidationError(
            "effects", "must be one list of variable indices per action"
        ) from None
    if len(entries) != n_actions:
        raise ValidationError(
            "effects", f"need one entry per action ({n_actions}), got {len(entries)}"
        )
    out = []
    for a, e in enumerate(entries):
        for q in e:
            if isinstance(q, bool) or not isinstance(q, int | np.integer) or not 0 <= q < n:
                raise ValidationError(
                    "effects", f"action {a}: variable indices must be in 0..{n - 1}, got {q!r}"
                )
        out.append(tuple(sorted({int(q) for q in e})))
    return tuple(out)
