"""``apomdp run``, ``apomdp reproduce`` and ``apomdp plot``: experiment grids end to end.

- ``run SPEC.toml --out DIR``: expand a spec into conditions, run those not yet stored in DIR
  (resumable), then write the report (tables, figures, ``index.html``) into DIR;
- ``reproduce [--out DIR]``: the same for the paper's grid shipped with the package;
- ``plot DIR``: rebuild the report from the stored results only.

:func:`register` adds the verbs to the main parser's sub-commands.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

from apomdp.cli.argtypes import int_at_least, int_in
from apomdp.cli.output import prepare_solvers, render_table
from apomdp.cli.progress import progress_bars
from apomdp.cli.simulate_cmds import add_memory_option
from apomdp.cli.verbs import summary
from apomdp.config.spec import ExperimentSpec, load_spec, paper_spec
from apomdp.errors import ValidationError
from apomdp.experiments.grid import Outcome, display_label, run_grid
from apomdp.experiments.runner import MAX_WORKERS
from apomdp.formats.files import check_output_dir
from apomdp.formats.owned import OwnedFolder

DEFAULT_OUT = "apomdp-results"


_positive = int_at_least(1)


def _make_runner(args: argparse.Namespace) -> Any:
    if args.backend == "ray":
        from apomdp.experiments.ray_runner import RayRunner

        return RayRunner(address=args.address, workers=args.workers, memory=args.max_memory)
    if args.address is not None:
        raise ValidationError("--address", "only applies with --backend ray")
    from apomdp.experiments.runner import LocalRunner

    return LocalRunner(args.workers, memory=args.max_memory)


def check_entries(spec: ExperimentSpec, runner: Any, command: str = "run") -> None:
    """Refuse, before anything runs or is stored, a condition that cannot fit the run; then
    compile (or load) the SARSOP kernels here if a condition needs them."""
    for e in spec.entries:
        if e.unavailable is None and e.skip is None:
            try:
                runner.check(e.condition)
            except ValidationError as err:
                raise ValidationError(f"{e.grid} {e.label}", str(err)) from None
    runnable = [e.condition for e in spec.entries if e.unavailable is None and e.skip is None]
    prepare_solvers(runnable, command)


def _workers_of(runner: Any) -> int:
    value: Any = getattr(runner, "workers", None) or getattr(runner, "parallelism", 1)
    return int(value)


def execute(spec: ExperimentSpec, args: argparse.Namespace, command: str) -> int:
    """Run a spec into ``args.out`` (resumable), write the report, print a summary.

    ``args.out`` must be a folder, or a new folder in an existing one; it is checked before
    anything runs (with the report files in it that apomdp did not write: refused unless
    ``--force``).
    """
    if args.trials is not None:
        spec = spec.with_trials(args.trials)
    if args.solver:
        spec = spec.select_solvers(args.solver)
    out = check_output_dir(args.out, "--out")  # before any work
    from apomdp.report import report_folder

    folder = report_folder(out, args.force, claim=False)  # a file it did not write: refused
    try:
        return _execute(spec, args, command, folder)
    except ConnectionError:  # a closed stdout (| head), a lost Ray cluster: not --out's
        raise
    except OSError as e:  # e.g. the disk filled up or the folder was removed during the run
        where = e.filename or out
        raise ValidationError("--out", f"cannot write {where}: {e.strerror or e}") from None


def _execute(
    spec: ExperimentSpec, args: argparse.Namespace, command: str, folder: OwnedFolder
) -> int:
    from apomdp.experiments.results import ResultStore
    from apomdp.report import build_report

    t0 = time.perf_counter()
    outcomes: list[Outcome] = []
    runner = _make_runner(args)
    check_entries(spec, runner, command)
    out = folder.root
    folder.claim()  # the checks passed: what is in the folder now is not apomdp's
    with runner:
        run_info = {
            "spec": spec.info(),
            "run": {
                "command": command,
                "backend": args.backend,
                "address": args.address,
                "workers": _workers_of(runner),
                "trials_override": args.trials,
                "solvers": args.solver,
            },
        }
        with ResultStore(out, run_info) as store, progress_bars() as bars:
            try:
                outcomes = run_grid(spec.entries, runner, store, bars, outcomes.append)
            except KeyboardInterrupt:
                done = sum(o.kind in ("computed", "stored") for o in outcomes)
                print(
                    f"apomdp {command}: interrupted; {done} of {len(spec.entries)} conditions are "
                    f"stored in {out} — run the same command again to resume",
                    file=sys.stderr,
                )
                raise
    run_seconds = time.perf_counter() - t0
    report = build_report(out, force=args.force)
    header = ["Condition", "R_c", "t_3 %", "top-value %", "H(T)"]
    versus = bool(report.groups)  # the oracle's columns only for specs with an oracle
    if versus:
        header += ["mean V", "t_3/oracle", "regret"]
    rows = []
    for r in report.rows:
        o = r.ours
        top_value = o.get("top_value_percent") if o else None
        row = [
            display_label(r.condition.label),
            f"{o['cumulative_reward'].mean:.3f}" if o else "-",
            f"{o['top3_percent'].mean:.3f}" if o else "-",
            f"{top_value.mean:.3f}" if top_value else "-",
            f"{o['final_entropy'].mean:.3f}" if o else "-",
        ]
        if versus:
            v = r.versus
            row += [
                f"{o['mean_value'].mean:.3f}" if o else "-",
                f"{v.comparison.top3_ratio.mean:.3f}" if v else "-",
                f"{v.comparison.regret.mean:.3f}" if v else "-",
            ]
        rows.append([*row, r.verdict])
    print(render_table((*header, "vs paper"), rows))
    kinds = [o.kind for o in outcomes]
    print(
        f"\n{kinds.count('computed')} computed, {kinds.count('stored')} already stored, "
        f"{kinds.count('unavailable')} unavailable, {kinds.count('skipped')} skipped; "
        f"run {run_seconds:.1f} s, "
        f"report {time.perf_counter() - t0 - run_seconds:.1f} s"
    )
    _print_written(report)
    return 0


def _print_written(report: Any) -> None:
    print(
        f"wrote {report.index_html}, {report.table1_md.name}, {report.table1_csv.name}, "
        f"{report.timings_md.name}, {report.timings_csv.name} and {len(report.figures)} figures "
        f"in {report.index_html.parent / 'figures'}"
    )


def cmd_run(args: argparse.Namespace) -> int:
    """``apomdp run SPEC.toml --out DIR``."""
    return execute(load_spec(args.spec), args, "run")


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``apomdp reproduce``: the paper's grid (Table 1 and Fig. 7)."""
    return execute(paper_spec(), args, "reproduce")


