"""A condition's trials shared between this process and a pool that starts in the background.

With ``workers`` cores a run uses this process and ``workers - 1`` spawned ones. Spawned
processes take a while to start (they import numpy and apomdp: about as long as this process
took), so the pool is started when the first condition needs it and this process does not wait
for it: it runs chunks itself, from the last trial backwards, while every ready worker is handed
the first chunk still waiting (from the front). The first chunk it runs measures the job; a rest
that costs less here than the pool's start-up is finished here as one batch. A pool whose
processes never became ready is stopped without waiting for them. So all cores (the default)
are never much slower than one worker on small jobs, and as fast as the pool on large ones.

Trials draw from their own seeds and batches never couple trials, so any split gives the same
results (merged in trial order).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

from apomdp.experiments.condition import Condition
from apomdp.simulation.episode import EpisodeBatch

#: Cap on the start-up estimate of a pool not yet ready (seconds): a long-lived process (a
#: notebook) has spent far more CPU than its imports.
MAX_STARTUP_ESTIMATE = 1.0

_progress_counter: Any = None


def _init_worker(counter: Any) -> None:
    global _progress_counter
    _progress_counter = counter


def worker_tick(n: int) -> None:
    """Count ``n`` trial steps done in a worker (the default ``on_step`` of a chunk)."""
    if _progress_counter is not None:
        with _progress_counter.get_lock():
            _progress_counter.value += n


def _ready() -> None:
    """A worker's first task: done once the process has started (and imported apomdp)."""


class WorkerPool:
    """``processes`` spawned worker processes, started on creation without waiting for them.

    Parameters
    ----------
    processes
        Worker processes (besides this one).
    """

    def __init__(self, processes: int) -> None:
        ctx = mp.get_context("spawn")
        self.counter: Any = ctx.Value("q", 0)
        self.started = time.perf_counter()
        #: What starting a worker is expected to cost until one is ready: the CPU this
        #: process spent so far (mostly its own imports, which a worker repeats).
        self.startup_estimate = min(time.process_time(), MAX_STARTUP_ESTIMATE)
        self.executor = ProcessPoolExecutor(
            processes, mp_context=ctx, initializer=_init_worker, initargs=(self.counter,)
        )
        self.warmups = [self.executor.submit(_ready) for _ in range(processes)]

    @property
    def ready(self) -> bool:
        """Whether at least one worker has started."""
        return any(f.done() for f in self.warmups)

    def remaining_startup(self) -> float:
        """Seconds until a worker is expected to be ready (0 once one is)."""
        if self.ready:
            return 0.0
        return max(0.0, self.startup_estimate - (time.perf_counter() - self.started))

    def close(self) -> None:
        """Shut the pool down; processes still starting are terminated, not awaited."""
        if self.ready:
            self.executor.shutdown(wait=True, cancel_futures=True)
            return
        # the executor has no public way to stop its processes before Python 3.14
        # (terminate_workers); without its private table this falls back to not terminating
        processes = dict(getattr(self.executor, "_processes", None) or {})
        self.executor.shutdown(wait=False, cancel_futures=True)
        for p in processes.values():
            p.terminate()
        for p in processes.values():
            p.join(5)


