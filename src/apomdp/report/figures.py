"""Figures in the paper's style (Figs. 3-7), drawn from stored results only.

Per condition, one PNG with three panels, as in the paper:

(a) cumulative model reward over iterations: mean (dark blue) and ``μ ± 2σ`` over trials (cyan);
(b) mean transition entropy ``H(T)`` over iterations, ``μ ± 2σ``;
(c) average number of iterations spent in each state, by the state's value rank
    (1 = most valuable).

Comparison PNGs put conditions that differ in one factor on the same axes: the reward
(SVR vs ISVR vs MSVR), ``t_c`` and the solver (QMDP vs SARSOP, when both have results).

Regret PNGs (specs with ``oracle = true``): one per oracle group
(:mod:`apomdp.report.oracle`), one line per strategy, the mean cumulative regret over
iterations with its 95 % band over trials, and the oracle's zero line.

Matplotlib (optional extra ``apomdp[report]``) is imported lazily and used through its
object-oriented API with the Agg canvas, so no global backend state is touched.
"""

from __future__ import annotations

import io
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import MissingExtraError
from apomdp.experiments.grid import reward_label
from apomdp.report.oracle import GroupMember, OracleGroup, oracle_groups
from apomdp.storage.results import StepSeries, StoredCondition, StoredRun

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FloatArray = NDArray[np.float64]

MEAN_COLOR = "#00008b"  # the paper's dark blue
BAND_COLOR = "#00e5ee"  # its cyan
ENTROPY_BAND = "#9ff3f7"  # "lighter background"
#: Colours of the members of a comparison.
PALETTE = ("#00008b", "#d1495b", "#2e933c", "#edae49", "#6a4c93", "#00798c")
#: More colours (regret curves of many strategies), then line styles when they run out.
WIDE_PALETTE = (
    *PALETTE,
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#17becf",
)
LINE_STYLES = ("-", "--", ":", "-.")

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


def _mpl() -> tuple[Any, Any]:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:  # pragma: no cover - exercised only without the extra
        raise MissingExtraError("matplotlib", "report", "drawing figures") from None
    return Figure, FigureCanvasAgg


@dataclass(frozen=True)
class SeriesStats:
    """Across-trial statistics of one condition's time series.

    Attributes
    ----------
    reward_mean, reward_std
        Cumulative model reward after each iteration, ``(n,)``.
    entropy_mean, entropy_std
        Mean ``H(T)`` at each iteration, ``(n,)``.
    rank_counts
        Average iterations per trial spent at each value rank, ``(S,)`` (index 0: best state).
    n_trials
        Number of trials.
    """

    reward_mean: FloatArray
    reward_std: FloatArray
    entropy_mean: FloatArray
    entropy_std: FloatArray
    rank_counts: FloatArray
    n_trials: int


def series_stats(series: StepSeries, n_states: int) -> SeriesStats:
    """Mean and standard deviation over trials of the stored series."""
    cum = np.cumsum(series.rewards, axis=1)
    n_trials = int(series.rewards.shape[0])
    counts = np.bincount(series.ranks.reshape(-1), minlength=n_states)[:n_states]
    return SeriesStats(
        cum.mean(axis=0),
        cum.std(axis=0),
        series.entropy.mean(axis=0),
        series.entropy.std(axis=0),
        counts.astype(np.float64) / n_trials,
        n_trials,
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


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    return buf.getvalue()


def _new_figure(title: str) -> tuple[Figure, list[Axes]]:
    figure_cls, canvas_cls = _mpl()
    fig = figure_cls(figsize=(7.5, 9.0))
    canvas_cls(fig)
    axes = list(fig.subplots(3, 1))
    # fixed margins: several times faster than a constrained layout
    fig.subplots_adjust(left=0.11, right=0.97, top=0.93, bottom=0.06, hspace=0.45)
    fig.suptitle(title, fontsize=11)
    return fig, axes


def _style(ax: Axes, title: str, xlabel: str, ylabel: str) -> None:
    ax.set_title(title, fontsize=10, loc="left")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3, linewidth=0.6)


