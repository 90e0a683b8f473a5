"""``apomdp`` command line: argument parsing, dispatch and error handling.

Every library error becomes one line on stderr and exit code 2; nothing prints a traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from collections.abc import Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any, NoReturn

import numpy as np

from apomdp import __version__
from apomdp.cli import experiment_cmds, model_cmds, server_cmds
from apomdp.cli.argtypes import float_in as _float_in
from apomdp.cli.argtypes import int_at_least as _int_at_least
from apomdp.cli.argtypes import param as _param
from apomdp.cli.progress import progress_bars
from apomdp.config import registry
from apomdp.errors import ApomdpError
from apomdp.errors import ValidationError as ApomdpValidation
from apomdp.experiments.condition import Condition
from apomdp.experiments.metrics import Summary
from apomdp.experiments.oracle import OracleComparison, compare, oracle_condition
from apomdp.experiments.paper import paper_row
from apomdp.experiments.runner import ConditionResult, LocalRunner

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are a single line (and exit code 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _params(pairs: Sequence[tuple[str, float]] | None) -> dict[str, float]:
    out: dict[str, float] = {}
    for key, value in pairs or ():
        if key in out and out[key] != value:
            raise ApomdpValidation(key, "given twice with different values")
        out[key] = value
    return out


# ---------------------------------------------------------------- formatting
def fmt(s: Summary, digits: int = 3, suffix: str = "") -> str:
    """``mean ± std`` with the paper's rounding."""
    return f"{s.mean:.{digits}f}{suffix} ± {s.std:.{digits}f}"


TABLE_HEADER = (
    "Solver",
    "Reward",
    "n",
    "t_c",
    "Final R_c",
    "t (s)",
    "t_3",
    "Final H(T)",
    "True impact",
)


def result_row(res: ConditionResult) -> list[str]:
    """One Table 1 row for a result."""
    c = res.condition
    s = res.summary()
    return [
        c.solver_name.upper(),
        c.reward.name.upper(),
        str(c.iterations),
        c.schedule.describe().replace("every ", ""),
        fmt(s["cumulative_reward"]),
        fmt(s["trial_seconds"], 5),
        fmt(s["top3_percent"], 3, "%"),
        fmt(s["final_entropy"]),
        fmt(s["true_impact"]),
    ]


def render_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A plain, aligned text table."""
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join(str(h).ljust(w) for h, w in zip(header, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines.extend("  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows)
    return "\n".join(lines)


def result_json(res: ConditionResult) -> dict[str, Any]:
    """The JSON object of one condition."""
    c = res.condition
    out: dict[str, Any] = {
        "scenario": c.scenario.name,
        "solver": c.solver_name,
        "reward": c.reward.name,
        "info_weight": c.reward.info_weight,
        "replan": c.schedule.describe(),
        "value_period": c.value_period,
        "observation_accuracy": c.observation_accuracy,
        "users": c.users.describe(),
        "trials": c.trials,
        "iterations": c.iterations,
        "seed": c.seed,
    }
    knobs = c.reward.params()
    if knobs:
        out["reward_params"] = knobs
    learn = c.learning.describe()
    if learn:
        out["learning"] = learn
    out.update({k: v.as_list() for k, v in res.summary().items()})
    out["wall_seconds"] = res.wall_seconds
    return out


# ------------------------------------------------------------------- commands
def _condition_from_args(args: argparse.Namespace, reward: str, replan_every: int) -> Condition:
    mdp = registry.mdp_solver(args.mdp_solver, args.vi_tolerance, args.vi_max_iterations)
    scenario = registry.scenario(args.scenario)
    if scenario.is_mdp and args.users != "deterministic":
        raise ApomdpValidation(
            "users", f"scenario {scenario.name!r} has its own dynamics; --users does not apply"
        )
    return Condition(
        scenario=scenario,
        reward=registry.reward_family(
            reward, args.info_weight, _params(getattr(args, "param", None)), args.discount
        ),
        planner=registry.planner(args.solver, mdp, warm_start=not args.cold_start),
        schedule=registry.schedule(replan_every),
        trials=args.trials,
        iterations=args.iterations,
        seed=args.seed,
        users=registry.users(
            args.users,
            args.support,
            args.concentration,
            getattr(args, "noise_share", None),
            getattr(args, "noise_support", None),
            getattr(args, "drift", None),
            getattr(args, "change_at", None),
        ),
        discount=args.discount,
        prior=args.prior,
        value_period=args.value_period,
        observation_accuracy=args.observation_accuracy,
        solver_name=args.solver,
        learning=registry.learning(
            args.prior,
            getattr(args, "forgetting", None),
            getattr(args, "forgetting_mode", "pair"),
            getattr(args, "window", None),
            bool(getattr(args, "factored", False)),
        ),
    )


def oracle_lines(cmp: OracleComparison) -> list[str]:
    """Human-readable regret and ``t_3`` ratio against the oracle."""
    r, q, o = cmp.regret, cmp.top3_ratio, cmp.oracle_top3
    return [
        f"vs oracle (same users): regret {r.mean:.3f} [95% CI {r.low:.3f}, {r.high:.3f}] "
        f"(true value over {r.n} trials)",
        f"t_3 / t_3(oracle) = {q.mean:.3f} [95% CI {q.low:.3f}, {q.high:.3f}]; "
        f"oracle t_3 {o.mean:.3f}%",
    ]


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run one condition and print its Table 1 row (or JSON)."""
    cond = _condition_from_args(args, args.reward, args.replan_every)
    cmp: OracleComparison | None = None
    with LocalRunner(args.workers) as runner, progress_bars() as bars:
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
    if args.json:
        out = result_json(res)
        if cmp is not None:
            # An interval from a single trial is undefined: null, not NaN (invalid JSON).
            out["oracle"] = {
                k: [x if np.isfinite(x) else None for x in v] for k, v in cmp.as_dict().items()
            }
        print(json.dumps(out))
    else:
        print(render_table(TABLE_HEADER, [result_row(res)]))
        for line in oracle_lines(cmp) if cmp is not None else []:
            print(line)
        print(
            f"\n{cond.trials} trials x {cond.iterations} iterations, "
            f"scenario {cond.scenario.name}, "
            f"seed {cond.seed}, wall {res.wall_seconds:.2f} s"
        )
    return 0