def run_shared(
    condition: Condition,
    pool: WorkerPool,
    chunk: int,
    per_batch: int,
    run_chunk: Callable[..., EpisodeBatch],
    progress: Callable[[int, int], None] | None = None,
) -> list[EpisodeBatch]:
    """Run every trial of ``condition`` here and on ``pool``; the batches in trial order.

    Parameters
    ----------
    condition
        The condition.
    pool
        The worker pool (possibly still starting).
    chunk
        Trials of the first chunk run here (which measures the job); later chunks are an
        equal share of the rest among the processes, down to a quarter of ``chunk``.
    per_batch
        Most trials one batch may hold (the memory budget's).
    run_chunk
        ``run_chunk(condition, start, stop[, on_step])`` runs trials ``start..stop-1``.
    progress
        Optional ``f(done_trial_steps, total_trial_steps)``.
    """
    total = condition.trials * condition.iterations
    workers = len(pool.warmups) + 1
    min_chunk = max(1, chunk // 4)
    lock = threading.Lock()
    pending = [0, condition.trials]  # trials [lo, hi) not yet handed out
    probing = [True]  # this process is running its first chunk
    futures: list[tuple[int, Future[EpisodeBatch]]] = []
    failures: list[BaseException] = []
    with pool.counter.get_lock():
        pool.counter.value = 0

    def share(rest: int, among: int) -> int:
        """Guided self-scheduling: an equal share of the rest among the processes taking from
        it, so chunks shrink towards the end and every process finishes at about the same
        time."""
        return max(min_chunk, min(per_batch, math.ceil(rest / among)))

    def take_front() -> tuple[int, int] | None:
        with lock:
            lo, hi = pending
            if lo >= hi:
                return None
            # while this process runs its first chunk (its share) the rest is the pool's
            among = workers - 1 if probing[0] else workers
            pending[0] = min(lo + share(hi - lo, among), hi)
            return lo, pending[0]

    def take_back(n: int | None = None) -> tuple[int, int] | None:
        with lock:
            lo, hi = pending
            if lo >= hi:
                return None
            pending[1] = max(lo, hi - (share(hi - lo, workers) if n is None else n))
            return pending[1], hi

    def feed(_: object = None) -> None:
        """Hand a ready (or just idle) worker the first chunk still waiting."""
        r = take_front()
        if r is None:
            return
        try:
            f = pool.executor.submit(run_chunk, condition, *r)
        except BaseException as e:  # a broken or closed pool: reported by the caller
            with lock:
                failures.append(e)
            return
        with lock:
            futures.append((r[0], f))
        f.add_done_callback(feed)

    local_done = 0

    def local_tick(n: int) -> None:
        nonlocal local_done
        local_done += n
        if progress is not None:
            progress(local_done + int(pool.counter.value), total)

    # this process's share first (the probe that measures the job), then the workers are fed
    first = take_back(chunk)
    for w in pool.warmups:
        w.add_done_callback(feed)  # called at once for a worker already ready
    local: list[tuple[int, EpisodeBatch]] = []
    if first is None:  # no trials
        return []
    t0 = time.perf_counter()
    local.append((first[0], run_chunk(condition, *first, local_tick)))
    probe = (first[1] - first[0], time.perf_counter() - t0)
    with lock:
        probing[0] = False
    while True:
        with lock:
            rest = pending[1] - pending[0]
        n: int | None = None
        # the rest as one batch here costs at most the probe's time per trial (batches get
        # cheaper per trial as they grow), and no more than the probe if not larger
        here = probe[1] * max(1.0, rest / probe[0])
        if not pool.ready and here * (1.0 - 1.0 / workers) <= pool.remaining_startup():
            n = per_batch  # sooner done here than by waiting for the pool to share it
        r = take_back(n)
        if r is None:
            break
        local.append((r[0], run_chunk(condition, *r, local_tick)))
    while True:
        with lock:
            waiting = [f for _, f in futures if not f.done()]
            if failures:
                raise failures[0]
        if not waiting:
            break
        time.sleep(0.02)
        if progress is not None:
            progress(local_done + int(pool.counter.value), total)
    with lock:
        remote = [(start, f.result()) for start, f in futures]
    if progress is not None:
        progress(total, total)
    return [batch for _, batch in sorted(local + remote, key=lambda item: item[0])]


#: Work (trial steps x states x actions) below which a QMDP condition with exact observation is
#: run here alone: on 2 cores such a job takes about 0.2 s (0.2 us a unit, measured on
#: ``reduced``), what a worker needs to start, so a pool could only slow it down.
SMALL_JOB_UNITS = 1_000_000


def small_job(condition: Condition) -> bool:
    """Whether ``condition`` is too small for a pool to speed up (see :data:`SMALL_JOB_UNITS`).

    Only the cheap planner (QMDP, exact observation) is judged by size; any other condition
    is measured while it runs.
    """
    if condition.planner.name != "qmdp" or condition.observation_accuracy < 1.0:
        return False
    sc = condition.scenario
    units = condition.trials * condition.iterations * sc.n_states * sc.n_actions
    return units <= SMALL_JOB_UNITS


def chunk_size(trials: int, workers: int, per_batch: int) -> int:
    """Trials of the first chunk: one process's share, within ``per_batch``."""
    return max(1, min(per_batch, math.ceil(trials / workers)))
