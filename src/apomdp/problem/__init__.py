"""The problem model: what a robot observes of its user and what it wants.

State spaces of named variables with level labels and the flat state order
(:mod:`~apomdp.problem.spaces`), the value language and value functions ``V(s)``
(:mod:`~apomdp.problem.expressions`, :mod:`~apomdp.problem.values`), transition models as
operators ``T[a, s, s']`` (:mod:`~apomdp.problem.transitions`), tabular POMDPs
(:mod:`~apomdp.problem.model`; with sparse transitions :mod:`~apomdp.problem.sparse_model`),
generative models for online planning (:mod:`~apomdp.problem.generative`) and observation
models ``Z[a, s', o]`` (:mod:`~apomdp.problem.observation`). Pure numpy; nothing here learns or
plans.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.problem.expressions import Expression, evaluate_expression, parse_expression, quoted
    from apomdp.problem.generative import GenerativeModel, TabularGenerative
    from apomdp.problem.model import TabularPOMDP, identity_observations
    from apomdp.problem.observation import FactoredObservationModel, accuracy_matrix
    from apomdp.problem.spaces import ActionSpace, StateSpace
    from apomdp.problem.sparse_model import SparsePOMDP
    from apomdp.problem.transitions import (
        DenseTransitions,
        SparseTransitions,
        TransitionOperator,
        check_stochastic,
        entropy_bits,
    )
    from apomdp.problem.values import (
        ValueFunction,
        ValueTables,
        normalized_weights,
        parse_linear_form,
        state_ranks,
        top_k_mask,
    )

#: Where each public name lives (imported on first use).
_NAMES = {
    "ActionSpace": "apomdp.problem.spaces",
    "DenseTransitions": "apomdp.problem.transitions",
    "Expression": "apomdp.problem.expressions",
    "FactoredObservationModel": "apomdp.problem.observation",
    "GenerativeModel": "apomdp.problem.generative",
    "SparsePOMDP": "apomdp.problem.sparse_model",
    "SparseTransitions": "apomdp.problem.transitions",
    "StateSpace": "apomdp.problem.spaces",
    "TabularGenerative": "apomdp.problem.generative",
    "TabularPOMDP": "apomdp.problem.model",
    "TransitionOperator": "apomdp.problem.transitions",
    "ValueFunction": "apomdp.problem.values",
    "ValueTables": "apomdp.problem.values",
    "accuracy_matrix": "apomdp.problem.observation",
    "check_stochastic": "apomdp.problem.transitions",
    "entropy_bits": "apomdp.problem.transitions",
    "evaluate_expression": "apomdp.problem.expressions",
    "identity_observations": "apomdp.problem.model",
    "normalized_weights": "apomdp.problem.values",
    "parse_expression": "apomdp.problem.expressions",
    "parse_linear_form": "apomdp.problem.values",
    "quoted": "apomdp.problem.expressions",
    "state_ranks": "apomdp.problem.values",
    "top_k_mask": "apomdp.problem.values",
}

__all__ = [
    "ActionSpace",
    "DenseTransitions",
    "Expression",
    "FactoredObservationModel",
    "GenerativeModel",
    "SparsePOMDP",
    "SparseTransitions",
    "StateSpace",
    "TabularGenerative",
    "TabularPOMDP",
    "TransitionOperator",
    "ValueFunction",
    "ValueTables",
    "accuracy_matrix",
    "check_stochastic",
    "entropy_bits",
    "evaluate_expression",
    "identity_observations",
    "normalized_weights",
    "parse_expression",
    "parse_linear_form",
    "quoted",
    "state_ranks",
    "top_k_mask",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