def _paper_cells(solver: str, reward: str, t_c: int) -> list[str]:
    row = paper_row(solver, reward, t_c)
    if row is None:
        return ["-"] * 4
    return [
        f"{row.cumulative_reward[0]:.3f} ± {row.cumulative_reward[1]:.3f}",
        f"{row.trial_seconds[0]:.3f} ± {row.trial_seconds[1]:.3f}",
        f"{row.top3_percent[0]:.3f}% ± {row.top3_percent[1]:.3f}",
        f"{row.final_entropy[0]:.3f} ± {row.final_entropy[1]:.3f}",
    ]


def cmd_table1(args: argparse.Namespace) -> int:
    """The paper's Table 1 (QMDP rows), ours beside the published ones."""
    args.scenario = "reduced"
    grid = [(reward, t_c) for reward in ("svr", "isvr", "msvr") for t_c in (1, 20)]
    conds = [_condition_from_args(args, reward, t_c) for reward, t_c in grid]
    t0 = time.perf_counter()
    results = []
    with LocalRunner(args.workers) as runner, progress_bars() as bars:
        for c in conds:
            results.append(runner.run(c, bars(c.label)))
    wall = time.perf_counter() - t0
    if args.json:
        out = []
        for (reward, t_c), r in zip(grid, results, strict=True):
            item = result_json(r)
            prow = paper_row(args.solver, reward, t_c)
            if prow is not None:
                item["paper"] = {
                    "cumulative_reward": list(prow.cumulative_reward),
                    "trial_seconds": list(prow.trial_seconds),
                    "top3_percent": list(prow.top3_percent),
                    "final_entropy": list(prow.final_entropy),
                }
            out.append(item)
        print(json.dumps({"rows": out, "wall_seconds": wall}))
        return 0
    rows: list[list[str]] = []
    for (reward, t_c), r in zip(grid, results, strict=True):
        ours = result_row(r)
        paper = _paper_cells(args.solver, reward, t_c)
        s = r.summary()
        prow = paper_row(args.solver, reward, t_c)
        rows.append(["ours", *ours])
        rows.append(["paper", *ours[:4], *paper, "-"])
        if prow is not None:
            rows.append(
                [
                    "diff",
                    "",
                    "",
                    "",
                    "",
                    f"{s['cumulative_reward'].mean - prow.cumulative_reward[0]:+.3f}",
                    "",
                    f"{s['top3_percent'].mean - prow.top3_percent[0]:+.3f} pp",
                    f"{s['final_entropy'].mean - prow.final_entropy[0]:+.3f}",
                    "",
                ]
            )
    print(render_table(("", *TABLE_HEADER), rows))
    print(
        f"\nTable 1, QMDP rows: {args.trials} trials x {args.iterations} iterations on 'reduced', "
        f"seed {args.seed}; all six conditions in {wall:.2f} s wall "
        f"(the paper's t is seconds per trial of the original Julia code)."
    )
    return 0


