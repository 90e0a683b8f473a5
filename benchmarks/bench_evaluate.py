"""Time and peak memory of evaluating a policy by simulation (``apomdp solve --simulate``).

Solves a ``.pomdp`` file with SARSOP for ``--sarsop-seconds`` (a policy of many alpha vectors),
then runs :func:`apomdp.simulation.pomdp_rollout.evaluate_policy` with ``--runs`` runs and
prints the seconds, the process's peak resident memory and the simulated return. Each run acts
on its exact belief: ``runs x vectors x states`` products per step, which were once formed at
once (15.1 GB and 275 s for 1,000 runs on RockSample(5,5)).

Run:  python benchmarks/bench_evaluate.py [--problem RockSample_5_5.pomdp] [--runs 1000]
      python benchmarks/bench_evaluate.py --problem Tiger.pomdp --runs 100000
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time

from apomdp.cli.blas import limit_blas_threads
from apomdp.formats import read_pomdp
from apomdp.simulation.pomdp_rollout import evaluate_policy
from apomdp.solvers.sarsop import SARSOPSolver
from problems import BENCH


def peak_mb() -> float:
    """Peak resident memory of this process so far (MB; Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--problem", default="RockSample_5_5.pomdp", help="a file of the benchmarks")
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--sarsop-seconds", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    limit_blas_threads()
    model = read_pomdp(BENCH / args.problem).model
    print(
        f"machine: {platform.machine()}, nproc {os.cpu_count()}, Python {platform.python_version()}"
    )
    res = SARSOPSolver(timeout=args.sarsop_seconds).solve(model)
    before = peak_mb()
    print(
        f"{args.problem}: {model.n_states} states, {model.n_actions} actions; SARSOP "
        f"{res.seconds:.1f} s: bounds [{res.lower:.3f}, {res.upper:.3f}], "
        f"{res.policy.n_vectors} alpha vectors; peak memory before the evaluation {before:.0f} MB"
    )
    t0 = time.perf_counter()
    ev = evaluate_policy(model, res.policy, args.runs, seed=args.seed)
    secs = time.perf_counter() - t0
    print(
        f"evaluate {args.runs} runs x horizon {ev.horizon}: {secs:.2f} s, peak memory "
        f"{peak_mb():.0f} MB; return {ev.mean:.3f} ± {ev.ci95:.3f} (95 % CI)"
    )


if __name__ == "__main__":
    main()
