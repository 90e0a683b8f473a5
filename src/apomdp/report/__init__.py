"""Reports from stored results: Table 1 (Markdown + CSV), timings, PNG figures, one HTML page.

The report reads a results directory written by :class:`apomdp.experiments.results.ResultStore`
and never simulates or recomputes a model quantity. :func:`build_report` writes, into the
results directory:

- ``table1.md``, ``table1.csv`` — one row per condition beside the paper's (no timing cells:
  byte-identical for the same seed on any backend or worker count);
- ``timings.md``, ``timings.csv`` — seconds per trial and wall time;
- ``figures/*.png`` — per condition, comparisons and regret curves against the oracle (see
  :mod:`apomdp.report.figures`);
- ``index.html`` — everything on one self-contained page;
- ``learning.csv`` — for runs with a population prior, ``t_3`` and ``t_3 / t_3(oracle)`` per
  wave of users and prior kind (see :mod:`apomdp.report.population`; ``table1.md`` and
  ``index.html`` get a section "Learning across users" with a by-wave table and a figure per
  group).

For specs with ``oracle = true``, the tables carry ``t_3 / t_3(oracle)`` and the regret of
every condition with an oracle, ``table1.md`` and ``index.html`` one compact table per oracle
group, and the figures one regret plot per group (see :mod:`apomdp.report.oracle`).

Needs the optional extra ``apomdp[report]`` (matplotlib, pyarrow).
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import os
from dataclasses import dataclass
from pathlib import Path

from apomdp.experiments.stored import StoredRun, load_run
from apomdp.formats.files import replace_atomically
from apomdp.report.figures import FigureFile, write_figures
from apomdp.report.html import render_index
from apomdp.report.oracle import OracleGroup, oracle_groups
from apomdp.report.population import (
    PopulationGroup,
    learning_csv,
    learning_markdown,
    population_groups,
)
from apomdp.report.tables import (
    Table1Row,
    TimingRow,
    table1_csv,
    table1_markdown,
    table1_rows,
    timing_rows,
    timings_csv,
    timings_markdown,
)

__all__ = ["ReportFiles", "build_report"]


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`build_report` wrote (and the rows it used)."""

    run: StoredRun
    table1_md: Path
    table1_csv: Path
    timings_md: Path
    timings_csv: Path
    index_html: Path
    figures: tuple[FigureFile, ...]
    rows: tuple[Table1Row, ...]
    timings: tuple[TimingRow, ...]
    groups: tuple[OracleGroup, ...] = ()
    population: tuple[PopulationGroup, ...] = ()
    learning_csv: Path | None = None


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    replace_atomically(path, text.encode("utf-8"))


def build_report(root: str | os.PathLike[str], figures: bool = True) -> ReportFiles:
    """Rebuild tables, figures and ``index.html`` of a results directory from stored data.

    Parameters
    ----------
    root
        The results directory (with ``manifest.json``).
    figures
        Draw the PNG figures (the slow part); without them ``index.html`` has tables only.

    Raises
    ------
    ValidationError
        If ``root`` is not a results directory or a listed file is missing.
    MissingExtraError
        If pyarrow or matplotlib is not installed.
    """
    base = Path(root)
    run = load_run(base)
    groups = oracle_groups(run)
    population = population_groups(run, groups)
    rows = table1_rows(run, groups)
    times = timing_rows(run)
    paths = {
        "table1_md": base / "table1.md",
        "table1_csv": base / "table1.csv",
        "timings_md": base / "timings.md",
        "timings_csv": base / "timings.csv",
        "index_html": base / "index.html",
    }
    table_md = table1_markdown(run, rows, groups)
    if population:
        table_md += "\n" + learning_markdown(population) + "\n"
    _write_text(paths["table1_md"], table_md)
    learning_path = base / "learning.csv"
    if population:
        _write_text(learning_path, learning_csv(population))
    else:
        learning_path.unlink(missing_ok=True)
    _write_text(paths["table1_csv"], table1_csv(rows))
    _write_text(paths["timings_md"], timings_markdown(run, times))
    _write_text(paths["timings_csv"], timings_csv(times))
    figs = write_figures(run, base / "figures", groups, population) if figures else []
    report_versions: dict[str, str] = {}
    for dist in ("matplotlib", "pyarrow"):
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            report_versions[dist] = importlib.metadata.version(dist)
    _write_text(
        paths["index_html"],
        render_index(run, rows, times, figs, report_versions, groups, population),
    )
    return ReportFiles(
        run,
        figures=tuple(figs),
        rows=tuple(rows),
        timings=tuple(times),
        groups=tuple(groups),
        population=tuple(population),
        learning_csv=learning_path if population else None,
        **paths,
    )
