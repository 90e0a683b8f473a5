import time
from concurrent.futures import Future

import pytest

from apomdp.experiments.condition import Condition
from apomdp.experiments.runner import LocalRunner, run_chunk
from apomdp.experiments.sharing import WorkerPool, chunk_size, run_shared, small_job
from apomdp.rewards.state_value import StateValueFamily
from apomdp.scenarios import reduced
from tests.experiments.test_runner import same

ISVR = StateValueFamily("isvr", 1, 1.0)


def cond(trials=40, iterations=20):
    return Condition(reduced(), ISVR, trials=trials, iterations=iterations, seed=7)


class _NeverReady:
    """A pool whose worker never starts (any hand-out to it would be a bug)."""

    def __init__(self, startup: float):
        self.warmups = [Future()]
        self.startup = startup

        class _Counter:
            value = 0

            def get_lock(self):
                import threading

                return threading.Lock()

        self.counter = _Counter()

        class _Executor:
            def submit(self, *a, **k):
                raise AssertionError("a chunk was handed to a worker that never started")

        self.executor = _Executor()

    @property
    def ready(self):
        return False

    def remaining_startup(self):
        return self.startup


def test_chunk_size_is_one_share_within_the_batch_limit():
    assert chunk_size(1000, 2, 500) == 500
    assert chunk_size(1000, 4, 500) == 250
    assert chunk_size(50, 2, 500) == 25
    assert chunk_size(3000, 2, 500) == 500
    assert chunk_size(1, 8, 500) == 1


def test_a_small_job_is_finished_here_in_two_batches_when_the_pool_is_slow():
    c = cond()
    calls = []

    def counted(condition, start, stop, on_step=None):
        calls.append((start, stop))
        return run_chunk(condition, start, stop, on_step or (lambda n: None))

    batches = run_shared(c, _NeverReady(startup=60.0), 20, 500, counted)
    # the probe (the last 20 trials), then the rest at once: no chunk waits for the pool
    assert calls == [(20, 40), (0, 20)]
    with LocalRunner(workers=1) as r:
        one = r.run(c)
    from apomdp.experiments.runner import merge

    same(one, merge(c, batches, 0.0))


def test_a_job_too_big_for_the_start_up_is_cut_in_shrinking_shares():
    c = cond(trials=64)
    calls = []

    def counted(condition, start, stop, on_step=None):
        calls.append((start, stop))
        return run_chunk(condition, start, stop, on_step or (lambda n: None))

    # a pool "ready in 0 s" that never takes anything: this process shares the rest with an
    # imaginary worker, in halves of what is left (down to a quarter of the first chunk)
    run_shared(c, _NeverReady(startup=0.0), 32, 500, counted)
    assert calls[0] == (32, 64)
    assert [b - a for a, b in calls] == [32, 16, 8, 8]
    assert sorted(calls) == [(0, 8), (8, 16), (16, 32), (32, 64)]


def test_a_real_pool_shares_the_trials_and_gives_the_serial_results():
    c = cond(trials=60, iterations=40)
    with LocalRunner(workers=1) as r:
        one = r.run(c)
    pool = WorkerPool(1)
    try:
        f = pool.warmups[0]
        f.result(timeout=120)  # ready: the worker takes shares from the front
        seen = []
        batches = run_shared(
            c, pool, chunk_size(60, 2, 500), 500, run_chunk, lambda d, t: seen.append((d, t))
        )
    finally:
        pool.close()
    from apomdp.experiments.runner import merge

    same(one, merge(c, batches, 0.0))
    assert seen[-1] == (60 * 40, 60 * 40)
    assert sum(b.states.shape[0] for b in batches) == 60 and len(batches) >= 2


def test_a_pool_still_starting_is_stopped_without_waiting():
    pool = WorkerPool(2)
    t0 = time.perf_counter()
    pool.close()
    assert time.perf_counter() - t0 < 1.0
    assert not pool.ready or all(f.done() for f in pool.warmups)


def test_small_qmdp_jobs_are_judged_by_their_size():
    # reduced: 9 states x 3 actions = 27 units per trial step
    assert small_job(cond(trials=370, iterations=100))  # 999,000 units
    assert not small_job(cond(trials=371, iterations=100))  # 1,001,700
    noisy = Condition(reduced(), ISVR, trials=2, iterations=2, observation_accuracy=0.9)
    assert not small_job(noisy)  # measured while it runs instead


@pytest.mark.parametrize(("trials", "iterations"), [(1, 20), (3, 20), (50, 20), (400, 100)])
def test_default_workers_give_the_same_results_as_one(trials, iterations):
    c = cond(trials=trials, iterations=iterations)  # the last one is shared with a pool
    with LocalRunner(workers=1) as r1, LocalRunner(workers=2) as r2:
        same(r1.run(c), r2.run(c))
        same(r1.run(c), r2.run(c))  # the pool, now started, serves a second condition


def test_warm_starts_the_pool_and_waits_for_it():
    with LocalRunner(workers=2) as r:
        r.warm(timeout=120)
        assert r._pool is not None and r._pool.ready
        c = cond(trials=30)
        with LocalRunner(workers=1) as one:
            same(one.run(c), r.run(c))
    with LocalRunner(workers=1) as r:
        r.warm()  # nothing to start
        assert r._pool is None
