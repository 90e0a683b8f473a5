"""What the agent learns with: the learner protocol and the :class:`Learning` recipe.

A learner is a :class:`~apomdp.problem.transitions.TransitionOperator` that can also record
samples and report what exploration strategies read off a posterior: visit counts, the
expected information gain of one more sample, a model drawn from the posterior. The flat
counts (:mod:`apomdp.learning.counts`), their forgetting and windowed variants
(:mod:`apomdp.learning.forgetting`) and the factored counts (:mod:`apomdp.learning.factored`) all
implement it; :class:`Learning` says which one to build.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.learning.counts import DEFAULT_PRIOR, TransitionCounts
from apomdp.learning.factored import FactoredCounts
from apomdp.learning.forgetting import DecayingCounts, ForgettingMode, WindowedCounts
from apomdp.problem.spaces import StateSpace
from apomdp.problem.transitions import TransitionOperator

FloatArray = NDArray[np.float64]


@runtime_checkable
class VisitCounts(Protocol):
    """A model that knows how often each pair was sampled (count bonuses, R-MAX)."""

    def visits(self) -> FloatArray:
        """Samples per row ``n(s, a)``, ``batch + (S, A)``."""
        ...


@runtime_checkable
class InformationGain(Protocol):
    """A model with a posterior per row (the information-gain bonus)."""

    def information_gain(self) -> FloatArray:
        """Expected information gain of one more sample per row (bits), ``batch + (S, A)``."""
        ...


@runtime_checkable
class PosteriorSampling(Protocol):
    """A model that can draw a model from its posterior (posterior sampling)."""

    def posterior_sample(
        self, pseudo_count: float, generators: Sequence[np.random.Generator]
    ) -> TransitionOperator:
        """A model drawn from the posterior (one generator per learner)."""
        ...


@runtime_checkable
class TransitionLearner(
    TransitionOperator, VisitCounts, InformationGain, PosteriorSampling, Protocol
):
    """A learned transition model the agent can update: counts, flat or factored."""

    @property
    def prior(self) -> float:
        """Pseudo-count per cell."""
        ...

    @property
    def n_samples(self) -> FloatArray | float:
        """Total count recorded (per learner for a batch)."""
        ...

    def record(
        self,
        state: ArrayLike,
        action: ArrayLike,
        next_state: ArrayLike,
        weight: ArrayLike = 1.0,
        trial: ArrayLike | None = None,
    ) -> None:
        """Integrate samples ``(s, a, s')``."""
        ...

    def mean_entropy(self) -> FloatArray | float:
        """Mean row entropy ``H(T)`` (Eq. 16), per learner for a batch."""
        ...

    def copy(self) -> TransitionLearner:
        """An independent snapshot."""
        ...


@dataclass(frozen=True)
class Learning:
    """How the agent learns ``P(s' | s, a)``: the prior, forgetting or a window, flat or factored.

    Parameters
    ----------
    prior
        Pseudo-count per cell (paper: ``1e-3``).
    forgetting
        Decay ``lambda`` in ``(0, 1]`` of the counts (1: no forgetting, the paper's).
    forgetting_mode
        :class:`~apomdp.learning.forgetting.ForgettingMode` (or its value ``"pair"`` /
        ``"global"``), see :class:`~apomdp.learning.forgetting.DecayingCounts`.
    window
        Keep only the last ``window`` steps (``None``: all). Exclusive with ``forgetting < 1``.
    factored
        Learn one factor per state variable (see :class:`~apomdp.learning.factored.FactoredCounts`)
        instead of one distribution over all next states.
    parents
        For a factored model: the parents of each variable as variable indices (``None``: each
        variable depends on itself only).
    effects
        For a factored model: the variables each action may change (a scenario's
        ``[effects]``); a variable an action does not change is known to keep its level (see
        :class:`~apomdp.learning.factored.FactoredCounts`). ``None``: nothing is assumed.
    """

    prior: float = DEFAULT_PRIOR
    forgetting: float = 1.0
    forgetting_mode: ForgettingMode = ForgettingMode.PAIR
    window: int | None = None
    factored: bool = False
    parents: tuple[tuple[int, ...], ...] | None = None
    effects: tuple[tuple[int, ...], ...] | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.prior) and self.prior > 0):
            raise ValidationError("prior", f"must be a finite number > 0, got {self.prior!r}")
        if not (np.isfinite(self.forgetting) and 0.0 < self.forgetting <= 1.0):
            raise ValidationError("forgetting", f"must be in (0, 1], got {self.forgetting!r}")
        object.__setattr__(self, "forgetting_mode", ForgettingMode.parse(self.forgetting_mode))
        if self.window is not None and (
            isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 1
        ):
            raise ValidationError("window", f"must be an integer >= 1, got {self.window!r}")
        if self.window is not None and self.forgetting < 1.0:
            raise ValidationError("window", "a window and forgetting < 1 exclude each other")
        if self.parents is not None and not self.factored:
            raise ValidationError("parents", "only apply to a factored model")
        if self.effects is not None and not self.factored:
            raise ValidationError("effects", "only apply to a factored model")

    @property
    def is_default(self) -> bool:
        """True for the paper's learner (flat counts, no forgetting, no window)."""
        return self.forgetting == 1.0 and self.window is None and not self.factored

    def describe(self) -> dict[str, Any]:
        """The non-default options as plain data (empty for the paper's learner)."""
        out: dict[str, Any] = {}
        if self.forgetting != 1.0:
            out["forgetting"] = float(self.forgetting)
            out["forgetting_mode"] = self.forgetting_mode.value
        if self.window is not None:
            out["window"] = int(self.window)
        if self.factored:
            out["factored"] = True
            if self.parents is not None:
                out["parents"] = [list(p) for p in self.parents]
            if self.effects is not None:
                out["effects"] = [list(e) for e in self.effects]
        return out

    def with_default_parents(self, parents: tuple[tuple[int, ...], ...] | None) -> Learning:
        """A factored learner without declared parents takes ``parents`` (e.g. a scenario's)."""
        if not self.factored or self.parents is not None or parents is None:
            return self
        return replace(self, parents=parents)

    def build(
        self,
        n_states: int,
        n_actions: int,
        batch: int | None = None,
        space: StateSpace | None = None,
    ) -> TransitionLearner:
        """A fresh learner for ``batch`` users (``space`` is needed for a factored model)."""
        if self.factored:
            if space is None:
                raise ValidationError("factored", "a factored model needs the state space")
            if space.n_states != n_states:
                raise ValidationError("space", f"has {space.n_states} states, expected {n_states}")
            return FactoredCounts(
                space,
                n_actions,
                parents=self.parents,
                prior=self.prior,
                batch=batch,
                forgetting=self.forgetting,
                forgetting_mode=self.forgetting_mode,
                window=self.window,
                effects=self.effects,
            )
        if self.window is not None:
            return WindowedCounts(n_states, n_actions, self.window, self.prior, batch)
        if self.forgetting != 1.0:
            return DecayingCounts(
                n_states, n_actions, self.forgetting, self.forgetting_mode, self.prior, batch
            )
        return TransitionCounts(n_states, n_actions, self.prior, batch)
