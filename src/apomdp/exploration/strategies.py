"""The exploration strategies as reward families: what the registry builds for each name.

A family is the per-condition recipe (:class:`~apomdp.rewards.schemes.RewardFamily`): given a batch
of users' value functions (or a benchmark's known reward) it builds the scheme, and it says how
the strategy acts (an action rule) and whether it needs the simulated user's true dynamics.
Knobs with a size are in V units (see :func:`~apomdp.exploration.schemes.reward_units`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from apomdp.errors import ValidationError
from apomdp.exploration.optimistic import RMaxReward
from apomdp.exploration.schemes import (
    EpsilonGreedy,
    PosteriorSamplingReward,
    TrueModelReward,
    reward_units,
)
from apomdp.rewards.bonuses import BEBBonus, InformationGainBonus, MBIEBonus, ShapedReward
from apomdp.rewards.schemes import ActionRule, RewardScheme
from apomdp.rewards.state_value import FixedReward, StateValueReward


@dataclass(frozen=True)
class ExplorationFamily:
    """Common part of the strategy families (see :class:`~apomdp.rewards.schemes.RewardFamily`).

    Subclasses wrap a base reward (SVR on the trial's value functions, or a known ``R``) in
    :meth:`wrap`; knobs are recorded by :meth:`params`.
    """

    name: str = field(default="", init=False)

    @property
    def n_functions(self) -> int:
        """One random value function per trial."""
        return 1

    @property
    def info_weight(self) -> float:
        """No entropy term."""
        return 0.0

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """The strategy's scheme on a base reward."""
        raise NotImplementedError

    def build(self, values: ArrayLike, weights: ArrayLike) -> RewardScheme:
        """The scheme for value functions ``batch + (K, S)`` and weights ``batch + (K,)``."""
        return self.wrap(
            StateValueReward(
                np.asarray(values, dtype=np.float64), np.asarray(weights, dtype=np.float64), 0.0
            )
        )

    def build_fixed(self, rewards: ArrayLike) -> RewardScheme:
        """The scheme for a known reward ``R[..., s, a]``."""
        return self.wrap(FixedReward(np.asarray(rewards, dtype=np.float64)))

    def params(self) -> dict[str, Any]:
        """Knob values (plain data)."""
        return {}

    def action_rule(self) -> ActionRule | None:
        """Greedy acting."""
        return None

    @property
    def needs_true_model(self) -> bool:
        """Only the oracle does."""
        return False


def _positive(value: float, name: str, allow_zero: bool = True) -> float:
    v = float(value)
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        raise ValidationError(name, f"must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return v


@dataclass(frozen=True)
class CountBonusFamily(ExplorationFamily):
    """SVR + ``beta * f(n(s, a))``: MBIE-EB (``f = 1/sqrt(n)``) or BEB (``f = 1/(1+n)``).

    Parameters
    ----------
    bonus
        :class:`~apomdp.rewards.bonuses.MBIEBonus` or :class:`~apomdp.rewards.bonuses.BEBBonus`
        (the family is named after it).
    beta_v
        Bonus weight in V units (points of ``V`` per bonus unit).
    discount
        ``gamma``, to convert ``beta_v`` into reward units.
    """

    bonus: MBIEBonus | BEBBonus = field(default_factory=MBIEBonus)
    beta_v: float = 0.0
    discount: float = 0.95

    def __post_init__(self) -> None:
        if not isinstance(self.bonus, MBIEBonus | BEBBonus):
            raise ValidationError("bonus", f"must be a count bonus, got {self.bonus!r}")
        _positive(self.beta_v, "beta_v")
        object.__setattr__(self, "name", self.bonus.name)

    @property
    def beta(self) -> float:
        """The weight in reward units, ``beta_v * (1 - gamma)``."""
        return reward_units(self.beta_v, self.discount)

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """``ShapedReward(base, bonus, beta)``."""
        return ShapedReward(base, self.bonus, self.beta)

    def params(self) -> dict[str, Any]:
        """``beta_v`` and the derived ``beta``."""
        return {"beta_v": self.beta_v, "beta": self.beta}


@dataclass(frozen=True)
class InformationGainFamily(ExplorationFamily):
    """ISVR with the Dirichlet expected information gain instead of the entropy (``isvr-ig``).

    Parameters
    ----------
    info_weight_v
        Weight in V units per bit of expected information gain.
    discount
        ``gamma`` (``weight_per_bit = info_weight_v * (1 - gamma)``).
    """

    info_weight_v: float = 20.0
    discount: float = 0.95

    def __post_init__(self) -> None:
        _positive(self.info_weight_v, "info_weight_v")
        object.__setattr__(self, "name", "isvr-ig")

    @property
    def weight_per_bit(self) -> float:
        """Reward units per bit."""
        return reward_units(self.info_weight_v, self.discount)

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """``ShapedReward(base, InformationGainBonus(), weight_per_bit)``."""
        return ShapedReward(base, InformationGainBonus(), self.weight_per_bit)

    def params(self) -> dict[str, Any]:
        """``info_weight_v`` and the derived weight per bit."""
        return {"info_weight_v": self.info_weight_v, "weight_per_bit": self.weight_per_bit}


@dataclass(frozen=True)
class RMaxFamily(ExplorationFamily):
    """R-MAX: pairs visited fewer than ``m`` times are optimistic (see :class:`RMaxReward`)."""

    m: float = 1.0
    discount: float = 0.95

    def __post_init__(self) -> None:
        if not (np.isfinite(self.m) and self.m >= 1):
            raise ValidationError("m", f"must be >= 1, got {self.m!r}")
        object.__setattr__(self, "name", "rmax")

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """``RMaxReward(base, m, gamma)``."""
        return RMaxReward(base, self.m, self.discount)

    def params(self) -> dict[str, Any]:
        """``m``."""
        return {"m": self.m}


@dataclass(frozen=True)
class PosteriorSamplingFamily(ExplorationFamily):
    """PSRL with a Dirichlet prior of ``pseudo_count`` per cell (see
    :class:`PosteriorSamplingReward`)."""

    pseudo_count: float = 1e-3

    def __post_init__(self) -> None:
        _positive(self.pseudo_count, "pseudo_count", allow_zero=False)
        object.__setattr__(self, "name", "psrl")

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """``PosteriorSamplingReward(base, pseudo_count)``."""
        return PosteriorSamplingReward(base, self.pseudo_count)

    def params(self) -> dict[str, Any]:
        """``pseudo_count``."""
        return {"pseudo_count": self.pseudo_count}


@dataclass(frozen=True)
class EpsilonGreedyFamily(ExplorationFamily):
    """SVR acted epsilon-greedily (see :class:`EpsilonGreedy`)."""

    epsilon: float = 0.1

    def __post_init__(self) -> None:
        EpsilonGreedy(self.epsilon)
        object.__setattr__(self, "name", "egreedy")

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """The base reward itself."""
        return base

    def params(self) -> dict[str, Any]:
        """``epsilon``."""
        return {"epsilon": self.epsilon}

    def action_rule(self) -> ActionRule:
        """:class:`EpsilonGreedy`."""
        return EpsilonGreedy(self.epsilon)


@dataclass(frozen=True)
class OracleFamily(ExplorationFamily):
    """The oracle (see :class:`TrueModelReward`); the simulation binds the true dynamics.

    Parameters
    ----------
    functions
        ``K`` random value functions per trial, combined with their weights: the ``K`` of the
        strategy the oracle is the yardstick of (MSVR's 3), so that both meet the same
        ``V_w(s)`` on the same seeds.
    """

    functions: int = 1

    def __post_init__(self) -> None:
        k = self.functions
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise ValidationError("n_functions", f"must be an integer >= 1, got {k!r}")
        object.__setattr__(self, "name", "oracle")

    @property
    def n_functions(self) -> int:
        """``K`` (see ``functions``)."""
        return int(self.functions)

    def wrap(self, base: StateValueReward | FixedReward) -> RewardScheme:
        """``TrueModelReward(base)`` (unbound)."""
        return TrueModelReward(base)

    @property
    def needs_true_model(self) -> bool:
        """True."""
        return True