def cmd_plot(args: argparse.Namespace) -> int:
    """``apomdp plot DIR``: rebuild tables, figures and index.html from stored results."""
    from apomdp.report import build_report

    if not os.path.isdir(args.dir):
        raise ValidationError("DIR", f"not a directory: {args.dir}")
    report = build_report(args.dir, force=args.force, field="DIR")
    n_done = sum(c.complete for c in report.run.conditions)
    print(f"{n_done} of {len(report.run.conditions)} conditions have results")
    _print_written(report)
    return 0


def _add_run_options(p: argparse.ArgumentParser, out_default: str | None) -> None:
    if out_default is None:
        p.add_argument(
            "--out",
            required=True,
            metavar="DIR",
            help="results directory (created if missing; its parent must exist) (required)",
        )
    else:
        p.add_argument(
            "--out",
            default=out_default,
            metavar="DIR",
            help=f"results directory (created if missing; its parent must exist) "
            f"(default: ./{out_default})",
        )
    p.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local processes, or Ray tasks (needs apomdp[ray]) (default: local)",
    )
    p.add_argument(
        "--workers",
        type=int_in(1, MAX_WORKERS),
        default=None,
        metavar="N",
        help="worker processes, or CPUs of the local Ray cluster (default: all cores)",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="address of a running Ray cluster, e.g. auto (default: start a local one)",
    )
    p.add_argument(
        "--trials",
        type=_positive,
        default=None,
        metavar="N",
        help="override the number of trials of every condition (default: the spec's)",
    )
    add_memory_option(p)
    p.add_argument(
        "--solver",
        action="append",
        default=None,
        metavar="NAME",
        help="run only the conditions of this solver (repeatable); the others are listed as "
        "skipped (default: all)",
    )
    _add_force_option(p)


def _add_force_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--force",
        action="store_true",
        help="replace report files in DIR that apomdp did not write (default: refuse, naming "
        "the first; apomdp never removes a file it did not write)",
    )


def register(subparsers: Any) -> None:
    """Add ``run``, ``reproduce`` and ``plot`` to the sub-commands of the ``apomdp`` parser.

    Parameters
    ----------
    subparsers
        The object returned by ``parser.add_subparsers(...)``.
    """
    p = subparsers.add_parser(
        "run",
        help=summary("run"),
        description="Expand the grids of SPEC.toml into conditions, run every condition that is "
        "not already stored in DIR (an interrupted run resumes), then write table1.md/.csv, "
        "timings, figures and index.html into DIR.",
    )
    p.add_argument("spec", metavar="SPEC.toml", help="the experiment spec")
    _add_run_options(p, None)
    p.set_defaults(func=cmd_run)

    p = subparsers.add_parser(
        "reproduce",
        help=summary("reproduce"),
        description="Run the paper's grid shipped with apomdp (reduced scenario: QMDP and "
        "SARSOP x SVR/ISVR/MSVR x t_c 1/20, 1000 trials x 100 iterations; full scenario: QMDP "
        "ISVR, t_c 200 and 1, 100 trials x 1000 iterations) and write the report into DIR. "
        "Conditions whose solver is not available are listed as unavailable.",
    )
    _add_run_options(p, DEFAULT_OUT)
    p.set_defaults(func=cmd_reproduce)

    p = subparsers.add_parser(
        "plot",
        help=summary("plot"),
        description="Rebuild table1.md/.csv, timings, figures and index.html of a results "
        "directory from its stored Parquet files (nothing is recomputed).",
    )
    p.add_argument("dir", metavar="DIR", help="a results directory written by run/reproduce")
    _add_force_option(p)
    p.set_defaults(func=cmd_plot)
