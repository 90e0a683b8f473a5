"""Start-up and small-job wall times of the CLI, end to end (issue 12, rows 1, 2, 4, 5).

Each command runs as a fresh process (what a user types), ``--repeat`` times after one warm-up
run (so the OS file cache and numba's on-disk cache are warm); the best and the median wall
time are printed, with the targets of the issue.

Run:  python benchmarks/bench_startup.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from problems import BENCH

APOMDP = [str(Path(sys.executable).with_name("apomdp"))]  # the console script a user runs
SIM = ["simulate", "--scenario", "reduced", "--iterations", "100", "--seed", "0"]

CASES: list[tuple[str, list[str], str]] = [
    ("apomdp --help", ["--help"], "<= 0.3 s"),
    ("solve Tiger.pomdp --json", ["solve", str(BENCH / "Tiger.pomdp"), "--json"], "<= 0.5 s"),
    ("simulate 1000 trials, default workers", [*SIM, "--trials", "1000"], "<= 1 worker"),
    ("simulate 1000 trials, --workers 1", [*SIM, "--trials", "1000", "--workers", "1"], ""),
    ("simulate 50 trials, default workers", [*SIM, "--trials", "50"], "<= 1 worker"),
    ("simulate 50 trials, --workers 1", [*SIM, "--trials", "50", "--workers", "1"], ""),
]


def wall(argv: list[str]) -> float:
    """Seconds until ``apomdp ARGV`` exits (it must succeed)."""
    t0 = time.perf_counter()
    subprocess.run([*APOMDP, *argv], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5, help="timed runs per command (default 5)")
    args = ap.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; best and median of {args.repeat} runs after a warm-up"
    )
    print(f"{'command':42s} {'best':>8s} {'median':>8s}   target")
    for name, argv, target in CASES:
        wall(argv)
        times = [wall(argv) for _ in range(args.repeat)]
        print(f"{name:42s} {min(times):7.3f}s {statistics.median(times):7.3f}s   {target}")


if __name__ == "__main__":
    main()
