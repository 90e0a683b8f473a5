"""Learning across users: the population priors against the paper's flat prior (issue 15).

Prints, for each setting of the issue, ``t_3`` and ``t_3 / t_3(oracle)`` of every prior over all
users and over the second half of the waves (the oracle meets the same users), the issue's
targets, and the wall time, with the machine's core count:

1. reduced scenario, ISVR, 4 user types, type noise 0.1, 1000 users x 100 iterations:
   ``mixture`` >= flat + 8 points of ``t_3`` and ``t_3 / t_3(oracle)`` >= 0.92 (second half);
2. the same when users share nothing (``--types`` = number of users): ``mixture`` no worse
   than ``none`` by more than 1 point;
3. full scenario with structured types (each action changes only what it acts on), factored
   learner, 300 users x 300 iterations, ``t_c = 20``: ``t_3 / t_3(oracle)`` >= 0.5; and the same
   with the learner trusting the scenario's ``[effects]`` (``--effects``).

Usage::

    python benchmarks/bench_population.py            # all of it (about 20 minutes on 2 cores)
    python benchmarks/bench_population.py --skip-full
    python benchmarks/bench_population.py --users 400 --full-users 100   # quicker, noisier
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

from apomdp.config import build, registry
from apomdp.config.fields import Surface
from apomdp.config.options import check_options
from apomdp.experiments.condition import Condition
from apomdp.experiments.oracle import oracle_condition, ratio_interval
from apomdp.experiments.runner import ConditionResult, LocalRunner


def condition(**options: Any) -> Condition:
    o = check_options(options, Surface.SPEC)
    return build.condition(o, registry.scenario(o["scenario"]))


def second_half(result: ConditionResult) -> slice:
    """The trials of the second half of the waves (all trials' second half without waves)."""
    starts = [int(w["first_trial"]) for w in result.waves]
    first = starts[len(starts) // 2] if len(starts) >= 2 else result.condition.trials // 2
    return slice(first, result.condition.trials)


def report(
    title: str, runner: LocalRunner, options: dict[str, Any], kinds: tuple[str, ...]
) -> dict[str, dict[str, float]]:
    print(f"\n## {title}")
    results = {}
    for kind in kinds:
        c = condition(population_prior=kind, **options)
        t0 = time.perf_counter()
        results[kind] = runner.run(c)
        print(f"  ran {kind:8s} {time.perf_counter() - t0:7.1f} s")
    t0 = time.perf_counter()
    oracle = runner.run(oracle_condition(condition(population_prior="none", **options)))
    print(f"  ran oracle   {time.perf_counter() - t0:7.1f} s")
    o3 = oracle.metrics["top3_percent"]
    half = second_half(results[kinds[-1]])
    print(
        f"  {'prior':8s}  {'t_3 all':>8s}  {'t_3 2nd half':>12s}  "
        f"{'ratio all':>9s}  {'ratio 2nd half [95% CI]':>26s}"
    )
    out: dict[str, dict[str, float]] = {}
    for kind, res in results.items():
        t3 = res.metrics["top3_percent"]
        r_all = ratio_interval(t3, o3)
        r_half = ratio_interval(t3[half], o3[half])
        out[kind] = {"t3": float(t3.mean()), "t3_half": float(t3[half].mean()),
                     "ratio_half": r_half.mean}  # fmt: skip
        print(
            f"  {kind:8s}  {t3.mean():8.2f}  {t3[half].mean():12.2f}  {r_all.mean:9.3f}  "
            f"{r_half.mean:8.3f} [{r_half.low:.3f}, {r_half.high:.3f}]"
        )
    print(f"  oracle    {o3.mean():8.2f}  {o3[half].mean():12.2f}")
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--users", type=int, default=1000, help="users of the reduced runs")
    p.add_argument("--full-users", type=int, default=300, help="users of the full run")
    p.add_argument("--skip-full", action="store_true", help="skip the full scenario")
    p.add_argument("--workers", type=int, default=None, help="worker processes (all cores)")
    args = p.parse_args()
    print(f"machine: {os.cpu_count()} cores; numpy {np.__version__}")
    t_start = time.perf_counter()
    with LocalRunner(args.workers) as runner:
        kinds = ("none", "pooled", "mixture")
        reduced = {"scenario": "reduced", "users": "population", "types": 4,
                   "type_noise": 0.1, "trials": args.users, "iterations": 100}  # fmt: skip
        r = report("reduced, ISVR, 4 types, type noise 0.1", runner, reduced, kinds)
        gain = r["mixture"]["t3_half"] - r["none"]["t3_half"]
        print(
            f"  target: mixture - none >= +8 points (2nd half): {gain:+.2f} "
            f"{'MET' if gain >= 8 else 'NOT MET'}; ratio >= 0.92: "
            f"{r['mixture']['ratio_half']:.3f} "
            f"{'MET' if r['mixture']['ratio_half'] >= 0.92 else 'NOT MET'}"
        )
        nothing = dict(reduced, types=args.users)
        r = report("reduced, users share nothing (types = users)", runner, nothing, kinds)
        loss = r["none"]["t3"] - r["mixture"]["t3"]
        print(
            f"  target: mixture no worse than none by more than 1 point: none - mixture = "
            f"{loss:+.2f} {'MET' if loss <= 1 else 'NOT MET'}"
        )
        if not args.skip_full:
            full = {"scenario": "full", "users": "population", "types": 4, "type_noise": 0.1,
                    "factored": True, "replan_every": 20, "trials": args.full_users,
                    "iterations": 300}  # fmt: skip
            r = report(
                "full, structured types, factored learner, t_c = 20",
                runner,
                full,
                ("none", "mixture"),
            )
            ratio = r["mixture"]["ratio_half"]
            print(
                f"  target: t_3 / t_3(oracle) >= 0.5 (2nd half): {ratio:.3f} "
                f"{'MET' if ratio >= 0.5 else 'NOT MET'}"
            )
            r = report(
                "full, the same, the learner also trusting the scenario's [effects] (--effects)",
                runner,
                dict(full, effects=True),
                ("none", "mixture"),
            )
    print(f"\ntotal {time.perf_counter() - t_start:.1f} s")


if __name__ == "__main__":
    main()
