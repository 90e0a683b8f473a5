"""Table 1 of the paper from stored results: ours beside the published row, and the difference.

Only stored per-trial metrics are read; nothing is simulated or recomputed from the model.

``table1.csv`` / ``table1.md`` hold no timing-dependent cell, so a run with the same spec and
seed gives byte-identical files whatever the backend or the number of workers. Timings (ours
and the paper's seconds per trial, and each condition's wall time) go to ``timings.csv`` /
``timings.md``.

A row *matches* the paper when both ``|Δt_3| <= 3 SE_diff`` and ``|ΔH| <= 3 SE_diff``, where
``SE_diff = sqrt(σ_ours² / N_ours + σ_paper² / N_paper)`` for that metric (σ: standard
deviation over trials, N: trials; the paper ran 1000 trials per row). Otherwise the row says by
how much (in metric units and in standard errors) it differs. :func:`compare_with_paper` is that
comparison, for the report and for ``apomdp table1``.

The main table (:func:`table1_columns`) reads left to right: what the condition is, the verdict,
then ``t_3`` (and the top-value share beside it), ``H(T)``, ``R_c``, the true impact and mean
value. Columns empty for every row are left out, and the paper's values and the differences
appear only for the paper's own spec (:func:`is_paper_run`); any other spec's table is headed
"Results". ``table1.csv`` keeps every column whatever the spec (new columns are appended).

Against the oracle (specs with ``oracle = true``, see :mod:`apomdp.report.oracle`), every row
also carries ``t_3 / t_3(oracle)`` and the final regret with 95 % intervals (``—`` without an
oracle), and :func:`oracle_markdown` gives one compact table per oracle group, sorted by ``t_3``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

from apomdp.experiments.grid import display_label, reward_label
from apomdp.experiments.metrics import Summary, summarize
from apomdp.experiments.oracle import Interval
from apomdp.experiments.paper import PaperRow, paper_row
from apomdp.experiments.results import StoredCondition, StoredRun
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
#: The ``name`` of the paper's spec (``apomdp reproduce``): only its tables show the paper's
#: values and the differences.
PAPER_SPEC = "paper"

TOLERANCE_NOTE = (
    f"A row matches the paper when |Δt_3| ≤ {MATCH_SE:g}·SE_diff and |ΔH| ≤ {MATCH_SE:g}·SE_diff, "
    "with SE_diff = √(σ_ours²/N_ours + σ_paper²/N_paper) for that metric (σ: standard deviation "
    f"over trials, N: trials; N_paper = {PAPER_TRIALS}). Δ = ours − paper; (k SE) gives "
    "Δ/SE_diff."
)

TOP_VALUE_NOTE = (
    "Top-value %: share of iterations spent in states whose V(s) is at least the third-best "
    "value, ties included (t_3, the paper's metric, counts exactly three states, breaking ties "
    "by state index; the two differ only when states tie for the third-best value, e.g. in the "
    "scenario real, where nine states share the best value)."
)

MEAN_VALUE_NOTE = (
    "Mean value: the mean true V(s) per step (for a benchmark MDP, the true expected reward)."
)

ORACLE_NOTE = (
    "Against the oracle (the same users, seeds and V(s), planned on the true dynamics; only "
    "specs with oracle = true): t_3 / t_3(oracle) is mean t_3 over mean oracle t_3 on the "
    "paired trials (delta-method 95 % CI); regret is the oracle's cumulative true V minus the "
    "condition's after the last iteration, mean and 95 % CI (1.96·s/√N) over the paired trials. "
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


# ------------------------------------------------------------- Markdown
@dataclass(frozen=True)
class Cell:
    """One cell of a report table.

    Attributes
    ----------
    text
        The main text (in HTML, the first line).
    detail
        Secondary text, e.g. ``"± 0.397"`` or ``"(+1.8 SE)"`` (in HTML, a second, smaller line).
    blank
        Nothing to report (``—``, or no paper row): a column blank in every row is left out.
    flat
        The one-line form, when it is not ``"<text> <detail>"``.
    """

    text: str
    detail: str = ""
    blank: bool = False
    flat: str | None = None

    def __str__(self) -> str:
        if self.flat is not None:
            return self.flat
        return f"{self.text} {self.detail}" if self.detail else self.text


#: An empty cell.
BLANK = Cell("—", blank=True)


@dataclass(frozen=True)
class Column:
    """One column of the main table.

    Attributes
    ----------
    key
        Stable name (tests, CSS).
    heading
        The one-line heading (Markdown).
    cell
        The cell of a row.
    group, sub
        In HTML, columns sharing a ``group`` sit under one spanning heading, each headed by its
        ``sub`` (no group: ``heading`` spans both heading rows).
    left
        Left-aligned (text columns).
    paper
        One of the paper's columns (its values or the differences).
    wrap
        Long text that may wrap onto more lines (in HTML).
    """

    key: str
    heading: str
    cell: Callable[[Table1Row], Cell]
    group: str = ""
    sub: str = ""
    left: bool = False
    paper: bool = False
    wrap: bool = False


def _pm_cell(s: Summary | None, suffix: str = "") -> Cell:
    if s is None:
        return BLANK
    return Cell(f"{s.mean:.3f}{suffix}", f"± {s.std:.3f}")


def _pm(s: Summary | None, suffix: str = "") -> str:
    return str(_pm_cell(s, suffix))


def _ours(metric: str, suffix: str = "") -> Callable[[Table1Row], Cell]:
    def cell(r: Table1Row) -> Cell:
        return _pm_cell(r.ours.get(metric) if r.ours is not None else None, suffix)

    return cell


def _paper_value(metric: str, suffix: str = "") -> Callable[[Table1Row], Cell]:
    def cell(r: Table1Row) -> Cell:
        return BLANK if r.paper is None else _pm_cell(_paper_summary(r.paper, metric), suffix)

    return cell


def diff_cell(d: Diff | None) -> Cell:
    """``"+0.546 (+0.2 SE)"``: ours − paper and its size in standard errors of the difference."""
    return BLANK if d is None else Cell(f"{d.delta:+.3f}", f"({d.z:+.1f} SE)")


def _delta(metric: str) -> Callable[[Table1Row], Cell]:
    return lambda r: diff_cell(r.diffs.get(metric))


def _t_c(p: dict[str, object]) -> str:
    t = p.get("replan_every")
    return "never" if t == 0 else str(t)


def _t_v(p: dict[str, object]) -> Cell:
    t = p.get("value_period", 0)
    return BLANK if t == 0 else Cell(str(t))


def _accuracy(p: dict[str, object]) -> Cell:
    acc = float(str(p.get("observation_accuracy", 1.0)))
    return BLANK if acc == 1.0 else Cell(f"{acc:g}")


def _users(p: dict[str, object]) -> Cell:
    users = str(p.get("users", "deterministic"))
    return BLANK if users in ("deterministic", "scenario dynamics") else Cell(users)


def _population_prior(p: dict[str, object]) -> Cell:
    """``"mixture (wave 50)"`` for a population prior, blank for the flat prior."""
    pop = p.get("population_prior")
    if not isinstance(pop, dict):
        return BLANK
    return Cell(str(pop.get("kind")), f"(wave {pop.get('wave')})")


#: The paper's entropy weight per reward, as the labels compare it.
_DEFAULT_BETA = {"svr": 0.0, "isvr": 1.0, "msvr": 1.0}


def _other(p: dict[str, object]) -> Cell:
    """Settings no other column shows (learning, beta, gamma, prior), as in the label."""
    parts = []
    learning = p.get("learning")
    if isinstance(learning, dict):
        parts += [k if v is True else f"{k}={v}" for k, v in learning.items()]
    beta = _DEFAULT_BETA.get(str(p.get("reward")))
    weight = p.get("info_weight")
    if beta is not None and isinstance(weight, int | float) and weight != beta:
        parts.append(f"beta={weight:g}")
    discount = p.get("discount", 0.95)
    if isinstance(discount, int | float) and discount != 0.95:
        parts.append(f"gamma={discount:g}")
    prior = p.get("prior", 1e-3)
    if isinstance(prior, int | float) and prior != 1e-3:
        parts.append(f"prior={prior:g}")
    return Cell(" ".join(parts)) if parts else BLANK


def verdict_cell(r: Table1Row) -> Cell:
    """``matches``, ``differs`` with the size of the metrics outside the tolerance (``t_3 +3.8
    SE``), or the row's status.

    Its one-line form is :attr:`Table1Row.verdict`; ``no paper row`` is blank.
    """
    if r.diffs:
        bad = _outside(r.diffs)
        if not bad:
            return Cell("matches")
        sizes = ", ".join(f"{SHORT[m]} {r.diffs[m].z:+.1f} SE" for m in bad)
        return Cell("differs", sizes, flat=r.verdict)
    if r.ours is not None:
        return Cell(r.verdict, blank=True)  # "no paper row"
    return Cell(r.verdict)  # not run: unavailable, skipped, pending or missing


def interval_text(iv: Interval, suffix: str = "") -> str:
    """``"0.873 [0.701, 1.045]"`` (``"—"`` for an undefined mean, no brackets without a CI)."""
    if not math.isfinite(iv.mean):
        return "—"
    if not (math.isfinite(iv.low) and math.isfinite(iv.high)):
        return f"{iv.mean:.3f}{suffix}"
    return f"{iv.mean:.3f}{suffix} [{iv.low:.3f}, {iv.high:.3f}]"


def percent_interval(iv: Interval) -> Interval:
    """A percentage's interval clipped to 0..100 % (its mean can be neither below nor above)."""
    low = max(iv.low, 0.0) if math.isfinite(iv.low) else iv.low
    high = min(iv.high, 100.0) if math.isfinite(iv.high) else iv.high
    return replace(iv, low=low, high=high)


