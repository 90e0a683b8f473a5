"""Speed of the αPOMDP simulation (issue: foundation).

Prints wall times for
  1. reduced scenario, QMDP ISVR, t_c = 1, 1000 trials x 100 iterations (target < 1 s);
  2. full scenario (243 states, 8 actions), QMDP ISVR, t_c = 1, 100 trials x 1000 iterations
     (target < 60 s),
each with all cores (process start-up included, and with a warm pool) and on one core, plus
the reduced condition with the paper's value iteration instead of exact policy iteration.

Run:  python benchmarks/bench_simulation.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

from apomdp.cli.blas import limit_blas_threads

limit_blas_threads()  # as the CLI does, before numpy loads

from apomdp.agent.schedule import Every  # noqa: E402
from apomdp.experiments.condition import Condition  # noqa: E402
from apomdp.experiments.runner import LocalRunner  # noqa: E402
from apomdp.rewards.state_value import StateValueFamily  # noqa: E402
from apomdp.scenarios import full, reduced  # noqa: E402
from apomdp.solvers.mdp import ValueIteration  # noqa: E402
from apomdp.solvers.qmdp import QMDPSolver  # noqa: E402

ISVR = StateValueFamily("isvr", 1, 1.0)


def timed(runner: LocalRunner, cond: Condition) -> tuple[float, float]:
    t0 = time.perf_counter()
    res = runner.run(cond)
    return time.perf_counter() - t0, res.summary()["top3_percent"].mean


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="skip the one-core full-scenario run")
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    print(
        f"machine: {platform.processor() or platform.machine()}, {cores} cores, "
        f"Python {platform.python_version()}"
    )
    red = Condition(reduced(), ISVR, QMDPSolver(), Every(1), trials=1000, iterations=100, seed=0)
    red_vi = Condition(reduced(), ISVR, QMDPSolver(ValueIteration()), Every(1), 1000, 100, 0)
    big = Condition(full(), ISVR, QMDPSolver(), Every(1), trials=100, iterations=1000, seed=0)
    rows = []
    for name, cond, one_core in [
        ("reduced QMDP(auto=PI) ISVR t_c=1, 1000x100", red, True),
        ("reduced QMDP(VI, paper) ISVR t_c=1, 1000x100", red_vi, True),
        ("full QMDP(auto=VI) ISVR t_c=1, 100x1000", big, not args.quick),
    ]:
        t_start = time.perf_counter()
        with LocalRunner(cores) as runner:
            cold, t3 = timed(runner, cond)
        cold_total = time.perf_counter() - t_start
        with LocalRunner(cores) as runner:
            runner.warm()
            hot, _ = timed(runner, cond)
        single = float("nan")
        if one_core:
            with LocalRunner(1) as runner:
                single, _ = timed(runner, cond)
        rows.append((name, cold_total, hot, single, t3))
    print(
        f"{'condition':48s} {'all cores (incl. start)':>24s} {'warm pool':>10s} "
        f"{'1 core':>8s} {'t_3 %':>7s}"
    )
    for name, cold, hot, single, t3 in rows:
        print(f"{name:48s} {cold:23.2f}s {hot:9.2f}s {single:7.2f}s {t3:7.2f}")


if __name__ == "__main__":
    main()
