"""``table1.md``: the main table, its notes and the tables against the oracle, in Markdown.

:func:`table1_markdown` writes the heading, the summary line, the main table
(:func:`~apomdp.report.cells.main_table`), the notes saying what its columns mean
(:func:`table_notes`) and, for specs with ``oracle = true``, :func:`oracle_markdown`: one compact
table per oracle group, sorted by ``t_3``. :func:`markdown_table` is the plain table the other
reports use too.
"""

from __future__ import annotations

from collections.abc import Sequence

from apomdp.experiments.grid import display_label
from apomdp.experiments.stored import StoredRun
from apomdp.report.cells import (
    Column,
    _pm,
    _ratio_text,
    _regret_text,
    interval_text,
    is_paper_run,
    main_table,
    percent_interval,
)
from apomdp.report.oracle import GroupMember, OracleGroup
from apomdp.report.table1 import TOLERANCE_NOTE, Table1Row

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
