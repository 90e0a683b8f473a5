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
"""

from __future__ import annotations

import io
import re
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import MissingExtraError
from apomdp.experiments.grid import display_label, reward_label
from apomdp.experiments.results import StepSeries, StoredCondition, StoredRun
from apomdp.report.oracle import GroupMember, OracleGroup, oracle_groups
from apomdp.report.population import FLAT, PopulationGroup, population_groups

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FloatArray = NDArray[np.float64]

MEAN_COLOR = "#00008b"  # the paper's dark blue
BAND_COLOR = "#00e5ee"  # its cyan
ENTROPY_BAND = "#9ff3f7"  # "lighter background"
#: Colours of the members of a comparison: Okabe and Ito's colour-blind-safe palette (without
#: its yellow, unreadable on white), then a grey and a brown.
PALETTE = (
    "#0072b2",  # blue
    "#d55e00",  # vermillion
    "#009e73",  # bluish green
    "#e69f00",  # orange
    "#cc79a7",  # reddish purple
    "#56b4e9",  # sky blue
    "#000000",  # black
    "#7f7f7f",  # grey
    "#8c564b",  # brown
)
#: The regret curves' colours (the oracle's zero line is dashed grey); line styles change when
#: the colours run out.
WIDE_PALETTE = PALETTE
LINE_STYLES = ("-", "--", ":", "-.")
#: The percentiles of the entropy band (H(T) is bounded below by 0 and above by log2 S).
ENTROPY_PERCENTILES = (10, 90)
ENTROPY_BAND_LABEL = "10th–90th percentile"
REWARD_BAND_LABEL = "μ ± 2σ"
#: More members than this: the legend goes beside the panel instead of inside it.
INSIDE_LEGEND = 4
#: A comparison with more members than this draws mean lines without bands.
BANDED = 3
#: Width in pixels of a panel of a 7.5-inch figure (see ``_new_figure``).
AXES_PX = (7.28 - 0.82) * 100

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
    entropy_low, entropy_high
        Its :data:`ENTROPY_PERCENTILES` over trials at each iteration, ``(n,)``.
    rank_counts
        Average iterations per trial spent at each value rank, ``(S,)`` (index 0: best state).
    n_trials
        Number of trials.
    top3_percent, top_value_percent
        Mean ``t_3`` and top-value share (percent) over trials, for the legend (``None``: not
        shown).
    """

    reward_mean: FloatArray
    reward_std: FloatArray
    entropy_mean: FloatArray
    entropy_std: FloatArray
    entropy_low: FloatArray
    entropy_high: FloatArray
    rank_counts: FloatArray
    n_trials: int
    top3_percent: float | None = None
    top_value_percent: float | None = None


def series_stats(
    series: StepSeries, n_states: int, metrics: dict[str, FloatArray] | None = None
) -> SeriesStats:
    """Mean, standard deviation and percentiles over trials of the stored series.

    Parameters
    ----------
    series
        The stored per-step series.
    n_states
        The scenario's state count (the ranks' range).
    metrics
        The stored per-trial metrics (for the mean ``t_3`` and top-value share in the legend).
    """
    cum = np.cumsum(series.rewards, axis=1)
    n_trials = int(series.rewards.shape[0])
    counts = np.bincount(series.ranks.reshape(-1), minlength=n_states)[:n_states]
    low, high = np.percentile(series.entropy, ENTROPY_PERCENTILES, axis=0)
    metrics = metrics or {}

    def mean_of(name: str) -> float | None:
        return float(np.mean(metrics[name])) if name in metrics else None

    return SeriesStats(
        cum.mean(axis=0),
        cum.std(axis=0),
        series.entropy.mean(axis=0),
        series.entropy.std(axis=0),
        np.asarray(low, dtype=np.float64),
        np.asarray(high, dtype=np.float64),
        counts.astype(np.float64) / n_trials,
        n_trials,
        mean_of("top3_percent"),
        mean_of("top_value_percent"),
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


def _new_figure(title: str, legend_beside: bool = False) -> tuple[Figure, list[Axes]]:
    """Three stacked panels; wider, with room on the right, when the legends go beside them."""
    figure_cls, canvas_cls = _mpl()
    width = 10.0 if legend_beside else 7.5
    fig = figure_cls(figsize=(width, 9.0))
    canvas_cls(fig)
    axes = list(fig.subplots(3, 1))
    lines = _wrap(title)
    # fixed margins: several times faster than a constrained layout
    fig.subplots_adjust(
        left=0.82 / width,
        right=(7.3 if legend_beside else 7.28) / width,
        top=0.93 - 0.02 * (lines.count("\n")),
        bottom=0.06,
        hspace=0.45,
    )
    fig.suptitle(lines, fontsize=11)
    return fig, axes


def _wrap(title: str, width: int = 78) -> str:
    """A title on at most three lines."""
    return "\n".join(textwrap.wrap(title, width, max_lines=3, placeholder=" …")) or title


def _style(ax: Axes, title: str, xlabel: str, ylabel: str) -> None:
    ax.set_title(title, fontsize=10, loc="left")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3, linewidth=0.6)


