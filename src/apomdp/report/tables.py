"""Table 1 of the paper from stored results: ours beside the published row, and the difference.

Only stored per-trial metrics are read; nothing is simulated or recomputed from the model.

``table1.csv`` / ``table1.md`` hold no timing-dependent cell, so a run with the same spec and
seed gives byte-identical files whatever the backend or the number of workers. Timings (ours
and the paper's seconds per trial, and each condition's wall time) go to ``timings.csv`` /
``timings.md``.

A row *matches* the paper when both ``|Δt_3| <= 3 SE_diff`` and ``|ΔH| <= 3 SE_diff``, where
``SE_diff = sqrt(σ_ours² / n_ours + σ_paper² / n_paper)`` for that metric (σ: standard
deviation over trials; the paper ran ``n = 1000`` trials per row). Otherwise the row says by
how much (in metric units and in standard errors) it differs.

Against the oracle (specs with ``oracle = true``, see :mod:`apomdp.report.oracle`), every row
also carries ``t_3 / t_3(oracle)`` and the final regret with 95 % intervals (``—`` without an
oracle), and :func:`oracle_markdown` gives one compact table per oracle group, sorted by ``t_3``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass

from apomdp.experiments.grid import reward_label
from apomdp.experiments.metrics import Summary, summarize
from apomdp.experiments.oracle import Interval
from apomdp.experiments.paper import PaperRow, paper_row
from apomdp.report.oracle import GroupMember, OracleGroup, member_of, oracle_groups
from apomdp.storage.results import StoredCondition, StoredRun

#: Rows within this many standard errors of the difference (t_3 and H) "match".
MATCH_SE = 3.0
#: Trials behind each published row (Table 1 caption).
PAPER_TRIALS = 1000
#: Metrics compared with the paper, and the two that decide a match.
COMPARED = ("cumulative_reward", "top3_percent", "final_entropy")
MATCH_ON = ("top3_percent", "final_entropy")
#: Metrics reported for our runs (all but timing).
OURS = ("cumulative_reward", "top3_percent", "final_entropy", "true_impact", "mean_value")
SHORT = {
    "cumulative_reward": "R_c",
    "top3_percent": "t_3",
    "final_entropy": "H",
    "true_impact": "impact",
    "mean_value": "value",
}
UNIT = {"top3_percent": " pp", "final_entropy": " bits"}

TOLERANCE_NOTE = (
    f"A row matches the paper when |Δt_3| ≤ {MATCH_SE:g}·SE_diff and |ΔH| ≤ {MATCH_SE:g}·SE_diff, "
    "with SE_diff = √(σ_ours²/n_ours + σ_paper²/n_paper) for that metric (σ: standard deviation "
    f"over trials; n_paper = {PAPER_TRIALS}). Δ = ours − paper; (k SE) gives Δ/SE_diff."
)

ORACLE_NOTE = (
    "Mean value: the mean true V(s) per step (for a benchmark MDP, the true expected reward). "
    "Against the oracle (the same users, seeds and V(s), planned on the true dynamics; only "
    "specs with oracle = true): t_3 / t_3(oracle) is mean t_3 over mean oracle t_3 on the "
    "paired trials (delta-method 95 % CI); regret is the oracle's cumulative true V minus the "
    "condition's after the last iteration, mean and 95 % CI (1.96·s/√n) over the paired trials. "
    "— : no oracle for that condition."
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


def _verdict(diffs: dict[str, Diff]) -> str:
    bad = [m for m in MATCH_ON if not abs(diffs[m].delta) <= MATCH_SE * diffs[m].se]
    if not bad:
        return "matches"
    parts = [
        f"{SHORT[m]} {diffs[m].delta:+.3f}{UNIT.get(m, '')} ({diffs[m].z:+.1f} SE)" for m in bad
    ]
    return f"differs: {', '.join(parts)}; tolerance {MATCH_SE:g} SE"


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
        if paper is not None:
            diffs = {m: _diff(ours[m], _paper_summary(paper, m)) for m in COMPARED}
        verdict = _verdict(diffs) if diffs else "no paper row"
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
            s = r.ours[m] if r.ours is not None else None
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
        w.writerow(cells)
    return buf.getvalue()


# ------------------------------------------------------------- Markdown
def _pm(s: Summary | None, suffix: str = "") -> str:
    if s is None:
        return "—"
    return f"{s.mean:.3f}{suffix} ± {s.std:.3f}"


def _paper_pm(r: Table1Row, metric: str, suffix: str = "") -> str:
    if r.paper is None:
        return "—"
    return _pm(_paper_summary(r.paper, metric), suffix)


def _delta(r: Table1Row, metric: str) -> str:
    d = r.diffs.get(metric)
    if d is None:
        return "—"
    return f"{d.delta:+.3f} ({d.z:+.1f} SE)"


def _t_c(p: dict[str, object]) -> str:
    t = p.get("replan_every")
    return "never" if t == 0 else str(t)


def _t_v(p: dict[str, object]) -> str:
    t = p.get("value_period", 0)
    return "—" if t == 0 else str(t)


TABLE1_COLUMNS: tuple[str, ...] = (
    "Scenario",
    "Solver",
    "Reward",
    "n",
    "t_c",
    "t_V(s)",
    "obs. acc.",
    "trials",
    "Final R_c (ours)",
    "R_c (paper)",
    "ΔR_c",
    "t_3 % (ours)",
    "t_3 % (paper)",
    "Δt_3 (pp)",
    "Final H(T) (ours)",
    "H(T) (paper)",
    "ΔH",
    "True impact",
    "Mean value",
    "t_3 / t_3(oracle) [95% CI]",
    "Regret [95% CI]",
    "vs paper",
)


def interval_text(iv: Interval, suffix: str = "") -> str:
    """``"0.873 [0.701, 1.045]"`` (``"—"`` for an undefined mean, no brackets without a CI)."""
    if not math.isfinite(iv.mean):
        return "—"
    if not (math.isfinite(iv.low) and math.isfinite(iv.high)):
        return f"{iv.mean:.3f}{suffix}"
    return f"{iv.mean:.3f}{suffix} [{iv.low:.3f}, {iv.high:.3f}]"


def _ratio_cell(v: GroupMember | None) -> str:
    if v is None:
        return "—"
    return "1 (oracle)" if v.reference else interval_text(v.comparison.top3_ratio)


def _regret_cell(v: GroupMember | None) -> str:
    if v is None:
        return "—"
    return "0 (oracle)" if v.reference else interval_text(v.comparison.regret)


def table1_cells(r: Table1Row) -> list[str]:
    """The Markdown/HTML cells of one row, in :data:`TABLE1_COLUMNS` order."""
    p = r.condition.params
    o = r.ours
    return [
        str(p.get("scenario", "")),
        str(p.get("solver", "")).upper(),
        reward_label(p),
        str(p.get("iterations", "")),
        _t_c(p),
        _t_v(p),
        f"{float(str(p.get('observation_accuracy', 1.0))):g}",
        str(p.get("trials", "")),
        _pm(o["cumulative_reward"] if o else None),
        _paper_pm(r, "cumulative_reward"),
        _delta(r, "cumulative_reward"),
        _pm(o["top3_percent"] if o else None, "%"),
        _paper_pm(r, "top3_percent", "%"),
        _delta(r, "top3_percent"),
        _pm(o["final_entropy"] if o else None),
        _paper_pm(r, "final_entropy"),
        _delta(r, "final_entropy"),
        _pm(o["true_impact"] if o else None),
        _pm(o["mean_value"] if o else None),
        _ratio_cell(r.versus),
        _regret_cell(r.versus),
        r.verdict,
    ]


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured Markdown table (``|`` in cells escaped)."""

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    out = [line(header), "|" + "|".join("---" for _ in header) + "|"]
    out.extend(line(r) for r in rows)
    return "\n".join(out)


