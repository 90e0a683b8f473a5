"""Compiling (or loading) the kernels a solver calls, and only those, before it starts.

:data:`KERNELS` names the kernels of each solver; :func:`compile_kernels_named` compiles each
for the argument types of a 2-state workspace (:func:`kernel_calls`), which are the types
every solve passes (only sizes differ), without running anything. Each kernel then loads in
milliseconds from numba's on-disk cache in later processes.
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np

from apomdp.problem.model import TabularPOMDP
from apomdp.solvers.sarsop import backup, bounds, prune, sample, tree
from apomdp.solvers.sarsop.state import MAX_DEPTH, TrialParams

#: The kernels each solver calls from Python (SARSOP backs up a warm start's re-used points
#: node by node, then runs trials, which call ``backup`` too; PBVI never runs trials). Each
#: also compiles the kernels it calls, if they are not compiled yet.
KERNELS = {
    "sarsop": (
        "belief_hash",
        "table_add",
        "blind",
        "fib",
        "refresh",
        "prune",
        "backup",
        "run_trials",
    ),
    "pbvi": ("belief_hash", "table_add", "blind", "fib", "refresh", "backup", "prune"),
}


def tiny_pomdp() -> TabularPOMDP:
    """A 2-state POMDP (its workspace has the argument types of any solve's)."""
    t = np.broadcast_to(np.eye(2), (2, 2, 2)).copy()
    z = np.full((2, 2, 2), 0.5)
    z[0] = [[0.8, 0.2], [0.2, 0.8]]
    return TabularPOMDP(t, np.array([[0.0, 1.0], [1.0, 0.0]]), z, 0.9)


def kernel_calls(ws: tree.Workspace) -> dict[str, tuple[Any, tuple[Any, ...]]]:
    """Each kernel of a solve with arguments of the types a solve passes it (see
    :data:`KERNELS`; the workspace's constructor compiles ``new_table``)."""
    m, q = ws.model, np.zeros((ws.n_s, ws.n_a))
    acc = np.zeros((ws.n_o, ws.n_a))
    groups = (ws.model, ws.nodes, ws.lower, ws.upper, ws.caches, ws.scratch, ws.cnt)
    params = TrialParams(0, 1e-3, 0.5, 0.25, MAX_DEPTH, 1, 1e-3)
    trial_args = (params, m, ws.nodes, ws.table, *groups[2:], ws.progress)
    return {
        "belief_hash": (tree.belief_hash, (ws.nodes.B[0],)),
        "table_add": (tree.table_add, (ws.table, 0, 0)),
        "blind": (bounds.blind, (q.T.copy(), q.T.copy(), m.r.T.copy(), m, 1e-9, 1)),
        "fib": (bounds.fib, (q, q.copy(), acc, m, 1e-9, 1)),
        "refresh": (backup.refresh, (0, *groups)),
        "backup": (backup.backup, (0, *groups)),
        "prune": (prune.prune, (m, ws.nodes, ws.lower, ws.caches, ws.cnt, False)),
        "run_trials": (sample.run_trials, trial_args),
    }


def compile_kernels_named(names: tuple[str, ...] | list[str], ws: tree.Workspace) -> None:
    """Compile (or load) the kernels ``names`` for the argument types of ``ws``, running none."""
    calls = kernel_calls(ws)
    for name in names:
        dispatcher, args = calls[name]
        dispatcher.compile(tuple(nb.typeof(a) for a in args))  # type: ignore[no-untyped-call]
