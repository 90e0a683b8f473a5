"""Policies: the one alpha-vector policy type every solver returns, and its files.

:class:`~apomdp.policies.alpha_vectors.AlphaVectorPolicy` (``action(belief)``,
``value(belief)``, the values of every action) and policy files
(:mod:`~apomdp.policies.files`: APPL's ``.policy`` XML and JSON).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.policies.alpha_vectors import AlphaVectorPolicy
    from apomdp.policies.files import policy_to_xml, read_policy, write_policy

#: Where each public name lives (imported on first use).
_NAMES = {
    "AlphaVectorPolicy": "apomdp.policies.alpha_vectors",
    "policy_to_xml": "apomdp.policies.files",
    "read_policy": "apomdp.policies.files",
    "write_policy": "apomdp.policies.files",
}

__all__ = [
    "AlphaVectorPolicy",
    "policy_to_xml",
    "read_policy",
    "write_policy",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
