"""Solvers: from a POMDP (or its MDP) to an alpha-vector policy.

QMDP (:mod:`~apomdp.solvers.qmdp`, the paper's fast solver, over the MDP solvers of
:mod:`~apomdp.solvers.mdp`), a native SARSOP (:mod:`~apomdp.solvers.sarsop`) and PBVI
(:mod:`~apomdp.solvers.pbvi`); :mod:`~apomdp.solvers.stopping` checks their stop rules. Online,
POMCP (:mod:`~apomdp.solvers.pomcp`) plans one decision at a time from a particle belief. They
depend on the problem model and the policy type only; the compiled kernels load on first use.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names, for type checkers; at run time they load on first use
    from apomdp.solvers.mdp import (
        MDPSolution,
        MDPSolver,
        PolicyIteration,
        ValueIteration,
        default_mdp_solver,
    )
    from apomdp.solvers.pbvi import PBVISolver
    from apomdp.solvers.pomcp import POMCP, BeliefDepletedError, BeliefUpdateCounts, Decision
    from apomdp.solvers.qmdp import QMDPResult, QMDPSolver
    from apomdp.solvers.sarsop import SARSOPSolver

#: Where each public name lives (imported on first use).
_NAMES = {
    "BeliefDepletedError": "apomdp.solvers.pomcp",
    "BeliefUpdateCounts": "apomdp.solvers.pomcp",
    "Decision": "apomdp.solvers.pomcp",
    "MDPSolution": "apomdp.solvers.mdp",
    "MDPSolver": "apomdp.solvers.mdp",
    "PBVISolver": "apomdp.solvers.pbvi",
    "POMCP": "apomdp.solvers.pomcp",
    "PolicyIteration": "apomdp.solvers.mdp",
    "QMDPResult": "apomdp.solvers.qmdp",
    "QMDPSolver": "apomdp.solvers.qmdp",
    "SARSOPSolver": "apomdp.solvers.sarsop",
    "ValueIteration": "apomdp.solvers.mdp",
    "default_mdp_solver": "apomdp.solvers.mdp",
}

__all__ = [
    "POMCP",
    "BeliefDepletedError",
    "BeliefUpdateCounts",
    "Decision",
    "MDPSolution",
    "MDPSolver",
    "PBVISolver",
    "PolicyIteration",
    "QMDPResult",
    "QMDPSolver",
    "SARSOPSolver",
    "ValueIteration",
    "default_mdp_solver",
]


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_NAMES[name]), name)
    globals()[name] = value
    return value
