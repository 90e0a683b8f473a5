"""Point-based value iteration (Pineau, Gordon & Thrun 2003), a baseline sharing SARSOP's code.

The belief set starts at ``b0``; each round backs up every belief (newest first) a few times
and then expands the set: for every belief and action one successor is sampled and the one
farthest (L1) from the set is added. The same compiled backup as SARSOP's maintains both bounds,
so PBVI reports a valid upper bound too.

It stops when the gap at ``b0`` is within ``precision``, at the ``timeout``, or when the gap has
stalled: it has not shrunk by more than ``stall_tolerance`` of itself for ``stall_iterations``
rounds (a full belief set whose backups have converged never closes the gap).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from apomdp.errors import ValidationError
from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.problem.model import TabularPOMDP
from apomdp.problem.sparse_model import SparsePOMDP
from apomdp.solvers.sarsop.backup import backup_node, refresh_node, root_bounds
from apomdp.solvers.sarsop.bounds import blind_policy_vectors, initial_upper_bound
from apomdp.solvers.sarsop.prune import prune_vectors
from apomdp.solvers.sarsop.results import BoundsRecord, SARSOPResult, StopReason
from apomdp.solvers.sarsop.solver import compile_kernels
from apomdp.solvers.sarsop.state import (
    N_BACKUPS,
    N_NODES,
    N_VECTORS,
    N_VECTORS_PRUNED,
)
from apomdp.solvers.sarsop.tree import Workspace
from apomdp.solvers.stopping import check_stall_rule


@dataclass(frozen=True)
class PBVISolver:
    """PBVI configuration.

    Parameters
    ----------
    precision
        Stop when the gap at ``b0`` is at most this.
    timeout
        Wall-time limit in seconds.
    max_beliefs
        Stop expanding the belief set beyond this many points.
    sweeps
        Backup sweeps over the set per round.
    seed
        Seed of the expansion's sampling.
    stall_iterations
        Stop (``stopped == "stalled"``) once this many rounds in a row have not shrunk the gap
        at ``b0`` by more than ``stall_tolerance`` of the gap it had when it last did
        (``None``: never). Rounds are counted, not seconds, so results are reproducible.
    stall_tolerance
        The relative shrinking of the gap that counts as progress for ``stall_iterations``.
    """

    precision: float = 1e-3
    timeout: float | None = None
    max_beliefs: int = 5000
    sweeps: int = 2
    seed: int = 0
    stall_iterations: int | None = field(default=20, metadata={"recorded": "non-default"})
    stall_tolerance: float = field(default=1e-3, metadata={"recorded": "non-default"})

    def __post_init__(self) -> None:
        if not self.precision > 0:
            raise ValidationError("precision", f"must be > 0, got {self.precision}")
        if self.timeout is not None and not self.timeout > 0:
            raise ValidationError("timeout", f"must be > 0 seconds, got {self.timeout}")
        if self.max_beliefs < 1:
            raise ValidationError("max_beliefs", f"must be >= 1, got {self.max_beliefs}")
        check_stall_rule(self.stall_iterations, self.stall_tolerance)

    def solve(
        self,
        model: TabularPOMDP | SparsePOMDP,
        progress: Callable[[BoundsRecord], None] | None = None,
    ) -> SARSOPResult:
        """Solve ``model``; the result has the same type as SARSOP's."""
        if not 0.0 <= model.discount < 1.0:
            raise ValidationError("discount", f"is {model.discount}; PBVI needs 0 <= discount < 1")
        compile_kernels(solver="pbvi")
        t0 = time.perf_counter()
        deadline = None if self.timeout is None else t0 + self.timeout
        ws = Workspace(model)
        blind = blind_policy_vectors(ws.model)
        for a in range(ws.n_a):
            ws.add_vector(blind[a], a)
        fib_deadline = None if self.timeout is None else t0 + 0.2 * self.timeout
        fib = initial_upper_bound(ws.model, None, fib_deadline)
        ws.upper.corner[:] = fib.max(axis=1)
        ws.add_node(np.asarray(model.b0, dtype=np.float64), 0)
        rng = np.random.default_rng(self.seed)
        history: list[BoundsRecord] = []
        rounds = 0

        def record() -> BoundsRecord:
            lo, hi = root_bounds(ws)
            cnt = ws.cnt
            rec = BoundsRecord(
                time.perf_counter() - t0, lo, hi, int(cnt[N_VECTORS]), int(cnt[N_NODES]), rounds
            )
            history.append(rec)
            if progress is not None:
                progress(rec)
            return rec

        rec = record()
        stopped: StopReason = "converged"
        best_gap, improved_at = rec.upper - rec.lower, 0
        while rec.upper - rec.lower > self.precision:
            if deadline is not None and time.perf_counter() >= deadline:
                stopped = "timeout"
                break
            n = int(ws.cnt[N_NODES])
            for _ in range(self.sweeps):
                for i in range(n - 1, -1, -1):
                    backup_node(ws, i)
                    if deadline is not None and time.perf_counter() >= deadline:
                        break
            ws.cnt[N_VECTORS_PRUNED] = min(int(ws.cnt[N_VECTORS_PRUNED]), int(ws.cnt[N_VECTORS]))
            if ws.cnt[N_VECTORS] > 1.1 * max(1, int(ws.cnt[N_VECTORS_PRUNED])):
                prune_vectors(ws)
            rounds += 1
            if n < self.max_beliefs:
                self._expand(ws, n, rng)
            rec = record()
            gap = rec.upper - rec.lower
            if gap < (1.0 - self.stall_tolerance) * best_gap:
                best_gap, improved_at = gap, rounds
            elif self.stall_iterations is not None and (
                rounds - improved_at >= self.stall_iterations
            ):
                stopped = "stalled"
                break
        prune_vectors(ws, with_children=True)
        final = record()
        if final.upper - final.lower <= self.precision:
            stopped = "converged"
        k = int(ws.cnt[N_VECTORS])
        return SARSOPResult(
            policy=AlphaVectorPolicy(ws.lower.G[:k].copy(), ws.lower.G_act[:k].copy()),
            lower=final.lower,
            upper=final.upper,
            seconds=time.perf_counter() - t0,
            iterations=rounds,
            backups=int(ws.cnt[N_BACKUPS]),
            history=tuple(history),
            beliefs=ws.nodes.B[: int(ws.cnt[N_NODES])].copy(),
            fib=fib,
            converged=stopped == "converged",
            stopped=stopped,
        )

    def _expand(self, ws: Workspace, n: int, rng: np.random.Generator) -> None:
        """Add, for every belief, its farthest sampled successor (PBVI's expansion)."""
        beliefs = ws.nodes.B[:n]
        for i in range(n):
            if ws.cnt[N_NODES] >= self.max_beliefs:
                return
            refresh_node(ws, i)
            best, best_d = None, 0.0
            for a in range(ws.n_a):
                p = ws.caches.poba[i, a]
                if p.sum() <= 0:
                    continue
                o = int(rng.choice(ws.n_o, p=p / p.sum()))
                child = ws.scratch.joint[a, o] / p[o]
                d = float(np.abs(beliefs - child).sum(axis=1).min())
                if d > best_d + 1e-9:
                    best, best_d = child.copy(), d
            if best is not None:
                ws.add_node(best, 0)
                beliefs = ws.nodes.B[: int(ws.cnt[N_NODES])]
