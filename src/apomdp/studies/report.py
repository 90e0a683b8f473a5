"""``apomdp study report``: one HTML page with the study's Fig. 8, its participants and the
statistics its design calls for.

The page (``index.html``, self-contained: figures embedded) holds, in order:

1. the study: design, conditions, session length, seed, who took part and which sessions are
   excluded and why;
2. Fig. 8 per condition, in the paper's layout — (a) the cumulative reward ``R_c`` over the steps,
   (b) the mean entropy ``H(T)`` of the learned model, (c) the average steps per session at each
   value rank (1 = most valuable; tied values share a rank) — as the mean over the condition's
   sessions with a ``μ ± 2σ`` band (bars: ``± 2σ`` whiskers), each band clipped to what the
   quantity can take (``0 <= H(T) <= log2 S``, steps ``>= 0``, ``R_c`` within what the reward
   scheme can pay per step); with ``--simulate N`` the same condition run with ``N`` simulated
   users is drawn beside it (orange);
3. the per-participant table (``participants.csv``);
4. the comparisons between conditions (:mod:`apomdp.studies.analysis`);
5. each questionnaire scale's Cronbach's alpha.

Every figure is also written as PNG and PDF under ``figures/``, the comparisons as
``comparisons.csv``.
"""

from __future__ import annotations

import base64
import io
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from apomdp.config.session import SessionConfig
from apomdp.formats.owned import OwnedFolder
from apomdp.report.figures import (
    BAND_COLOR,
    ENTROPY_BAND,
    MEAN_COLOR,
    REWARD_BAND_LABEL,
    _legend,
    _mean_band,
    _new_figure,
    _style,
    slug,
)
from apomdp.report.html import _CSS, _dl, _e, _table
from apomdp.report.style import literal_text
from apomdp.rewards.state_value import StateValueFamily
from apomdp.studies.analysis import (
    ComparisonRow,
    ConditionSeries,
    compare_conditions,
    condition_series,
    condition_values,
    exclusions,
    reliability,
)
from apomdp.studies.export import PARTICIPANT_COLUMNS, StudyData, Table, utc