def cmd_scenario(args: argparse.Namespace) -> int:
    """Describe (and validate) a scenario."""
    sc = registry.scenario(args.scenario)
    info: dict[str, Any] = {
        "name": sc.name,
        "description": sc.description,
        "variables": dict(zip(sc.space.variables, sc.space.levels, strict=True)),
        "n_states": sc.n_states,
        "actions": list(sc.actions.names),
        "values": [v.label for v in sc.values] if sc.values else "random per trial (1..100)",
        "weights": list(sc.weights),
    }
    if args.json:
        print(json.dumps(info))
    else:
        for k, v in info.items():
            print(f"{k:12s} {v}")
    return 0


def _add_condition_options(p: argparse.ArgumentParser, table1: bool = False) -> None:
    if not table1:
        p.add_argument(
            "--scenario",
            default="reduced",
            help="reduced | full | real | riverswim | sixarms | chain | path to a scenario .toml "
            "(default: reduced)",
        )
        p.add_argument(
            "--reward",
            default="isvr",
            choices=registry.REWARDS,
            help="reward scheme or exploration strategy (default: isvr)",
        )
        p.add_argument(
            "--param",
            type=_param,
            action="append",
            default=None,
            metavar="KEY=VALUE",
            help="a knob of the reward (repeatable): isvr/msvr info_weight_v; rmax m; mbie-eb "
            "and beb beta_v; psrl pseudo_count; isvr-ig info_weight_v; egreedy epsilon "
            "(V units: points of V; default: the tuned values)",
        )
        p.add_argument(
            "--replan-every",
            type=_int_at_least(0),
            default=1,
            metavar="T_C",
            help="re-solve every T_C steps; 0 = never (default: 1)",
        )
    p.add_argument("--solver", default="qmdp", choices=registry.SOLVERS, help="POMDP solver")
    p.add_argument("--trials", type=_int_at_least(1), default=1000, help="trials (default: 1000)")
    p.add_argument(
        "--iterations",
        type=_int_at_least(1),
        default=100,
        help="iterations per trial (default: 100)",
    )
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="root seed (default: 0)")
    p.add_argument(
        "--workers",
        type=_int_at_least(1),
        default=None,
        help="worker processes (default: all cores)",
    )
    p.add_argument(
        "--info-weight",
        type=_float_in(0.0, 1e6),
        default=None,
        help="weight of the entropy term for isvr/msvr (default: 1, the paper's)",
    )
    p.add_argument(
        "--discount",
        type=_float_in(0.0, 0.999999),
        default=0.95,
        help="discount factor in [0, 1) (default: 0.95)",
    )
    p.add_argument(
        "--prior",
        type=_float_in(0.0, 1e6, lo_open=True),
        default=1e-3,
        help="pseudo-count per transition cell (default: 0.001)",
    )
    p.add_argument(
        "--observation-accuracy",
        type=_float_in(0.0, 1.0, lo_open=True),
        default=1.0,
        metavar="P",
        help="each state variable is observed correctly with probability P, else as another "
        "level; below 1 the agent keeps an exact belief (default: 1, fully observable)",
    )
    p.add_argument(
        "--value-period",
        type=_int_at_least(0),
        default=0,
        metavar="T_V",
        help="redraw the random V(s) every T_V steps, the paper's t_V(s); 0 = never (default: 0)",
    )
    p.add_argument(
        "--users",
        default="deterministic",
        choices=registry.USERS,
        help="simulated users: the paper's deterministic ones, stochastic, noisy, drifting or "
        "abrupt",
    )
    p.add_argument(
        "--noise-share",
        type=_float_in(0.0, 1.0),
        default=None,
        help=f"noisy users: share of random pairs (default: {registry.NOISE_SHARE})",
    )
    p.add_argument(
        "--noise-support",
        type=_int_at_least(1),
        default=None,
        help=f"noisy users: states a random pair reacts into (default: {registry.NOISE_SUPPORT})",
    )
    p.add_argument(
        "--drift",
        type=_float_in(0.0, 1.0),
        default=None,
        help=f"drifting users: per-step probability a pair changes (default: {registry.DRIFT})",
    )
    p.add_argument(
        "--change-at",
        type=_int_at_least(1),
        default=None,
        help=f"abrupt users: step of the change to a new user (default: {registry.CHANGE_AT})",
    )
    p.add_argument(
        "--forgetting",
        type=_float_in(0.0, 1.0, lo_open=True),
        default=None,
        metavar="L",
        help="decay the counts by L at every sample (default: 1, no forgetting)",
    )
    p.add_argument(
        "--forgetting-mode",
        default="pair",
        choices=registry.FORGETTING_MODES,
        help="pair: decay the sampled pair; global: decay every pair (default: pair)",
    )
    p.add_argument(
        "--window",
        type=_int_at_least(1),
        default=None,
        metavar="W",
        help="learn from the last W steps only (default: all)",
    )
    p.add_argument(
        "--factored",
        action="store_true",
        help="learn one factor per state variable (parents from the scenario file's "
        "[parents], else each variable its own)",
    )
    p.add_argument(
        "--support",
        type=_int_at_least(1),
        default=None,
        help="stochastic users: next states per (s, a) (default: all)",
    )
    p.add_argument(
        "--concentration",
        type=_float_in(0.0, 1e6, lo_open=True),
        default=1.0,
        help="stochastic users: Dirichlet concentration (default: 1)",
    )
    p.add_argument(
        "--mdp-solver",
        default="auto",
        choices=registry.MDP_SOLVERS,
        help="how QMDP solves the MDP: auto (exact policy iteration up to 128 states, "
        "else value iteration), vi, pi (default: auto)",
    )
    p.add_argument(
        "--vi-tolerance",
        type=_float_in(0.0, 1e6, lo_open=True),
        default=1e-3,
        help="value iteration tolerance (default: 0.001, the paper's)",
    )
    p.add_argument(
        "--vi-max-iterations",
        type=_int_at_least(1),
        default=100,
        help="value iteration sweep cap (default: 100, the paper's)",
    )
    p.add_argument(
        "--cold-start",
        action="store_true",
        help="solve every re-plan from scratch instead of warm-starting",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser."""
    parser = _Parser(
        prog="apomdp",
        description="αPOMDP: user-adaptive decision-making for social robots.",
    )
    parser.add_argument("--version", action="version", version=f"apomdp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    p = sub.add_parser(
        "simulate",
        help="run one condition against simulated users",
        description="Run n trials x n iterations of the αPOMDP loop for one "
        "condition and print its Table 1 row (mu ± sigma).",
    )
    _add_condition_options(p)
    p.add_argument(
        "--vs-oracle",
        action="store_true",
        help="also run the oracle (true dynamics) on the same users and print the regret and "
        "t_3 / t_3(oracle)",
    )
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "table1",
        help="reproduce the QMDP rows of the paper's Table 1",
        description="Run the six QMDP conditions of Table 1 (SVR/ISVR/MSVR x "
        "t_c 1/20, reduced scenario) and print them beside the "
        "published rows.",
    )
    _add_condition_options(p, table1=True)
    p.set_defaults(func=cmd_table1)

    p = sub.add_parser(
        "scenario",
        help="describe and validate a scenario",
        description="Print a built-in scenario or check a scenario .toml file.",
    )
    p.add_argument("scenario", help="reduced | full | real | path to a .toml file")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_scenario)

    model_cmds.register(sub, _float_in, _int_at_least)
    experiment_cmds.register(sub)
    server_cmds.register(sub, _add_condition_options)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``apomdp`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.WARNING, format="apomdp: warning: %(message)s")
    try:
        code = int(args.func(args))
    except ApomdpError as e:
        print(f"apomdp {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"apomdp {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenProcessPool:
        kept = "; finished conditions are kept" if args.command in ("run", "reproduce") else ""
        print(
            f"apomdp {args.command}: error: a worker process died (out of memory? try fewer "
            f"--workers){kept}",
            file=sys.stderr,
        )
        return 1
    except BrokenPipeError:  # e.g. `apomdp ... | head`
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
