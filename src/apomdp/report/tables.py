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

The parts, by job: :mod:`apomdp.report.table1` (the rows, the comparison with the paper and
``table1.csv``), :mod:`apomdp.report.cells` (the main table's cells and columns),
:mod:`apomdp.report.markdown` (``table1.md`` and the tables against the oracle) and
:mod:`apomdp.report.timings` (``timings.csv`` / ``timings.md``). Their names are importable from
here too.
"""

from __future__ import annotations

from apomdp.report.cells import (
    BLANK,
    PAPER_SPEC,
    Cell,
    Column,
    diff_cell,
    interval_text,
    is_paper_run,
    main_table,
    percent_interval,
    table1_columns,
    verdict_cell,
)
from apomdp.report.markdown import (
    MEAN_VALUE_NOTE,
    ORACLE_COLUMNS,
    ORACLE_NOTE,
    ORACLE_TABLE_NOTE,
    TOP_VALUE_NOTE,
    group_heading,
    markdown_table,
    oracle_cells,
    oracle_markdown,
    summary_line,
    table1_markdown,
    table_heading,
    table_notes,
)
from apomdp.report.table1 import (
    ADDED,
    COMPARED,
    CSV_HEADER,
    MATCH_ON,
    MATCH_SE,
    OURS,
    PAPER_TRIALS,
    SHORT,
    TOLERANCE_NOTE,
    UNIT,
    Diff,
    Table1Row,
    compare_with_paper,
    published_row,
    table1_csv,
    table1_rows,
)
from apomdp.report.table1 import _verdict as _verdict
from apomdp.report.timings import (
    TIMING_COLUMNS,
    TimingRow,
    timing_cells,
    timing_rows,
    timings_csv,
    timings_markdown,
)

__all__ = [
    "ADDED",
    "BLANK",
    "COMPARED",
    "CSV_HEADER",
    "MATCH_ON",
    "MATCH_SE",
    "MEAN_VALUE_NOTE",
    "ORACLE_COLUMNS",
    "ORACLE_NOTE",
    "ORACLE_TABLE_NOTE",
    "OURS",
    "PAPER_SPEC",
    "PAPER_TRIALS",
    "SHORT",
    "TIMING_COLUMNS",
    "TOLERANCE_NOTE",
    "TOP_VALUE_NOTE",
    "UNIT",
    "Cell",
    "Column",
    "Diff",
    "Table1Row",
    "TimingRow",
    "compare_with_paper",
    "diff_cell",
    "group_heading",
    "interval_text",
    "is_paper_run",
    "main_table",
    "markdown_table",
    "oracle_cells",
    "oracle_markdown",
    "percent_interval",
    "published_row",
    "summary_line",
    "table1_columns",
    "table1_csv",
    "table1_markdown",
    "table1_rows",
    "table_heading",
    "table_notes",
    "timing_cells",
    "timing_rows",
    "timings_csv",
    "timings_markdown",
    "verdict_cell",
]
