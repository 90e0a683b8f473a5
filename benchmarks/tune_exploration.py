"""Tune the exploration strategies' knobs on held-out seeds (issue 6).

For every strategy and every value of its knob on a small grid, runs the paper's reduced
scenario (deterministic users, QMDP, t_c = 1, 100 iterations) on seeds that the reported
experiments never use (root seed ``--seed``, default 1000; reported runs use seed 0, whose
trials draw from ``SeedSequence(0, spawn_key=(i,))``, a disjoint stream) and prints, per
setting, ``t_3`` (mean and 95 % CI), the mean true V per step and the time. The best setting
of each strategy (highest mean ``t_3``) is what ``registry.TUNED_DEFAULTS`` holds; the script
says whether they still agree.

Run:  python benchmarks/tune_exploration.py [--trials 500] [--seed 1000] [--strategy beb]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

from apomdp.agent.schedule import Every
from apomdp.config import registry
from apomdp.experiments.condition import Condition
from apomdp.experiments.runner import LocalRunner
from apomdp.scenarios import reduced
from apomdp.solvers.qmdp import QMDPSolver

#: The knob grid per strategy (V units where the knob has a size).
GRID: dict[str, tuple[str, tuple[float, ...]]] = {
    "isvr": ("info_weight_v", (5.0, 7.5, 10.0, 12.5, 20.0)),
    "rmax": ("m", (1.0, 2.0, 3.0)),
    "mbie-eb": ("beta_v", (1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0)),
    "beb": ("beta_v", (1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 80.0)),
    "psrl": ("pseudo_count", (1e-3, 1e-2, 0.05, 0.1, 0.3, 1.0)),
    "isvr-ig": ("info_weight_v", (2.0, 5.0, 7.5, 10.0, 12.5, 15.0, 20.0, 40.0)),
    "egreedy": ("epsilon", (0.0, 0.01, 0.03, 0.05, 0.1)),
}


def run(runner: LocalRunner, name: str, params: dict[str, float], trials: int, seed: int):
    cond = Condition(
        reduced(),
        registry.reward_family(name, None, params),
        QMDPSolver(),
        Every(1),
        trials=trials,
        iterations=100,
        seed=seed,
    )
    t0 = time.perf_counter()
    res = runner.run(cond)
    wall = time.perf_counter() - t0
    t3 = res.metrics["top3_percent"]
    half = 1.96 * float(t3.std(ddof=1)) / math.sqrt(len(t3))
    return float(t3.mean()), half, float(res.true_values.mean()), wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=500)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--strategy", choices=sorted(GRID), action="append")
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    print(
        f"machine: {platform.machine()}, {cores} cores; reduced, deterministic users, QMDP, "
        f"t_c=1, {args.trials} trials x 100 iterations, held-out seed {args.seed}"
    )
    print(f"{'strategy':<10} {'knob':<14} {'t_3 %':>16} {'mean V':>8} {'s':>6}")
    with LocalRunner(cores) as runner:
        t3, half, mv, wall = run(runner, "isvr", {}, args.trials, args.seed)
        print(f"{'isvr':<10} {'(paper)':<14} {t3:7.2f} ± {half:5.2f} {mv:8.2f} {wall:6.1f}")
        for name in args.strategy or GRID:
            knob, values = GRID[name]
            best = (-1.0, 0.0)
            for value in values:
                t3, half, mv, wall = run(runner, name, {knob: value}, args.trials, args.seed)
                print(
                    f"{name:<10} {f'{knob}={value:g}':<14} {t3:7.2f} ± {half:5.2f} "
                    f"{mv:8.2f} {wall:6.1f}"
                )
                best = max(best, (t3, value))
            if name not in registry.TUNED_DEFAULTS:
                flag = "not shipped: the paper's default (1 bit = 20 V units) is kept"
            else:
                shipped = registry.TUNED_DEFAULTS[name][knob]
                flag = "matches" if shipped == best[1] else f"DIFFERS from shipped {shipped:g}"
            print(f"  best {name}: {knob}={best[1]:g} (t_3 {best[0]:.2f}); {flag}")


if __name__ == "__main__":
    main()