#: Where a panel's legend goes: in the panel (where it covers the fewest points), in one row
#: above the panel's right side (beside its title), or beside the panel on the right.
Placement = Literal["inside", "above", "beside"]


def _legend(ax: Axes, where: Placement, extra: Sequence[Any] = ()) -> None:
    """The panel's legend: its artists' labels, then ``extra`` handles."""
    handles, labels = ax.get_legend_handles_labels()
    handles = [*handles, *extra]
    labels = [*labels, *(h.get_label() for h in extra)]
    if where == "beside":
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
                  borderaxespad=0.0, frameon=False)  # fmt: skip
    elif where == "above":
        ax.legend(handles, labels, loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8,
                  ncol=len(handles), frameon=False, borderaxespad=0.15, handlelength=1.6,
                  columnspacing=1.0, handletextpad=0.5)  # fmt: skip
    else:
        ax.legend(handles, labels, loc="best", fontsize=8, framealpha=0.9)


def _fits_above(title: str, labels: Sequence[str], axes_px: float) -> bool:
    """Whether a panel title and a one-row legend of ``labels`` fit side by side above a panel
    ``axes_px`` pixels wide (estimated from character counts at the fonts used)."""
    legend = sum(5.6 * len(label) + 34.0 for label in labels)
    return 7.2 * len(title) + legend + 24.0 <= axes_px


def _band_key(label: str) -> Any:
    """A grey legend entry saying what the shaded bands are."""
    from matplotlib.patches import Patch

    return Patch(facecolor="#d9d9d9", edgecolor="#8c8c8c", linewidth=0.7, label=f"band: {label}")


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
    edges: bool = False,
) -> None:
    """A mean line over a shaded band (drawn first, so the line stays on top); ``edges`` also
    outlines the band with thin lines of the line's colour (bands that overlap stay apart)."""
    ax.fill_between(x, low, high, color=band_color, alpha=band_alpha, linewidth=0, label=band_label)
    if edges:
        for y in (low, high):
            ax.plot(x, y, color=color, linewidth=0.7, alpha=0.6, linestyle=(0, (3, 2)))
    ax.plot(x, mean, color=color, linestyle=linestyle, linewidth=width, label=label)


def _same_as(names: Sequence[str], curves: Sequence[tuple[FloatArray, ...]]) -> list[str]:
    """``names``, each followed by ``(same as <earlier name>)`` when its curves equal those of
    an earlier member (e.g. QMDP and SARSOP on a fully observed user)."""
    out = []
    for k, name in enumerate(names):
        twin = next(
            (
                names[j]
                for j in range(k)
                if all(np.array_equal(u, v) for u, v in zip(curves[j], curves[k], strict=True))
            ),
            None,
        )
        out.append(name if twin is None else f"{name} (same as {twin})")
    return out


def _share_text(stats: SeriesStats) -> str:
    parts = []
    if stats.top3_percent is not None:
        parts.append(f"t_3 {stats.top3_percent:.1f} %")
    if stats.top_value_percent is not None:
        parts.append(f"top-value {stats.top_value_percent:.1f} %")
    return f" ({', '.join(parts)})" if parts else ""


