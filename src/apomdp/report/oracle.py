"""Strategies against the oracle, from stored results: regret and ``t_3 / t_3(oracle)``.

A spec with ``oracle = true`` stores, beside its conditions, an oracle condition (reward
``"oracle"``: planning on the simulated user's true dynamics) on the same users, seeds and
iterations. Conditions are matched with an oracle by
:func:`~apomdp.experiments.oracle.oracle_key` of their stored parameters; each key with a
stored oracle is one :class:`OracleGroup`. When several stored oracles share a key, the one
with the most trials (then the first in spec order) is the reference.

Per member of a group (the oracle itself included, as the reference), over the first
``pairs = min(trials, oracle trials)`` trials, which met the same users and ``V(s)``:

- regret curve: ``sum_{j <= i} V(s^oracle_j) - V(s_j)`` per trial and iteration ``i`` (from the
  ``true_value`` column of ``data/steps``), its mean and normal 95 % band over trials;
- final regret: the last point of that curve, mean and 95 % interval over trials;
- ``t_3 / t_3(oracle)``: ratio of the mean ``t_3`` (``data/trials``) over the paired trials,
  with a delta-method 95 % interval.

Nothing is simulated; the same stored results always give the same numbers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import MissingExtraError, ValidationError
from apomdp.experiments.metrics import Summary
from apomdp.experiments.oracle import (
    Interval,
    OracleComparison,
    compare,
    mean_interval,
    oracle_key,
    regret_band,
    regret_curves,
)
from apomdp.experiments.stored import StoredCondition, StoredRun

FloatArray = NDArray[np.float64]

#: The stored ``reward`` name of an oracle condition.
ORACLE_REWARD = "oracle"


def is_oracle(condition: StoredCondition) -> bool:
    """True if the stored condition is an oracle (reward ``"oracle"``)."""
    return condition.params.get("reward") == ORACLE_REWARD


def true_values(condition: StoredCondition) -> FloatArray:
    """The stored true value ``V(s_i)`` per step, ``(trials, iterations)`` in trial order.

    Parameters
    ----------
    condition
        A complete stored condition.

    Raises
    ------
    ValidationError
        If its step file is missing or has the wrong number of rows.
    MissingExtraError
        If pyarrow is not installed.
    """
    try:
        import pyarrow.parquet as pq  # type: ignore[import-untyped,unused-ignore]
    except ImportError:  # pragma: no cover - exercised only without the extra
        raise MissingExtraError("pyarrow", "report", "reading stored results") from None
    path = condition.steps_path()
    try:
        table = pq.read_table(path, columns=["trial", "iteration", "true_value"])
    except FileNotFoundError:
        raise ValidationError("results", f"missing file {path}") from None
    except OSError as e:
        raise ValidationError("results", f"cannot read {path}: {e}") from None
    n = int(condition.params["iterations"])
    trials = int(condition.params["trials"])
    if table.num_rows != n * trials:
        raise ValidationError(
            "results", f"{path} has {table.num_rows} rows, expected {trials} x {n}"
        )
    trial = np.asarray(table.column("trial").to_numpy(), dtype=np.int64)
    it = np.asarray(table.column("iteration").to_numpy(), dtype=np.int64)
    order = np.argsort(trial * n + it, kind="stable")
    values = np.asarray(table.column("true_value").to_numpy(), dtype=np.float64)[order]
    return values.reshape(trials, n)


@dataclass(frozen=True)
class GroupMember:
    """One condition of an oracle group, measured against the group's oracle.

    Attributes
    ----------
    condition
        The stored condition.
    name
        Short name within the group (its label without the parts every member shares).
    reference
        True for the group's oracle itself (regret 0, ratio 1).
    oracle_id
        The id of the group's oracle.
    pairs
        Trials compared with the oracle (the first ``min(trials, oracle trials)``).
    comparison
        Final regret, ``t_3 / t_3(oracle)``, the ``t_3`` gap and the oracle's ``t_3`` over
        the paired trials.
    top3
        The condition's own ``t_3`` (percent) over all its trials: mean and 95 % interval.
    mean_value
        Mean true ``V`` per step (the ``mean_value`` metric): ``mu``, ``sigma`` over trials.
    regret_mean, regret_low, regret_high
        Cumulative regret after each iteration, ``(n,)``: mean and 95 % band over trials.
    top_value
        The condition's top-value share (percent, ``top_value_percent``) over all its trials:
        mean and 95 % interval (``None`` for results stored before that metric existed).
    """

    condition: StoredCondition
    name: str
    reference: bool
    oracle_id: str
    pairs: int
    comparison: OracleComparison
    top3: Interval
    mean_value: Summary
    regret_mean: FloatArray
    regret_low: FloatArray
    regret_high: FloatArray
    top_value: Interval | None = None


@dataclass(frozen=True)
class OracleGroup:
    """The conditions sharing one oracle (same scenario, users, seeds, iterations, ...).

    Attributes
    ----------
    key
        The :func:`~apomdp.experiments.oracle.oracle_key` shared by the members.
    oracle
        The reference oracle condition.
    title
        What the members share, e.g. ``"reduced, deterministic users, n=15, seed=3"`` (a stable
        form, also in file names; :func:`~apomdp.experiments.grid.display_label` gives the form
        shown to readers, ``iterations=15``).
    members
        Every complete condition with that key, the oracle included, in spec order.
    """

    key: str
    oracle: StoredCondition
    title: str
    members: tuple[GroupMember, ...]

    def ranked(self) -> list[GroupMember]:
        """The members by decreasing mean ``t_3`` (ties in spec order)."""
        return sorted(self.members, key=lambda m: -m.top3.mean)


def _title(params: dict[str, Any], grid: str) -> str:
    parts = [
        str(params.get("scenario")),
        f"{params.get('users')} users",
        f"n={params.get('iterations')}",
        f"seed={params.get('seed')}",
    ]
    if params.get("value_period"):
        parts.append(f"t_V={params.get('value_period')}")
    if params.get("observation_accuracy", 1.0) != 1.0:
        parts.append(f"acc={float(params['observation_accuracy']):g}")
    if params.get("discount", 0.95) != 0.95:
        parts.append(f"gamma={float(params['discount']):g}")
    return ", ".join(parts) + (f" (grid {grid})" if grid else "")


def short_names(labels: Sequence[str]) -> list[str]:
    """Labels without the words every label has (duplicates get a ``#k`` suffix).

    Parameters
    ----------
    labels
        Condition labels such as ``"reduced QMDP BEB(beta_v=20) t_c=1 n=15"``.
    """
    words = [label.split() for label in labels]
    common = set.intersection(*(set(w) for w in words)) if len(words) > 1 else set()
    names = [" ".join(x for x in w if x not in common) or " ".join(w) for w in words]
    out = []
    for i, name in enumerate(names):
        k = names[:i].count(name)
        out.append(name if k == 0 and names.count(name) == 1 else f"{name} #{k + 1}")
    return out


def _member(
    c: StoredCondition,
    name: str,
    oracle: StoredCondition,
    oracle_metrics: dict[str, FloatArray],
    oracle_values: FloatArray,
) -> GroupMember:
    metrics = c.metrics()
    values = oracle_values if c.id == oracle.id else true_values(c)
    pairs = min(values.shape[0], oracle_values.shape[0])
    if values.shape[1] != oracle_values.shape[1]:
        raise ValidationError(
            "results", f"{c.id} and its oracle {oracle.id} have different iteration counts"
        )
    comparison = compare(
        metrics["top3_percent"][:pairs],
        values[:pairs],
        oracle_metrics["top3_percent"][:pairs],
        oracle_values[:pairs],
    )
    band = regret_band(regret_curves(values[:pairs], oracle_values[:pairs]))
    mv = metrics["mean_value"]
    top_value = metrics.get("top_value_percent")
    return GroupMember(
        c,
        name,
        c.id == oracle.id,
        oracle.id,
        pairs,
        comparison,
        mean_interval(metrics["top3_percent"]),
        Summary(float(np.mean(mv)), float(np.std(mv)), int(mv.size)),
        *band,
        None if top_value is None else mean_interval(top_value),
    )


def oracle_groups(run: StoredRun) -> list[OracleGroup]:
    """Every oracle group of a run with stored results, in the spec order of their oracles.

    Only complete conditions take part. Conditions whose key has no stored oracle belong to
    no group. Step files are read only for the members of a group.

    Parameters
    ----------
    run
        The stored run.

    Raises
    ------
    ValidationError
        If a member's stored files are missing or inconsistent.
    """
    done = [c for c in run.conditions if c.complete]
    oracles: dict[str, StoredCondition] = {}
    for c in done:
        if is_oracle(c):
            key = oracle_key(c.params)
            best = oracles.get(key)
            if best is None or int(c.params["trials"]) > int(best.params["trials"]):
                oracles[key] = c
    groups = []
    for key, oracle in sorted(oracles.items(), key=lambda kv: done.index(kv[1])):
        members = [c for c in done if oracle_key(c.params) == key]
        names = short_names([c.label for c in members])
        o_metrics = oracle.metrics()
        o_values = true_values(oracle)
        groups.append(
            OracleGroup(
                key,
                oracle,
                _title(oracle.params, oracle.grid),
                tuple(
                    _member(c, n, oracle, o_metrics, o_values)
                    for c, n in zip(members, names, strict=True)
                ),
            )
        )
    return groups


def member_of(groups: Sequence[OracleGroup], condition_id: str) -> GroupMember | None:
    """The group member of a condition, or ``None`` if it has no oracle."""
    for g in groups:
        for m in g.members:
            if m.condition.id == condition_id:
                return m
    return None
