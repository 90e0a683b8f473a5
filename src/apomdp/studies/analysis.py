"""What a study's report shows, computed from its exported tables alone.

- **Fig. 8 per condition** (:func:`condition_series`): over the condition's sessions (excluded
  ones left out), at every step, the mean and standard deviation of the cumulative reward
  ``R_c`` and of ``H(T)``, and per session the number of steps spent at each value rank
  (1 = most valuable, tied values sharing a rank), averaged. Sessions of different lengths
  (a time limit, an early end) count at the steps they reached.
- **Outcomes per participant** (:func:`outcome_values`): ``mean_value``, ``top_value_share``,
  ``final_entropy`` and ``cumulative_reward`` from the participants table, and every
  questionnaire scale; between subjects a participant's sessions are averaged, within
  subjects each condition's session is its own value.
- **Comparisons** (:func:`compare_conditions`): every pair of conditions on every outcome, with
  the tests the design calls for (:mod:`apomdp.studies.statistics`: Welch's t and Mann-Whitney
  U between subjects, paired t and Wilcoxon within), an effect size with its 95 % CI, and the
  Benjamini-Hochberg adjustment over the pairs of an outcome. ``R_c`` is flagged as not
  comparable between conditions with different reward schemes (ISVR's counts its information
  bonus); the other outcomes mean the same under every scheme.

Every figure is the same number a reader would compute from ``steps.csv`` and
``participants.csv`` (the tests do).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.config.session import SessionConfig
from apomdp.config.session_setup import resolve
from apomdp.studies.export import StudyData, Table, dense_ranks
from apomdp.studies.instruments import cronbach_alpha, recode
from apomdp.studies.spec import StudySpec
from apomdp.studies.statistics import Comparison, adjust_p, compare_between, compare_within

FloatArray = NDArray[np.float64]

#: The session outcomes compared, with their labels (questionnaire scales follow them).
SESSION_OUTCOMES = (
    ("mean_value", "mean V(s) per step"),
    ("top_value_share", "share of steps in top-valued states"),
    ("final_entropy", "final H(T) (bits)"),
    ("cumulative_reward", "cumulative reward R_c"),
)
#: Knobs that make two conditions' rewards (and so their R_c) the same scheme.
REWARD_KNOBS = ("reward", "info_weight", "params", "discount", "values")


@dataclass(frozen=True)
class ConditionSeries:
    """A condition's Fig. 8 statistics over its sessions (people or simulated users).

    Attributes
    ----------
    condition
        Its name.
    sessions
        How many sessions are averaged.
    at_step
        Sessions that reached each step, ``(n,)``.
    reward_mean, reward_std
        ``R_c`` after each step over those sessions, ``(n,)`` (std: ``ddof=0``, as Figs. 3-7).
    entropy_mean, entropy_std
        ``H(T)`` at each step, ``(n,)``.
    rank_mean, rank_std
        Steps per session at each value rank (index 0: rank 1), ``(R,)``.
    entropy_max
        ``log2 S``: the largest ``H(T)`` can be (bands are clipped to ``[0, entropy_max]``).
    """

    condition: str
    sessions: int
    at_step: NDArray[np.int64]
    reward_mean: FloatArray
    reward_std: FloatArray
    entropy_mean: FloatArray
    entropy_std: FloatArray
    rank_mean: FloatArray
    rank_std: FloatArray
    entropy_max: float

    @property
    def steps(self) -> int:
        """The longest session's steps."""
        return int(self.at_step.size)


def _nan_stats(
    rows: Sequence[Sequence[float]], n: int
) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """Mean and (population) std at each of ``n`` steps over ragged rows."""
    grid = np.full((max(len(rows), 1), n), np.nan)
    for i, r in enumerate(rows):
        grid[i, : len(r)] = r
    count = np.sum(~np.isnan(grid), axis=0)
    with np.errstate(all="ignore"):
        mean = np.where(count > 0, np.nansum(grid, axis=0) / np.maximum(count, 1), np.nan)
        var = np.where(
            count > 0, np.nansum((grid - mean) ** 2, axis=0) / np.maximum(count, 1), np.nan
        )
    return mean, np.sqrt(var), count.astype(np.int64)


