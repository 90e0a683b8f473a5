"""Timings from stored results: ``timings.csv`` and ``timings.md``, kept apart from Table 1.

Ours are seconds per trial amortised over a vectorised batch, the paper's the seconds per trial
of the original implementation, and the wall time each condition's whole run took; these differ
from run to run, so ``table1.csv`` / ``table1.md`` hold none of them and stay byte-identical.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass

from apomdp.experiments.grid import display_label
from apomdp.experiments.metrics import Summary, summarize
from apomdp.experiments.stored import StoredCondition, StoredRun
from apomdp.report.markdown import markdown_table
from apomdp.report.table1 import _num, published_row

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