#: The simulated users' colour (Okabe-Ito vermillion).
SIMULATED_COLOR = "#d55e00"


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote."""

    index: Path
    figures: tuple[Path, ...]
    comparisons: Path | None


def reward_bounds(data: StudyData, condition: str) -> tuple[float, float] | None:
    """The least and most reward one step of a condition can pay (SVR, ISVR, MSVR with fixed
    values: ``V_min - V_max`` and ``V_max - V_min + info_weight * log2 S``), or ``None``."""
    config = SessionConfig.from_mapping(data.spec.session_config(condition, 0, 1))
    family = config.family()
    v = condition_values(data.spec, condition)
    if not isinstance(family, StateValueFamily) or v is None:
        return None
    spread = float(v.max() - v.min())
    return -spread, spread + family.info_weight * math.log2(v.size)


def _png_pdf(fig: Any) -> tuple[bytes, bytes]:
    out = []
    for fmt in ("png", "pdf"):
        buf = io.BytesIO()
        with literal_text(fig):
            fig.savefig(
                buf,
                format=fmt,
                dpi=100,
                metadata={"Creator": None} if fmt == "pdf" else {"Software": None},
            )
        out.append(buf.getvalue())
    return out[0], out[1]


#: Bounds of a band: numbers, or arrays per step (``None``: unbounded).
Clip = tuple[Any, Any] | None


def _band(
    ax: Any, mean: Any, std: Any, clip: Clip, color: str, band: str, label: str, dashed: bool
) -> None:
    """A mean line over its ``μ ± 2σ`` band, the band clipped to ``clip``."""
    x = np.arange(1, mean.size + 1)
    low, high = mean - 2 * std, mean + 2 * std
    if clip is not None:
        low, high = np.maximum(low, clip[0]), np.minimum(high, clip[1])
    _mean_band(
        ax, x, mean, low, high, color=color, band_color=band, band_alpha=0.45 if dashed else 0.6,
        width=1.8, label=label, band_label=f"{label}: {REWARD_BAND_LABEL}",
        linestyle="--" if dashed else "-", edges=dashed,
    )  # fmt: skip


def _bars(ax: Any, ranks: Any, s: ConditionSeries, shift: float, width: float, color: str,
          label: str) -> None:  # fmt: skip
    """Mean steps per rank with ``± 2σ`` whiskers that stop at 0."""
    err = np.vstack([np.minimum(2 * s.rank_std, s.rank_mean), 2 * s.rank_std])
    ax.bar(ranks + shift, s.rank_mean, width=width, color=color, yerr=err, capsize=3,
           ecolor="#555555", label=f"{label} (± 2σ)")  # fmt: skip


def fig8(
    title: str,
    people: ConditionSeries,
    simulated: ConditionSeries | None,
    bounds: tuple[float, float] | None,
) -> tuple[bytes, bytes]:
    """The three panels of the paper's Fig. 8 for one condition (PNG and PDF bytes).

    ``bounds``: the least and most reward one step can pay (the ``R_c`` band stays within
    ``step * bounds``), or ``None``.
    """
    fig, (a, b, c) = _new_figure(title)
    top = people.entropy_max
    members = [(people, MEAN_COLOR, BAND_COLOR, ENTROPY_BAND, f"{people.sessions} people", False)]
    if simulated is not None:
        sim = f"{simulated.sessions} simulated users"
        members.append((simulated, SIMULATED_COLOR, "#f6c7a8", "#f6c7a8", sim, True))
    for s, color, band, h_band, label, dashed in members:
        x = np.arange(1, s.steps + 1)
        clip = None if bounds is None else (bounds[0] * x, bounds[1] * x)
        _band(a, s.reward_mean, s.reward_std, clip, color, band, label, dashed)
        _band(b, s.entropy_mean, s.entropy_std, (0.0, top), color, h_band, label, dashed)
    ranks = np.arange(1, people.rank_mean.size + 1)
    if simulated is None:
        _bars(c, ranks, people, 0.0, 0.8, MEAN_COLOR, members[0][4])
    else:
        _bars(c, ranks, people, -0.2, 0.4, MEAN_COLOR, members[0][4])
        _bars(c, ranks, simulated, 0.2, 0.4, SIMULATED_COLOR, members[1][4])
    _legend(a, "inside")
    _style(a, "(a) Evolution of cumulative reward", "step", "cumulative reward R_c")
    _legend(b, "inside")
    _style(b, "(b) Evolution of T entropy", "step", "mean H(T) (bits)")
    b.set_ylim(0, top * 1.05)
    _legend(c, "inside")
    _style(c, "(c) Average steps spent in each state according to rank",
           "value rank (1 = most valuable)", "steps per session")  # fmt: skip
    c.set_xticks(ranks)
    c.set_ylim(bottom=0)
    return _png_pdf(fig)


# ------------------------------------------------------------------- tables
def _num(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _ci(pair: tuple[float, float]) -> str:
    return f"[{_num(pair[0], 2)}, {_num(pair[1], 2)}]"


COMPARISON_COLUMNS = (
    "outcome", "conditions", "n", "mean (sd) a", "mean (sd) b", "b − a [95 % CI]", "test",
    "statistic", "p", "p (BH)", "rank test", "statistic", "p", "p (BH)", "effect [95 % CI]",
    "rank-biserial r", "note",
)  # fmt: skip


def comparison_cells(r: ComparisonRow) -> list[str]:
    """One comparison as the report's table row."""
    c = r.result
    stat = f"t({_num(c.df, 1)}) = {_num(c.statistic, 2)}"
    notes = [n for n in (c.note, "" if r.comparable else "R_c is not comparable: the reward "
                         "schemes differ (ISVR's counts its information bonus)") if n]  # fmt: skip
    return [
        r.outcome.label, f"{c.a} vs {c.b}", f"{c.n_a} / {c.n_b}",
        f"{_num(c.mean_a)} ({_num(c.sd_a)})", f"{_num(c.mean_b)} ({_num(c.sd_b)})",
        f"{_num(c.difference)} {_ci(c.difference_ci)}", c.test, stat, _num(c.p, 4),
        _num(r.p_adjusted, 4), c.rank_test, _num(c.rank_statistic, 1), _num(c.rank_p, 4),
        _num(r.rank_p_adjusted, 4), f"{c.effect} {_num(c.effect_size, 2)} {_ci(c.effect_ci)}",
        _num(c.rank_effect_size, 2), "; ".join(notes),
    ]  # fmt: skip


