"""``apomdp plan``: an online planner (POMCP) on a ``.pomdp`` file.

Prints the planner's first decision at the initial belief with, per action, its visit count
and value estimate (why this action); with ``--episodes N``, its mean discounted return over
``N`` simulated episodes (95 % CI), the time per decision and the simulations per second.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from apomdp.cli.argtypes import float_in, int_at_least, int_in
from apomdp.cli.output import strict_json
from apomdp.cli.verbs import summary
from apomdp.errors import ValidationError
from apomdp.formats.pomdp_file import read_pomdp
from apomdp.simulation.pomdp_rollout import MAX_SEED

#: Simulations per decision unless ``--simulations`` or ``--seconds`` is given.
DEFAULT_SIMULATIONS = 1000


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan online on a ``.pomdp`` file; see the module docstring."""
    from apomdp.solvers.pomcp import POMCP
    from apomdp.solvers.qmdp import QMDPSolver

    model = read_pomdp(args.file).model
    if not 0.0 <= model.discount < 1.0:
        raise ValidationError(
            "discount", f"is {model.discount}; POMCP here plans discounted problems (0 <= it < 1)"
        )
    sims = args.simulations if args.seconds is None else None
    if sims is None and args.seconds is None:
        sims = DEFAULT_SIMULATIONS
    rollout: Any = "random" if args.leaf == "random" else QMDPSolver().solve(model).policy
    planner = POMCP(
        model, c=args.exploration, simulations=sims, seconds=args.seconds,
        max_depth=args.max_depth, rollout=rollout, particles=args.particles, seed=args.seed,
    )  # fmt: skip
    first = planner.plan()
    names = model.action_names or tuple(str(a) for a in range(model.n_actions))
    why = [
        {"action": names[a], "visits": int(first.visits[a]),
         "value": None if math.isnan(first.values[a]) else float(first.values[a])}
        for a in range(model.n_actions)
    ]  # fmt: skip
    out: dict[str, Any] = {
        "file": str(args.file),
        "planner": "pomcp",
        "states": model.n_states,
        "actions": model.n_actions,
        "observations": model.n_observations,
        "discount": model.discount,
        "exploration": planner.c,
        "leaf": args.leaf,
        "horizon": planner.horizon,
        "first_action": names[first.action],
        "first_decision": why,
        "simulations": first.simulations,
        "seconds": first.seconds,
    }
    if args.episodes:
        from apomdp.simulation.online_rollout import evaluate_online

        ev = evaluate_online(planner, args.episodes, seed=args.seed)
        out["episodes"] = args.episodes
        out["return"] = [ev.returns.mean, ev.returns.ci95]
        out["decisions"] = ev.decisions
        out["seconds_per_decision"] = ev.seconds_per_decision
        out["simulations_per_second"] = ev.simulations_per_second
        b = ev.beliefs
        out["belief_updates"] = {"search": b.from_search, "rejection": b.rejection,
                                 "exact": b.exact}  # fmt: skip
        out["deprived_episodes"] = ev.deprived
    if args.json:
        print(strict_json(out))
        return 0
    print(
        f"{Path(args.file).name}: {model.n_states} states, {model.n_actions} actions, "
        f"{model.n_observations} observations, discount {model.discount:g}"
    )
    print(f"planner    POMCP, c = {planner.c:g}, leaf {args.leaf}, horizon {planner.horizon}")
    print(f"first      {out['first_action']} ({first.simulations} simulations, "
          f"{first.seconds * 1e3:.1f} ms)")  # fmt: skip
    for row in why:
        value = "untried" if row["value"] is None else f"{row['value']:.4f}"
        print(f"  {row['action']:<12s} visits {row['visits']:>8d}  value {value}")
    if args.episodes:
        ret = out["return"]
        print(
            f"return     {ret[0]:.4f} ± {ret[1]:.4f} (95% CI, {args.episodes} episodes; "
            f"{out['seconds_per_decision'] * 1e3:.2f} ms and "
            f"{out['simulations_per_second']:,.0f} simulations/s per decision)"
        )
        print(f"beliefs    {out['belief_updates']}; episodes whose particles could not explain "
              f"an observation (ended there): {ev.deprived}")  # fmt: skip
    sys.stdout.flush()
    return 0


def register(sub: Any) -> None:
    """Add the ``plan`` verb to a subparsers object."""
    p = sub.add_parser(
        "plan",
        help=summary("plan"),
        description="Plan online with POMCP (Monte-Carlo tree search from a particle belief) on "
        "a .pomdp file: the first decision with each action's visits and value, and with "
        "--episodes the mean discounted return of simulated episodes.",
    )
    p.add_argument("file", help="the .pomdp file")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument(
        "--simulations",
        type=int_at_least(1),
        default=None,
        metavar="N",
        help=f"simulations per decision (default: {DEFAULT_SIMULATIONS})",
    )
    budget.add_argument(
        "--seconds",
        type=float_in(0.0, 3600.0, lo_open=True),
        default=None,
        metavar="S",
        help="wall time per decision instead of --simulations (not reproducible) "
        "(default: a budget in simulations)",
    )
    p.add_argument(
        "--exploration",
        type=float_in(0.0, 1e12),
        default=None,
        metavar="C",
        help="UCB1's exploration constant (default: the range of the rewards)",
    )
    p.add_argument(
        "--leaf",
        choices=("qmdp", "random"),
        default="qmdp",
        help="value of a new leaf: the QMDP value of the particle's state, or a random "
        "rollout (default: qmdp)",
    )
    p.add_argument(
        "--particles", type=int_at_least(1), default=1000, help="belief particles (default: 1000)"
    )
    p.add_argument(
        "--max-depth",
        type=int_at_least(1),
        default=None,
        metavar="D",
        help="search depth (default: until discount^depth < 0.01)",
    )
    p.add_argument(
        "--episodes",
        type=int_at_least(2),
        default=None,
        metavar="N",
        help="evaluate the planner on N simulated episodes (default: none)",
    )
    p.add_argument(
        "--seed", type=int_in(0, MAX_SEED, "2^63-1"), default=0, help="seed, 0..2^63-1 (default: 0)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_plan)


__all__ = ["cmd_plan", "register"]
