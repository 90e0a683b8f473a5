"""The oracle baseline and the honest metrics measured against it.

The oracle (:class:`~apomdp.exploration.strategies.OracleFamily`) plans on the simulated user's true
dynamics. Run on the same seeds as a strategy, trial ``i`` meets the same user, start state and
value functions (the strategy's own random draws come from a separate stream), so per-trial
differences are paired:

- ``regret``: the oracle's cumulative true value minus the strategy's, after every iteration
  (``sum_{j <= i} V(s^oracle_j) - V(s_j)``; for a benchmark MDP the true expected reward);
- ``t_3 / t_3(oracle)``: the share of time in the top-3 states relative to the oracle's (the
  ratio of the means over trials, with a delta-method 95 % interval from the paired trials).

:func:`oracle_condition` builds the oracle's twin of a condition and :func:`oracle_key` says
which conditions share an oracle.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.agent.schedule import Every
from apomdp.errors import ValidationError
from apomdp.experiments.condition import Condition
from apomdp.exploration.strategies import OracleFamily
from apomdp.learning.learners import Learning
from apomdp.solvers.qmdp import QMDPSolver

FloatArray = NDArray[np.float64]

#: Condition parameters that must match for the oracle's trials to be the strategy's users.
ORACLE_KEY = (
    "scenario",
    "scenario_sha",
    "users",
    "n_functions",
    "seed",
    "iterations",
    "value_period",
    "discount",
    "observation_accuracy",
)
#: z of a two-sided 95 % normal interval.
Z95 = 1.959963984540054


def oracle_key(params: Mapping[str, Any]) -> str:
    """The parameters that decide which oracle a condition is compared with, as a string."""
    return json.dumps({k: params.get(k) for k in ORACLE_KEY}, sort_keys=True)


def oracle_condition(condition: Condition) -> Condition:
    """The oracle on the same scenario, users, seeds, iterations, ``t_V(s)`` and ``gamma``.

    It plans with QMDP on the true dynamics and is re-solved only when they or ``V`` change
    (its schedule asks every step; unchanged re-plans are skipped). It draws as many value
    functions as the condition's reward (MSVR: 3, weighted), so it pursues the same ``V_w``.
    """
    return dataclasses.replace(
        condition,
        reward=OracleFamily(condition.reward.n_functions),
        planner=QMDPSolver(),
        schedule=Every(1),
        learning=Learning(prior=condition.learning.prior),
        population_prior="none",
    )


@dataclass(frozen=True)
class Interval:
    """A mean with a 95 % confidence interval."""

    mean: float
    low: float
    high: float
    n: int

    def as_list(self) -> list[float]:
        """``[mean, low, high]`` (the JSON form)."""
        return [self.mean, self.low, self.high]


def mean_interval(x: FloatArray) -> Interval:
    """Mean and normal 95 % interval (``1.96 * std / sqrt(n)``) of a sample."""
    a = np.asarray(x, dtype=np.float64)
    n = int(a.size)
    m = float(a.mean())
    half = Z95 * float(a.std(ddof=1)) / math.sqrt(n) if n > 1 else math.nan
    return Interval(m, m - half, m + half, n)


def _paired(agent: FloatArray, oracle: FloatArray, what: str) -> tuple[FloatArray, FloatArray]:
    a = np.asarray(agent, dtype=np.float64)
    o = np.asarray(oracle, dtype=np.float64)
    if a.shape[1:] != o.shape[1:]:
        raise ValidationError(what, f"shapes differ: {a.shape} and {o.shape}")
    if o.shape[0] < a.shape[0]:
        raise ValidationError(what, f"the oracle has {o.shape[0]} trials, need {a.shape[0]}")
    return a, o[: a.shape[0]]


def regret_curves(agent_values: FloatArray, oracle_values: FloatArray) -> FloatArray:
    """Cumulative regret per trial and iteration, ``(trials, n)``.

    Parameters
    ----------
    agent_values, oracle_values
        True value per step ``(trials, n)`` of the strategy and of the oracle (same seeds;
        the oracle may have more trials, the first ones are used).
    """
    a, o = _paired(agent_values, oracle_values, "true_values")
    return np.asarray(np.cumsum(o - a, axis=1), dtype=np.float64)


def regret_band(curves: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mean and 95 % interval of regret curves over trials, each ``(n,)``."""
    c = np.asarray(curves, dtype=np.float64)
    m = c.mean(axis=0)
    if c.shape[0] < 2:
        return m, m.copy(), m.copy()
    half = Z95 * c.std(axis=0, ddof=1) / math.sqrt(c.shape[0])
    return m, m - half, m + half


def ratio_interval(agent: FloatArray, oracle: FloatArray) -> Interval:
    """``mean(agent) / mean(oracle)`` over paired trials, with a delta-method 95 % interval."""
    a, o = _paired(agent[:, None], oracle[:, None], "top3_percent")
    a, o = a[:, 0], o[:, 0]
    n = a.size
    ma, mo = float(a.mean()), float(o.mean())
    if mo == 0:
        return Interval(math.nan, math.nan, math.nan, n)
    r = ma / mo
    if n < 2:
        return Interval(r, math.nan, math.nan, n)
    cov = np.cov(a, o, ddof=1)
    var = (cov[0, 0] - 2 * r * cov[0, 1] + r * r * cov[1, 1]) / (mo * mo * n)
    half = Z95 * math.sqrt(max(var, 0.0))
    return Interval(r, r - half, r + half, n)


@dataclass(frozen=True)
class OracleComparison:
    """A strategy against the oracle on the same users.

    Attributes
    ----------
    regret
        Final cumulative regret (true value), mean and 95 % interval over trials.
    top3_ratio
        ``t_3 / t_3(oracle)``.
    top3_gap
        ``t_3(oracle) - t_3`` in percentage points (paired), mean and interval.
    oracle_top3
        The oracle's ``t_3`` over the same trials.
    """

    regret: Interval
    top3_ratio: Interval
    top3_gap: Interval
    oracle_top3: Interval

    def as_dict(self) -> dict[str, list[float]]:
        """JSON form: every field as ``[mean, low, high]``."""
        return {f.name: getattr(self, f.name).as_list() for f in dataclasses.fields(self)}


def compare(
    agent_top3: FloatArray,
    agent_values: FloatArray,
    oracle_top3: FloatArray,
    oracle_values: FloatArray,
) -> OracleComparison:
    """Regret and ``t_3`` ratio of a strategy (per-trial ``t_3``, per-step true values)."""
    curves = regret_curves(agent_values, oracle_values)
    a, o = _paired(agent_top3[:, None], oracle_top3[:, None], "top3_percent")
    return OracleComparison(
        mean_interval(curves[:, -1]),
        ratio_interval(a[:, 0], o[:, 0]),
        mean_interval(o[:, 0] - a[:, 0]),
        mean_interval(o[:, 0]),
    )
