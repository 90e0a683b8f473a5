"""Figures in the paper's style (Figs. 3-7), drawn from stored results only.

Per condition, one PNG with three panels, as in the paper:

(a) cumulative model reward over iterations: mean (dark blue) and ``μ ± 2σ`` over trials (cyan);
(b) mean transition entropy ``H(T)`` over iterations: mean and the 10th-90th percentile band
    over trials (entropy is bounded, ``0 <= H <= log2 S``, and skewed near 0, where a
    ``μ ± 2σ`` band would cross the bound; a percentile band never leaves the data's range);
(c) average number of iterations spent in each state, by the state's value rank
    (1 = most valuable); the legend gives ``t_3`` and the top-value share.

Comparison PNGs put conditions that differ in one factor on the same axes (the reward, ``t_c``
or the solver), one colour per condition from a colour-blind-safe palette (Okabe-Ito), with the
same bands drawn as light fills edged by thin lines; every panel has a legend.

Regret PNGs (specs with ``oracle = true``): one per oracle group
(:mod:`apomdp.report.oracle`), one line per strategy, the mean cumulative regret over
iterations with its 95 % band over trials, and the oracle's zero line.

Learning-across-users PNGs (conditions with a population prior, :mod:`apomdp.report.population`):
one per group of conditions differing only in their prior, per wave of users (x: the wave's mid
user index) the mean ``t_3 / t_3(oracle)`` over its users with a delta-method 95 % band, one
line per prior kind (``none``, the paper's flat prior, in black), and below it ``t_3`` itself
beside the oracle's; without an oracle, ``t_3`` per wave alone.

Every legend says what its bands are. Titles and labels say "iterations" where the stored
labels (and the file names made from them) say ``n=``.

Matplotlib (optional extra ``apomdp[report]``) is imported lazily and used through its
object-oriented API with the Agg canvas, so no global backend state is touched.

The parts, by job: :mod:`apomdp.report.style` (colours, bands, legends, the figure and its
PNG), :mod:`apomdp.report.plots` (the series statistics and each kind of figure) and this module
(which figures a run gets, their names, titles and captions, and writing them). The names of
the first two are importable from here too.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apomdp.experiments.grid import display_label, reward_label
from apomdp.experiments.stored import StoredCondition, StoredRun
from apomdp.formats.owned import OwnedFolder
from apomdp.report.oracle import OracleGroup, oracle_groups
from apomdp.report.plots import (
    MEAN_BAND_LABEL,
    PRIOR_NAMES,
    PRIOR_STYLE,
    RATIO_BAND_LABEL,
    SeriesStats,
    comparison_figure,
    condition_figure,
    learning_figure,
    regret_figure,
    series_stats,
)
from apomdp.report.population import PopulationGroup, population_groups
from apomdp.report.style import (
    AXES_PX,
    BAND_COLOR,
    BANDED,
    ENTROPY_BAND,
    ENTROPY_BAND_LABEL,
    ENTROPY_PERCENTILES,
    INSIDE_LEGEND,
    LINE_STYLES,
    MEAN_COLOR,
    PALETTE,
    REWARD_BAND_LABEL,
    WIDE_PALETTE,
    FloatArray,
    Placement,
)
from apomdp.report.style import _legend as _legend
from apomdp.report.style import _mean_band as _mean_band
from apomdp.report.style import _new_figure as _new_figure
from apomdp.report.style import _same_as as _same_as
from apomdp.report.style import _style as _style

__all__ = [
    "AXES_PX",
    "BANDED",
    "BAND_COLOR",
    "ENTROPY_BAND",
    "ENTROPY_BAND_LABEL",
    "ENTROPY_PERCENTILES",
    "FACTORS",
    "FACTOR_NAMES",
    "INSIDE_LEGEND",
    "LINE_STYLES",
    "MEAN_BAND_LABEL",
    "MEAN_COLOR",
    "PALETTE",
    "PAPER_FIGURES",
    "PRIOR_NAMES",
    "PRIOR_STYLE",
    "RATIO_BAND_LABEL",
    "REWARD_BAND_LABEL",
    "WIDE_PALETTE",
    "ComparisonGroup",
    "FigureFile",
    "FloatArray",
    "Placement",
    "SeriesStats",
    "comparison_figure",
    "comparison_groups",
    "condition_figure",
    "learning_figure",
    "paper_figure",
    "regret_figure",
    "series_stats",
    "slug",
    "write_figures",
]

#: The paper's figures, keyed by (scenario, solver, reward, t_c, iterations).
PAPER_FIGURES = {
    ("reduced", "qmdp", "svr", 1, 100): "Fig. 3",
    ("reduced", "qmdp", "isvr", 1, 100): "Fig. 4",
    ("reduced", "sarsop", "isvr", 20, 100): "Fig. 5",
    ("reduced", "sarsop", "msvr", 1, 100): "Fig. 6",
    ("full", "qmdp", "isvr", 200, 1000): "Fig. 7",
}

#: Comparison factors: the parameter that varies, and every parameter that varies with it.
FACTORS = (
    ("reward", ("reward", "n_functions", "info_weight", "reward_params")),
    ("replan_every", ("replan_every", "schedule")),
    ("solver", ("solver", "planner")),
)


def paper_figure(params: dict[str, Any]) -> str | None:
    """The paper's figure showing the same condition (e.g. ``"Fig. 4"``), if any."""
    for (scenario, solver, reward, t_c, n), fig in PAPER_FIGURES.items():
        same = (
            params.get("scenario") == scenario
            and params.get("solver") == solver
            and params.get("reward") == reward
            and params.get("replan_every") == t_c
            and params.get("iterations") == n
        )
        if same:
            return fig
    return None


