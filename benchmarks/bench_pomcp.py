"""POMCP's speed and its returns on Tiger and RockSample(5,5), with random rollouts and the
QMDP leaf value.

For each problem (``Tiger.pomdp``, ``RockSample_5_5.pomdp`` in :data:`problems.BENCH`) and each
leaf evaluation it prints

- simulations per second at 100, 1,000 and 10,000 simulations per decision (decisions from
  ``b0``, a fresh tree each; the kernels compiled or loaded before the clock starts), and
  the ratio to pomdp-py's POMCP as reported (1,000 simulations in 20 ms on Tiger, in 171 ms
  on RockSample(5,5): 50,000 and 5,850 per second; its settings, e.g. its depth, are not
  known here, so random rollouts are also timed with ``max_depth`` 5 and 20);
- the mean discounted return +- the 95 % confidence interval (1.96 standard errors) over
  ``--episodes`` episodes at ``--simulations`` per decision, each episode run for the
  horizon ``H`` (``gamma^H < 0.01``: 90 steps at 0.95) or until an absorbing state without
  reward (RockSample's exit); the value after ``H`` steps is left out (at most
  ``gamma^H max|V|``, under 1 % of it), beside APPL SARSOP's bounds on the optimal value
  from ``references.json``.

The exploration constant is ``--c`` (default: the model's reward range, POMCP's default).
``--quick``: 20 episodes and fewer timing repetitions.

Run:  python benchmarks/bench_pomcp.py [--episodes N] [--simulations N] [--c C] [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any

from apomdp.cli.blas import limit_blas_threads

limit_blas_threads()  # as the CLI does, before numpy loads

import numba  # noqa: E402
import numpy as np  # noqa: E402

from apomdp.formats.pomdp_file import read_pomdp  # noqa: E402
from apomdp.policies.alpha_vectors import AlphaVectorPolicy  # noqa: E402
from apomdp.problem.generative import TabularGenerative  # noqa: E402
from apomdp.simulation.online_rollout import evaluate_online  # noqa: E402
from apomdp.solvers.pomcp import POMCP  # noqa: E402
from apomdp.solvers.qmdp import QMDPSolver  # noqa: E402
from problems import BENCH, references  # noqa: E402

PROBLEMS = ("Tiger.pomdp", "RockSample_5_5.pomdp")
#: pomdp-py's POMCP as reported: seconds per 1,000 simulations.
POMDP_PY = {"Tiger.pomdp": 0.020, "RockSample_5_5.pomdp": 0.171}


def sims_per_second(
    model: TabularGenerative, rollout: Any, c: float | None, sims: int, decisions: int,
    max_depth: int | None = None,
) -> float:  # fmt: skip
    """Simulations per second over ``decisions`` decisions from ``b0`` (best of 3 rounds)."""
    p = POMCP(model, c=c, simulations=sims, rollout=rollout, seed=0, batch=1024,
              max_depth=max_depth)  # fmt: skip
    p.plan()  # compiled or loaded before the clock
    best = 0.0
    for _ in range(3):
        t = 0.0
        for _ in range(decisions):
            p.reset()
            t0 = time.perf_counter()
            p.plan()
            t += time.perf_counter() - t0
        best = max(best, sims * decisions / t)
    return best


def episodes(
    model: TabularGenerative, rollout: Any, c: float | None, sims: int, n: int, seed: int
) -> tuple[float, float, float, dict[str, int]]:
    """Mean discounted return, its 95 % half-width, seconds per decision, belief counters
    (:func:`apomdp.simulation.online_rollout.evaluate_online`)."""
    p = POMCP(model, c=c, simulations=sims, rollout=rollout, seed=seed, batch=1024)
    ev = evaluate_online(p, n, seed=seed + 1)
    u = ev.beliefs
    counts = {"search": u.from_search, "rejection": u.rejection, "exact": u.exact}
    return ev.returns.mean, ev.returns.ci95, ev.seconds_per_decision, counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=200, help="episodes per return (200)")
    ap.add_argument("--simulations", type=int, default=1000, help="per decision, for returns")
    ap.add_argument("--c", type=float, default=None, help="exploration constant")
    ap.add_argument("--quick", action="store_true", help="20 episodes, fewer repetitions")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    n_episodes = 20 if args.quick else args.episodes
    refs = references()
    print(
        f"machine: {os.cpu_count()} CPUs (nproc {len(os.sched_getaffinity(0))}), "
        f"{platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}, "
        f"numba {numba.__version__}; {'quick' if args.quick else 'full'} run"
    )
    for name in PROBLEMS:
        m = read_pomdp(BENCH / name).model
        g = TabularGenerative.from_model(m)
        qmdp: AlphaVectorPolicy = QMDPSolver().solve(m).policy
        ref = refs.get(name, {}).get("final", {})
        c = args.c if args.c is not None else float(g.rewards.max() - g.rewards.min())
        probe = POMCP(g, c=c, simulations=1)
        print(
            f"\n{name}: S={g.n_states} A={g.n_actions} O={g.n_observations} "
            f"gamma={g.discount} horizon={probe.horizon} c={c:g}; APPL SARSOP's optimal value "
            f"in [{ref.get('lower', float('nan')):.4f}, {ref.get('upper', float('nan')):.4f}]"
        )
        for label, rollout in (("random rollouts", "random"), ("QMDP leaf", qmdp)):
            rates = []
            for sims in (100, 1000, 10_000):
                decisions = {100: 200, 1000: 40, 10_000: 6}[sims] // (4 if args.quick else 1)
                rates.append(sims_per_second(g, rollout, c, sims, max(decisions, 2)))
            ratio = rates[1] * POMDP_PY[name] / 1000
            print(
                f"  {label:15s} sims/s at 100 / 1,000 / 10,000 per decision: "
                + " / ".join(f"{r:,.0f}" for r in rates)
                + f"  (1,000 sims in {1000 / rates[1] * 1e3:.2f} ms; {ratio:.0f}x pomdp-py's)"
            )
            if rollout == "random":  # shorter rollouts, for a comparison at another depth
                shallow = [sims_per_second(g, rollout, c, 1000, 10 if args.quick else 40, d)
                           for d in (5, 20)]  # fmt: skip
                print(
                    f"  {label:15s} sims/s at 1,000 per decision with max_depth 5 / 20: "
                    + " / ".join(f"{r:,.0f}" for r in shallow)
                    + f"  ({shallow[0] * POMDP_PY[name] / 1000:.0f}x / "
                    f"{shallow[1] * POMDP_PY[name] / 1000:.0f}x pomdp-py's)"
                )
            mean, half, per, counts = episodes(
                g, rollout, c, args.simulations, n_episodes, args.seed
            )
            print(
                f"  {label:15s} return over {n_episodes} episodes at {args.simulations:,} "
                f"sims/decision: {mean:.2f} +- {half:.2f} ({per * 1e3:.1f} ms/decision; "
                f"beliefs: {counts})"
            )


if __name__ == "__main__":
    main()
