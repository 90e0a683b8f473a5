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
from apomdp.formats.owned import RECORD, OwnedFolder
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

__all__ = ["REPORT_FILES", "ReportFiles", "build_report", "report_folder"]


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


#: The report's files always written, by their :class:`ReportFiles` field.
_PATHS = {
    "index_html": "index.html",
    "table1_md": "table1.md",
    "table1_csv": "table1.csv",
    "timings_md": "timings.md",
    "timings_csv": "timings.csv",
}
#: The learning-across-users table (written when the run has population priors).
LEARNING_CSV = "learning.csv"
#: The report's files in a results folder, besides ``figures/*.png``.
REPORT_FILES = (*_PATHS.values(), LEARNING_CSV)


def report_folder(
    root: str | os.PathLike[str], force: bool = False, field: str = "--out", claim: bool = True
) -> OwnedFolder:
    """The results folder ``root`` as the report writes it: refusing, before anything is
    written, to replace a report file apomdp did not write (:class:`OwnedFolder`; ``force``
    replaces it). A results folder from before the record (it has a ``manifest.json``) keeps
    its report files as apomdp's. ``claim``: keep the record now (:meth:`OwnedFolder.claim`,
    creating the folder); a caller that checks before other checks claims later.

    Raises
    ------
    ValidationError
        Naming ``field``.
    """
    base = Path(root)
    adopt: list[str] = []
    if (base / "manifest.json").is_file() and not (base / RECORD).exists():
        adopt = [*REPORT_FILES, *(f"figures/{p.name}" for p in (base / "figures").glob("*.png"))]
    folder = OwnedFolder(base, field, force, adopt)
    folder.check([base / name for name in REPORT_FILES])
    if claim:
        folder.claim()
    return folder


def build_report(
    root: str | os.PathLike[str], figures: bool = True, force: bool = False, field: str = "--out"
) -> ReportFiles:
    """Rebuild tables, figures and ``index.html`` of a results directory from stored data.

    Parameters
    ----------
    root
        The results directory (with ``manifest.json``).
    figures
        Draw the PNG figures (the slow part); without them ``index.html`` has tables only.
    force
        Replace report files that apomdp did not write (see :func:`report_folder`).
    field
        The option named when a file is in the way.

    Raises
    ------
    ValidationError
        If ``root`` is not a results directory or a listed file is missing; naming ``--out``,
        for a report file in the way that apomdp did not write.
    MissingExtraError
        If pyarrow or matplotlib is not installed.
    """
    base = Path(root)
    run = load_run(base)
    folder = report_folder(base, force, field)

    def _write_text(path: Path, text: str) -> None:
        folder.write(path, text.encode("utf-8"))

    groups = oracle_groups(run)
    population = population_groups(run, groups)
    rows = table1_rows(run, groups)
    times = timing_rows(run)
    paths = {field: base / name for field, name in _PATHS.items()}
    table_md = table1_markdown(run, rows, groups)
    if population:
        table_md += "\n" + learning_markdown(population) + "\n"
    _write_text(paths["table1_md"], table_md)
    learning_path = base / LEARNING_CSV
    if population:
        _write_text(learning_path, learning_csv(population))
    else:
        folder.remove(learning_path)
    _write_text(paths["table1_csv"], table1_csv(rows))
    _write_text(paths["timings_md"], timings_markdown(run, times))
    _write_text(paths["timings_csv"], timings_csv(times))
    figs = write_figures(run, base / "figures", groups, population, folder) if figures else []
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
