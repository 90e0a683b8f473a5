"""Run a condition's trials as Ray tasks, on an existing cluster or a local one.

The interface is :class:`~apomdp.experiments.runner.LocalRunner`'s: a context manager with
``run(condition, progress) -> ConditionResult``. Trials are cut with
:func:`~apomdp.experiments.runner.chunks`, each chunk runs
:func:`~apomdp.experiments.runner.run_chunk` as one Ray task, and the chunks are merged in
trial order with :func:`~apomdp.experiments.runner.merge`, so the results are identical to
the local runner's for the same seed.

Ray is the optional extra ``apomdp[ray]``; it is imported only when a runner is entered. On a
remote cluster, every node needs the same apomdp version installed.
"""

from __future__ import annotations

import importlib
import logging
import os
import time
from typing import Any

from apomdp.errors import MissingExtraError, ValidationError
from apomdp.experiments.budget import default_budget, trials_per_batch
from apomdp.experiments.condition import Condition
from apomdp.experiments.grid import ProgressFn
from apomdp.experiments.runner import MAX_CHUNK, ConditionResult, chunks, merge, run_chunk
from apomdp.experiments.waves import Wave, run_waves
from apomdp.simulation.episode import EpisodeBatch

#: Seconds between progress messages a task sends to the driver.
TICK_SECONDS = 0.2


def _ray() -> Any:
    try:
        return importlib.import_module("ray")
    except ImportError:
        raise MissingExtraError("ray", "ray", "the ray backend") from None


class _Counter:
    """A tiny Ray actor counting finished trial-steps (progress)."""

    def __init__(self) -> None:
        self.done = 0

    def add(self, n: int) -> None:
        self.done += n

    def value(self) -> int:
        return self.done


def _chunk_task(
    condition: Condition, start: int, stop: int, counter: Any, wave: Wave | None = None
) -> EpisodeBatch:
    """Body of one Ray task: one vectorised batch, reporting progress now and then."""
    pending = 0
    last = time.monotonic()

    def tick(n: int) -> None:
        nonlocal pending, last
        pending += n
        now = time.monotonic()
        if now - last >= TICK_SECONDS:
            counter.add.remote(pending)
            pending, last = 0, now

    batch = run_chunk(condition, start, stop, tick, wave)
    if pending:
        counter.add.remote(pending)
    return batch


class RayRunner:
    """Runs conditions as Ray tasks (one task per chunk of trials).

    Parameters
    ----------
    address
        Address of a running cluster (``"auto"``, ``"ray://host:10001"``, ``"host:6379"``).
        ``None`` starts a local cluster, unless Ray is already initialised in this process,
        in which case that cluster is used (and left running).
    workers
        CPUs of the local cluster to start (default: all cores); with an existing cluster,
        the number of chunks to aim for (default: its CPU count).
    max_chunk
        Upper bound on trials per task.
    memory
        Memory budget in bytes of what one task and the driver's results may use per CPU
        (default: :func:`~apomdp.experiments.budget.default_budget`); see
        :func:`~apomdp.experiments.budget.trials_per_batch`.
    """

    def __init__(
        self,
        address: str | None = None,
        workers: int | None = None,
        max_chunk: int = MAX_CHUNK,
        memory: int | None = None,
    ) -> None:
        if workers is not None and (isinstance(workers, bool) or workers < 1):
            raise ValidationError("workers", f"must be >= 1, got {workers}")
        if max_chunk < 1:
            raise ValidationError("max_chunk", f"must be >= 1, got {max_chunk}")
        self.address = address
        self.workers = workers
        self.max_chunk = int(max_chunk)
        self.memory = default_budget() if memory is None else int(memory)
        self._ray: Any = None
        self._started = False
        self._cpus = 1
        self._task: Any = None
        self._counter: Any = None

    def __enter__(self) -> RayRunner:
        ray = _ray()
        self._ray = ray
        if not ray.is_initialized():
            common: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
            try:
                if self.address is not None:
                    ray.init(address=self.address, **common)
                else:
                    ray.init(
                        num_cpus=self.workers or os.cpu_count() or 1,
                        include_dashboard=False,
                        **common,
                    )
            except (ConnectionError, RuntimeError, ValueError) as e:
                where = self.address or "a local cluster"
                msg = " ".join(str(e).split())[:300]
                raise ValidationError("address", f"cannot start or reach {where}: {msg}") from None
            self._started = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self._cpus = max(1, self.workers if self.workers and self.address else cpus)
        self._task = ray.remote(num_cpus=1)(_chunk_task)
        self._counter = ray.remote(num_cpus=0)(_Counter)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._started and self._ray is not None:
            self._ray.shutdown()
        self._started = False
        self._ray = None

    @property
    def parallelism(self) -> int:
        """Number of chunks a condition is cut into (at least)."""
        return self._cpus

    def check(self, condition: Condition) -> int:
        """The trials per task ``condition`` will run with (or a :class:`ValidationError` if it
        cannot fit the memory budget)."""
        return trials_per_batch(condition, self.memory, 1, self.max_chunk)

    def run(self, condition: Condition, progress: ProgressFn | None = None) -> ConditionResult:
        """Run every trial of ``condition`` on the cluster.

        Parameters
        ----------
        condition
            The condition.
        progress
            Optional ``f(done_trial_steps, total_trial_steps)``, called now and then.
        """
        if self._ray is None:
            raise ValidationError("runner", "use RayRunner as a context manager (with ...)")
        t0 = time.perf_counter()
        if condition.waves:
            self.check(condition)
            batches, waves = run_waves(condition, self._batches, progress)
            return merge(condition, batches, time.perf_counter() - t0, waves)
        return merge(condition, self._batches(condition, None, progress), time.perf_counter() - t0)

    def _batches(
        self, condition: Condition, wave: Wave | None, progress: ProgressFn | None
    ) -> list[EpisodeBatch]:
        """Every trial of ``condition`` (of ``wave``) as Ray tasks, in trial order."""
        ray = self._ray
        total = condition.trials * condition.iterations
        parts = chunks(condition.trials, self._cpus, self.check(condition))
        counter = self._counter.remote()
        cref = ray.put(condition)
        refs = [self._task.remote(cref, a, b, counter, wave) for a, b in parts]
        try:
            pending = list(refs)
            while pending:
                _, pending = ray.wait(pending, num_returns=len(pending), timeout=0.1)
                if progress is not None:
                    progress(min(int(ray.get(counter.value.remote())), total), total)
            batches = ray.get(refs)
        except BaseException:
            for r in refs:
                ray.cancel(r)
            raise
        finally:
            ray.kill(counter)
        if progress is not None:
            progress(total, total)
        return list(batches)
