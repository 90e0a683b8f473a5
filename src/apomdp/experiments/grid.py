"""Run a list of experimental conditions with a runner, one after another, resumably.

The grid runner knows nothing about files: it asks a :class:`ResultSink` (implemented by
:class:`apomdp.experiments.results.ResultStore`) whether a condition is already complete, hands it
each finished :class:`~apomdp.experiments.runner.ConditionResult`, and tells it the status of
every condition after each change. A condition whose solver is not available (for instance
SARSOP before it is implemented) is not run: it carries an :class:`UnavailablePlanner` and is
recorded as ``"unavailable: <reason>"``.

Every condition is described as plain data by :func:`condition_params`; storage hashes that
description into a stable condition id.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np

from apomdp.agent.schedule import Every, Never
from apomdp.errors import ValidationError
from apomdp.experiments.condition import Condition
from apomdp.experiments.runner import ConditionResult
from apomdp.scenarios import Scenario

ProgressFn = Callable[[int, int], None]
#: ``bars(label) -> update(done, total)`` (the shape of :func:`apomdp.cli.progress.progress_bars`).
BarFactory = Callable[[str], ProgressFn]

#: Status strings recorded per condition.
PENDING = "pending"
DONE = "done"
UNAVAILABLE = "unavailable"
SKIPPED = "skipped"


@dataclass(frozen=True)
class UnavailablePlanner:
    """Stands in for a solver that cannot be built (yet); planning with it raises.

    Parameters
    ----------
    name
        The solver's registry name, e.g. ``"sarsop"``.
    reason
        Why it is unavailable (one line).
    """

    name: str
    reason: str

    def plan(self, *args: Any, **kwargs: Any) -> Any:
        """Always raises :class:`~apomdp.errors.ValidationError`."""
        raise ValidationError("solver", self.reason)


def unavailable_reason(condition: Condition) -> str | None:
    """Why ``condition`` cannot run, or ``None`` if it can."""
    planner = condition.planner
    return planner.reason if isinstance(planner, UnavailablePlanner) else None


@dataclass(frozen=True)
class GridEntry:
    """A condition, the name of the grid (spec section) it came from, and why to skip it.

    A skipped entry (``skip`` is a reason) is not run, but its stored results still count.
    """

    condition: Condition
    grid: str = ""
    skip: str | None = None

    @property
    def unavailable(self) -> str | None:
        """Why the condition cannot run, or ``None``."""
        return unavailable_reason(self.condition)

    @property
    def label(self) -> str:
        """Human-readable label (see :func:`condition_label`)."""
        return condition_label(self.condition)


def scenario_digest(scenario: Scenario) -> str:
    """A short hash of everything that defines a scenario (spaces, values, weights, and a
    benchmark's rewards, dynamics, start distribution and declared parents)."""
    head = {
        "name": scenario.name,
        "variables": list(scenario.space.variables),
        "levels": [int(n) for n in scenario.space.levels],
        "actions": list(scenario.actions.names),
        "weights": [float(w) for w in scenario.weights],
    }
    if scenario.parents is not None:
        head["parents"] = [list(p) for p in scenario.parents]
    h = hashlib.sha256(json.dumps(head, sort_keys=True).encode("utf-8"))
    if scenario.values:
        h.update(np.ascontiguousarray(scenario.value_array(), dtype="<f8").tobytes())
    for extra in (scenario.rewards, scenario.dynamics, scenario.start):
        if extra is not None:
            h.update(np.ascontiguousarray(extra, dtype="<f8").tobytes())
    return h.hexdigest()[:16]


def replan_period(condition: Condition) -> int | str:
    """The integer ``t_c`` of the schedule (0: never), or its description if it has none."""
    sched = condition.schedule
    if isinstance(sched, Never):
        return 0
    if isinstance(sched, Every):
        return sched.period
    return sched.describe()


def planner_description(planner: Any) -> str:
    """The solver configuration as recorded in a condition's parameters (its ``repr``).

    A configuration field added after the first results were stored carries the metadata
    ``{"recorded": "non-default"}`` and is left out while it has its default, so the ids of
    existing conditions never change.
    """
    if isinstance(planner, UnavailablePlanner):
        return f"unavailable({planner.name})"
    if not dataclasses.is_dataclass(planner) or isinstance(planner, type):
        return repr(planner)
    shown = [
        f"{f.name}={getattr(planner, f.name)!r}"
        for f in dataclasses.fields(planner)
        if f.repr
        and not (
            f.metadata.get("recorded") == "non-default" and getattr(planner, f.name) == f.default
        )
    ]
    return f"{type(planner).__name__}({', '.join(shown)})"


def condition_params(condition: Condition) -> dict[str, Any]:
    """Describe a condition as JSON-ready data (the input of the condition id).

    Keys: ``scenario``, ``scenario_sha``, ``n_states``, ``n_actions``, ``solver``, ``planner``
    (the solver's configuration), ``reward``, ``n_functions``, ``info_weight``,
    ``replan_every`` (``t_c``; 0 = never), ``schedule``, ``value_period`` (``t_V(s)``),
    ``observation_accuracy``, ``trials``, ``iterations``, ``seed``, ``users``, ``discount``,
    ``prior``, ``smoothing``; and, only when they are not the paper's (so that the ids of the
    paper's conditions never change), ``reward_params`` (an exploration strategy's knobs),
    ``learning`` (forgetting, window, factored model) and ``population_prior`` (its kind and
    wave size).
    """
    c = condition
    planner_desc = planner_description(c.planner)
    out: dict[str, Any] = {
        "scenario": c.scenario.name,
        "scenario_sha": scenario_digest(c.scenario),
        "n_states": int(c.scenario.n_states),
        "n_actions": int(c.scenario.n_actions),
        "solver": c.solver_name,
        "planner": planner_desc,
        "reward": c.reward.name,
        "n_functions": int(c.reward.n_functions),
        "info_weight": float(c.reward.info_weight),
        "replan_every": replan_period(c),
        "schedule": c.schedule.describe(),
        "value_period": int(c.value_period),
        "observation_accuracy": float(c.observation_accuracy),
        "trials": int(c.trials),
        "iterations": int(c.iterations),
        "seed": int(c.seed),
        "users": c.users.describe(),
        "discount": float(c.discount),
        "prior": float(c.prior),
        "smoothing": repr(c.smoothing),
    }
    knobs = c.reward.params()
    if knobs:
        out["reward_params"] = {k: float(v) for k, v in sorted(knobs.items())}
    learn = c.learning.describe()
    if learn:
        out["learning"] = learn
    if c.waves:
        out["population_prior"] = {"kind": c.population_prior, "wave": int(c.wave)}
    return out


def reward_label(params: dict[str, Any]) -> str:
    """E.g. ``"ISVR"``, ``"RMAX(m=1)"``, ``"BEB(beta_v=20)"`` from condition parameters."""
    name = str(params.get("reward", "")).upper()
    knobs = params.get("reward_params") or {}
    shown = {k: v for k, v in knobs.items() if k not in DERIVED_KNOBS}
    if not shown:
        return name
    return f"{name}({', '.join(f'{k}={v:g}' for k, v in shown.items())})"


#: Knobs recorded for information only (derived from the others).
DERIVED_KNOBS = frozenset(("beta", "weight_per_bit"))


def canonical_json(params: dict[str, Any]) -> str:
    """Key-sorted, whitespace-free JSON of a parameter mapping."""
    return json.dumps(params, sort_keys=True, separators=(",", ":"), allow_nan=False)


def display_label(label: str) -> str:
    """A condition label as a reader sees it: ``n=100`` reads ``iterations=100``.

    Stored labels, and the file names and ids made from them, keep the short ``n=`` form.

    Parameters
    ----------
    label
        E.g. ``"reduced QMDP ISVR t_c=1 n=100"`` (:func:`condition_label`).
    """
    return re.sub(r"(?<!\S)n=(?=\d)", "iterations=", label)


def condition_label(condition: Condition) -> str:
    """E.g. ``"reduced QMDP ISVR t_c=1 n=100"``, plus any non-default setting."""
    c = condition
    t_c = replan_period(c)
    parts = [
        c.scenario.name,
        c.solver_name.upper(),
        reward_label(condition_params(c)),
        f"t_c={t_c if isinstance(t_c, int) else c.schedule.describe()}",
        f"n={c.iterations}",
    ]
    if c.value_period:
        parts.append(f"t_V={c.value_period}")
    if c.observation_accuracy != 1.0:
        parts.append(f"acc={c.observation_accuracy:g}")
    if c.users.describe() not in ("deterministic", "scenario dynamics"):
        parts.append(c.users.describe())
    for key, value in c.learning.describe().items():
        parts.append(key if value is True or key == "effects" else f"{key}={value}")
    default_beta = {"svr": 0.0, "isvr": 1.0, "msvr": 1.0}.get(c.reward.name)
    if default_beta is not None and c.reward.info_weight != default_beta:
        parts.append(f"beta={c.reward.info_weight:g}")
    if c.discount != 0.95:
        parts.append(f"gamma={c.discount:g}")
    if c.prior != 1e-3:
        parts.append(f"prior={c.prior:g}")
    if c.seed:
        parts.append(f"seed={c.seed}")
    if c.waves:  # last, as the report's labels of stored results put it
        parts.append(f"prior={c.population_prior}(wave={c.wave})")
    return " ".join(parts)


class Runner(Protocol):
    """What the grid needs from a backend (:class:`~apomdp.experiments.runner.LocalRunner`,
    :class:`~apomdp.experiments.ray_runner.RayRunner`)."""

    def run(self, condition: Condition, progress: ProgressFn | None = None) -> ConditionResult:
        """Run every trial of ``condition``."""
        ...

    def check(self, condition: Condition) -> int:
        """Refuse (``ValidationError``) a condition that cannot run, before anything runs."""
        ...


@dataclass(frozen=True)
class EntryStatus:
    """One entry's status: ``"pending"``, ``"done"``, ``"unavailable: ..."``, ``"skipped: ..."``."""

    entry: GridEntry
    status: str


class ResultSink(Protocol):
    """Where the grid puts its results (see :class:`apomdp.experiments.results.ResultStore`)."""

    def is_complete(self, entry: GridEntry) -> bool:
        """True if the entry's results are stored and match its parameters."""
        ...

    def save(self, entry: GridEntry, result: ConditionResult) -> None:
        """Store one finished condition (atomically)."""
        ...

    def record(self, statuses: Sequence[EntryStatus], complete: bool) -> None:
        """Note the status of every entry (called after every change)."""
        ...


@dataclass(frozen=True, eq=False)
class Outcome:
    """What happened to one grid entry.

    Attributes
    ----------
    entry
        The entry.
    kind
        ``"computed"`` (run now), ``"stored"`` (already complete, not rerun),
        ``"unavailable"`` (its solver cannot be built) or ``"skipped"`` (not selected).
    status
        The recorded status string.
    result
        The result, for computed entries.
    seconds
        Wall time spent on the entry in this run (run plus storing).
    """

    entry: GridEntry
    kind: Literal["computed", "stored", "unavailable", "skipped"]
    status: str
    result: ConditionResult | None
    seconds: float


def as_entries(items: Sequence[GridEntry | Condition]) -> list[GridEntry]:
    """Wrap bare conditions and drop duplicates (same :func:`condition_params`), keeping order."""
    seen: set[str] = set()
    out: list[GridEntry] = []
    for item in items:
        entry = item if isinstance(item, GridEntry) else GridEntry(item)
        key = canonical_json(condition_params(entry.condition))
        if key not in seen:
            seen.add(key)
            out.append(entry)
    return out


def run_grid(
    items: Sequence[GridEntry | Condition],
    runner: Runner,
    sink: ResultSink,
    bars: BarFactory | None = None,
    on_outcome: Callable[[Outcome], None] | None = None,
) -> list[Outcome]:
    """Run every condition that is available and not yet stored, storing each as it finishes.

    Parameters
    ----------
    items
        Conditions (or grid entries), in run order; duplicates are run once.
    runner
        The backend; it must already be entered if it is a context manager.
    sink
        Where results go; :meth:`ResultSink.is_complete` decides what is skipped.
    bars
        Optional progress-bar factory ``bars(label) -> update(done, total)``; called once for
        ``"all conditions"`` and once per condition that is run.
    on_outcome
        Optional callback after each entry is settled (stored, skipped or unavailable).
        An exception it raises (e.g. ``KeyboardInterrupt``) stops the grid after the statuses
        are recorded, leaving every finished condition stored.

    Returns
    -------
    list of Outcome
        One per (deduplicated) entry, in order.
    """
    entries = as_entries(items)
    statuses: list[str] = []
    for e in entries:
        reason = e.unavailable
        if reason is not None:
            statuses.append(f"{UNAVAILABLE}: {reason}")
        elif sink.is_complete(e):
            statuses.append(DONE)
        elif e.skip is not None:
            statuses.append(f"{SKIPPED}: {e.skip}")
        else:
            statuses.append(PENDING)

    def record(complete: bool) -> None:
        sink.record([EntryStatus(e, s) for e, s in zip(entries, statuses, strict=True)], complete)

    record(complete=PENDING not in statuses)
    grand = sum(
        e.condition.trials * e.condition.iterations
        for e, s in zip(entries, statuses, strict=True)
        if s == PENDING
    )
    overall = bars("all conditions") if bars is not None and grand else None
    if overall is not None:
        overall(0, grand)
    base = 0
    outcomes: list[Outcome] = []
    try:
        for i, entry in enumerate(entries):
            t0 = time.perf_counter()
            if statuses[i] != PENDING:
                kind: Literal["stored", "unavailable", "skipped"] = (
                    "stored"
                    if statuses[i] == DONE
                    else "skipped"
                    if statuses[i].startswith(SKIPPED)
                    else "unavailable"
                )
                outcome = Outcome(entry, kind, statuses[i], None, 0.0)
            else:
                cond = entry.condition
                own = bars(entry.label) if bars is not None else None

                def update(
                    done: int, total: int, own: ProgressFn | None = own, base: int = base
                ) -> None:
                    if own is not None:
                        own(done, total)
                    if overall is not None:
                        overall(base + done, grand)

                result = runner.run(cond, update)
                sink.save(entry, result)
                statuses[i] = DONE
                base += cond.trials * cond.iterations
                record(complete=PENDING not in statuses)
                outcome = Outcome(entry, "computed", DONE, result, time.perf_counter() - t0)
            outcomes.append(outcome)
            if on_outcome is not None:
                on_outcome(outcome)
    except BaseException:
        record(complete=False)
        raise
    return outcomes
