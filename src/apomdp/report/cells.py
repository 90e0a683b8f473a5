"""The main table's cell and column model: what each column of Table 1 shows for a row.

A :class:`Cell` holds a main text and a detail (one line in Markdown, two in HTML), a
:class:`Column` the heading and the function giving a row's cell. :func:`table1_columns` lists
every column in order; :func:`main_table` leaves out the columns blank in every row, and the
paper's columns for any spec but the paper's own (:func:`is_paper_run`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from apomdp.experiments.grid import reward_label
from apomdp.experiments.metrics import Summary
from apomdp.experiments.oracle import Interval
from apomdp.experiments.stored import StoredRun
from apomdp.report.oracle import GroupMember
from apomdp.report.table1 import SHORT, Diff, Table1Row, _outside, _paper_summary

#: The ``name`` of the paper's spec (``apomdp reproduce``): only its tables show the paper's
#: values and the differences.
PAPER_SPEC = "paper"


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
