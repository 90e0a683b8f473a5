"""The figures, one PNG (bytes) per call: a condition, a comparison, regret or learning.

:func:`series_stats` reduces a condition's stored series to the across-trial statistics its
figures show; :func:`condition_figure` draws the three panels of the paper's Figs. 3-7,
:func:`comparison_figure` several conditions on the same panels, :func:`regret_figure` an oracle
group's regret curves and :func:`learning_figure` a population-prior group wave by wave, all in
the style of :mod:`apomdp.report.style`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from apomdp.experiments.stored import StepSeries
from apomdp.report.oracle import GroupMember
from apomdp.report.population import FLAT, PopulationGroup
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
    _band_key,
    _fits_above,
    _legend,
    _mean_band,
    _mpl,
    _new_figure,
    _png,
    _same_as,
    _style,
    _wrap,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes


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
