"""SARSOP re-plans inside the αPOMDP loop (issue 12, last row).

Runs the reduced scenario with a noisy sensor (each variable read right with probability 0.9),
ISVR, t_c = 5, SARSOP capped at ``--max-trials`` trials per re-plan, on one core, warm-started
from the previous plan (the default) and cold (``warm_start=False``). Every SARSOP solve of the
run is timed (CPU seconds of this process); prints the median and 90th percentile per re-plan,
the mean root gap after each re-plan, and the run's t_3 (share of steps in the 3 best states).

Run:  python benchmarks/bench_replan.py [--trials 20] [--max-trials 30]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

from apomdp.cli.blas import limit_blas_threads

limit_blas_threads()  # as the CLI does, before numpy loads

import numpy as np  # noqa: E402

from apomdp.agent.schedule import Every  # noqa: E402
from apomdp.core.rewards import StateValueFamily  # noqa: E402
from apomdp.experiments.condition import Condition  # noqa: E402
from apomdp.experiments.runner import LocalRunner  # noqa: E402
from apomdp.simulation.scenarios import reduced  # noqa: E402
from apomdp.solvers.sarsop import SARSOPSolver, compile_kernels  # noqa: E402
from apomdp.solvers.sarsop import solver as sarsop_solver  # noqa: E402

ISVR = StateValueFamily("isvr", 1, 1.0)


def timed_run(planner: SARSOPSolver, trials: int) -> tuple[list[float], list[float], float]:
    """CPU seconds and final gaps of every solve, and the run's mean t_3 (%)."""
    seconds: list[float] = []
    gaps: list[float] = []
    solve = sarsop_solver.SARSOPSolver.solve

    def timed(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        t0 = time.process_time()
        res = solve(self, *args, **kwargs)
        seconds.append(time.process_time() - t0)
        gaps.append(res.gap)
        return res

    sarsop_solver.SARSOPSolver.solve = timed  # type: ignore[method-assign]
    try:
        cond = Condition(
            reduced(),
            ISVR,
            planner,
            Every(5),
            trials=trials,
            iterations=100,
            seed=0,
            observation_accuracy=0.9,
        )
        with LocalRunner(1) as runner:
            res = runner.run(cond)
    finally:
        sarsop_solver.SARSOPSolver.solve = solve  # type: ignore[method-assign]
    return seconds, gaps, float(res.summary()["top3_percent"].mean)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=20, help="simulated users (default 20)")
    ap.add_argument("--max-trials", type=int, default=30, help="SARSOP trials per re-plan")
    args = ap.parse_args()
    compile_kernels()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores (1 used), Python "
        f"{platform.python_version()}; reduced, noisy sensor 0.9, ISVR, t_c = 5, "
        f"{args.trials} users x 100 steps, SARSOP max {args.max_trials} trials per re-plan"
    )
    head = ("solves", "median ms", "p90 ms", "mean gap", "t_3 %")
    print(f"{'start':6s} " + " ".join(f"{h:>10s}" for h in head))
    rows = (
        ("cold", {"warm_start": False}),
        ("warm", {}),
    )
    for name, knobs in rows:
        planner = SARSOPSolver(max_iterations=args.max_trials, **knobs)
        secs, gaps, t3 = timed_run(planner, args.trials)
        ms = np.asarray(secs) * 1e3
        print(
            f"{name:6s} {len(ms):10d} {np.median(ms):10.1f} {np.percentile(ms, 90):10.1f} "
            f"{np.mean(gaps):10.4f} {t3:10.2f}"
        )


if __name__ == "__main__":
    main()
