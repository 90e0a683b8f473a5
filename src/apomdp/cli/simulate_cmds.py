"""``apomdp simulate`` and ``apomdp table1``: one condition at a time."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from apomdp.agent.memory import human
from apomdp.cli.argtypes import byte_size, int_in
from apomdp.cli.options import add_options, condition_from_args, renamed
from apomdp.cli.output import (
    TABLE_HEADER,
    TOP_VALUE_LINE,
    oracle_json,
    oracle_lines,
    prepare_solvers,
    render_table,
    result_json,
    result_row,
    strict_json,
    wave_lines,
)
from apomdp.cli.progress import progress_bars
from apomdp.cli.verbs import summary
from apomdp.config.fields import Surface
from apomdp.errors import ValidationError
from apomdp.experiments.budget import default_budget
from apomdp.experiments.condition import Condition
from apomdp.experiments.oracle import OracleComparison, compare, oracle_condition
from apomdp.experiments.paper import paper_row
from apomdp.experiments.runner import MAX_WORKERS, ConditionResult, LocalRunner
from apomdp.experiments.waves import wave_metrics

#: Knobs ``table1`` fixes (the paper's scenario, rewards and ``t_c``).
TABLE1_FIXED = ("scenario", "reward", "params", "replan_every")


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run one condition and print its Table 1 row (or JSON)."""
    cond = condition_from_args(args)
    cmp: OracleComparison | None = None
    ores: ConditionResult | None = None
    runner = LocalRunner(args.workers, memory=args.max_memory)
    checked(runner, cond)
    with runner, progress_bars() as bars:
        res = runner.run(cond, bars(cond.label))
        if args.vs_oracle:
            ocond = oracle_condition(cond)
            ores = runner.run(ocond, bars(ocond.label))
            cmp = compare(
                res.metrics["top3_percent"],
                res.true_values,
                ores.metrics["top3_percent"],
                ores.true_values,
            )
    by_wave = wave_metrics(res, ores) if cond.waves else None
    if args.json:
        out = result_json(res)
        if cmp is not None:
            out["oracle"] = oracle_json(cmp)
        if by_wave is not None:
            out["by_wave"] = by_wave
        print(strict_json(out))
    else:
        print(render_table(TABLE_HEADER, [result_row(res)]))
        for line in oracle_lines(cmp) if cmp is not None else []:
            print(line)
        for line in wave_lines(by_wave) if by_wave is not None else []:
            print(line)
        print(
            f"\n{cond.trials} trials x {cond.iterations} iterations, "
            f"scenario {cond.scenario.name}, "
            f"seed {cond.seed}, wall {res.wall_seconds:.2f} s\n{TOP_VALUE_LINE}"
        )
    return 0


def _paper_cells(solver: str, reward: str, t_c: int) -> list[str]:
    """The published row in :data:`TABLE_HEADER`'s metric columns (``-``: not published)."""
    row = paper_row(solver, reward, t_c)
    if row is None:
        return ["-"] * 6
    return [
        f"{row.cumulative_reward[0]:.3f} ± {row.cumulative_reward[1]:.3f}",
        f"{row.trial_seconds[0]:.3f} ± {row.trial_seconds[1]:.3f}",
        f"{row.top3_percent[0]:.3f}% ± {row.top3_percent[1]:.3f}",
        "-",
        f"{row.final_entropy[0]:.3f} ± {row.final_entropy[1]:.3f}",
        "-",
    ]


#: The verdict of a row whose setup is not the paper's (other users, iterations, ...).
NOT_COMPARED = "not compared: the setup differs from the paper's"


