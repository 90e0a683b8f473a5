"""Learning a user's reactions: the transition learners of the alphaPOMDP loop.

Count histograms ``N[a, s, s']`` with a prior pseudo-count (:mod:`~apomdp.learning.counts`,
paper Eq. 12-13), forgetting and windows (:mod:`~apomdp.learning.forgetting`), factored
models (:mod:`~apomdp.learning.factored`), the learner configuration
(:mod:`~apomdp.learning.learners`), Dirichlet arithmetic (:mod:`~apomdp.learning.dirichlet`),
sample checks (:mod:`~apomdp.learning.samples`) and per-user random streams
(:mod:`~apomdp.learning.streams`).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.learning.counts import TransitionCounts
    from apomdp.learning.dirichlet import (
        check_population_counts,
        check_positive,
        dirichlet_information_gain,
        dirichlet_multinomial_log_pmf,
        sample_dirichlet_rows,
        xlog2x,
    )
    from apomdp.learning.factored import (
        FactoredCounts,
        FactoredTransitions,
        check_parents,
        parents_from_names,
    )
    from apomdp.learning.forgetting import DecayingCounts, ForgettingMode, WindowedCounts
    from apomdp.learning.learners import (
        InformationGain,
        Learning,
        PosteriorSampling,
        TransitionLearner,
        VisitCounts,
    )
    from apomdp.learning.samples import check_samples
    from apomdp.learning.streams import BatchRandom, StreamState

#: Where each public name lives (imported on first use).
_NAMES = {
    "BatchRandom": "apomdp.learning.streams",
    "DecayingCounts": "apomdp.learning.forgetting",
    "FactoredCounts": "apomdp.learning.factored",
    "FactoredTransitions": "apomdp.learning.factored",
    "ForgettingMode": "apomdp.learning.forgetting",
    "InformationGain": "apomdp.learning.learners",
    "Learning": "apomdp.learning.learners",
    "PosteriorSampling": "apomdp.learning.learners",
    "StreamState": "apomdp.learning.streams",
    "TransitionCounts": "apomdp.learning.counts",
    "TransitionLearner": "apomdp.learning.learners",
    "VisitCounts": "apomdp.learning.learners",
    "WindowedCounts": "apomdp.learning.forgetting",
    "check_parents": "apomdp.learning.factored",
    "check_population_counts": "apomdp.learning.dirichlet",
    "check_positive": "apomdp.learning.dirichlet",
    "check_samples": "apomdp.learning.samples",
    "dirichlet_information_gain": "apomdp.learning.dirichlet",
    "dirichlet_multinomial_log_pmf": "apomdp.learning.dirichlet",
    "parents_from_names": "apomdp.learning.factored",
    "sample_dirichlet_rows": "apomdp.learning.dirichlet",
    "xlog2x": "apomdp.learning.dirichlet",
}

__all__ = [
    "BatchRandom",
    "DecayingCounts",
    "FactoredCounts",
    "FactoredTransitions",
    "ForgettingMode",
    "InformationGain",
    "Learning",
    "PosteriorSampling",
    "StreamState",
    "TransitionCounts",
    "TransitionLearner",
    "VisitCounts",
    "WindowedCounts",
    "check_parents",
    "check_population_counts",
    "check_positive",
    "check_samples",
    "dirichlet_information_gain",
    "dirichlet_multinomial_log_pmf",
    "parents_from_names",
    "sample_dirichlet_rows",
    "xlog2x",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