def _ratio_text(v: GroupMember | None) -> str:
    if v is None:
        return "—"
    return "1 (oracle)" if v.reference else interval_text(v.comparison.top3_ratio)


def _regret_text(v: GroupMember | None) -> str:
    if v is None:
        return "—"
    return "0 (oracle)" if v.reference else interval_text(v.comparison.regret)


def _interval_cell(text: str) -> Cell:
    """``"0.873 [0.701, 1.045]"`` as the mean over its bracketed interval."""
    if text == "—":
        return BLANK
    mean, _, rest = text.partition(" [")
    return Cell(mean, f"[{rest}" if rest else "")


def table1_columns(paper: bool) -> list[Column]:
    """Every column of the main table, in order (before blank ones are left out).

    Parameters
    ----------
    paper
        The paper's own spec: ours beside the paper's values and the differences.
    """
    ours = " (ours)" if paper else ""

    def grouped(group: str) -> str:
        return group if paper else ""

    def param(text: Callable[[dict[str, object]], str]) -> Callable[[Table1Row], Cell]:
        return lambda r: Cell(text(r.condition.params))

    t3, h, rc = "t_3 %", "Final H(T) (bits)", "Final R_c"
    return [
        Column("scenario", "Scenario", param(lambda p: str(p.get("scenario", ""))),
               left=True),
        Column("solver", "Solver", param(lambda p: str(p.get("solver", "")).upper()),
               left=True),
        Column("reward", "Reward", param(reward_label), left=True),
        Column("users", "Users", lambda r: _users(r.condition.params), left=True, wrap=True),
        Column("prior", "Population prior", lambda r: _population_prior(r.condition.params),
               left=True),
        Column("iterations", "iterations",
               param(lambda p: str(p.get("iterations", "")))),
        Column("t_c", "t_c", param(_t_c)),
        Column("t_v", "t_V(s)", lambda r: _t_v(r.condition.params)),
        Column("accuracy", "obs. acc.", lambda r: _accuracy(r.condition.params)),
        Column("other", "Other", lambda r: _other(r.condition.params), left=True, wrap=True),
        Column("trials", "trials", param(lambda p: str(p.get("trials", "")))),
        Column("verdict", "vs paper", verdict_cell, left=True),
        Column("t3", f"t_3 %{ours}", _ours("top3_percent", "%"), grouped(t3), "ours"),
        Column("t3_paper", "t_3 % (paper)", _paper_value("top3_percent", "%"), t3, "paper",
               paper=True),
        Column("t3_diff", "Δt_3 (pp)", _delta("top3_percent"), t3, "Δ", paper=True),
        Column("top_value", "Top-value %", _ours("top_value_percent", "%")),
        Column("h", f"Final H(T){ours}", _ours("final_entropy"), grouped(h), "ours"),
        Column("h_paper", "H(T) (paper)", _paper_value("final_entropy"), h, "paper",
               paper=True),
        Column("h_diff", "ΔH", _delta("final_entropy"), h, "Δ", paper=True),
        Column("rc", f"Final R_c{ours}", _ours("cumulative_reward"), grouped(rc), "ours"),
        Column("rc_paper", "R_c (paper)", _paper_value("cumulative_reward"), rc, "paper",
               paper=True),
        Column("rc_diff", "ΔR_c", _delta("cumulative_reward"), rc, "Δ", paper=True),
        Column("impact", "True impact", _ours("true_impact")),
        Column("value", "Mean value", _ours("mean_value")),
        Column("ratio", "t_3 / t_3(oracle) [95% CI]",
               lambda r: _interval_cell(_ratio_text(r.versus))),
        Column("regret", "Regret [95% CI]", lambda r: _interval_cell(_regret_text(r.versus))),
    ]  # fmt: skip


