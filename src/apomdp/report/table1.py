"""Table 1's rows from stored results: ours, the comparable published row and the difference.

Only stored per-trial metrics are read; nothing is simulated or recomputed from the model. A
row *matches* the paper when both ``|Δt_3| <= 3 SE_diff`` and ``|ΔH| <= 3 SE_diff``
(:data:`TOLERANCE_NOTE`); :func:`compare_with_paper` is that comparison, for the report and for
``apomdp table1``. :func:`table1_csv` writes the rows as ``table1.csv`` (every column whatever
the spec, new columns appended; no timing-dependent cell).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from apomdp.experiments.metrics import Summary, summarize
from apomdp.experiments.paper import PaperRow, paper_row
from apomdp.experiments.stored import StoredCondition, StoredRun
from apomdp.report.oracle import GroupMember, OracleGroup, member_of, oracle_groups

#: Rows within this many standard errors of the difference (t_3 and H) "match".
MATCH_SE = 3.0
#: Trials behind each published row (Table 1 caption).
PAPER_TRIALS = 1000
#: Metrics compared with the paper, and the two that decide a match.
COMPARED = ("cumulative_reward", "top3_percent", "final_entropy")
MATCH_ON = ("top3_percent", "final_entropy")
#: Metrics reported for our runs (all but timing), in ``table1.csv``'s original columns.
OURS = ("cumulative_reward", "top3_percent", "final_entropy", "true_impact", "mean_value")
#: Metrics added since, whose ``table1.csv`` columns come after all the original ones.
ADDED = ("top_value_percent",)
SHORT = {
    "cumulative_reward": "R_c",
    "top3_percent": "t_3",
    "final_entropy": "H",
    "true_impact": "impact",
    "mean_value": "value",
    "top_value_percent": "top-value",
}
UNIT = {"top3_percent": " pp", "final_entropy": " bits"}

TOLERANCE_NOTE = (
    f"A row matches the paper when |Δt_3| ≤ {MATCH_SE:g}·SE_diff and |ΔH| ≤ {MATCH_SE:g}·SE_diff, "
    "with SE_diff = √(σ_ours²/N_ours + σ_paper²/N_paper) for that metric (σ: standard deviation "
    f"over trials, N: trials; N_paper = {PAPER_TRIALS}). Δ = ours − paper; (k SE) gives "
    "Δ/SE_diff."
)


@dataclass(frozen=True)
class Diff:
    """Our mean minus the paper's, its standard error and the ratio ``z = delta / se``."""

    delta: float
    se: float

    @property
    def z(self) -> float:
        """``delta / se`` (``nan`` if ``se`` is 0)."""
        return self.delta / self.se if self.se > 0 else math.nan


@dataclass(frozen=True)
class Table1Row:
    """One condition's row: our summaries, the paper's row (if any) and the differences.

    Attributes
    ----------
    condition
        The stored condition.
    ours
        ``mu, sigma`` of every metric (``None`` when the condition has no results).
    paper
        The published row for the same solver, reward and ``t_c`` (reduced scenario,
        ``n`` = 100, the paper's users and ``t_V(s)`` = 0 only).
    diffs
        ``Diff`` per compared metric (empty without both sides).
    verdict
        ``"matches"``, ``"differs: ..."``, ``"no paper row"``, ``"unavailable: ..."``,
        ``"pending"`` or ``"missing: ..."``.
    versus
        The condition against its oracle (``None`` when it has none).
    """

    condition: StoredCondition
    ours: dict[str, Summary] | None
    paper: PaperRow | None
    diffs: dict[str, Diff]
    verdict: str
    versus: GroupMember | None = None

    @property
    def matches(self) -> bool | None:
        """True/False when compared with the paper, else ``None``."""
        if not self.diffs:
            return None
        return self.verdict == "matches"


def published_row(params: dict[str, object]) -> PaperRow | None:
    """The paper's Table 1 row comparable with a condition, if there is one."""
    t_c = params.get("replan_every")
    if not isinstance(t_c, int):
        return None
    row = paper_row(str(params.get("solver")), str(params.get("reward")), t_c)
    if row is None:
        return None
    paper_weight = _PAPER_INFO_WEIGHT.get(str(params.get("reward")))
    same_setup = (
        params.get("scenario") == "reduced"
        and params.get("iterations") == row.iterations
        and params.get("users") == "deterministic"
        and params.get("value_period") == 0
        and params.get("observation_accuracy", 1.0) == 1.0
        and params.get("info_weight", paper_weight) == paper_weight
        and "learning" not in params
        and "reward_params" not in params
    )
    return row if same_setup else None


#: The paper's entropy weight per reward (reward units per bit).
_PAPER_INFO_WEIGHT = {"svr": 0.0, "isvr": 1.0, "msvr": 1.0}


def _paper_summary(row: PaperRow, metric: str) -> Summary:
    mean, std = getattr(row, metric)
    return Summary(float(mean), float(std), PAPER_TRIALS)


def _diff(ours: Summary, paper: Summary) -> Diff:
    se = math.sqrt(ours.std**2 / ours.n + paper.std**2 / paper.n)
    return Diff(ours.mean - paper.mean, se)


def _outside(diffs: Mapping[str, Diff]) -> list[str]:
    """The deciding metrics whose difference is outside the tolerance (none: a match)."""
    return [m for m in MATCH_ON if not abs(diffs[m].delta) <= MATCH_SE * diffs[m].se]