def condition_figure(title: str, stats: SeriesStats) -> bytes:
    """The three-panel PNG of one condition (the layout of the paper's Figs. 3-7)."""
    fig, (a, b, c) = _new_figure(title)
    x = np.arange(1, stats.reward_mean.size + 1)
    r, dr = stats.reward_mean, 2 * stats.reward_std
    _mean_band(
        a, x, r, r - dr, r + dr, color=MEAN_COLOR, band_color=BAND_COLOR, band_alpha=0.6,
        width=1.8, label="mean", band_label=REWARD_BAND_LABEL,
    )  # fmt: skip
    _legend(a, "above")
    _style(a, "(a) Evolution of cumulative reward", "iteration", "cumulative reward R_c")
    _mean_band(
        b, x, stats.entropy_mean, stats.entropy_low, stats.entropy_high, color=MEAN_COLOR,
        band_color=ENTROPY_BAND, band_alpha=0.8, width=1.8, label="mean",
        band_label=ENTROPY_BAND_LABEL,
    )  # fmt: skip
    _legend(b, "above")
    _style(b, "(b) Evolution of T entropy", "iteration", "mean H(T) (bits)")
    ranks = np.arange(1, stats.rank_counts.size + 1)
    c.bar(
        ranks, stats.rank_counts, width=0.8 if ranks.size <= 30 else 1.0, color=MEAN_COLOR,
        label=f"mean over {stats.n_trials} trials{_share_text(stats)}",
    )  # fmt: skip
    c.set_ylim(0, max(float(stats.rank_counts.max(initial=0.0)), 1e-9) * 1.22)  # legend room
    _legend(c, "inside")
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
    """Several conditions on the same three panels, one colour each, a legend in every panel.

    Mean lines; with at most :data:`BANDED` members, also bands (cumulative reward ``μ ± 2σ``,
    entropy 10th-90th percentile) as light fills edged by thin lines (more bands than that only
    hide each other: each condition's own figure has them). Legends sit in one row above each
    panel, or beside the panels when they are too long for that.
    """
    banded = len(members) <= BANDED
    names = _same_as(
        [name for name, _ in members],
        [(s.reward_mean, s.entropy_mean, s.rank_counts) for _, s in members],
    )
    what = "" if banded else ", mean over trials"
    titles = (
        f"(a) Cumulative reward{what}",
        f"(b) T entropy{what}",
        "(c) Iterations per state rank, mean over trials",
    )
    keys: list[list[Any]] = [[], [], []]
    if banded:
        keys = [[_band_key(REWARD_BAND_LABEL)], [_band_key(ENTROPY_BAND_LABEL)], []]
    above = len(members) <= INSIDE_LEGEND and all(
        _fits_above(t, [*names, *(k.get_label() for k in extra)], AXES_PX)
        for t, extra in zip(titles, keys, strict=True)
    )
    where: Placement = "above" if above else "beside"
    fig, (a, b, c) = _new_figure(title, not above)
    n_states = max(s.rank_counts.size for _, s in members)
    width = 0.8 / len(members)
    for k, (name, (_, s)) in enumerate(zip(names, members, strict=True)):
        color = PALETTE[k % len(PALETTE)]
        # one line style per member too: identical curves stay visible, one dashed over the other
        style = LINE_STYLES[k % len(LINE_STYLES)]
        x = np.arange(1, s.reward_mean.size + 1)
        r, dr = s.reward_mean, 2 * s.reward_std
        for ax, mean, low, high in (
            (a, r, r - dr, r + dr),
            (b, s.entropy_mean, s.entropy_low, s.entropy_high),
        ):
            if banded:
                _mean_band(
                    ax, x, mean, low, high, color=color, band_color=color, band_alpha=0.08,
                    width=1.7, label=name, linestyle=style, edges=True,
                )  # fmt: skip
            else:
                ax.plot(x, mean, color=color, linestyle=style, linewidth=1.7, label=name)
        ranks = np.arange(1, s.rank_counts.size + 1)
        if n_states <= 30:
            left = ranks - 0.4 + width * (k + 0.5)
            c.bar(left, s.rank_counts, width=width, color=color, label=name)
        else:
            c.step(ranks, s.rank_counts, where="mid", color=color, linewidth=1.2,
                   linestyle=style, label=name)  # fmt: skip
    for ax, extra in zip((a, b, c), keys, strict=True):
        _legend(ax, where, extra)
    _style(a, titles[0], "iteration", "cumulative reward R_c")
    _style(b, titles[1], "iteration", "mean H(T) (bits)")
    _style(c, titles[2], "state rank (1 = most valuable)", "iterations per trial")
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
    shown = [m for m in members if not m.reference]
    beside = len(shown) > INSIDE_LEGEND
    width = 10.0 if beside else 7.5
    fig = figure_cls(figsize=(width, 4.8))
    canvas_cls(fig)
    ax = fig.subplots(1, 1)
    fig.subplots_adjust(left=0.82 / width, right=7.28 / width, top=0.86, bottom=0.12)
    fig.suptitle(_wrap(title, 90), fontsize=10)
    n = max((m.regret_mean.size for m in members), default=1)
    ax.axhline(0.0, color="#444444", linewidth=1.0, linestyle="--", label="oracle")
    names = _same_as([m.name for m in shown], [(m.regret_mean,) for m in shown])
    for k, (m, name) in enumerate(zip(shown, names, strict=True)):
        color = WIDE_PALETTE[k % len(WIDE_PALETTE)]
        style = LINE_STYLES[(k // len(WIDE_PALETTE)) % len(LINE_STYLES)]
        if name != m.name:  # a twin of an earlier curve: dashed over it, so both show
            style = "--"
        x = np.arange(1, m.regret_mean.size + 1)
        _mean_band(
            ax, x, m.regret_mean, m.regret_low, m.regret_high, color=color, band_color=color,
            band_alpha=0.10, width=1.6, label=name, linestyle=style,
        )  # fmt: skip
    ax.set_xlim(1, max(n, 2))
    _legend(ax, "beside" if beside else "inside", [_band_key("95 % CI of the mean")])
    _style(
        ax,
        "Cumulative regret (oracle's true V minus the strategy's): mean, band 95 % CI",
        "iteration",
        "cumulative regret",
    )
    return _png(fig)


#: Colour and line style of each population prior kind (``none``: the paper's flat prior).
PRIOR_STYLE = {FLAT: ("#000000", "--"), "pooled": (PALETTE[0], "-"), "mixture": (PALETTE[1], "-")}
#: How a legend names a prior kind.
PRIOR_NAMES = {FLAT: "none (flat prior, the paper's)"}
#: What the learning figure's bands are.
RATIO_BAND_LABEL = "95 % CI (delta method)"
MEAN_BAND_LABEL = "95 % CI of the mean"


def learning_figure(title: str, group: PopulationGroup) -> bytes:
    """``t_3 / t_3(oracle)`` per wave of users, one line per prior kind, and ``t_3`` below it.

    Parameters
    ----------
    title
        The figure title.
    group
        The conditions differing only in their prior, measured wave by wave. Without an
        oracle, a single panel shows ``t_3`` per wave (the axis label says so).
    """
    figure_cls, canvas_cls = _mpl()
    versus = group.oracle is not None
    width = 10.0  # the legends beside the panels: the lines stay uncovered
    fig = figure_cls(figsize=(width, 8.4 if versus else 4.8))
    canvas_cls(fig)
    axes = list(fig.subplots(2, 1)) if versus else [fig.subplots(1, 1)]
    fig.subplots_adjust(
        left=0.82 / width, right=7.3 / width, top=0.9 if versus else 0.84,
        bottom=0.07 if versus else 0.12, hspace=0.42,
    )  # fmt: skip
    fig.suptitle(_wrap(title, 90), fontsize=10)
    x = np.array([w.mid for w in group.waves])

    def draw(ax: Axes, value: Any) -> None:
        for k, kind in enumerate(group.kinds):
            color, style = PRIOR_STYLE.get(kind, (PALETTE[(k + 2) % len(PALETTE)], "-"))
            ivs = [value(w, kind) for w in group.waves]
            mean = np.array([iv.mean for iv in ivs], dtype=np.float64)
            low = np.array([iv.low for iv in ivs], dtype=np.float64)
            high = np.array([iv.high for iv in ivs], dtype=np.float64)
            _mean_band(
                ax, x, mean, low, high, color=color, band_color=color, band_alpha=0.12,
                width=1.6, label=PRIOR_NAMES.get(kind, kind), linestyle=style,
            )  # fmt: skip
            ax.plot(x, mean, color=color, linestyle="none", marker="o", markersize=3.5)

    xlabel = f"user index (mid user of each wave of {group.wave} users)"
    last = group.users - 1
    if versus:
        a, b = axes
        a.axhline(1.0, color="#7f7f7f", linewidth=1.0, linestyle=":", label="oracle (= 1)")
        draw(a, lambda w, kind: w.ratio[kind])
        _legend(a, "beside", [_band_key(RATIO_BAND_LABEL)])
        _style(a, "(a) t_3 / t_3(oracle) per wave of users", xlabel, "t_3 / t_3(oracle)")
        oracle = [w.oracle_top3 for w in group.waves]
        b.plot(x, [o.mean if o else np.nan for o in oracle], color="#7f7f7f", linewidth=1.4,
               linestyle=":", marker="s", markersize=3, label="oracle")  # fmt: skip
        draw(b, lambda w, kind: w.top3[kind])
        _legend(b, "beside", [_band_key(MEAN_BAND_LABEL)])
        _style(b, "(b) t_3 per wave of users", xlabel, "t_3 % (mean over the wave's users)")
    else:
        (a,) = axes
        draw(a, lambda w, kind: w.top3[kind])
        _legend(a, "beside", [_band_key(MEAN_BAND_LABEL)])
        _style(
            a,
            "t_3 per wave of users",
            xlabel,
            "t_3 % per wave (no oracle in this grid: no t_3 / t_3(oracle))",
        )
    for ax in axes:
        ax.set_xlim(-0.5, max(last, 1) + 0.5)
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
) -> list[FigureFile]:
    """Write every condition, comparison, regret and learning figure of a run into ``out_dir``.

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
    population
        The run's population-prior groups (default: computed with
        :func:`~apomdp.report.population.population_groups`); one learning PNG each.
    """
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
    files: list[FigureFile] = []
    for c in done:
        ref = paper_figure(c.params)
        s = stats[c.id]
        label = display_label(c.label)
        title = f"{label} — {s.n_trials} trials" + (f" (paper {ref})" if ref else "")
        path = out_dir / f"{slug(c.label)}-{c.id}.png"
        path.write_bytes(condition_figure(title, s))
        caption = f"{label}: {s.n_trials} trials" + (f"; the paper's {ref}" if ref else "")
        files.append(FigureFile(path, title, caption, "condition", (c.id,)))
    for cg in comparison_groups(done):
        path = out_dir / f"{cg.stem}.png"
        named = [(_member_name(cg.factor, m), stats[m.id]) for m in cg.members]
        path.write_bytes(comparison_figure(cg.short_title, named))
        ids = tuple(m.id for m in cg.members)
        files.append(FigureFile(path, cg.short_title, cg.title, f"compare-{cg.factor}", ids))
    for g in groups:
        shown = [m for m in g.members if not m.reference]
        if not shown:
            continue
        title = f"Regret vs oracle: {display_label(g.title)}"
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
    for pg in population:
        title = f"Learning across users: {display_label(pg.title)}"
        ids = pg.ids
        path = out_dir / f"learning-{slug(pg.title)}-{ids[0]}.png"
        path.write_bytes(learning_figure(title, pg))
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
    keep = {f.path.name for f in files}
    for old in out_dir.glob("*.png"):
        if old.name not in keep:
            old.unlink()
    return files