def slug(text: str) -> str:
    """A file-name-safe version of a label."""
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:80] or "figure"


@dataclass(frozen=True)
class FigureFile:
    """A written figure.

    Attributes
    ----------
    path
        The PNG.
    title, caption
        For the report.
    kind
        ``"condition"``, ``"compare-<factor>"``, ``"regret"`` or ``"learning"``.
    ids
        The conditions shown (for ``"regret"``: the oracle first; for ``"learning"``: the
        members in prior-kind order, then the oracle if any).
    """

    path: Path
    title: str
    caption: str
    kind: str
    ids: tuple[str, ...]


def _member_name(factor: str, c: StoredCondition) -> str:
    v = c.params.get(factor)
    if factor == "replan_every":
        return f"t_c={'never' if v == 0 else v}"
    if factor == "reward":
        return reward_label(c.params)
    return str(v).upper()


#: How a comparison names the factor its members differ in (titles with many members).
FACTOR_NAMES = {"reward": "rewards", "replan_every": "re-planning periods", "solver": "solvers"}


@dataclass(frozen=True)
class ComparisonGroup:
    """Conditions differing in one factor only.

    Attributes
    ----------
    factor
        The parameter that varies (``"reward"``, ``"replan_every"``, ``"solver"``).
    title
        ``"<names> (<what they share>)"``, e.g. ``"SVR vs ISVR (reduced QMDP iterations=100
        t_c=1)"``.
    short_title
        The figure's title: :attr:`title`, or with more than :data:`INSIDE_LEGEND` members
        ``"<k> rewards (<what they share>)"`` (the legends name them).
    stem
        The PNG's name without ``.png`` (the stored ``n=`` form of the title: stable).
    members
        The conditions, in spec order.
    """

    factor: str
    title: str
    short_title: str
    stem: str
    members: list[StoredCondition]


def comparison_groups(conditions: Sequence[StoredCondition]) -> list[ComparisonGroup]:
    """Every set of >= 2 conditions differing in one factor only."""
    out: list[ComparisonGroup] = []
    for factor, varying in FACTORS:
        groups: dict[str, list[StoredCondition]] = {}
        for c in conditions:
            key = repr(sorted((k, repr(v)) for k, v in c.params.items() if k not in varying))
            groups.setdefault(key, []).append(c)
        for members in groups.values():
            if len(members) < 2:
                continue
            ref = members[0].params
            t_c = ref.get("replan_every")
            fixed = [str(ref.get("scenario")), f"n={ref.get('iterations')}"]
            if factor != "solver":
                fixed.insert(1, str(ref.get("solver")).upper())
            if factor != "reward":
                fixed.append(str(ref.get("reward")).upper())
            if factor != "replan_every":
                fixed.append(f"t_c={t_c}")
            names = " vs ".join(_member_name(factor, m) for m in members)
            stored = f"{names} ({' '.join(fixed)})"
            extra = _shared_settings(members)
            shared = display_label(" ".join([*fixed, *extra]))
            short = (
                f"{len(members)} {FACTOR_NAMES[factor]} ({shared})"
                if len(members) > INSIDE_LEGEND
                else f"{names} ({shared})"
            )
            stem = f"compare-{slug(factor)}-{slug(stored)}"
            if extra and any(g.stem == stem for g in out):
                # groups that differ only in a setting the stored form leaves out (users, t_V,
                # ...): the later ones get it in their name, so no figure overwrites another
                stem = f"{stem[:90]}-{slug(' '.join(extra))[:60]}"
            out.append(ComparisonGroup(factor, f"{names} ({shared})", short, stem, members))
    return out


def _shared_settings(members: Sequence[StoredCondition]) -> list[str]:
    """The label words after ``n=<iterations>`` (non-default settings: users, ``t_V``,
    ``acc``, learning, ...) that every member's label has."""

    def after_n(label: str) -> list[str]:
        words = label.split()
        k = next((i for i, w in enumerate(words) if re.fullmatch(r"n=\d+", w)), len(words))
        return words[k + 1 :]

    rest = [after_n(m.label) for m in members]
    return [w for w in rest[0] if all(w in r for r in rest[1:])]


