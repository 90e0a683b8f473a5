"""SARSOP (Kurniawati, Hsu & Lee, RSS 2008): point-based POMDP planning over the reachable space."""

from apomdp.solvers.sarsop.solver import (
    EXACT_MDP_MAX_STATES,
    MAX_DEPTH,
    BoundsRecord,
    SARSOPPlan,
    SARSOPResult,
    SARSOPSolver,
    compile_kernels,
)

__all__ = [
    "EXACT_MDP_MAX_STATES",
    "MAX_DEPTH",
    "BoundsRecord",
    "SARSOPPlan",
    "SARSOPResult",
    "SARSOPSolver",
    "compile_kernels",
]
