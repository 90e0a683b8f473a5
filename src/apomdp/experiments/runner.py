"""Run a condition's trials in batches, in this process or over local worker processes.

Trials are cut into contiguous chunks; each chunk is one vectorised batch. Because every
trial draws from its own seed and batches never couple trials, the merged results are
identical for any chunking and any number of workers.
"""

from __future__ import annotations

import functools
import itertools
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import ValidationError
from apomdp.experiments.budget import default_budget, trials_per_batch
from apomdp.experiments.condition import Condition
from apomdp.experiments.metrics import Summary, summarize, trial_metrics
from apomdp.experiments.sharing import WorkerPool, chunk_size, run_shared, small_job, worker_tick
from apomdp.experiments.waves import Wave, run_waves
from apomdp.simulation.episode import EpisodeBatch, run_episodes

FloatArray = NDArray[np.float64]

#: Default upper bound on trials per vectorised batch.
MAX_CHUNK = 500


def trial_seeds(seed: int, start: int, stop: int) -> list[np.random.SeedSequence]:
    """Seed sequences of trials ``start..stop-1`` of a condition with root ``seed``."""
    return [np.random.SeedSequence(seed, spawn_key=(i,)) for i in range(start, stop)]


#: Most local worker processes a runner starts (``--workers``): far above any machine's cores,
#: low enough that a typo cannot ask for billions of processes.
MAX_WORKERS = 1024