def is_paper_run(run: StoredRun) -> bool:
    """True for the paper's own spec (``apomdp reproduce``, or a spec named ``paper``)."""
    return bool(run.manifest.get("spec", {}).get("name") == PAPER_SPEC)


def main_table(run: StoredRun, rows: Sequence[Table1Row]) -> tuple[list[Column], list[list[Cell]]]:
    """The main table's columns and cells: blank columns left out, the paper's columns only for
    the paper's own spec.

    Parameters
    ----------
    run
        The stored run.
    rows
        Its :func:`table1_rows`.
    """
    paper = is_paper_run(run)
    columns = [c for c in table1_columns(paper) if paper or not c.paper]
    cells = [[c.cell(r) for c in columns] for r in rows]
    keep = [k for k in range(len(columns)) if not all(row[k].blank for row in cells)]
    return [columns[k] for k in keep], [[row[k] for k in keep] for row in cells]


def table_heading(run: StoredRun) -> str:
    """``"Table 1: ours beside the paper's"`` for the paper's spec, else ``"Results"``."""
    return "Table 1: ours beside the paper's" if is_paper_run(run) else "Results"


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


def table_notes(run: StoredRun, columns: Sequence[Column]) -> list[str]:
    """The notes under the main table: what its columns mean and which were left out."""
    keys = {c.key for c in columns}
    notes = []
    if "verdict" in keys:
        notes.append(TOLERANCE_NOTE)
        notes.append(
            "“vs paper” compares the rows with a published counterpart (the reduced scenario, "
            "100 iterations, the paper's users, t_V(s) and rewards); other rows say “no paper "
            "row”; conditions whose solver is not available, or that were not selected, were not "
            "run and say why."
            + ("" if is_paper_run(run) else " The paper's values are in table1.csv.")
        )
    notes.append(TOP_VALUE_NOTE)
    notes.append(MEAN_VALUE_NOTE)
    if keys & {"ratio", "regret"}:
        notes.append(ORACLE_NOTE)
    gone = [
        f"{name} ({why})"
        for key, name, why in (
            ("users", "Users", "all the paper's deterministic users"),
            ("t_v", "t_V(s)", "V(s) never redrawn"),
            ("accuracy", "obs. acc.", "all fully observed"),
        )
        if key not in keys
    ]
    if gone:
        notes.append("Columns left out, the same for every row: " + "; ".join(gone) + ".")
    if "prior" in keys:
        notes.append(
            "Population prior: users arrive in waves of that many, each wave's learners "
            "starting from a prior fit from the earlier users (pooled: one Dirichlet per (s, a); "
            "mixture: user types); — : the paper's flat prior. See Learning across users."
        )
    if keys & {"users", "t_v", "accuracy"}:
        notes.append(
            "— in Users, t_V(s) or obs. acc.: the paper's setting (deterministic users, V(s) "
            "never redrawn, full observability)."
        )
    return notes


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
    columns, cells = main_table(run, rows)
    heading = table_heading(run).replace(": ", " — ", 1)
    parts = [
        f"# {heading}",
        "",
        summary_line(run),
        "μ ± σ over trials; `t_3` in percent, `H(T)` in bits. Seconds per trial are in "
        "`timings.md` (kept apart so that this table is byte-identical for the same seed on any "
        "backend and worker count).",
        "",
        markdown_table([c.heading for c in columns], [[str(x) for x in row] for row in cells]),
    ]
    for note in table_notes(run, columns):  # one paragraph each
        parts += ["", note]
    if groups:
        parts += ["", oracle_markdown(groups)]
    return "\n".join(parts) + "\n"


