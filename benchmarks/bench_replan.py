"""SARSOP re-plans inside the αPOMDP loop (issue 12, last row).

Runs the reduced scenario with a noisy sensor (each variable read right with probability 0.9),
ISVR, t_c = 5, on one core, with SARSOP capped at 30 trials per re-plan (the issue's starting
point) and at fewer, cold (``warm_start=False``) and warm-started from the previous plan (the
default: the previous plan re-valued under the new model, and both bounds backed up at its
beliefs first; :mod:`apomdp.solvers.sarsop.warm`). Every SARSOP solve of the run is timed (CPU
seconds of this process); prints the median and 90th percentile per re-plan, the mean root gap
after a re-plan, and the run's t_3 (share of steps in the 3 best states) with its 95 %
interval over users, and the paired difference to the first row's t_3 (the same users, so the
interval of the difference is much narrower than either's).

Run:  python benchmarks/bench_replan.py [--trials 20] [--caps 30 10 5]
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
from apomdp.experiments.condition import Condition  # noqa: E402
from apomdp.experiments.runner import LocalRunner  # noqa: E402
from apomdp.rewards.state_value import StateValueFamily  # noqa: E402
from apomdp.scenarios import reduced  # noqa: E402
from apomdp.solvers.sarsop import SARSOPSolver, compile_kernels  # noqa: E402
from apomdp.solvers.sarsop import solver as sarsop_solver  # noqa: E402

ISVR = StateValueFamily("isvr", 1, 1.0)


def timed_run(planner: SARSOPSolver, trials: int) -> tuple[list[float], list[float], np.ndarray]:
    """CPU seconds and final gaps of every solve, and each user's t_3 (%)."""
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
    return seconds, gaps, np.asarray(res.metrics["top3_percent"], dtype=np.float64)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=20, help="simulated users (default 20)")
    ap.add_argument(
        "--caps", type=int, nargs="+", default=[30, 10, 5], help="SARSOP trials per re-plan"
    )
    args = ap.parse_args()
    compile_kernels()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores (1 used), Python "
        f"{platform.python_version()}; reduced, noisy sensor 0.9, ISVR, t_c = 5, "
        f"{args.trials} users x 100 steps"
    )
    head = ("solves", "median ms", "p90 ms", "mean gap", "t_3 %", "95 % +-", "paired d", "95 % +-")
    print(f"{'start':6s} {'trials':>6s} " + " ".join(f"{h:>10s}" for h in head))
    reference = None  # each user's t_3 in the first row (paired differences against it)
    for cap in args.caps:
        for name, warm in (("cold", False), ("warm", True)):
            planner = SARSOPSolver(max_iterations=cap, warm_start=warm)
            secs, gaps, t3 = timed_run(planner, args.trials)
            reference = t3 if reference is None else reference
            d = t3 - reference
            ms = np.asarray(secs) * 1e3
            print(
                f"{name:6s} {cap:6d} {len(ms):10d} {np.median(ms):10.1f} "
                f"{np.percentile(ms, 90):10.1f} {np.mean(gaps):10.4f} {t3.mean():10.2f} "
                f"{half_width(t3):10.2f} {d.mean():+10.2f} {half_width(d):10.2f}",
                flush=True,
            )


def half_width(x: np.ndarray) -> float:
    """The normal 95 % interval's half-width of the mean of ``x``."""
    return 1.96 * float(x.std(ddof=1)) / float(np.sqrt(x.size)) if x.size > 1 else float("nan")


if __name__ == "__main__":
    main()
