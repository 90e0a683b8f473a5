"""Wall time of `apomdp reproduce`: the paper's grid end to end, split per condition.

Runs the packaged paper grid (Table 1: reduced scenario, QMDP and SARSOP x SVR/ISVR/MSVR x
t_c 1/20, 1000 trials x 100 iterations; Fig. 7: full scenario, QMDP ISVR, t_c 200 and 1,
100 trials x 1000 iterations) into a fresh temporary directory, exactly as the CLI does (same
runner, store and report), and prints for every condition the simulation time, the time to
write its Parquet files, and the totals including the report (tables, figures, index.html).

Run:  python benchmarks/bench_reproduce.py [--quick] [--solver qmdp] [--backend ray]
      --quick: 100 trials per condition instead of the spec's (a smoke run)
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

from apomdp.config.spec import paper_spec
from apomdp.experiments.grid import Outcome, run_grid
from apomdp.experiments.results import ResultStore
from apomdp.experiments.runner import LocalRunner
from apomdp.report import build_report


def main() -> None:
    t_start = time.perf_counter()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="100 trials per condition")
    ap.add_argument("--solver", action="append", help="only these solvers (repeatable)")
    ap.add_argument("--backend", choices=("local", "ray"), default="local")
    ap.add_argument("--workers", type=int, default=None, help="default: all cores")
    ap.add_argument("--keep", type=Path, default=None, help="write results here and keep them")
    args = ap.parse_args()

    spec = paper_spec()
    if args.quick:
        spec = spec.with_trials(100)
    if args.solver:
        spec = spec.select_solvers(args.solver)
    out = args.keep or Path(tempfile.mkdtemp(prefix="bench-reproduce-"))
    cores = os.cpu_count() or 1
    print(
        f"machine: {platform.machine()}, {cores} cores, Python {platform.python_version()}, "
        f"backend {args.backend}, workers {args.workers or cores}"
    )
    if args.backend == "ray":
        from apomdp.experiments.ray_runner import RayRunner

        runner: LocalRunner | RayRunner = RayRunner(workers=args.workers)
    else:
        runner = LocalRunner(args.workers)

    rows: list[tuple[str, str, str, str, str]] = []

    def note(o: Outcome) -> None:
        c = o.entry.condition
        size = f"{c.trials} x {c.iterations}"
        if o.result is None:
            rows.append((o.entry.label, size, "-", "-", o.status[:60]))
            return
        sim = o.result.wall_seconds
        rows.append((o.entry.label, size, f"{sim:.2f}", f"{o.seconds - sim:.2f}", o.status))
        print(f"  {o.entry.label:38s} {size:>12s}  {sim:7.2f} s", flush=True)

    t0 = time.perf_counter()
    with runner, ResultStore(out, {"spec": spec.info()}) as store:
        t_ready = time.perf_counter()
        run_grid(spec.entries, runner, store, on_outcome=note)
    t_grid = time.perf_counter()
    report = build_report(out)
    t_end = time.perf_counter()

    print()
    w = max(len(r[0]) for r in rows)
    print(f"{'condition':{w}s}  {'trials x n':>12s}  {'simulate s':>10s}  {'store s':>7s}  status")
    for label, size, sim, st, status in rows:
        print(f"{label:{w}s}  {size:>12s}  {sim:>10s}  {st:>7s}  {status}")
    print()
    print(f"runner and store set-up          {t_ready - t0:7.2f} s")
    print(f"grid (simulate + store)          {t_grid - t_ready:7.2f} s")
    print(f"report ({len(report.figures):2d} figures, tables, html) {t_end - t_grid:7.2f} s")
    print(f"total wall (after imports)       {t_end - t_start:7.2f} s")
    if args.keep is None:
        shutil.rmtree(out)
    else:
        print(f"results kept in {out}")


if __name__ == "__main__":
    main()
