"""``apomdp scenario``: describe and validate a scenario, as text or as JSON.

The text shows the variables with their level labels, the actions, the parents of a factored
model and, per value function, its most and least valuable states (with labels); a benchmark
MDP shows its known rewards ``R(s, a)`` and its start state instead. ``--json`` adds the full
value tables, one flat list per function in :meth:`StateSpace.index
<apomdp.problem.spaces.StateSpace.index>` order (the first variable varies slowest).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.cli.output import strict_json
from apomdp.cli.verbs import summary
from apomdp.config import registry
from apomdp.problem.values import state_ranks
from apomdp.scenarios import Scenario
from apomdp.scenarios.draws import RANDOM_VALUE_RANGE

#: How many best and worst states the text shows per value function.
SHOWN_STATES = 3
#: Most states whose rewards a benchmark MDP's text lists one by one.
SHOWN_REWARD_STATES = 20

_RANDOM = f"random per trial ({RANDOM_VALUE_RANGE[0]}..{RANDOM_VALUE_RANGE[1]})"
_MDP = "none: a benchmark MDP with known rewards R(s, a) (see rewards)"


def number(x: float) -> str:
    """A value as the text shows it: ``12``, ``0.005``, ``-2.5``, ``1.23457e+09``."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:.6g}"


def scenario_info(sc: Scenario) -> dict[str, Any]:
    """What ``apomdp scenario --json`` prints: plain JSON data.

    Keys (the first seven as before labels existed): ``name``, ``description``, ``variables``
    (``{name: number of levels}``), ``n_states``, ``actions``, ``values`` (the functions'
    expressions, or a sentence), ``weights``; then ``labels`` (``{name: [labels] or null}``),
    ``state_order``, ``value_tables`` (one list of ``n_states`` numbers per function, flat
    index order; empty when drawn per trial or for a benchmark MDP), ``parents``
    (``{variable: [parents]}`` or ``null``), ``rewards`` (a benchmark MDP's ``R[s][a]``, else
    ``null``) and ``start`` (its start distribution over flat states, else ``null``: uniform).
    """
    space = sc.space
    if sc.values:
        values: list[str] | str = [v.label for v in sc.values]
    else:
        values = _MDP if sc.is_mdp else _RANDOM
    parents = None
    if sc.parents is not None:
        parents = {
            v: [space.variables[q] for q in ps]
            for v, ps in zip(space.variables, sc.parents, strict=True)
        }
    return {
        "name": sc.name,
        "description": sc.description,
        "variables": dict(zip(space.variables, space.levels, strict=True)),
        "n_states": sc.n_states,
        "actions": list(sc.actions.names),
        "values": values,
        "weights": list(sc.weights),
        "labels": {
            v: None if ls is None else list(ls)
            for v, ls in zip(space.variables, space.labels, strict=True)
        },
        "state_order": "row-major: flat index = sum of (level - 1) x stride, the first "
        "variable varying slowest and the last fastest",
        "value_tables": [[float(x) for x in v.values] for v in sc.values],
        "parents": parents,
        "rewards": None if sc.rewards is None else np.asarray(sc.rewards).tolist(),
        "start": None if sc.start is None else np.asarray(sc.start).tolist(),
    }


def _ranked(values: NDArray[np.float64]) -> NDArray[np.int64]:
    """States from the most to the least valuable (ties as the top-3 metric breaks them)."""
    ranks = state_ranks(values[None, :])[0]
    return np.asarray(np.argsort(ranks), dtype=np.int64)


def _state(sc: Scenario, index: int) -> str:
    return sc.space.format_state(sc.space.state(index))


def _value_lines(sc: Scenario) -> list[str]:
    if not sc.values:
        if sc.is_mdp:
            return _reward_lines(sc)
        lo, hi = RANDOM_VALUE_RANGE
        return [
            f"values       random per trial: an integer {lo}..{hi} drawn for every state",
            f"{'':12s} (MSVR: K such functions, weights rand(K) normalised)",
        ]
    out: list[str] = []
    many = len(sc.values) > 1
    for k, (fn, w) in enumerate(zip(sc.values, sc.weights, strict=True)):
        head = "values" if k == 0 else ""
        name = f"V{k + 1} (weight {number(w)}): " if many else ""
        out.append(f"{head:12s} {name}{fn.label}")
        out.extend(_extremes(sc, fn.values))
    if many:
        out.append(f"{'':12s} V_w = sum of weight x V_k (what the rewards use):")
        combined = np.asarray(sc.weights) @ sc.value_array()
        out.extend(_extremes(sc, np.asarray(combined, dtype=np.float64)))
    return out


