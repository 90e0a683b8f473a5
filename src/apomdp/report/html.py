"""``index.html``: the whole evaluation on one self-contained page.

Tables, figures (embedded as base64 ``data:`` URIs), the spec, the seed, package versions and
the machine — no external assets, so the file can be mailed or archived on its own.
"""

from __future__ import annotations

import base64
import html
import time
from collections.abc import Sequence
from typing import Any

from apomdp.experiments.grid import display_label
from apomdp.experiments.stored import StoredRun
from apomdp.report.figures import FigureFile
from apomdp.report.oracle import OracleGroup
from apomdp.report.population import (
    LEARNING_NOTE,
    PopulationGroup,
    wave_columns,
    wave_table,
)
from apomdp.report.population import group_heading as population_heading
from apomdp.report.tables import (
    ORACLE_COLUMNS,
    ORACLE_TABLE_NOTE,
    TIMING_COLUMNS,
    Cell,
    Column,
    Table1Row,
    TimingRow,
    group_heading,
    is_paper_run,
    main_table,
    oracle_cells,
    summary_line,
    table_heading,
    table_notes,
    timing_cells,
)

_CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 2rem auto;
       max-width: 1400px; padding: 0 1rem; color: #1b1b1b; line-height: 1.45; }
h1 { font-size: 1.6rem; } h2 { margin-top: 2.2rem; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; font-size: 0.82rem; margin: 0.8rem 0; }
th, td { border: 1px solid #d6d6d6; padding: 0.25rem 0.45rem; text-align: right;
         white-space: nowrap; }