def _differing(diffs: Mapping[str, Diff]) -> list[str]:
    """``"t_3 +4.600 pp (+4.2 SE)"`` per deciding metric outside the tolerance (none: a match)."""
    bad = _outside(diffs)
    return [
        f"{SHORT[m]} {diffs[m].delta:+.3f}{UNIT.get(m, '')} ({diffs[m].z:+.1f} SE)" for m in bad
    ]


def _verdict(diffs: Mapping[str, Diff]) -> str:
    parts = _differing(diffs)
    if not parts:
        return "matches"
    return f"differs: {', '.join(parts)}; tolerance {MATCH_SE:g} SE"


def compare_with_paper(ours: Mapping[str, Summary], paper: PaperRow) -> tuple[dict[str, Diff], str]:
    """Our summaries against a published row: the differences and the verdict.

    Parameters
    ----------
    ours
        ``mu, sigma`` and trial count of at least every metric of :data:`COMPARED`.
    paper
        The comparable published row (:func:`published_row`).

    Returns
    -------
    tuple
        ``Diff`` (ours − paper, ``SE_diff``) per metric of :data:`COMPARED`, and the verdict:
        ``"matches"`` or ``"differs: <metric> <Δ> (<k> SE), ...; tolerance 3 SE"``.
    """
    diffs = {m: _diff(ours[m], _paper_summary(paper, m)) for m in COMPARED}
    return diffs, _verdict(diffs)


def table1_rows(run: StoredRun, groups: Sequence[OracleGroup] | None = None) -> list[Table1Row]:
    """One row per condition of the run, in spec order.

    Parameters
    ----------
    run
        The stored run.
    groups
        Its oracle groups (default: computed with :func:`~apomdp.report.oracle.oracle_groups`).
    """
    if groups is None:
        groups = oracle_groups(run)
    rows = []
    for c in run.conditions:
        paper = published_row(c.params)
        if not c.complete:
            verdict = c.status if c.status != "done" else "missing"
            rows.append(Table1Row(c, None, paper, {}, verdict))
            continue
        ours = summarize(c.metrics())
        diffs: dict[str, Diff] = {}
        verdict = "no paper row"
        if paper is not None:
            diffs, verdict = compare_with_paper(ours, paper)
        rows.append(Table1Row(c, ours, paper, diffs, verdict, member_of(groups, c.id)))
    return rows


# ------------------------------------------------------------------ CSV
def _num(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return ""
    return repr(float(x))


CSV_HEADER: tuple[str, ...] = (
    "condition_id",
    "grid",
    "label",
    "scenario",
    "solver",
    "reward",
    "iterations",
    "replan_every",
    "value_period",
    "observation_accuracy",
    "trials",
    "seed",
    "status",
    *(f"{m}_{s}" for m in OURS for s in ("mean", "std")),
    *(f"paper_{m}_{s}" for m in COMPARED for s in ("mean", "std")),
    *(f"{k}_{m}" for m in COMPARED for k in ("diff", "se_diff", "z")),
    "matches",
    "verdict",
    "oracle_id",
    "oracle_pairs",
    "oracle_top3_percent_mean",
    *(f"{m}_{s}" for m in ("top3_ratio", "regret") for s in ("mean", "low", "high")),
    *(f"{m}_{s}" for m in ADDED for s in ("mean", "std")),
)


def table1_csv(rows: Sequence[Table1Row]) -> str:
    """``table1.csv``: numbers at full precision, empty cells where there is nothing."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_HEADER)
    for r in rows:
        p = r.condition.params
        cells: list[str] = [
            r.condition.id,
            r.condition.grid,
            r.condition.label,
            str(p.get("scenario", "")),
            str(p.get("solver", "")),
            str(p.get("reward", "")),
            str(p.get("iterations", "")),
            str(p.get("replan_every", "")),
            str(p.get("value_period", "")),
            repr(float(p.get("observation_accuracy", 1.0))),
            str(p.get("trials", "")),
            str(p.get("seed", "")),
            r.condition.status,
        ]
        for m in OURS:
            s = r.ours.get(m) if r.ours is not None else None
            cells += [_num(s.mean if s else None), _num(s.std if s else None)]
        for m in COMPARED:
            ps = _paper_summary(r.paper, m) if r.paper is not None else None
            cells += [_num(ps.mean if ps else None), _num(ps.std if ps else None)]
        for m in COMPARED:
            d = r.diffs.get(m)
            cells += [_num(d.delta if d else None), _num(d.se if d else None)]
            cells.append(_num(d.z if d else None))
        cells.append("" if r.matches is None else str(r.matches).lower())
        cells.append(r.verdict)
        v = r.versus
        if v is None:
            cells += [""] * 9
        else:
            cmp = v.comparison
            cells += [v.oracle_id, str(v.pairs), _num(cmp.oracle_top3.mean)]
            for iv in (cmp.top3_ratio, cmp.regret):
                cells += [_num(iv.mean), _num(iv.low), _num(iv.high)]
        for m in ADDED:  # absent from results stored before the metric existed
            s = r.ours.get(m) if r.ours is not None else None
            cells += [_num(s.mean if s else None), _num(s.std if s else None)]
        w.writerow(cells)
    return buf.getvalue()