def comparisons_table(rows: Sequence[ComparisonRow]) -> Table:
    """The comparisons as a tidy table (``comparisons.csv``)."""
    columns = (
        "outcome", "a", "b", "design", "n_a", "n_b", "mean_a", "mean_b", "sd_a", "sd_b",
        "difference", "difference_low", "difference_high", "test", "statistic", "df", "p",
        "p_bh", "rank_test", "rank_statistic", "rank_p", "rank_p_bh", "effect", "effect_size",
        "effect_low", "effect_high", "rank_effect_size", "comparable", "note",
    )  # fmt: skip
    out = []
    for r in rows:
        c = r.result
        out.append((
            r.outcome.column, c.a, c.b, c.design, c.n_a, c.n_b, c.mean_a, c.mean_b, c.sd_a,
            c.sd_b, c.difference, *c.difference_ci, c.test, c.statistic, c.df, c.p,
            r.p_adjusted, c.rank_test, c.rank_statistic, c.rank_p, r.rank_p_adjusted, c.effect,
            c.effect_size, *c.effect_ci, c.rank_effect_size, r.comparable, c.note,
        ))  # fmt: skip
    return Table(columns, tuple(out))


def _img(png: bytes, title: str, pdf_name: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return (
        f'<figure><img alt="{_e(title)}" src="data:image/png;base64,{data}">'
        f'<figcaption>{_e(title)} (<a href="figures/{_e(pdf_name)}">PDF</a>)</figcaption></figure>'
    )


def _participants_html(t: Table) -> str:
    keep = [c for c in t.columns if c not in ("study", "started_utc")]
    rows = [[_num(r[c]) for c in keep] for r in t.records()]
    classes = ["excluded" if r["excluded"] else "" for r in t.records()]
    return _table(keep, rows, classes, left=3)


def write_report(
    data: StudyData,
    out: str | os.PathLike[str],
    source: str,
    simulated: dict[str, tuple[ConditionSeries, list[str]]] | None = None,
    seed: int = 0,
    force: bool = False,
) -> ReportFiles:
    """Write the report folder (``index.html``, ``figures/``, ``comparisons.csv``).

    A file of the folder that apomdp did not write is not replaced: the report is refused,
    naming it, before any file is written, unless ``force``
    (:class:`~apomdp.formats.owned.OwnedFolder`).

    Parameters
    ----------
    data
        The study's export.
    out
        The folder (created if needed).
    source
        Where the data came from (the service's URL or the database), for the page.
    simulated
        Per condition, its run with simulated users and the knobs set aside
        (:func:`~apomdp.studies.simulated.simulated_series`).
    seed
        The bootstrap's seed (effect-size intervals).
    force
        Replace files that apomdp did not write.
    """
    owned = OwnedFolder(out, "--out", force)
    folder = owned.root
    spec = data.spec
    stems = [f"fig8-{slug(name)}" for name in spec.condition_names]
    owned.check(  # all or nothing: a file in the way is refused before any is written
        [
            *(folder / "figures" / f"{stem}.{ext}" for stem in stems for ext in ("png", "pdf")),
            folder / "comparisons.csv",
            folder / "index.html",
        ]
    )
    figures: list[Path] = []
    parts: list[str] = []
    for name in spec.condition_names:
        people = condition_series(data, name)
        sim = None if simulated is None else simulated[name][0]
        title = f"{spec.name}: {name} — {people.sessions} sessions"
        png, pdf = fig8(title, people, sim, reward_bounds(data, name))
        stem = f"fig8-{slug(name)}"
        for ext, blob in (("png", png), ("pdf", pdf)):
            owned.write(folder / "figures" / f"{stem}.{ext}", blob)
            figures.append(folder / "figures" / f"{stem}.{ext}")
        parts.append(_img(png, title, f"{stem}.pdf"))
    rows = compare_conditions(data, seed) if len(spec.conditions) > 1 else []
    comparisons = None
    if rows:
        comparisons = folder / "comparisons.csv"
        owned.write(comparisons, comparisons_table(rows).to_csv().encode())
    html = render(data, source, parts, rows, simulated)
    index = folder / "index.html"
    owned.write(index, html.encode())
    return ReportFiles(index, tuple(figures), comparisons)


def _questionnaires_html(data: StudyData) -> list[str]:
    """The page's questionnaires section: each scale's Cronbach's α and its answer sheets."""
    alphas = reliability(data)
    sheets = {
        q.name: sum(a.questionnaire == q.name for a in data.answers)
        for q in data.spec.questionnaires
    }
    cells = [
        [q, scale, str(sheets[q]), _num(a, 3)]
        for q, scales in alphas.items()
        for scale, a in scales.items()
    ]
    header = ("questionnaire", "scale", "sheets", "Cronbach's α")
    return [
        "<h2>Questionnaires</h2>",
        '<p class="note">Cronbach\'s α of each scale over every answer sheet '
        "(reverse-coded items recoded).</p>",
        _table(header, cells, left=2),
    ]


def render(
    data: StudyData,
    source: str,
    figures: Sequence[str],
    rows: Sequence[ComparisonRow],
    simulated: dict[str, tuple[ConditionSeries, list[str]]] | None,
) -> str:
    """The report page."""
    from apomdp import __version__

    spec = data.spec
    p = data.participants
    people = sorted({str(x) for x in p.column("participant")})
    excluded = exclusions(p)
    info = {
        "design": f"{spec.design} subjects, {spec.sessions} session(s) per participant",
        "conditions": ", ".join(spec.condition_names),
        "scenario": spec.scenario if isinstance(spec.scenario, str) else spec.scenario.get("name"),
        "session length": spec.length.describe(),
        "participants": f"{len(people)} of {spec.participants} planned",
        "sessions": f"{len(p.rows)} ({len(excluded)} excluded)",
        "seed": spec.seed,
        "data": source,
        "created": utc(data.created),
        "closed": "open" if data.closed is None else utc(data.closed),
        "report": f"apomdp {__version__}, {utc(time.time())}",
    }
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_e(spec.name)} — study report</title><style>{_CSS}"
        "tr.excluded td { color: #888; background: #fafafa; }</style></head><body>",
        f"<h1>{_e(spec.name)}</h1>", f'<p class="note">{_e(spec.description)}</p>', _dl(info),
        "<h2>Exclusions</h2>",
        f'<p class="note">{len(excluded)} of {len(p.rows)} sessions excluded from the figures '
        "and statistics" + (":" if excluded else ".") + "</p>",
    ]  # fmt: skip
    if excluded:
        parts.append("<ul>" + "".join(f"<li>{_e(s)}: {_e(r)}</li>" for s, r in excluded) + "</ul>")
    parts.append("<h2>Fig. 8 per condition</h2>")
    note = ("Mean over the condition's sessions (dark blue) with a μ ± 2σ band (cyan), clipped "
            "to what the quantity can take; bars: mean steps per session at each value rank, "
            "± 2σ.")  # fmt: skip
    if simulated:
        users = next(iter(simulated.values()))[0].sessions
        aside = sorted({k for _, ks in simulated.values() for k in ks})
        note += (f" Orange: the same condition with {users} simulated users (the paper's "
                 "deterministic random users), as long as the sessions")  # fmt: skip
        note += f"; set aside for them: {', '.join(aside)}." if aside else "."
    parts += [f'<p class="note">{_e(note)}</p>', *figures]
    parts += ["<h2>Participants</h2>", '<div class="wide">', _participants_html(p), "</div>"]
    if rows:
        tests = ("Welch's t and Mann–Whitney U" if spec.design == "between" else
                 "the paired t test and Wilcoxon's signed-rank test")  # fmt: skip
        parts += [
            "<h2>Comparisons between conditions</h2>",
            f'<p class="note">{_e(spec.design.capitalize())} subjects: {_e(tests)}, with '
            "Benjamini–Hochberg-adjusted p values over the pairs of conditions of each outcome, "
            "an effect size with its 95 % bootstrap CI and the rank-biserial correlation "
            "(positive: the second condition higher). Excluded sessions are left out.</p>",
            '<div class="wide">', _table(COMPARISON_COLUMNS, [comparison_cells(r) for r in rows],
                                         left=2), "</div>",
        ]  # fmt: skip
    if spec.questionnaires:
        parts += _questionnaires_html(data)
    parts.append("</body></html>")
    return "\n".join(parts)


__all__ = ["PARTICIPANT_COLUMNS", "ReportFiles", "fig8", "render", "reward_bounds", "write_report"]
