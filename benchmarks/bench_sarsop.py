"""SARSOP against the C++ reference (APPL SARSOP) on the standard problems.

For every problem in ``../shared/benchmarks/references.json`` this prints the bounds APPL reached
after 1, 10 and 60 CPU-seconds and the time our solver needs to reach bounds at least as tight
(lower >= APPL's lower and gap <= APPL's gap; for problems APPL solved, the time to close the
gap to 1e-3 against APPL's), with the ratio. Like APPL's, our times are CPU seconds of the
process (read at each progress record, so to about 0.2 s on long solves, and exactly at the
end). The kernels are compiled (or loaded from numba's cache) before the clock starts ("warm
process"), and OpenBLAS runs one thread, as the CLI sets it.

APPL's figures come from running APPL's ``pomdpsol`` here, just before ours on each problem,
when it is in ``$APPL_POMDPSOL`` or on ``PATH`` (one ``--timeout 60`` run, its bounds read off its
trace at 1, 10 and 60 CPU-s); otherwise, or with ``--reference file``, from references.json,
made the same way on a machine of the same kind. The header line says which.

With ``--trace`` it also prints the root bounds, alpha vectors and beliefs at 5, 10, 20, 30, 45
and 60 s (a solve whose sampling stops producing beliefs shows frozen rows), and each final
column says why the solve stopped.

Run:  python benchmarks/bench_sarsop.py [--budget SECONDS] [--only NAME ...] [--trace]
          [--reference {auto,appl,file}] [--appl-timeout SECONDS]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import replace
from typing import Any

from apomdp.cli.blas import limit_blas_threads

limit_blas_threads()  # as the CLI does, before numpy loads

import appl  # noqa: E402
from apomdp.formats.pomdp_file import read_pomdp  # noqa: E402
from apomdp.problem.model import TabularPOMDP  # noqa: E402
from apomdp.solvers.sarsop import (  # noqa: E402
    BoundsRecord,
    SARSOPResult,
    SARSOPSolver,
    compile_kernels,
)
from problems import BENCH, references  # noqa: E402

MID_SIZE = {"Hallway.pomdp", "Hallway2.pomdp", "tiger-grid.POMDP", "RockSample_4_4.pomdp",
            "RockSample_5_5.pomdp"}  # fmt: skip


def first_time(history: list[BoundsRecord], lower: float | None, gap: float) -> float | None:
    """Seconds until the gap was at most ``gap`` (and, if given, the lower bound at least
    ``lower``, to the 4 decimals the reference is printed with)."""
    for rec in history:
        ok_lower = lower is None or rec.lower >= lower - 5e-5 * max(1.0, abs(lower))
        if ok_lower and rec.upper - rec.lower <= gap + 1e-9:
            return rec.seconds
    return None


def solve_on_cpu_clock(
    model: TabularPOMDP, budget: float
) -> tuple[SARSOPResult, list[BoundsRecord]]:
    """SARSOP to 1e-3 within ``budget`` s; its progress records timed in CPU seconds."""
    history: list[BoundsRecord] = []
    cpu0 = time.process_time()

    def on_cpu_clock(rec: BoundsRecord) -> None:
        history.append(replace(rec, seconds=time.process_time() - cpu0))

    res = SARSOPSolver(precision=1e-3, timeout=budget).solve(model, progress=on_cpu_clock)
    return res, history


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--budget", type=float, default=120.0, help="our time limit per problem")
    ap.add_argument("--only", nargs="*", default=None, help="problem files to run")
    ap.add_argument("--trace", action="store_true", help="print the bounds over time too")
    ap.add_argument(
        "--reference",
        choices=("auto", "appl", "file"),
        default="auto",
        help="APPL's figures: run pomdpsol here (appl), read references.json (file), or run "
        "pomdpsol if installed, else read the file (auto, the default)",
    )
    ap.add_argument(
        "--appl-timeout", type=float, default=60.0, help="pomdpsol's --timeout (default 60)"
    )
    args = ap.parse_args()
    if args.budget <= 0:
        ap.error(f"--budget must be > 0 (got {args.budget:g})")
    if args.appl_timeout <= 0:
        ap.error(f"--appl-timeout must be > 0 (got {args.appl_timeout:g})")
    sol = appl.pomdpsol() if args.reference != "file" else None
    if args.reference == "appl" and sol is None:
        ap.error("--reference appl: no pomdpsol in $APPL_POMDPSOL or on PATH")
    refs = references()
    unknown = sorted(set(args.only or ()) - set(refs))
    if unknown:
        ap.error(f"--only: no reference for {', '.join(unknown)} (choose from {', '.join(refs)})")
    compile_kernels()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; our budget {args.budget:g} s per problem"
    )
    if sol:
        print(
            f"APPL: {sol}, run here before ours on each problem "
            f"(--precision 1e-3 --timeout {args.appl_timeout:g}; CPU seconds)"
        )
    else:
        print(f"APPL: {BENCH / 'references.json'} (pomdpsol not run)")
    print(
        f"{'problem':26s} {'at':>4s} {'APPL lower':>11s} {'APPL upper':>11s} "
        f"{'ours (s)':>9s} {'ratio':>6s}   our final [lower, upper] after"
    )
    for name, ref in refs.items():
        if "final" not in ref or (args.only and name not in args.only):
            continue
        if sol:
            ref = appl_here(sol, name, args.appl_timeout, ref)
        model = read_pomdp(BENCH / name).model
        res, history = solve_on_cpu_clock(model, args.budget)
        tag = " (mid-size)" if name in MID_SIZE else ""
        solved = bool(ref["gap_1e-3_reached"])
        for at in (f"at_{b}s" for b in appl.BUDGETS if f"at_{b}s" in ref):
            r = ref[at]
            budget = float(at[3:-1])
            if solved:  # the reference closed the gap: compare the times to close it
                t = first_time(history, None, 1e-3)
                appl_t = ref["final"]["cpu_seconds"]
            else:
                t = first_time(history, r["lower"], r["upper"] - r["lower"])
                appl_t = budget
            ours = "-" if t is None else f"{t:9.3f}"
            ratio = "-" if t is None else f"{t / max(appl_t, 0.01):6.2f}"
            print(
                f"{name:26s} {at[3:]:>4s} {r['lower']:11.4f} {r['upper']:11.4f} {ours:>9s} "
                f"{ratio:>6s}   [{res.lower:.4f}, {res.upper:.4f}] {history[-1].seconds:.1f}s "
                f"{res.stopped}{tag}"
            )
        if args.trace:
            print_trace(name, history)


def appl_here(sol: str, name: str, timeout: float, stored: dict[str, Any]) -> dict[str, Any]:
    """APPL's figures for ``name`` from a ``pomdpsol`` run now; ``stored`` if it fails."""
    try:
        done = appl.run(sol, BENCH / name, timeout)
    except appl.ApplFailed as e:
        print(f"{name:26s} APPL failed ({e}); its figures from references.json")
        return stored
    final = done.rows[-1]
    print(
        f"{name:26s} APPL here: [{final.lower:.4f}, {final.upper:.4f}] after "
        f"{final.cpu_seconds:.2f} s ({done.process_cpu_seconds:.2f} CPU-s with loading), "
        f"{'converged' if done.converged else 'timeout'}; stored: "
        f"[{stored['final']['lower']:.4f}, {stored['final']['upper']:.4f}] after "
        f"{stored['final']['cpu_seconds']:.2f} s"
    )
    return appl.as_reference(done, timeout, f"pomdpsol here ({sol})")


def print_trace(name: str, history: list[BoundsRecord]) -> None:
    """The last progress record at or before each of a few moments of the solve."""
    for at in (5.0, 10.0, 20.0, 30.0, 45.0, 60.0):
        seen = [r for r in history if r.seconds <= at]
        if not seen or (at > history[-1].seconds + 1.0):
            continue
        r = seen[-1]
        print(
            f"  {name} at {at:4.0f} s: [{r.lower:.4f}, {r.upper:.4f}] "
            f"{r.alpha_vectors} alpha vectors, {r.beliefs} beliefs, {r.iterations} trials"
        )


if __name__ == "__main__":
    main()
