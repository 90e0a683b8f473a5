"""Reward schemes: SVR (Eq. 8), ISVR (Eq. 10), MSVR (Eq. 11) and a plain ``R[s, a]``.

All three αPOMDP rewards are one formula,

``R(s, a) = sum_k w_k * sum_s' P(s'|s,a) (V_k(s') - V_k(s)) + beta * H(P(.|s,a))``,

with ``K = 1, w = 1, beta = 0`` for SVR, ``K = 1, beta = info_weight`` for ISVR and ``K >= 1``
for MSVR. Because it is linear in the ``V_k``, it equals the single-function form on the
effective value ``V_w = sum_k w_k V_k``; :class:`StateValueReward` computes it that way for all
``(s, a)`` at once through :meth:`TransitionOperator.expectation`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apomdp.errors import ValidationError
from apomdp.problem.transitions import TransitionOperator
from apomdp.problem.values import ValueFunction
from apomdp.rewards.bonuses import EntropyBonus, ShapedReward
from apomdp.rewards.schemes import ActionRule, RewardScheme

FloatArray = NDArray[np.float64]


def _as_values(v: ValueFunction | ArrayLike) -> FloatArray:
    if isinstance(v, ValueFunction):
        return v.values
    arr = np.asarray(v, dtype=np.float64)
    if arr.ndim < 1 or not np.all(np.isfinite(arr)):
        raise ValidationError("values", "must be a finite array of shape (..., S)")
    return arr


@dataclass(frozen=True, eq=False)
class StateValueReward:
    """The state-value reward family (SVR / ISVR / MSVR).

    Parameters
    ----------
    values
        ``V_k(s)`` with shape ``batch + (K, S)``.
    weights
        ``w_k`` with shape ``batch + (K,)``.
    info_weight
        ``beta``, the weight of the entropy (information) term, in reward units per bit.
    """

    values: FloatArray
    weights: FloatArray
    info_weight: float = 0.0
    _effective: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        v = np.array(self.values, dtype=np.float64)
        w = np.array(self.weights, dtype=np.float64)
        if v.ndim < 2:
            raise ValidationError("values", f"must have shape (..., K, S), got {v.shape}")
        if w.shape != v.shape[:-1]:
            raise ValidationError("weights", f"must have shape {v.shape[:-1]}, got {w.shape}")
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(w))):
            raise ValidationError("values", "values and weights must be finite")
        if not np.isfinite(self.info_weight) or self.info_weight < 0:
            raise ValidationError("info_weight", f"must be >= 0, got {self.info_weight}")
        vw = np.asarray((w[..., :, None] * v).sum(axis=-2), dtype=np.float64)
        for a in (v, w, vw):
            a.setflags(write=False)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "info_weight", float(self.info_weight))
        object.__setattr__(self, "_effective", vw)

    @property
    def effective_values(self) -> FloatArray:
        """``V_w(s) = sum_k w_k V_k(s)``, shape ``batch + (S,)`` (read-only)."""
        return self._effective

    def matrix(self, transitions: TransitionOperator) -> FloatArray:
        """``R[..., s, a]`` for the given transition model."""
        vw = self.effective_values
        if vw.shape[-1] != transitions.n_states:
            raise ValidationError(
                "values", f"defined on {vw.shape[-1]} states, the model has {transitions.n_states}"
            )
        r = transitions.expectation(vw) - vw[..., :, None]
        if self.info_weight:
            r = r + self.info_weight * transitions.entropy()
        return np.asarray(r, dtype=np.float64)

    def optimistic(self, n_actions: int, discount: float) -> tuple[FloatArray, FloatArray]:
        """The most a pair can be worth, for R-MAX: ``(r_opt[..., s, a], continuation[...])``.

        In SVR units an action that reached the most valuable state and stayed there forever
        is worth ``Q = V_max - V(s)`` (Eq. 8 telescopes), which is the reward
        ``V_max - V(s)`` followed by a continuation value of 0.
        """
        vw = self.effective_values
        r = np.repeat((vw.max(axis=-1, keepdims=True) - vw)[..., None], n_actions, axis=-1)
        return np.asarray(r, dtype=np.float64), np.zeros(vw.shape[:-1])


def SVR(values: ValueFunction | ArrayLike) -> StateValueReward:
    """State Value Reward (Eq. 8): expected impact ``sum P(s'|s,a) (V(s') - V(s))``."""
    v = _as_values(values)
    return StateValueReward(v[..., None, :], np.ones((*v.shape[:-1], 1)), 0.0)


def ISVR(values: ValueFunction | ArrayLike, info_weight: float = 1.0) -> StateValueReward:
    """SVR plus the entropy of ``P(.|s,a)`` in bits, weighted by ``info_weight`` (Eq. 10)."""
    v = _as_values(values)
    return StateValueReward(v[..., None, :], np.ones((*v.shape[:-1], 1)), info_weight)


def MSVR(
    values: Sequence[ValueFunction] | ArrayLike,
    weights: ArrayLike,
    info_weight: float = 1.0,
) -> StateValueReward:
    """Weighted sum of SVRs over several ``V_k`` plus the entropy term (Eq. 11).

    Parameters
    ----------
    values
        A sequence of value functions, or an array ``batch + (K, S)``.
    weights
        ``w_k``, shape ``batch + (K,)``; used as given (normalise beforehand if wanted).
    info_weight
        Weight of the entropy term.
    """
    if isinstance(values, Sequence) and values and isinstance(values[0], ValueFunction):
        v = np.stack([_as_values(x) for x in values])
    else:
        v = _as_values(values)  # type: ignore[arg-type]
    return StateValueReward(v, np.asarray(weights, dtype=np.float64), info_weight)


@dataclass(frozen=True, eq=False)
class FixedReward:
    """A user-given reward matrix ``R[..., s, a]`` that does not depend on the model."""

    rewards: FloatArray

    def __post_init__(self) -> None:
        r = np.array(self.rewards, dtype=np.float64)
        if r.ndim < 2 or not np.all(np.isfinite(r)):
            raise ValidationError("rewards", "must be a finite array of shape (..., S, A)")
        r.setflags(write=False)
        object.__setattr__(self, "rewards", r)

    def matrix(self, transitions: TransitionOperator) -> FloatArray:
        """The stored matrix (checked against the model's shape)."""
        want = (transitions.n_states, transitions.n_actions)
        if self.rewards.shape[-2:] != want:
            raise ValidationError("rewards", f"must end in shape {want}, got {self.rewards.shape}")
        return np.array(np.broadcast_to(self.rewards, (*transitions.batch_shape, *want)))

    def optimistic(self, n_actions: int, discount: float) -> tuple[FloatArray, FloatArray]:
        """For R-MAX: the reward ``R_max`` and the continuation ``R_max / (1 - gamma)``."""
        r_max = self.rewards.max(axis=(-1, -2))
        r = np.broadcast_to(r_max[..., None, None], self.rewards.shape)
        return np.array(r, dtype=np.float64), np.asarray(r_max / (1.0 - discount))


@dataclass(frozen=True)
class StateValueFamily:
    """A recipe for :class:`StateValueReward` when the value functions vary per user.

    The experiment runner draws ``V_k`` per trial and calls :meth:`build` on the whole batch.

    Parameters
    ----------
    name
        Label (``"svr"``, ``"isvr"``, ``"msvr"``).
    n_functions
        ``K`` random value functions per trial (used when the scenario fixes none).
    info_weight
        ``beta``: 0 for SVR, 1 for ISVR and MSVR in the paper.
    """

    name: str
    n_functions: int = 1
    info_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.n_functions < 1:
            raise ValidationError("n_functions", f"must be >= 1, got {self.n_functions}")
        if not (np.isfinite(self.info_weight) and self.info_weight >= 0):
            raise ValidationError("info_weight", f"must be >= 0, got {self.info_weight}")

    def build(self, values: ArrayLike, weights: ArrayLike) -> StateValueReward:
        """The reward for value functions ``batch + (K, S)`` and weights ``batch + (K,)``."""
        return StateValueReward(
            np.asarray(values, dtype=np.float64),
            np.asarray(weights, dtype=np.float64),
            self.info_weight,
        )

    def build_fixed(self, rewards: ArrayLike) -> RewardScheme:
        """The same scheme on a known reward ``R[..., s, a]`` (benchmark MDPs): ``R`` plus the
        entropy term weighted by ``info_weight``."""
        base = FixedReward(np.asarray(rewards, dtype=np.float64))
        return ShapedReward(base, EntropyBonus(), self.info_weight) if self.info_weight else base

    def params(self) -> dict[str, Any]:
        """Knobs beyond the paper's (none: the paper's schemes are described by their fields)."""
        return {}

    def action_rule(self) -> ActionRule | None:
        """No exploration rule: act greedily on the policy."""
        return None

    @property
    def needs_true_model(self) -> bool:
        """False: these schemes learn the model."""
        return False
