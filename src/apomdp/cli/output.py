"""What the condition verbs print: Table 1 rows as text, and their JSON objects.

Shared by ``simulate``, ``table1``, ``conduct`` and the experiment verbs.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING, Any

from apomdp.errors import ValidationError
from apomdp.formats.nested import find_leaf

if TYPE_CHECKING:  # only annotations: `solve` and `--help` need not load the experiments
    from apomdp.experiments.metrics import Summary
    from apomdp.experiments.oracle import OracleComparison
    from apomdp.experiments.runner import ConditionResult


def fmt(s: Summary, digits: int = 3, suffix: str = "") -> str:
    """``mean ± std`` with the paper's rounding."""
    return f"{s.mean:.{digits}f}{suffix} ± {s.std:.{digits}f}"


TABLE_HEADER = (
    "Solver",
    "Reward",
    "iterations",
    "t_c",
    "Final R_c",
    "t (s)",
    "t_3",
    "top-value",
    "Final H(T)",
    "True impact",
)

#: What the ``top-value`` column is (printed under the tables that have it).
TOP_VALUE_LINE = (
    "top-value: % of iterations in states whose V(s) is at least the third-best value, ties "
    "included (t_3 counts exactly three states)"
)


def result_row(res: ConditionResult) -> list[str]:
    """One Table 1 row for a result (columns of :data:`TABLE_HEADER`)."""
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
        fmt(s["top_value_percent"], 3, "%"),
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
    if c.waves:
        out["population_prior"] = c.population_prior
        out["wave"] = c.wave
    out.update({k: v.as_list() for k, v in res.summary().items()})
    out["wall_seconds"] = res.wall_seconds
    return out


def wave_lines(waves: list[dict[str, Any]]) -> list[str]:
    """The per-wave table of a population-prior run (see
    :func:`~apomdp.experiments.waves.wave_metrics`)."""
    oracle = bool(waves) and "oracle_top3_percent" in waves[0]
    header = ["wave", "users", "prior", "t_3 %", "top-value %", "mean V"]
    if oracle:
        header += ["t_3(oracle) %", "t_3 / t_3(oracle)", "regret"]
    rows = []
    for w in waves:
        p = w["prior"]
        prior = "flat" if p is None else f"{p['kind']}, {p['types']} type(s), {p['users']} users"
        row = [
            str(w["wave"]),
            f"{w['first_trial']}-{w['first_trial'] + w['users'] - 1}",
            prior,
            f"{w['top3_percent']:.2f}",
            f"{w['top_value_percent']:.2f}",
            f"{w['mean_value']:.2f}",
        ]
        if oracle:
            ratio = w["top3_ratio"]
            row += [
                f"{w['oracle_top3_percent']:.2f}",
                "-" if ratio is None else f"{ratio:.3f}",
                f"{w['regret']:.1f}",
            ]
        rows.append(row)
    return ["", "By wave:", render_table(header, rows)]


def oracle_lines(cmp: OracleComparison) -> list[str]:
    """Human-readable regret and ``t_3`` ratio against the oracle."""
    r, q, o = cmp.regret, cmp.top3_ratio, cmp.oracle_top3
    return [
        f"vs oracle (same users): regret {r.mean:.3f} [95% CI {r.low:.3f}, {r.high:.3f}] "
        f"(true value over {r.n} trials)",
        f"t_3 / t_3(oracle) = {q.mean:.3f} [95% CI {q.low:.3f}, {q.high:.3f}]; "
        f"oracle t_3 {o.mean:.3f}%",
    ]


def oracle_json(cmp: OracleComparison) -> dict[str, list[float | None]]:
    """The comparison as JSON: an interval from a single trial is ``null``, not NaN."""
    return {k: [x if math.isfinite(x) else None for x in v] for k, v in cmp.as_dict().items()}


def strict_json(obj: Any, hint: str = "") -> str:
    """``json.dumps(obj)`` as strict JSON: a NaN or an infinity is an error, never printed.

    Values whose meaning is "undefined" must be turned into ``None`` (``null``) before; any
    other non-finite value is a :class:`~apomdp.errors.ValidationError` naming its field
    (``hint`` says why it can happen).
    """
    try:
        return json.dumps(obj, allow_nan=False)
    except ValueError:
        found = find_leaf(obj, lambda v: isinstance(v, float) and not math.isfinite(v))
        if found is None:
            raise
        field, value = found
        why = f" ({hint})" if hint else ""
        raise ValidationError(field, f"is {value}, not a finite number{why}") from None


def notice(command: str) -> Callable[[str], None]:
    """A function that writes ``apomdp COMMAND: note: MESSAGE`` as one line on stderr."""

    def write(message: str) -> None:
        sys.stderr.write(f"apomdp {command}: note: {message}\n")
        sys.stderr.flush()

    return write


def prepare_solvers(conditions: Iterable[Any], command: str, quiet: bool = False) -> None:
    """Compile (or load) SARSOP's kernels here, before workers start, if a condition needs
    them: the workers then load them from the cache instead of each compiling them, and a cold
    cache is announced on stderr (unless ``quiet``)."""
    if any(getattr(c.planner, "name", None) == "sarsop" for c in conditions):
        from apomdp.solvers.sarsop import compile_kernels

        compile_kernels(None if quiet else notice(command))
