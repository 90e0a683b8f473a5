"""Learning across users: the population priors a new user's learner starts from.

Fitting a pooled prior (:mod:`~apomdp.priors.pooled`) or a mixture of user types
(:mod:`~apomdp.priors.mixture`) from earlier users' counts, the choice between them
(:mod:`~apomdp.priors.population`), and the learners that start from a prior, flat or factored
(:mod:`~apomdp.priors.prior_counts`, :mod:`~apomdp.priors.factored`).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.priors.factored import FactoredMixtureCounts, FactoredPriorCounts, FactorLayout
    from apomdp.priors.mixture import (
        MixturePrior,
        fit_mixture_prior,
        planning_counts,
        type_posterior,
    )
    from apomdp.priors.pooled import PooledPrior, fit_pooled_prior
    from apomdp.priors.population import (
        PopulationPrior,
        check_kind,
        fit_population_prior,
        user_counts,
    )
    from apomdp.priors.prior_counts import MixtureCounts, PriorCounts, TypedLearner, TypePosterior

#: Where each public name lives (imported on first use).
_NAMES = {
    "FactorLayout": "apomdp.priors.factored",
    "FactoredMixtureCounts": "apomdp.priors.factored",
    "FactoredPriorCounts": "apomdp.priors.factored",
    "MixtureCounts": "apomdp.priors.prior_counts",
    "MixturePrior": "apomdp.priors.mixture",
    "PooledPrior": "apomdp.priors.pooled",
    "PopulationPrior": "apomdp.priors.population",
    "PriorCounts": "apomdp.priors.prior_counts",
    "TypePosterior": "apomdp.priors.prior_counts",
    "TypedLearner": "apomdp.priors.prior_counts",
    "check_kind": "apomdp.priors.population",
    "fit_mixture_prior": "apomdp.priors.mixture",
    "fit_pooled_prior": "apomdp.priors.pooled",
    "fit_population_prior": "apomdp.priors.population",
    "planning_counts": "apomdp.priors.mixture",
    "type_posterior": "apomdp.priors.mixture",
    "user_counts": "apomdp.priors.population",
}

__all__ = [
    "FactorLayout",
    "FactoredMixtureCounts",
    "FactoredPriorCounts",
    "MixtureCounts",
    "MixturePrior",
    "PooledPrior",
    "PopulationPrior",
    "PriorCounts",
    "TypePosterior",
    "TypedLearner",
    "check_kind",
    "fit_mixture_prior",
    "fit_pooled_prior",
    "fit_population_prior",
    "planning_counts",
    "type_posterior",
    "user_counts",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