def series_of(
    condition: str,
    rewards: Sequence[Sequence[float]],
    entropies: Sequence[Sequence[float]],
    ranks: Sequence[Sequence[int]],
    n_ranks: int,
    n_states: int,
) -> ConditionSeries:
    """Fig. 8's statistics of sessions given by their per-step rewards, entropies and value
    ranks (1-based)."""
    n = max((len(r) for r in rewards), default=0)
    cum = [np.cumsum(np.asarray(r, dtype=np.float64)).tolist() for r in rewards]
    r_mean, r_std, count = _nan_stats(cum, n)
    h_mean, h_std, _ = _nan_stats(entropies, n)
    per = np.array(
        [
            np.bincount(np.asarray(k, dtype=np.int64) - 1, minlength=n_ranks)[:n_ranks]
            for k in ranks
        ],
        dtype=np.float64,
    ).reshape(len(ranks), n_ranks)
    rank_mean = per.mean(axis=0) if len(ranks) else np.zeros(n_ranks)
    rank_std = per.std(axis=0) if len(ranks) else np.zeros(n_ranks)
    return ConditionSeries(condition, len(rewards), count, r_mean, r_std, h_mean, h_std,
                           rank_mean, rank_std, math.log2(n_states))  # fmt: skip


def condition_values(spec: StudySpec, condition: str) -> FloatArray | None:
    """``V_w(s)`` of a condition's sessions, or ``None`` when they are drawn per session."""
    config = SessionConfig.from_mapping(spec.session_config(condition, 0, 1))
    setup = resolve(config)
    if config["values"] is None and setup.scenario.random_values:
        return None
    values, weights = setup.tables.arrays()
    with np.errstate(all="ignore"):
        return np.asarray(weights @ values, dtype=np.float64)


def rank_count(spec: StudySpec, condition: str) -> int:
    """How many value ranks a condition's states have (the distinct values of ``V``; every
    state when the values are drawn per session)."""
    v = condition_values(spec, condition)
    n_states = resolve(
        SessionConfig.from_mapping(spec.session_config(condition, 0, 1))
    ).scenario.n_states
    return n_states if v is None else int(dense_ranks(v).max())


def condition_series(data: StudyData, condition: str) -> ConditionSeries:
    """Fig. 8's statistics of a condition's sessions with people (excluded ones left out)."""
    by_session: dict[str, list[dict[str, Any]]] = {}
    for r in data.steps.records():
        if r["condition"] == condition and not r["excluded"]:
            by_session.setdefault(str(r["session"]), []).append(r)
    rows = [sorted(v, key=lambda r: int(r["step"])) for v in by_session.values()]
    n_states = resolve(
        SessionConfig.from_mapping(data.spec.session_config(condition, 0, 1))
    ).scenario.n_states
    return series_of(
        condition,
        [[float(r["reward"]) for r in s] for s in rows],
        [[float(r["mean_entropy"]) for r in s] for s in rows],
        [[int(r["value_rank"]) for r in s] for s in rows],
        rank_count(data.spec, condition),
        n_states,
    )


# ------------------------------------------------------------------- outcomes
@dataclass(frozen=True)
class Outcome:
    """One compared outcome: its column, label, and whether it means the same under every
    condition (``R_c`` does not when the reward schemes differ)."""

    column: str
    label: str
    questionnaire: str | None = None


def outcomes_of(spec: StudySpec) -> list[Outcome]:
    """The session outcomes and every questionnaire scale, in order."""
    out = [Outcome(c, label) for c, label in SESSION_OUTCOMES]
    for q in spec.questionnaires:
        for scale, _ in q.instrument.scales:
            out.append(Outcome(f"{q.name}_{scale}", f"{q.name}: {scale}", q.name))
    return out


