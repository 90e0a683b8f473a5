"""Exploration bonuses per state-action pair, and a reward shaped by one.

A bonus reads the learned model: the entropy of the mean row (the paper's information term,
Eq. 9), the expected information gain of one more sample, or a function of the visits
``n(s, a)`` (MBIE-EB, BEB). :class:`ShapedReward` adds a weighted bonus to a base reward.
What a bonus needs from the model is a protocol of :mod:`apomdp.learning.learners`, so a model
without it is refused with a message instead of failing deep inside.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.learning.learners import InformationGain, VisitCounts
from apomdp.problem.transitions import TransitionOperator
from apomdp.rewards.schemes import RewardScheme

FloatArray = NDArray[np.float64]


class Bonus(Protocol):
    """An exploration bonus per state-action pair, computed from the learned model."""

    @property
    def name(self) -> str:
        """Short label."""
        ...

    def values(self, transitions: TransitionOperator) -> FloatArray:
        """Bonus of every pair, shape ``batch + (S, A)``."""
        ...


def _needs(kind: str, bonus: str) -> ValidationError:
    return ValidationError("reward", f"the {bonus} bonus needs a learned model ({kind})")


@dataclass(frozen=True)
class EntropyBonus:
    """The paper's information term: the entropy in bits of the mean row (Eq. 9)."""

    name: str = "entropy"

    def values(self, transitions: TransitionOperator) -> FloatArray:
        """``H(P(. | s, a))`` in bits."""
        return transitions.entropy()


@dataclass(frozen=True)
class InformationGainBonus:
    """The expected information gain (bits) of one more sample of the pair (Dirichlet posterior).

    Unlike the entropy of the mean row, it vanishes as a pair is sampled, even when the user's
    reaction is random (no "noisy TV" trap).
    """

    name: str = "information gain"

    def values(self, transitions: TransitionOperator) -> FloatArray:
        """``I(s'; theta_{s,a})`` in bits."""
        if not isinstance(transitions, InformationGain):
            raise _needs("a posterior per row", self.name)
        return np.asarray(transitions.information_gain(), dtype=np.float64)


def _visits(transitions: TransitionOperator, bonus: str) -> FloatArray:
    if not isinstance(transitions, VisitCounts):
        raise _needs("visit counts", bonus)
    return np.asarray(transitions.visits(), dtype=np.float64)


@dataclass(frozen=True)
class MBIEBonus:
    """MBIE-EB's bonus (Strehl & Littman 2008): ``1 / sqrt(n(s, a))``.

    An unvisited pair counts as visited once: its bonus is that of ``n = 1``, its expected
    impact the prior's.
    """

    name: str = "mbie-eb"

    def values(self, transitions: TransitionOperator) -> FloatArray:
        """``1 / sqrt(max(n, 1))``."""
        n = _visits(transitions, self.name)
        return np.asarray(1.0 / np.sqrt(np.maximum(n, 1.0)), dtype=np.float64)


@dataclass(frozen=True)
class BEBBonus:
    """BEB's bonus (Kolter & Ng 2009): ``1 / (1 + n(s, a))``."""

    name: str = "beb"

    def values(self, transitions: TransitionOperator) -> FloatArray:
        """``1 / (1 + n)``."""
        n = _visits(transitions, self.name)
        return np.asarray(1.0 / (1.0 + n), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class ShapedReward:
    """A base reward plus a weighted exploration bonus: ``R = base + weight * bonus``.

    Parameters
    ----------
    base
        SVR (:class:`~apomdp.rewards.state_value.StateValueReward` without information term) or a
        :class:`~apomdp.rewards.state_value.FixedReward`.
    bonus
        The bonus.
    weight
        Reward units per bonus unit (``>= 0``).
    """

    base: RewardScheme
    bonus: Bonus
    weight: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.weight) and self.weight >= 0):
            raise ValidationError("weight", f"must be >= 0, got {self.weight}")

    def matrix(self, transitions: TransitionOperator) -> FloatArray:
        """``base.matrix(T) + weight * bonus(T)``."""
        r = self.base.matrix(transitions)
        if self.weight:
            r = r + self.weight * self.bonus.values(transitions)
        return np.asarray(r, dtype=np.float64)