def write_figures(
    run: StoredRun,
    out_dir: Path,
    groups: Sequence[OracleGroup] | None = None,
    population: Sequence[PopulationGroup] | None = None,
    owned: OwnedFolder | None = None,
) -> list[FigureFile]:
    """Write every condition, comparison, regret and learning figure of a run into ``out_dir``.

    Only conditions with stored results are drawn; stale PNGs in ``out_dir`` that apomdp wrote
    are removed (any other file is left alone, and one in the way of a figure is refused:
    :class:`~apomdp.formats.owned.OwnedFolder`).

    Parameters
    ----------
    run
        The stored run.
    out_dir
        The figures folder (created if needed).
    groups
        The run's oracle groups (default: computed with
        :func:`~apomdp.report.oracle.oracle_groups`); one regret PNG each that has a strategy.
    population
        The run's population-prior groups (default: computed with
        :func:`~apomdp.report.population.population_groups`); one learning PNG each.
    owned
        The output folder the figures are written through (default: ``out_dir`` itself).

    Raises
    ------
    ValidationError
        Naming ``--out``, for a file in the way that apomdp did not write.
    """
    if owned is None:
        owned = OwnedFolder(out_dir, "--out")
    if groups is None:
        groups = oracle_groups(run)
    if population is None:
        population = population_groups(run, groups)
    out_dir.mkdir(parents=True, exist_ok=True)
    done = [c for c in run.conditions if c.complete]
    stats = {
        c.id: series_stats(
            c.series(), int(c.scenario.get("n_states", c.params["n_states"])), c.metrics()
        )
        for c in done
    }
    files = [
        *_condition_files(done, stats, out_dir, owned.write),
        *_comparison_files(done, stats, out_dir, owned.write),
        *_regret_files(groups, out_dir, owned.write),
        *_learning_files(population, out_dir, owned.write),
    ]
    keep = {f.path.name for f in files}
    for old in out_dir.glob("*.png"):
        if old.name not in keep:
            owned.remove(old)
    return files


def _condition_files(
    done: Sequence[StoredCondition],
    stats: Mapping[str, SeriesStats],
    out_dir: Path,
    write: Callable[[Path, bytes], None],
) -> list[FigureFile]:
    """One three-panel PNG per condition with results (named as the paper's figure, if any)."""
    files: list[FigureFile] = []
    for c in done:
        ref = paper_figure(c.params)
        s = stats[c.id]
        label = display_label(c.label)
        title = f"{label} — {s.n_trials} trials" + (f" (paper {ref})" if ref else "")
        path = out_dir / f"{slug(c.label)}-{c.id}.png"
        write(path, condition_figure(title, s))
        caption = f"{label}: {s.n_trials} trials" + (f"; the paper's {ref}" if ref else "")
        files.append(FigureFile(path, title, caption, "condition", (c.id,)))
    return files


def _comparison_files(
    done: Sequence[StoredCondition],
    stats: Mapping[str, SeriesStats],
    out_dir: Path,
    write: Callable[[Path, bytes], None],
) -> list[FigureFile]:
    """One PNG per :func:`comparison_groups` group of the conditions with results."""
    files: list[FigureFile] = []
    for cg in comparison_groups(done):
        path = out_dir / f"{cg.stem}.png"
        named = [(_member_name(cg.factor, m), stats[m.id]) for m in cg.members]
        write(path, comparison_figure(cg.short_title, named))
        ids = tuple(m.id for m in cg.members)
        files.append(FigureFile(path, cg.short_title, cg.title, f"compare-{cg.factor}", ids))
    return files


def _regret_files(
    groups: Sequence[OracleGroup], out_dir: Path, write: Callable[[Path, bytes], None]
) -> list[FigureFile]:
    """One regret PNG per oracle group that has a strategy besides the oracle."""
    files: list[FigureFile] = []
    for g in groups:
        shown = [m for m in g.members if not m.reference]
        if not shown:
            continue
        title = f"Regret vs oracle: {display_label(g.title)}"
        path = out_dir / f"regret-{slug(g.title)}-{g.oracle.id}.png"
        write(path, regret_figure(title, g.members))
        caption = (
            f"{title}; {g.oracle.params.get('trials')} oracle trials; mean cumulative regret "
            "with its 95 % band over the paired trials"
        )
        files.append(
            FigureFile(
                path, title, caption, "regret", (g.oracle.id, *(m.condition.id for m in shown))
            )
        )
    return files


def _learning_files(
    population: Sequence[PopulationGroup], out_dir: Path, write: Callable[[Path, bytes], None]
) -> list[FigureFile]:
    """One learning-across-users PNG per population-prior group."""
    files: list[FigureFile] = []
    for pg in population:
        title = f"Learning across users: {display_label(pg.title)}"
        ids = pg.ids
        path = out_dir / f"learning-{slug(pg.title)}-{ids[0]}.png"
        write(path, learning_figure(title, pg))
        what = (
            "mean t_3 / t_3(oracle) over each wave's users (delta-method 95 % band), and t_3"
            if pg.oracle is not None
            else "mean t_3 over each wave's users (95 % band; no oracle in this grid)"
        )
        caption = (
            f"{title}; {pg.users} users in waves of {pg.wave}; {what}, per prior "
            f"({', '.join(pg.kinds)}; none is the paper's flat prior)"
        )
        files.append(FigureFile(path, title, caption, "learning", ids))
    return files