def chunks(n_trials: int, workers: int, max_chunk: int = MAX_CHUNK) -> list[tuple[int, int]]:
    """Contiguous ``[start, stop)`` ranges: at least one per worker, at most ``max_chunk`` each."""
    n_chunks = max(workers, -(-n_trials // max_chunk))
    n_chunks = min(n_chunks, n_trials)
    bounds = np.linspace(0, n_trials, n_chunks + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in itertools.pairwise(bounds) if b > a]


def run_chunk(
    condition: Condition,
    start: int,
    stop: int,
    on_step: Callable[[int], None] = worker_tick,
    wave: Wave | None = None,
) -> EpisodeBatch:
    """Run trials ``start..stop-1`` of ``condition`` as one batch (of ``wave``: its trials
    ``wave.first_trial + start ..``, from its prior)."""
    first = 0 if wave is None else wave.first_trial
    return run_episodes(
        condition.setup,
        condition.scenario,
        condition.iterations,
        trial_seeds(condition.seed, first + start, first + stop),
        users=condition.users,
        value_period=condition.value_period,
        on_step=on_step,
        prior=None if wave is None else wave.prior,
    )


@dataclass(frozen=True, eq=False)
class ConditionResult:
    """All trials of one condition.

    Attributes
    ----------
    condition
        What was run.
    metrics
        Per-trial metric arrays (trial order).
    states, actions, rewards, entropy, ranks, true_values, impacts
        Time series ``(trials, n [+1])`` (see :class:`~apomdp.simulation.episode.EpisodeBatch`).
    values, weights
        Per-trial value functions.
    wall_seconds
        Wall time of the whole condition.
    waves
        With a population prior: each wave's description (:meth:`~apomdp.experiments.waves.
        Wave.describe`); empty otherwise.
    """

    condition: Condition
    metrics: dict[str, FloatArray]
    states: NDArray[np.int64]
    actions: NDArray[np.int64]
    rewards: FloatArray
    entropy: FloatArray
    ranks: NDArray[np.int64]
    true_values: FloatArray
    impacts: FloatArray
    values: FloatArray
    weights: FloatArray
    wall_seconds: float
    waves: tuple[dict[str, Any], ...] = ()

    def summary(self) -> dict[str, Summary]:
        """``mu`` and ``sigma`` of every metric."""
        return summarize(self.metrics)


def merge(
    condition: Condition,
    batches: Sequence[EpisodeBatch],
    wall: float,
    waves: Sequence[Wave] = (),
) -> ConditionResult:
    """Concatenate chunk results (in trial order) and compute the metrics."""
    per = [trial_metrics(b) for b in batches]
    metrics = {k: np.concatenate([m[k] for m in per]) for k in per[0]}

    def cat(name: str) -> Any:
        return np.concatenate([getattr(b, name) for b in batches])

    return ConditionResult(
        condition,
        metrics,
        cat("states"),
        cat("actions"),
        cat("rewards"),
        cat("entropy"),
        cat("ranks"),
        cat("true_values"),
        cat("impacts"),
        cat("values"),
        cat("weights"),
        wall,
        tuple(w.describe() for w in waves),
    )


class LocalRunner:
    """Runs conditions on local worker processes (or in-process with ``workers=1``).

    Parameters
    ----------
    workers
        Number of processes; default: all cores.
    max_chunk
        Upper bound on trials per batch.
    memory
        Memory budget of a run in bytes (default: :func:`~apomdp.experiments.budget.
        default_budget`); batches are made small enough to fit it, and a condition that cannot
        fit is refused before it runs.

    The worker pool starts (in the background) at the first run that needs it and serves the
    following ones; use the runner as a context manager so the pool is shut down afterwards.
    """

    def __init__(
        self, workers: int | None = None, max_chunk: int = MAX_CHUNK, memory: int | None = None
    ) -> None:
        w = (os.cpu_count() or 1) if workers is None else workers
        if isinstance(w, bool) or not 1 <= w <= MAX_WORKERS:
            raise ValidationError("workers", f"must be in 1..{MAX_WORKERS}, got {workers}")
        if max_chunk < 1:
            raise ValidationError("max_chunk", f"must be >= 1, got {max_chunk}")
        self.workers = int(w)
        self.max_chunk = int(max_chunk)
        self.memory = default_budget() if memory is None else int(memory)
        self._pool: WorkerPool | None = None

    def __enter__(self) -> LocalRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def warm(self, timeout: float | None = None) -> None:
        """Start the worker pool now and wait until its processes are ready (a long-lived
        caller pays their start-up before its first condition, not during it)."""
        if self.workers > 1:
            if self._pool is None:
                self._pool = WorkerPool(self.workers - 1)
            for f in self._pool.warmups:
                f.result(timeout)

    def check(self, condition: Condition) -> int:
        """The trials per batch ``condition`` will run with, or a :class:`ValidationError` if
        it cannot fit the memory budget (see :func:`~apomdp.experiments.budget.trials_per_batch`).
        """
        return trials_per_batch(condition, self.memory, self.workers, self.max_chunk)

    def run(
        self,
        condition: Condition,
        progress: Callable[[int, int], None] | None = None,
    ) -> ConditionResult:
        """Run every trial of ``condition``.

        Parameters
        ----------
        condition
            The condition.
        progress
            Optional ``f(done_trial_steps, total_trial_steps)``, called now and then.
        """
        t0 = time.perf_counter()
        per_batch = self.check(condition)
        if condition.waves:
            batches, waves = run_waves(condition, self._wave, progress)
            return merge(condition, batches, time.perf_counter() - t0, waves)
        return merge(
            condition, self._batches(condition, per_batch, progress), time.perf_counter() - t0
        )

    def _wave(
        self, condition: Condition, wave: Wave, progress: Callable[[int, int], None] | None
    ) -> list[EpisodeBatch]:
        return self._batches(condition, self.check(condition), progress, wave)

    def _batches(
        self,
        condition: Condition,
        per_batch: int,
        progress: Callable[[int, int], None] | None,
        wave: Wave | None = None,
    ) -> list[EpisodeBatch]:
        """Every trial of ``condition`` (of ``wave``), the batches in trial order."""
        run = run_chunk if wave is None else functools.partial(run_chunk, wave=wave)
        if self.workers == 1 or condition.trials == 1 or small_job(condition):
            total = condition.trials * condition.iterations
            done = 0

            def local_tick(n: int) -> None:
                nonlocal done
                done += n
                if progress is not None:
                    progress(done, total)

            parts = chunks(condition.trials, 1, per_batch)
            return [run(condition, a, b, local_tick) for a, b in parts]
        if self._pool is None:  # started now, in the background: this process works meanwhile
            self._pool = WorkerPool(self.workers - 1)
        chunk = chunk_size(condition.trials, self.workers, per_batch)
        return run_shared(condition, self._pool, chunk, per_batch, run, progress)


def run_condition(
    condition: Condition,
    workers: int | None = 1,
    progress: Callable[[int, int], None] | None = None,
    memory: int | None = None,
) -> ConditionResult:
    """Run every trial of ``condition`` (on ``workers`` local processes; ``None``: all cores),
    within a memory budget of ``memory`` bytes (see :class:`LocalRunner`).

    The result does not depend on ``workers``: every trial draws from its own seed.
    """
    with LocalRunner(workers, memory=memory) as runner:
        return runner.run(condition, progress)
