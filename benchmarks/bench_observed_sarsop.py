"""SARSOP inside the αPOMDP loop on large fully observed scenarios (issue 29, item 1).

Observed exactly, SARSOP's plan is the MDP's: exact policy iteration up to 256 states, value
iteration on the learned counts to SARSOP's precision above (no dense ``A x S x S`` array, no
belief tree). Before, above 256 states a 1,024-state scenario took more than 200 s for 10
steps and a 16,384-state one was refused as needing 37.3 GiB per trial (4 actions).

Writes scenarios of ``4^k`` states (``k`` variables of 4 levels, 4 actions) to a temporary
folder and runs ``apomdp simulate --solver sarsop --trials 1`` on each, printing the wall
time and the peak resident memory of the run.

Run:  python benchmarks/bench_observed_sarsop.py [--iterations 100] [--variables 5 7]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def scenario(k: int) -> str:
    names = [f"v{i}" for i in range(k)]
    levels = "\n".join(f"{n} = 4" for n in names)
    value = " + ".join(names[: (k + 1) // 2]) + " - " + " - ".join(names[(k + 1) // 2 :])
    return (
        f'name = "observed{4**k}"\nactions = ["a", "b", "c", "d"]\n[variables]\n{levels}\n'
        f"[[values]]\nexpression = '{value}'\n"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--variables", type=int, nargs="+", default=[5, 7])
    args = ap.parse_args()
    cli = Path(sys.executable).with_name("apomdp")
    py = platform.python_version()
    print(f"machine: {platform.machine()}, nproc {os.cpu_count()}, Python {py}")
    with tempfile.TemporaryDirectory() as tmp:
        for k in sorted(args.variables):
            path = Path(tmp) / f"observed{k}.toml"
            path.write_text(scenario(k))
            cmd = [str(cli), "simulate", "--scenario", str(path), "--solver", "sarsop",
                   "--trials", "1", "--iterations", str(args.iterations), "--workers", "1",
                   "--json"]  # fmt: skip
            t0 = time.perf_counter()
            done = subprocess.run(cmd, capture_output=True, text=True)
            secs = time.perf_counter() - t0
            peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
            if done.returncode != 0:
                print(f"{4**k} states: failed: {done.stderr.strip()}")
                continue
            print(
                f"{4**k:>6} states x 4 actions, {args.iterations} steps, SARSOP observed: "
                f"{secs:.2f} s wall (process start included), peak memory {peak:.0f} MB"
            )


if __name__ == "__main__":
    main()