def _extremes(sc: Scenario, values: NDArray[np.float64]) -> list[str]:
    """The most and least valuable states (all of them, best first, for a small space)."""
    order = _ranked(values)
    if sc.n_states <= 2 * SHOWN_STATES:
        groups = [("states", order)]
    else:
        groups = [("best", order[:SHOWN_STATES]), ("worst", order[::-1][:SHOWN_STATES])]
    width = max(len(number(values[i])) for _, idx in groups for i in idx)
    out = []
    for title, idx in groups:
        for j, i in enumerate(idx):
            label = title if j == 0 else ""
            value = number(values[i])
            out.append(f"{'':12s}   {label:6s} {value:>{width}}  at {_state(sc, int(i))}")
    return out


def _reward_lines(sc: Scenario) -> list[str]:
    assert sc.rewards is not None
    r = np.asarray(sc.rewards)
    out = ["rewards      R(s, a) of a benchmark MDP, known to the agent (which learns its fixed"]
    out.append(f"{'':12s} dynamics); the nonzero ones:")
    rows = [s for s in range(sc.n_states) if np.any(r[s] != 0)]
    for s in rows[:SHOWN_REWARD_STATES]:
        cells = ", ".join(
            f"{sc.actions.names[a]} {number(r[s, a])}" for a in range(sc.n_actions) if r[s, a]
        )
        out.append(f"{'':12s}   {_state(sc, s)}: {cells}")
    if len(rows) > SHOWN_REWARD_STATES:
        out.append(f"{'':12s}   ... and {len(rows) - SHOWN_REWARD_STATES} more states (--json)")
    if not rows:
        out.append(f"{'':12s}   (all rewards are 0)")
    return out


def _start_line(sc: Scenario) -> list[str]:
    if sc.start is None:
        return []
    p = np.asarray(sc.start)
    support = np.flatnonzero(p)
    if support.size == 1:
        return [f"start        {_state(sc, int(support[0]))}"]
    shown = ", ".join(f"{_state(sc, int(s))} ({number(p[s])})" for s in support[:5])
    more = f", ... ({support.size} states)" if support.size > 5 else ""
    return [f"start        {shown}{more}"]


def scenario_lines(sc: Scenario) -> list[str]:
    """What ``apomdp scenario`` prints as text, one string per line."""
    space = sc.space
    out = [f"name         {sc.name}"]
    if sc.description:
        out.append(f"description  {sc.description}")
    out.append(
        f"states       {sc.n_states:,} (flat index order: the first variable varies slowest, "
        "the last fastest)"
    )
    width = max(len(v) for v in space.variables)
    for k, (v, n, ls) in enumerate(zip(space.variables, space.levels, space.labels, strict=True)):
        head = "variables" if k == 0 else ""
        levels = f"{n} level{'s' if n != 1 else ''}"
        shown = ", ".join(f"{j + 1}={x}" for j, x in enumerate(ls)) if ls else f"1..{n}"
        out.append(f"{head:12s} {v:<{width}}  {levels}: {shown}")
    out.append(f"actions      {', '.join(sc.actions.names)} ({sc.n_actions})")
    if sc.parents is None:
        out.append("parents      none given: in a factored model each variable depends on itself")
    else:
        for k, (v, ps) in enumerate(zip(space.variables, sc.parents, strict=True)):
            head = "parents" if k == 0 else ""
            names = ", ".join(space.variables[q] for q in ps)
            out.append(f"{head:12s} {v:<{width}}  <- {names}")
    out.extend(_value_lines(sc))
    out.extend(_start_line(sc))
    return out


def cmd_scenario(args: argparse.Namespace) -> int:
    """Describe (and validate) a scenario."""
    sc = registry.scenario(args.scenario)
    if args.json:
        print(strict_json(scenario_info(sc)))
    else:
        print("\n".join(scenario_lines(sc)))
    return 0


def register(sub: Any) -> None:
    """Add ``scenario`` to the main parser's sub-commands."""
    from apomdp.scenarios import BUILTIN

    p = sub.add_parser(
        "scenario",
        help=summary("scenario"),
        description="Print a built-in scenario or check a scenario .toml file: its variables "
        "and labels, actions, parents and most and least valuable states (--json: also every "
        "value table, in flat state order). The format: docs/scenarios.md.",
    )
    p.add_argument("scenario", help=f"a built-in ({', '.join(BUILTIN)}) or a .toml file")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_scenario)