def outcome_values(participants: Table, column: str) -> dict[str, dict[str, float]]:
    """``condition -> participant -> value`` of one outcome, excluded sessions left out (a
    participant's several sessions under one condition averaged)."""
    acc: dict[str, dict[str, list[float]]] = {}
    for r in participants.records():
        v = r.get(column)
        if r["excluded"] or v is None or (isinstance(v, float) and not math.isfinite(v)):
            continue
        acc.setdefault(str(r["condition"]), {}).setdefault(str(r["participant"]), []).append(
            float(v)
        )
    return {c: {p: float(np.mean(vs)) for p, vs in ps.items()} for c, ps in acc.items()}


def same_reward(spec: StudySpec, a: str, b: str) -> bool:
    """Whether two conditions use the same reward scheme (so their ``R_c`` compare)."""
    ka, kb = spec.condition(a).knobs, spec.condition(b).knobs
    return all(ka.get(k) == kb.get(k) for k in REWARD_KNOBS)


@dataclass(frozen=True)
class ComparisonRow:
    """A comparison with its outcome's label, the adjusted p values and whether the outcome
    compares across these two conditions."""

    outcome: Outcome
    result: Comparison
    p_adjusted: float
    rank_p_adjusted: float
    comparable: bool


def compare_conditions(
    data: StudyData, seed: int = 0, resamples: int = 9999
) -> list[ComparisonRow]:
    """Every pair of conditions on every outcome, with the design's tests."""
    spec = data.spec
    names = spec.condition_names
    per_session = {q.name for q in spec.questionnaires if q.per == "session"}
    rows: list[ComparisonRow] = []
    for outcome in outcomes_of(spec):
        q = outcome.questionnaire
        if spec.design == "within" and q is not None and q not in per_session:
            continue  # one sheet per participant: nothing to pair by condition
        values = outcome_values(data.participants, outcome.column)
        found: list[tuple[Comparison, bool]] = []
        for a, b in itertools.combinations(names, 2):
            va, vb = values.get(a, {}), values.get(b, {})
            if spec.design == "within":
                both = sorted(set(va) & set(vb))
                c = compare_within(
                    outcome.column, a, b, [(va[p], vb[p]) for p in both], seed, resamples
                )
            else:
                c = compare_between(
                    outcome.column, a, list(va.values()), b, list(vb.values()), seed, resamples
                )
            comparable = outcome.column != "cumulative_reward" or same_reward(spec, a, b)
            found.append((c, comparable))
        p_adj = adjust_p([c.p for c, _ in found])
        rank_adj = adjust_p([c.rank_p for c, _ in found])
        rows += [
            ComparisonRow(outcome, c, pa, ra, ok)
            for (c, ok), pa, ra in zip(found, p_adj, rank_adj, strict=True)
        ]
    return rows


def reliability(data: StudyData) -> dict[str, dict[str, float]]:
    """Cronbach's alpha of every questionnaire scale over all the study's answer sheets, on
    the reverse-coded items (``nan`` with fewer than 2 sheets or 2 items)."""
    out: dict[str, dict[str, float]] = {}
    for q in data.spec.questionnaires:
        sheets = [
            recode(q.instrument, a.answers) for a in data.answers if a.questionnaire == q.name
        ]
        out[q.name] = {}
        for scale, items in q.instrument.scales:
            table = np.array([[s[i] for i in items] for s in sheets], dtype=np.float64)
            out[q.name][scale] = cronbach_alpha(table.reshape(len(sheets), len(items)))
    return out


def exclusions(participants: Table) -> list[tuple[str, str]]:
    """``(session, reason)`` of every excluded session."""
    return [
        (str(r["session"]), str(r["exclusion_reason"]))
        for r in participants.records()
        if r["excluded"]
    ]
