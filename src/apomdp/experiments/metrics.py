"""Evaluation metrics of the paper (Sec. 4.2) plus the honest ones it lacks.

Definitions (docs/design.md §4):

- ``R_c`` (Eq. 14): sum over iterations of the model reward ``R(s, a)`` at the time of acting,
  bonus included;
- ``t_3`` (Eq. 15): share of the visited states (the state before each of the trial's
  iterations) that are among the 3 highest-valued states, in percent. States are ranked by the
  sum of the ``V_k`` in effect at that step; ties are broken towards the higher flat index, as
  the original plotter's reverse sort did;
- top-value share (``top_value_percent``, not in the paper): share of the visited states whose
  value (the same sum of the ``V_k``) is at least the third-largest value of that step, ties
  included, in percent. It equals ``t_3`` unless the third-largest value is shared by a state
  ranked below the top 3; then (scenario ``real``: nine states share the best value) ``t_3``
  counts only the three states the tie rule picks, this counts every tied state;
- final ``H(T)`` (Eq. 16): mean row entropy before the last sample is integrated;
- true impact: ``sum_i V(s_{i+1}) - V(s_i)`` under the weighted value the agent optimises,
  without any bonus;
- mean value: the average of that value over the visited states.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apomdp.problem.values import top_value_mask
from apomdp.simulation.episode import EpisodeBatch

FloatArray = NDArray[np.float64]

#: Metric names, in storage order (a new metric goes last, so stored columns keep their place).
METRICS = (
    "cumulative_reward",
    "top3_percent",
    "final_entropy",
    "true_impact",
    "mean_value",
    "trial_seconds",
    "top_value_percent",
)


def _top_values(batch: EpisodeBatch) -> NDArray[np.bool_]:
    """Per step, whether the state's value is at least the third-largest (ties included)."""
    if batch.top_values is not None:
        return batch.top_values
    # a batch that does not record it keeps its initial value functions for the whole trial
    top_of = top_value_mask(batch.values.sum(axis=1))
    return np.take_along_axis(top_of, batch.states[:, :-1], axis=1)


def trial_metrics(batch: EpisodeBatch) -> dict[str, FloatArray]:
    """Per-trial metrics of a batch, each an array of shape ``(B,)``, in :data:`METRICS` order."""
    return {
        "cumulative_reward": batch.rewards.sum(axis=1),
        "top3_percent": 100.0 * (batch.ranks < 3).mean(axis=1),
        "final_entropy": batch.entropy[:, -1].copy(),
        "true_impact": batch.impacts.sum(axis=1),
        "mean_value": batch.true_values.mean(axis=1),
        "trial_seconds": np.full(batch.n_trials, batch.seconds / batch.n_trials),
        "top_value_percent": 100.0 * _top_values(batch).mean(axis=1),
    }


@dataclass(frozen=True)
class Summary:
    """Mean and (population) standard deviation of a metric over trials."""

    mean: float
    std: float
    n: int

    @property
    def sem(self) -> float:
        """Standard error of the mean."""
        return self.std / np.sqrt(self.n) if self.n > 1 else float("nan")

    def as_list(self) -> list[float]:
        """``[mean, std]`` (the JSON form)."""
        return [self.mean, self.std]


def summarize(metrics: Mapping[str, FloatArray]) -> dict[str, Summary]:
    """``mu`` and ``sigma`` (``np.std``, as the original plotter) of every metric."""
    return {
        k: Summary(float(np.mean(v)), float(np.std(v)), int(np.size(v))) for k, v in metrics.items()
    }
