"""Speed of the ``.pomdp`` reader (and of writing + re-reading the canonical text).

Times :func:`apomdp.formats.read_pomdp` on every ``*.pomdp`` file of the benchmark folder (best
of 3) and prints one row per file; the target for ``RockSample_5_5.pomdp`` (1.1 MB) is < 0.3 s.

Run:  python benchmarks/bench_pomdp_read.py [--dir ../shared/benchmarks] [--repeat 3] [--write]
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import platform
import time
from collections.abc import Callable
from pathlib import Path

from apomdp.errors import ParseError
from apomdp.formats import parse_pomdp, read_pomdp, write_pomdp
from problems import BENCH

DEFAULT_DIR = BENCH


def best_of(repeat: int, fn: Callable[[], object]) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--dir", type=Path, default=DEFAULT_DIR, help="folder of .pomdp files")
    ap.add_argument("--repeat", type=int, default=3, help="runs per file (the best is shown)")
    ap.add_argument("--write", action="store_true", help="also time write + re-read")
    args = ap.parse_args()
    logging.getLogger("apomdp.formats").setLevel(logging.ERROR)  # the warnings are counted
    files = sorted(p for p in args.dir.iterdir() if p.suffix.lower() == ".pomdp")
    print(
        f"machine: {platform.processor() or platform.machine()}, Python "
        f"{platform.python_version()}; best of {args.repeat}"
    )
    header = f"{'file':26} {'KB':>7} {'S':>5} {'A':>3} {'O':>3} {'read s':>8}  status"
    if args.write:
        header += f"  {'write s':>8} {'re-read s':>9}"
    print(header)
    print("-" * len(header))
    total = 0.0
    for path in files:
        kb = path.stat().st_size / 1024
        try:
            f = read_pomdp(path)
        except ParseError as exc:
            secs = best_of(args.repeat, lambda p=path: _refused(p))
            total += secs
            print(
                f"{path.name:26} {kb:7.1f} {'':>5} {'':>3} {'':>3} {secs:8.4f}  "
                f"refused (line {exc.line})"
            )
            continue
        secs = best_of(args.repeat, lambda p=path: read_pomdp(p))
        total += secs
        m = f.model
        status = f"{len(f.warnings)} warning(s)" if f.warnings else "ok"
        row = (
            f"{path.name:26} {kb:7.1f} {m.n_states:5} {m.n_actions:3} "
            f"{m.n_observations:3} {secs:8.4f}  {status:12}"
        )
        if args.write:
            text = write_pomdp(m)
            w = best_of(args.repeat, lambda m=m: write_pomdp(m))
            r = best_of(args.repeat, lambda t=text: parse_pomdp(t))
            row += f"  {w:8.4f} {r:9.4f}"
        print(row.rstrip())
    print(f"total read time: {total:.3f} s")


def _refused(path: Path) -> None:
    with contextlib.suppress(ParseError):
        read_pomdp(path)


if __name__ == "__main__":
    main()