def summary_line(run: StoredRun) -> str:
    """One line naming the spec, seed and condition counts."""
    spec = run.manifest.get("spec", {})
    n = len(run.conditions)
    done = sum(c.complete for c in run.conditions)
    unav = sum(c.status.startswith("unavailable") for c in run.conditions)
    skipped = sum(c.status.startswith("skipped") for c in run.conditions)
    pending = n - done - unav - skipped
    name, source, seed = spec.get("name", "?"), spec.get("source", "?"), spec.get("seed", "?")
    return (
        f"Spec `{name}` ({source}), seed {seed}: "
        f"{n} conditions, {done} with results, {unav} unavailable, {skipped} skipped, "
        f"{pending} pending."
    )


def table1_markdown(
    run: StoredRun, rows: Sequence[Table1Row], groups: Sequence[OracleGroup] = ()
) -> str:
    """``table1.md``: the table, the tolerance rule and notes (no timing-dependent text).

    Parameters
    ----------
    run
        The stored run.
    rows
        Its :func:`table1_rows`.
    groups
        Its oracle groups: one comparison table each is appended (none: no such section).
    """
    parts = [
        "# Table 1 — ours beside the paper's",
        "",
        summary_line(run),
        "μ ± σ over trials; `t_3` in percent, `H(T)` in bits. Seconds per trial are in "
        "`timings.md` (kept apart so that this table is byte-identical for the same seed on any "
        "backend and worker count).",
        "",
        markdown_table(TABLE1_COLUMNS, [table1_cells(r) for r in rows]),
        "",
        TOLERANCE_NOTE,
        "Rows without a published counterpart (other scenarios, n, users or t_V(s)) say "
        "“no paper row”; conditions whose solver is not available, or that were not selected, "
        "were not run and say why.",
        "",
        ORACLE_NOTE,
    ]
    if groups:
        parts += ["", oracle_markdown(groups)]
    return "\n".join(parts) + "\n"