def _mean_band(
    ax: Axes,
    x: NDArray[Any],
    mean: FloatArray,
    low: FloatArray,
    high: FloatArray,
    *,
    color: str,
    band_color: str,
    band_alpha: float,
    width: float,
    label: str,
    band_label: str | None = None,
    linestyle: str = "-",
) -> None:
    """A mean line over a shaded band (drawn first, so the line stays on top)."""
    ax.fill_between(x, low, high, color=band_color, alpha=band_alpha, linewidth=0, label=band_label)
    ax.plot(x, mean, color=color, linestyle=linestyle, linewidth=width, label=label)


def condition_figure(title: str, stats: SeriesStats) -> bytes:
    """The three-panel PNG of one condition (the layout of the paper's Figs. 3-7)."""
    fig, (a, b, c) = _new_figure(title)
    x = np.arange(1, stats.reward_mean.size + 1)
    r, dr = stats.reward_mean, 2 * stats.reward_std
    _mean_band(
        a, x, r, r - dr, r + dr, color=MEAN_COLOR, band_color=BAND_COLOR, band_alpha=0.6,
        width=1.8, label="mean", band_label="μ ± 2σ",
    )  # fmt: skip
    a.legend(loc="upper left", fontsize=8)
    _style(a, "(a) Evolution of cumulative reward", "iteration", "cumulative reward R_c")
    h, dh = stats.entropy_mean, 2 * stats.entropy_std
    _mean_band(
        b, x, h, h - dh, h + dh, color=MEAN_COLOR, band_color=ENTROPY_BAND, band_alpha=0.8,
        width=1.8, label="mean", band_label="μ ± 2σ",
    )  # fmt: skip
    b.legend(loc="upper right", fontsize=8)
    _style(b, "(b) Evolution of T entropy", "iteration", "mean H(T) (bits)")
    ranks = np.arange(1, stats.rank_counts.size + 1)
    c.bar(ranks, stats.rank_counts, width=0.8 if ranks.size <= 30 else 1.0, color=MEAN_COLOR)
    _style(
        c,
        "(c) Average iterations spent in each state according to rank",
        "state rank (1 = most valuable)",
        "iterations per trial",
    )
    if ranks.size <= 30:
        c.set_xticks(ranks)
    return _png(fig)


def comparison_figure(title: str, members: Sequence[tuple[str, SeriesStats]]) -> bytes:
    """Several conditions on the same three panels (mean lines with ``μ ± 2σ`` bands)."""
    fig, (a, b, c) = _new_figure(title)
    n_states = max(s.rank_counts.size for _, s in members)
    width = 0.8 / len(members)
    for k, (name, s) in enumerate(members):
        color = PALETTE[k % len(PALETTE)]
        x = np.arange(1, s.reward_mean.size + 1)
        for ax, mean, std in ((a, s.reward_mean, s.reward_std), (b, s.entropy_mean, s.entropy_std)):
            _mean_band(
                ax, x, mean, mean - 2 * std, mean + 2 * std, color=color, band_color=color,
                band_alpha=0.12, width=1.6, label=name,
            )  # fmt: skip
        ranks = np.arange(1, s.rank_counts.size + 1)
        if n_states <= 30:
            c.bar(ranks - 0.4 + width * (k + 0.5), s.rank_counts, width=width, color=color)
        else:
            c.step(ranks, s.rank_counts, where="mid", color=color, linewidth=1.2)
    a.legend(loc="upper left", fontsize=8)
    b.legend(loc="upper right", fontsize=8)
    _style(a, "(a) Cumulative reward, mean and μ ± 2σ", "iteration", "cumulative reward R_c")
    _style(b, "(b) T entropy, mean and μ ± 2σ", "iteration", "mean H(T) (bits)")
    _style(c, "(c) Iterations per state rank", "state rank (1 = most valuable)", "iterations")
    if n_states <= 30:
        c.set_xticks(np.arange(1, n_states + 1))
    return _png(fig)


