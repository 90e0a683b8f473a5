"""How a service solves background re-plans unless told: its planner pool and how long a step
waits for a re-plan (light: read by the command line's ``--help``)."""

from __future__ import annotations

import os

#: Longest a step of a background session waits for its re-plan still running (ms; see
#: :meth:`Session._await_plan <apomdp.service.session.Session._await_plan>`): a robot that
#: steps every 100 ms never waits; one stepping back to back acts on the newest policy when
#: it comes within this, as the offline loop would, and on the one it has otherwise.
DEFAULT_PLAN_WAIT_MS = 10.0


def default_threads(cores: int | None) -> int:
    """The planner threads of a pool of threads by default: ``min(4, cores)``."""
    return min(4, cores or 1)


def default_planners(cores: int | None = None) -> tuple[int, int]:
    """The planner pool ``apomdp serve`` uses when neither size is given: ``(processes,
    threads)``.

    With two cores or more, ``min(4, cores - 1)`` worker processes (the service's own process
    keeps a core for its GIL); on one core, one thread. Measured on 2 cores
    (``benchmarks/bench_server.py``, ``full``, t_c = 1): a worker process gives back to back
    about 1,150 steps/s where four threads give 700, and at 600 steps/s (Poisson) a p99 of
    about a tenth of the threads' (whose solves hold the GIL the steps wait for). Its re-plans
    come back 1 to 3 ms later, which made back-to-back background sessions act on older
    policies and learn worse; a step now waits for a re-plan still running
    (:data:`DEFAULT_PLAN_WAIT_MS`), so they learn as the offline loop does.
    """
    n = cores if cores is not None else (os.cpu_count() or 1)
    if n >= 2:
        return min(4, n - 1), 0
    return 0, 1


__all__ = ["DEFAULT_PLAN_WAIT_MS", "default_planners", "default_threads"]