th { background: #f2f4f8; } td.l, th.l { text-align: left; }
table.main { font-size: 0.78rem; line-height: 1.25; }
table.main th, table.main td { padding: 0.2rem 0.26rem; }
table.main th { white-space: normal; text-align: center; }
table.main td.verdict { white-space: normal; min-width: 4.5rem; max-width: 9.5rem; }
table.main td.wrap { white-space: normal; min-width: 6rem; max-width: 12rem; }
table.main td.blank { color: #777; }
td .d { display: block; color: #5a5a5a; font-size: 0.92em; }
tr.match td.verdict { background: #e3f6e5; } tr.differ td.verdict { background: #fde8e8; }
tr.unavailable td { color: #777; background: #fafafa; }
.wide { overflow-x: auto; }
figure { display: inline-block; margin: 0.6rem; vertical-align: top;
         max-width: min(640px, calc(50% - 1.4rem)); }
figure.full { max-width: min(1000px, calc(100% - 1.4rem)); }
@media (max-width: 900px) { figure { max-width: calc(100% - 1.4rem); } }
figure img { max-width: 100%; box-sizing: border-box; border: 1px solid #e4e4e4; }
figcaption { font-size: 0.82rem; color: #444; }
pre { background: #f6f8fa; padding: 0.8rem; overflow-x: auto; font-size: 0.8rem; }
.note { font-size: 0.88rem; color: #333; max-width: 1000px; }
dl { display: grid; grid-template-columns: max-content auto; gap: 0.2rem 1rem; }
dt { font-weight: 600; }
"""


def _e(x: object) -> str:
    return html.escape(str(x), quote=True)


def _table(
    header: Sequence[str],
    rows: Sequence[Sequence[str]],
    classes: Sequence[str] | None = None,
    left: int = 0,
) -> str:
    out = ["<table><thead><tr>"]
    out += [f'<th class="{"l" if i < left else ""}">{_e(h)}</th>' for i, h in enumerate(header)]
    out.append("</tr></thead><tbody>")
    for k, row in enumerate(rows):
        cls = classes[k] if classes else ""
        out.append(f'<tr class="{cls}">')
        for i, cell in enumerate(row):
            c = "l" if i < left else ""
            out.append(f'<td class="{c}">{_e(cell)}</td>')
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _row_class(r: Table1Row) -> str:
    if r.condition.status.startswith(("unavailable", "skipped")):
        return "unavailable"
    if r.matches is True:
        return "match"
    if r.matches is False:
        return "differ"
    return ""


def _cell_html(cell: Cell) -> str:
    if not cell.detail:
        return _e(cell.text)
    return f'{_e(cell.text)}<span class="d">{_e(cell.detail)}</span>'


def _main_table(
    columns: Sequence[Column], cells: Sequence[Sequence[Cell]], classes: Sequence[str]
) -> str:
    """The main table: grouped columns under one spanning heading, details on a second line."""
    grouped = any(c.group for c in columns)
    top: list[str] = []
    sub: list[str] = []
    k = 0
    while k < len(columns):
        c = columns[k]
        align = ' class="l"' if c.left else ""
        if not c.group:
            span = ' rowspan="2"' if grouped else ""
            top.append(f"<th{span}{align}>{_e(c.heading)}</th>")
            k += 1
            continue
        n = 1
        while k + n < len(columns) and columns[k + n].group == c.group:
            n += 1
        top.append(f'<th colspan="{n}">{_e(c.group)}</th>')
        sub += [f"<th>{_e(x.sub)}</th>" for x in columns[k : k + n]]
        k += n
    out = ['<div class="wide"><table class="main"><thead>', "<tr>", *top, "</tr>"]
    if grouped:
        out += ["<tr>", *sub, "</tr>"]
    out.append("</thead><tbody>")
    for row, cls in zip(cells, classes, strict=True):
        out.append(f'<tr class="{cls}">')
        for c, cell in zip(columns, row, strict=True):
            names = [
                *(["l"] if c.left else []),
                *(["verdict"] if c.key == "verdict" else []),
                *(["wrap"] if c.wrap else []),
                *(["blank"] if cell.blank else []),
            ]
            attr = f' class="{" ".join(names)}"' if names else ""
            out.append(f"<td{attr}>{_cell_html(cell)}</td>")
        out.append("</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def _figure(f: FigureFile) -> str:
    """The figure, embedded; one wider than the usual 750 px (a legend beside its panels) gets
    a row of its own so that its text stays readable."""
    png = f.path.read_bytes()
    data = base64.b64encode(png).decode("ascii")
    width = int.from_bytes(png[16:20], "big") if png[12:16] == b"IHDR" else 0
    cls = ' class="full"' if width > 800 else ""
    return (
        f'<figure{cls}><img alt="{_e(f.title)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{_e(f.caption)}</figcaption></figure>"
    )


def _dl(items: dict[str, Any]) -> str:
    return "<dl>" + "".join(f"<dt>{_e(k)}</dt><dd>{_e(v)}</dd>" for k, v in items.items()) + "</dl>"


def render_index(
    run: StoredRun,
    table_rows: Sequence[Table1Row],
    timings: Sequence[TimingRow],
    figures: Sequence[FigureFile],
    report_versions: dict[str, str] | None = None,
    groups: Sequence[OracleGroup] = (),
    population: Sequence[PopulationGroup] = (),
) -> str:
    """The HTML page (a string) for a run, its tables and its written figures.

    Parameters
    ----------
    run
        The stored run.
    table_rows, timings
        Its Table 1 and timing rows.
    figures
        The written figures (embedded as ``data:`` URIs).
    report_versions
        Versions of the report's own dependencies (shown when they differ from the run's).
    groups
        The run's oracle groups: a section with one table and regret figure each.
    population
        The run's population-prior groups: a section "Learning across users" with one
        by-wave table and learning figure each.
    """
    by_grid: dict[str, list[FigureFile]] = {}
    labels = {c.id: c for c in run.conditions}
    for f in figures:
        if f.kind == "condition":
            by_grid.setdefault(labels[f.ids[0]].grid or "conditions", []).append(f)
    compare = [f for f in figures if f.kind.startswith("compare")]
    regret = {f.ids[0]: f for f in figures if f.kind == "regret"}
    learning = {f.ids: f for f in figures if f.kind == "learning"}
    parts = _head_and_main_table(run, table_rows)
    if groups:
        parts += _oracle_section(groups, regret)
    if population:
        parts += _learning_section(population, learning)
    parts += [
        "<h2>Timings</h2>",
        '<p class="note">Ours: seconds per trial amortised over a vectorised batch; the '
        "paper's: seconds per trial of the original implementation.</p>",
        _table(TIMING_COLUMNS, [timing_cells(t) for t in timings], left=1),
    ]
    for grid, figs in by_grid.items():
        parts.append(f"<h2>Figures: {_e(grid)}</h2>")
        parts += [_figure(f) for f in figs]
    if compare:
        parts.append("<h2>Comparisons</h2>")
        parts += [_figure(f) for f in compare]
    parts += _run_section(run, report_versions)
    return "\n".join(parts) + "\n"


def _head_and_main_table(run: StoredRun, table_rows: Sequence[Table1Row]) -> list[str]:
    """The page's head, title, description and summary line, the main table and its notes."""
    m = run.manifest
    spec = m.get("spec", {})
    title = f"apomdp — {spec.get('name', 'results')}"
    columns, cells = main_table(run, table_rows)
    return [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
        f'<p class="note">{_e(spec.get("description", ""))}</p>',
        f'<p class="note">{_e(summary_line(run).replace("`", ""))}</p>',
        f"<h2>{_e(table_heading(run))}</h2>",
        '<p class="note">μ ± σ over trials (σ on the second line); t_3 and top-value in percent, '
        "H(T) in bits"
        + (
            "; Δ = ours − paper, with its size in standard errors of the difference."
            if is_paper_run(run)
            else "."
        )
        + "</p>",
        _main_table(columns, cells, [_row_class(r) for r in table_rows]),
        *(f'<p class="note">{_e(note)}</p>' for note in table_notes(run, columns)),
    ]


def _oracle_section(groups: Sequence[OracleGroup], regret: dict[str, FigureFile]) -> list[str]:
    """The section "Against the oracle": a table per group, and its regret figure (by oracle id)."""
    parts = ["<h2>Against the oracle</h2>", f'<p class="note">{_e(ORACLE_TABLE_NOTE)}</p>']
    for g in groups:
        parts += [
            f"<h3>{_e(group_heading(g))}</h3>",
            _table(ORACLE_COLUMNS, [oracle_cells(m) for m in g.ranked()], left=1),
        ]
        if g.oracle.id in regret:
            parts.append(_figure(regret[g.oracle.id]))
    return parts


def _learning_section(
    population: Sequence[PopulationGroup], learning: dict[tuple[str, ...], FigureFile]
) -> list[str]:
    """The section "Learning across users": one by-wave table per group, and its learning figure
    (by the group's ids)."""
    parts = ["<h2>Learning across users</h2>", f'<p class="note">{_e(LEARNING_NOTE)}</p>']
    for pg in population:
        parts += [
            f"<h3>{_e(population_heading(pg))}</h3>",
            '<div class="wide">',
            _table(wave_columns(pg), wave_table(pg), left=2),
            "</div>",
        ]
        if pg.ids in learning:
            parts.append(_figure(learning[pg.ids]))
    return parts


def _run_section(run: StoredRun, report_versions: dict[str, str] | None) -> list[str]:
    """The section "Run" (the spec, seed, backend and times, the versions, the machine, the
    conditions and the spec's text), then the page's end."""
    m = run.manifest
    spec = m.get("spec", {})
    runinfo = m.get("run", {})
    versions = dict(m.get("versions", {}))
    for k, v in (report_versions or {}).items():
        if versions.get(k) != v:
            versions[f"{k} (report)"] = v
    machine = m.get("machine", {})
    return [
        "<h2>Run</h2>",
        _dl(
            {
                "spec": f"{spec.get('name', '?')} ({spec.get('source', '?')})",
                "seed": spec.get("seed", "?"),
                "backend": runinfo.get("backend", "?"),
                "workers": runinfo.get("workers", "?"),
                "started": runinfo.get("started", "?"),
                "last update": runinfo.get("updated", "?"),
                "complete": runinfo.get("complete", "?"),
                "report generated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            }
        ),
        "<h3>Versions</h3>",
        _dl(versions),
        "<h3>Machine</h3>",
        _dl(machine),
        "<h3>Conditions</h3>",
        _table(
            ("id", "grid", "label", "status"),
            [(c.id, c.grid, display_label(c.label), c.status) for c in run.conditions],
            left=4,
        ),
        "<h3>Spec</h3>",
        f"<pre>{_e(spec.get('text', ''))}</pre>",
        "</body></html>",
    ]