def regret_figure(title: str, members: Sequence[GroupMember]) -> bytes:
    """One panel: mean cumulative regret over iterations with a 95 % band, per strategy.

    Parameters
    ----------
    title
        The figure title.
    members
        The strategies (the group's oracle, if given, is drawn as the zero line).
    """
    figure_cls, canvas_cls = _mpl()
    fig = figure_cls(figsize=(7.5, 4.8))
    canvas_cls(fig)
    ax = fig.subplots(1, 1)
    fig.subplots_adjust(left=0.11, right=0.97, top=0.88, bottom=0.12)
    fig.suptitle(title, fontsize=10)
    n = max((m.regret_mean.size for m in members), default=1)
    ax.axhline(0.0, color="#444444", linewidth=1.0, linestyle="--", label="oracle")
    k = 0
    for m in members:
        if m.reference:
            continue
        color = WIDE_PALETTE[k % len(WIDE_PALETTE)]
        style = LINE_STYLES[(k // len(WIDE_PALETTE)) % len(LINE_STYLES)]
        x = np.arange(1, m.regret_mean.size + 1)
        _mean_band(
            ax, x, m.regret_mean, m.regret_low, m.regret_high, color=color, band_color=color,
            band_alpha=0.15, width=1.6, label=m.name, linestyle=style,
        )  # fmt: skip
        k += 1
    ax.set_xlim(1, max(n, 2))
    ax.legend(loc="upper left", fontsize=8)
    _style(
        ax,
        "Cumulative regret (oracle's true V minus the strategy's), mean and 95 % CI",
        "iteration",
        "cumulative regret",
    )
    return _png(fig)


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
        ``"condition"``, ``"compare-<factor>"`` or ``"regret"``.
    ids
        The conditions shown (for ``"regret"``: the oracle first).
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


def comparison_groups(
    conditions: Sequence[StoredCondition],
) -> list[tuple[str, str, list[StoredCondition]]]:
    """``(factor, title, members)`` for every set of >= 2 conditions differing in one factor."""
    out = []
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
            out.append((factor, f"{names} ({' '.join(fixed)})", members))
    return out


def write_figures(
    run: StoredRun, out_dir: Path, groups: Sequence[OracleGroup] | None = None
) -> list[FigureFile]:
    """Write every condition, comparison and regret figure of a run into ``out_dir``.

    Only conditions with stored results are drawn; stale PNGs in ``out_dir`` are removed.

    Parameters
    ----------
    run
        The stored run.
    out_dir
        The figures folder (created if needed).
    groups
        The run's oracle groups (default: computed with
        :func:`~apomdp.report.oracle.oracle_groups`); one regret PNG each that has a strategy.
    """
    if groups is None:
        groups = oracle_groups(run)
    out_dir.mkdir(parents=True, exist_ok=True)
    done = [c for c in run.conditions if c.complete]
    stats = {
        c.id: series_stats(c.series(), int(c.scenario.get("n_states", c.params["n_states"])))
        for c in done
    }
    files: list[FigureFile] = []
    for c in done:
        ref = paper_figure(c.params)
        s = stats[c.id]
        title = f"{c.label} — {s.n_trials} trials" + (f" (paper {ref})" if ref else "")
        path = out_dir / f"{slug(c.label)}-{c.id}.png"
        path.write_bytes(condition_figure(title, s))
        caption = f"{c.label}: {s.n_trials} trials × {c.params['iterations']} iterations" + (
            f"; the paper's {ref}" if ref else ""
        )
        files.append(FigureFile(path, title, caption, "condition", (c.id,)))
    for factor, title, members in comparison_groups(done):
        path = out_dir / f"compare-{slug(factor)}-{slug(title)}.png"
        path.write_bytes(
            comparison_figure(title, [(_member_name(factor, m), stats[m.id]) for m in members])
        )
        files.append(
            FigureFile(path, title, title, f"compare-{factor}", tuple(m.id for m in members))
        )
    for g in groups:
        shown = [m for m in g.members if not m.reference]
        if not shown:
            continue
        title = f"Regret vs oracle: {g.title}"
        path = out_dir / f"regret-{slug(g.title)}-{g.oracle.id}.png"
        path.write_bytes(regret_figure(title, g.members))
        caption = (
            f"{title}; {g.oracle.params.get('trials')} oracle trials; mean cumulative regret "
            "with its 95 % band over the paired trials"
        )
        files.append(
            FigureFile(
                path, title, caption, "regret", (g.oracle.id, *(m.condition.id for m in shown))
            )
        )
    keep = {f.path.name for f in files}
    for old in out_dir.glob("*.png"):
        if old.name not in keep:
            old.unlink()
    return files
