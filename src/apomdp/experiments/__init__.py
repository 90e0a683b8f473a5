"""Experiments: conditions run for many simulated users, on all cores or a Ray cluster, with
their results stored and read back.

A :class:`~apomdp.experiments.condition.Condition` is one cell of a table; the runner plays its
trials in parallel chunks (:mod:`~apomdp.experiments.runner`, :mod:`~apomdp.experiments.sharing`,
:mod:`~apomdp.experiments.ray_runner`, sized by :mod:`~apomdp.experiments.budget`) and scores
them (:mod:`~apomdp.experiments.metrics`); a grid of conditions is resumable
(:mod:`~apomdp.experiments.grid`) into a results folder written by
:mod:`~apomdp.experiments.results` and read by :mod:`~apomdp.experiments.stored`. Beyond the
paper: users arriving in waves with a population prior (:mod:`~apomdp.experiments.waves`) and
the comparison with an oracle (:mod:`~apomdp.experiments.oracle`); the published Table 1 is
:mod:`~apomdp.experiments.paper`.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.experiments.condition import Condition
    from apomdp.experiments.grid import GridEntry, run_grid
    from apomdp.experiments.metrics import METRICS, Summary, summarize, trial_metrics
    from apomdp.experiments.oracle import OracleComparison, compare
    from apomdp.experiments.paper import PaperRow, paper_row
    from apomdp.experiments.ray_runner import RayRunner
    from apomdp.experiments.results import ResultStore, condition_id
    from apomdp.experiments.runner import ConditionResult, LocalRunner, run_condition
    from apomdp.experiments.stored import (
        StepSeries,
        StoredCondition,
        StoredRun,
        load_run,
        read_manifest,
    )
    from apomdp.experiments.waves import Wave, WaveResult, run_waves

#: Where each public name lives (imported on first use).
_NAMES = {
    "Condition": "apomdp.experiments.condition",
    "ConditionResult": "apomdp.experiments.runner",
    "GridEntry": "apomdp.experiments.grid",
    "LocalRunner": "apomdp.experiments.runner",
    "METRICS": "apomdp.experiments.metrics",
    "OracleComparison": "apomdp.experiments.oracle",
    "PaperRow": "apomdp.experiments.paper",
    "RayRunner": "apomdp.experiments.ray_runner",
    "ResultStore": "apomdp.experiments.results",
    "StepSeries": "apomdp.experiments.stored",
    "StoredCondition": "apomdp.experiments.stored",
    "StoredRun": "apomdp.experiments.stored",
    "Summary": "apomdp.experiments.metrics",
    "Wave": "apomdp.experiments.waves",
    "WaveResult": "apomdp.experiments.waves",
    "compare": "apomdp.experiments.oracle",
    "condition_id": "apomdp.experiments.results",
    "load_run": "apomdp.experiments.stored",
    "paper_row": "apomdp.experiments.paper",
    "read_manifest": "apomdp.experiments.stored",
    "run_condition": "apomdp.experiments.runner",
    "run_grid": "apomdp.experiments.grid",
    "run_waves": "apomdp.experiments.waves",
    "summarize": "apomdp.experiments.metrics",
    "trial_metrics": "apomdp.experiments.metrics",
}

__all__ = [
    "METRICS",
    "Condition",
    "ConditionResult",
    "GridEntry",
    "LocalRunner",
    "OracleComparison",
    "PaperRow",
    "RayRunner",
    "ResultStore",
    "StepSeries",
    "StoredCondition",
    "StoredRun",
    "Summary",
    "Wave",
    "WaveResult",
    "compare",
    "condition_id",
    "load_run",
    "paper_row",
    "read_manifest",
    "run_condition",
    "run_grid",
    "run_waves",
    "summarize",
    "trial_metrics",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