def cmd_table1(args: argparse.Namespace) -> int:
    """The paper's Table 1 (QMDP rows), ours beside the published ones, with the verdict and
    the differences in standard errors as ``reproduce`` reports them."""
    from apomdp.experiments.grid import condition_params
    from apomdp.report.tables import TOLERANCE_NOTE, compare_with_paper, diff_cell, published_row

    grid = [(reward, t_c) for reward in ("svr", "isvr", "msvr") for t_c in (1, 20)]
    conds = [
        condition_from_args(
            args, TABLE1_FIXED, {"scenario": "reduced", "reward": r, "replan_every": t_c}
        )
        for r, t_c in grid
    ]
    t0 = time.perf_counter()
    results = []
    runner = LocalRunner(args.workers, memory=args.max_memory)
    for c in conds:
        checked(runner, c)
    with runner, progress_bars() as bars:
        for c in conds:
            results.append(runner.run(c, bars(c.label)))
    wall = time.perf_counter() - t0
    solver = conds[0].solver_name
    compared = []
    for r in results:
        comparable = published_row(condition_params(r.condition))
        compared.append(
            compare_with_paper(r.summary(), comparable) if comparable else ({}, NOT_COMPARED)
        )
    if args.json:
        out = []
        for (reward, t_c), r, (diffs, verdict) in zip(grid, results, compared, strict=True):
            item = result_json(r)
            prow = paper_row(solver, reward, t_c)
            if prow is not None:
                item["paper"] = {
                    "cumulative_reward": list(prow.cumulative_reward),
                    "trial_seconds": list(prow.trial_seconds),
                    "top3_percent": list(prow.top3_percent),
                    "final_entropy": list(prow.final_entropy),
                }
            item["vs_paper"] = {
                "verdict": verdict,
                **{
                    m: {"diff": d.delta, "se_diff": d.se, "z": d.z if d.se > 0 else None}
                    for m, d in diffs.items()
                },
            }
            out.append(item)
        print(strict_json({"rows": out, "wall_seconds": wall}))
        return 0
    rows: list[list[str]] = []
    for (reward, t_c), r, (diffs, verdict) in zip(grid, results, compared, strict=True):
        ours = result_row(r)
        rows.append(["ours", *ours, verdict])
        rows.append(["paper", *ours[:4], *_paper_cells(solver, reward, t_c), ""])
        if diffs:
            delta = {m: str(diff_cell(d)) for m, d in diffs.items()}
            metric_cells = [
                delta["cumulative_reward"],
                "",
                delta["top3_percent"],
                "",
                delta["final_entropy"],
                "",
            ]
            rows.append(["Δ (SE)", "", "", "", "", *metric_cells, ""])
    print(render_table(("", *TABLE_HEADER, "vs paper"), rows))
    print(
        f"\nTable 1, QMDP rows: {conds[0].trials} trials x {conds[0].iterations} iterations on "
        f"'reduced', seed {conds[0].seed}; all six conditions in {wall:.2f} s wall "
        f"(the paper's t is seconds per trial of the original Julia code).\n"
        f"{TOLERANCE_NOTE}\n{TOP_VALUE_LINE}."
    )
    return 0


def add_memory_option(p: argparse.ArgumentParser) -> None:
    """``--max-memory`` of the verbs that run conditions."""
    p.add_argument(
        "--max-memory",
        type=byte_size,
        default=None,
        metavar="BYTES",
        help="memory budget of the run, e.g. 8G: batches are sized to fit it and a condition "
        "that cannot fit is refused before anything runs (default: half the RAM, at most "
        f"{human(default_budget())} here)",
    )


def add_run_options(p: argparse.ArgumentParser, memory: bool = True) -> None:
    """``--workers``, ``--max-memory`` (if ``memory``) and ``--json`` of the verbs that run
    conditions."""
    p.add_argument(
        "--workers",
        type=int_in(1, MAX_WORKERS),
        default=None,
        help="worker processes (default: all cores)",
    )
    if memory:
        add_memory_option(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def checked(runner: LocalRunner, condition: Condition) -> Condition:
    """``condition``, once the runner has checked it fits (errors name the flags).

    SARSOP with a noisy sensor and neither ``--max-trials`` nor ``--timeout`` gets a note on
    stderr: each re-plan then runs until the gap is within ``--precision`` (or stalls), which
    can take minutes per solve.
    """
    try:
        runner.check(condition)
    except ValidationError as e:
        raise renamed(e) from None
    prepare_solvers([condition], "simulate")
    planner = condition.planner
    if (
        condition.observation_accuracy < 1.0
        and planner.name == "sarsop"
        and getattr(planner, "max_iterations", None) is None
        and getattr(planner, "timeout", None) is None
    ):
        gap = getattr(planner, "precision", 1e-3)
        sys.stderr.write(
            "apomdp: note: SARSOP with a noisy sensor solves every re-plan to a gap of "
            f"{gap:g} (or until it stalls), which can take minutes per solve; "
            "--max-trials N bounds each solve and keeps the results reproducible\n"
        )
    return condition


def register(sub: Any) -> None:
    """Add ``simulate`` and ``table1`` to the main parser's sub-commands."""
    p = sub.add_parser(
        "simulate",
        help=summary("simulate"),
        description="Run --trials trials of --iterations iterations each of the αPOMDP loop "
        "for one condition and print its Table 1 row (mu ± sigma), with the top-value share "
        "beside t_3.",
    )
    add_options(p, Surface.CLI)
    add_run_options(p)
    p.add_argument(
        "--vs-oracle",
        action="store_true",
        help="also run the oracle (true dynamics) on the same users and print the regret and "
        "t_3 / t_3(oracle)",
    )
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "table1",
        help=summary("table1"),
        description="Run the six QMDP conditions of Table 1 (SVR/ISVR/MSVR x "
        "t_c 1/20, reduced scenario) and print them beside the "
        "published rows, with the verdict and the differences in standard errors (as "
        "'reproduce' reports them).",
    )
    add_options(p, Surface.CLI, exclude=TABLE1_FIXED)
    add_run_options(p)
    p.set_defaults(func=cmd_table1)
