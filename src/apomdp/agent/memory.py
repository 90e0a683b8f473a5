"""What an agent will hold in memory, estimated before anything is allocated.

A user's model is a few arrays of ``S x A`` numbers (the learner's row totals, entropies and
visits, the rewards, the policy), plus what the solver needs: exact policy iteration builds
``S x S`` policy matrices, SARSOP on a noisy model the dense ``A x S x S`` transition tensor and
the observation tensor, a noisy observation the ``S x S`` pair posterior of every step. Callers
(the service before creating a session, the experiment runner before a batch) compare the
estimate with a limit and refuse with the numbers instead of running out of memory.

The estimate counts the arrays that scale with the problem (floats are 8 bytes) and rounds up
the transient copies numpy makes; it is meant to be within a small factor, never far below.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from apomdp.agent.setup import AgentSetup

#: Bytes per float64 (and per int64).
WORD = 8


@runtime_checkable
class SizedPlanner(Protocol):
    """A planner that can say how much memory it needs."""

    def memory_bytes(
        self, n_states: int, n_actions: int, n_observations: int | None, batch: int
    ) -> int:
        """Bytes a plan of ``batch`` models needs (``n_observations`` ``None``: exact)."""
        ...


def human(n: float) -> str:
    """``n`` bytes as ``"3.2 GiB"``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")  # pragma: no cover


@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes by what holds them."""

    parts: dict[str, int] = field(default_factory=dict)

    @property
    def total(self) -> int:
        """Bytes in all."""
        return sum(self.parts.values())

    def __add__(self, other: MemoryEstimate) -> MemoryEstimate:
        merged = dict(self.parts)
        for k, v in other.parts.items():
            merged[k] = merged.get(k, 0) + v
        return MemoryEstimate(merged)

    def scaled(self, k: int) -> MemoryEstimate:
        """The estimate of ``k`` independent copies."""
        return MemoryEstimate({name: v * k for name, v in self.parts.items()})

    def describe(self) -> str:
        """E.g. ``"9.0 GiB (learner 6.0 GiB, rewards 3.0 GiB)"``, largest parts first."""
        items = sorted(self.parts.items(), key=lambda kv: -kv[1])
        shown = ", ".join(f"{name} {human(v)}" for name, v in items if v)
        return f"{human(self.total)} ({shown})"


def agent_memory(setup: AgentSetup, batch: int = 1, steps: int = 0) -> MemoryEstimate:
    """The estimated memory of ``batch`` agents of ``setup`` after ``steps`` samples each.

    Parameters
    ----------
    setup
        The agents' setup.
    batch
        Users in the batch.
    steps
        Samples learned per user (the observed cells of the counts grow with them).
    """
    s, a, b = setup.n_states, setup.n_actions, max(1, batch)
    sa = s * a
    learning = setup.learning
    n_obs = None if setup.observation is None else setup.observation.space.n_states
    noisy = n_obs is not None
    cells_per_step = min(s * s, 1000) if noisy else 1
    if learning.factored:
        space = setup.space
        factor_cells = 0
        for v, lv in enumerate(space.levels):
            parents = learning.parents[v] if learning.parents is not None else (v,)
            configs = 1
            for p in parents:
                configs *= space.levels[p]
            factor_cells += a * configs * lv
        learner = b * (factor_cells + 4 * sa) * WORD
    else:
        cells = min(steps * cells_per_step, sa * s)  # distinct (s, a, s') cells per user
        learner = b * (3 * sa + 2 * cells) * WORD
    parts = {"learner": learner, "rewards": b * 3 * sa * WORD}
    planner = setup.planner
    if isinstance(planner, SizedPlanner):
        parts["solver"] = planner.memory_bytes(s, a, n_obs, b)
    else:  # unknown solvers: at least a policy and a value table per user
        parts["solver"] = b * 4 * sa * WORD
    if n_obs is not None:
        parts["belief"] = (a * s * n_obs + 3 * b * s * s) * WORD
    return MemoryEstimate(parts)