# ------------------------------------------------------- against the oracle
ORACLE_COLUMNS: tuple[str, ...] = (
    "Strategy",
    "trials",
    "t_3 % [95% CI]",
    "Top-value % [95% CI]",
    "t_3 / t_3(oracle) [95% CI]",
    "Regret [95% CI]",
    "Mean true V",
)

ORACLE_TABLE_NOTE = (
    "Sorted by t_3 (best first). t_3 and top-value %: mean over the strategy's trials with a "
    "95 % CI (1.96·s/√N, clipped to 0..100 %); the ratio and the regret pair each trial with "
    "the oracle's trial on the same user; mean true V: μ ± σ over trials."
)


def oracle_cells(m: GroupMember) -> list[str]:
    """The cells of one member in :data:`ORACLE_COLUMNS` order."""
    top_value = "—" if m.top_value is None else interval_text(percent_interval(m.top_value), "%")
    return [
        m.name + (" (reference)" if m.reference else ""),
        str(m.top3.n),
        interval_text(percent_interval(m.top3), "%"),
        top_value,
        _ratio_text(m),
        _regret_text(m),
        _pm(m.mean_value),
    ]


def group_heading(g: OracleGroup) -> str:
    """``"<what the members share> — oracle <id>"``."""
    return f"{display_label(g.title)} — oracle {g.oracle.id}"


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
    "trials × iterations",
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
    ours = "—"
    if r.ours:  # every trial of a batch gets the same share: a spread below 1e-9 is rounding
        spread = r.ours.std if r.ours.std > 1e-9 * abs(r.ours.mean) else 0.0
        ours = f"{r.ours.mean:.3g} ± {spread:.2g}"
    paper = f"{r.paper[0]:.3f} ± {r.paper[1]:.3f}" if r.paper else "—"
    ratio = f"{r.paper[0] / r.ours.mean:,.0f}×" if r.paper and r.ours and r.ours.mean > 0 else "—"
    wall = f"{r.wall_seconds:.2f}" if r.wall_seconds is not None else r.condition.status
    return [
        display_label(r.condition.label),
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