# ------------------------------------------------------- against the oracle
ORACLE_COLUMNS: tuple[str, ...] = (
    "Strategy",
    "trials",
    "t_3 % [95% CI]",
    "t_3 / t_3(oracle) [95% CI]",
    "Regret [95% CI]",
    "Mean true V",
)

ORACLE_TABLE_NOTE = (
    "Sorted by t_3 (best first). t_3: mean over the strategy's trials with a 95 % CI "
    "(1.96·s/√n); the ratio and the regret pair each trial with the oracle's trial on the "
    "same user; mean true V: μ ± σ over trials."
)


def oracle_cells(m: GroupMember) -> list[str]:
    """The cells of one member in :data:`ORACLE_COLUMNS` order."""
    return [
        m.name + (" (reference)" if m.reference else ""),
        str(m.top3.n),
        interval_text(m.top3, "%"),
        _ratio_cell(m),
        _regret_cell(m),
        _pm(m.mean_value),
    ]


def group_heading(g: OracleGroup) -> str:
    """``"<what the members share> — oracle <id>"``."""
    return f"{g.title} — oracle {g.oracle.id}"


def oracle_markdown(groups: Sequence[OracleGroup]) -> str:
    """One compact table per oracle group, members sorted by ``t_3`` (Markdown)."""
    parts = ["## Against the oracle", "", ORACLE_TABLE_NOTE]
    for g in groups:
        parts += [
            "",
            f"### {group_heading(g)}",
            "",
            markdown_table(ORACLE_COLUMNS, [oracle_cells(m) for m in g.ranked()]),
        ]
    return "\n".join(parts)


# --------------------------------------------------------------- timings
TIMING_COLUMNS = (
    "Condition",
    "trials × n",
    "t ours (s/trial)",
    "t paper (s/trial)",
    "paper / ours",
    "wall (s)",
)


@dataclass(frozen=True)
class TimingRow:
    """Seconds per trial (ours amortised over a batch, and the paper's) and wall time."""

    condition: StoredCondition
    ours: Summary | None
    paper: tuple[float, float] | None
    wall_seconds: float | None


def timing_rows(run: StoredRun) -> list[TimingRow]:
    """One per condition, in spec order."""
    out = []
    for c in run.conditions:
        paper = published_row(c.params)
        ours = summarize(c.metrics())["trial_seconds"] if c.complete else None
        out.append(TimingRow(c, ours, paper.trial_seconds if paper else None, c.wall_seconds))
    return out


def timing_cells(r: TimingRow) -> list[str]:
    """Cells in :data:`TIMING_COLUMNS` order."""
    p = r.condition.params
    ours = f"{r.ours.mean:.3g} ± {r.ours.std:.2g}" if r.ours else "—"
    paper = f"{r.paper[0]:.3f} ± {r.paper[1]:.3f}" if r.paper else "—"
    ratio = f"{r.paper[0] / r.ours.mean:,.0f}×" if r.paper and r.ours and r.ours.mean > 0 else "—"
    wall = f"{r.wall_seconds:.2f}" if r.wall_seconds is not None else r.condition.status
    return [
        r.condition.label,
        f"{p.get('trials')} × {p.get('iterations')}",
        ours,
        paper,
        ratio,
        wall,
    ]


def timings_csv(rows: Sequence[TimingRow]) -> str:
    """``timings.csv``: seconds per trial (μ, σ), the paper's, and wall seconds."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        [
            "condition_id",
            "label",
            "status",
            "trial_seconds_mean",
            "trial_seconds_std",
            "paper_trial_seconds_mean",
            "paper_trial_seconds_std",
            "wall_seconds",
        ]
    )
    for r in rows:
        w.writerow(
            [
                r.condition.id,
                r.condition.label,
                r.condition.status,
                _num(r.ours.mean if r.ours else None),
                _num(r.ours.std if r.ours else None),
                _num(r.paper[0] if r.paper else None),
                _num(r.paper[1] if r.paper else None),
                _num(r.wall_seconds),
            ]
        )
    return buf.getvalue()


def timings_markdown(run: StoredRun, rows: Sequence[TimingRow]) -> str:
    """``timings.md``."""
    m = run.manifest.get("machine", {})
    r = run.manifest.get("run", {})
    return (
        "\n".join(
            [
                "# Timings",
                "",
                f"Backend {r.get('backend', '?')}, {r.get('workers', '?')} workers on "
                f"{m.get('cores', '?')} cores ({m.get('platform', '?')}). Ours: seconds per "
                "trial amortised over a vectorised batch (batch wall time / batch size); the "
                "paper's: seconds per trial of the original implementation. Wall: the whole "
                "condition, in the run that computed it.",
                "",
                markdown_table(TIMING_COLUMNS, [timing_cells(x) for x in rows]),
            ]
        )
        + "\n"
    )
