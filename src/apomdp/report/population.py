"""Learning across users, from stored results: ``t_3`` (and ``t_3 / t_3(oracle)``) per wave.

With a population prior (``population_prior = "pooled" | "mixture"``) a condition's trials are
users arriving in waves of ``wave`` users; before each wave the prior is fit from the earlier
users (:mod:`apomdp.experiments.waves`). The report groups such conditions with the conditions
of the same grid that differ from them only in their prior, the flat prior (``none``, the
paper's) included, and measures each wave of users:

- ``t_3`` per prior kind: mean over the wave's users, with a normal 95 % interval;
- with an oracle on the same users (``oracle = true``): the oracle's ``t_3`` over the same users
  and ``t_3 / t_3(oracle)`` per kind, the ratio of the means over the wave's users with a
  delta-method 95 % interval (:func:`~apomdp.experiments.oracle.ratio_interval`);
- the number of user types of each fitted prior (its stored wave description; the first wave
  learns from the flat prior).

``none`` conditions have no waves; their users are cut into the same waves for binning (user
``i`` is the same simulated user under every prior: same seed, same trial index). The same
numbers over all users and over the second half of the waves (the last ``ceil(W / 2)`` of
``W`` waves, once the prior has been fit from at least half of the users) summarise a group.

Nothing is simulated; the same stored results always give the same numbers.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apomdp.experiments.grid import display_label
from apomdp.experiments.oracle import Interval, mean_interval, ratio_interval
from apomdp.experiments.stored import StoredCondition, StoredRun
from apomdp.experiments.waves import wave_bounds
from apomdp.priors.population import PRIOR_KINDS
from apomdp.report.oracle import OracleGroup, is_oracle, member_of

FloatArray = NDArray[np.float64]

#: The flat prior (the paper's learners): no population prior.
FLAT = "none"
#: Wave size used to bin a group without any stored wave size (never for a real group).
DEFAULT_WAVE = 50


def prior_kind(params: dict[str, Any]) -> str:
    """The population prior's kind of stored parameters (``"none"`` when they have none)."""
    pop = params.get("population_prior")
    return str(pop.get("kind", FLAT)) if isinstance(pop, dict) else FLAT


def prior_wave(params: dict[str, Any]) -> int | None:
    """The wave size of stored parameters (``None`` without a population prior)."""
    pop = params.get("population_prior")
    return int(pop["wave"]) if isinstance(pop, dict) and "wave" in pop else None


@dataclass(frozen=True)
class WaveRow:
    """One wave of users, measured under every prior of a group.

    Attributes
    ----------
    wave
        The wave's index (0 first).
    first, stop
        Its users: trial indices ``first .. stop - 1``.
    types
        Per prior kind, the number of user types of the prior its users started from (``None``:
        the flat prior, e.g. the first wave or ``none``).
    top3
        Per prior kind, ``t_3`` (percent) over the wave's users: mean and 95 % interval.
    oracle_top3
        The oracle's ``t_3`` over the same users (``None`` without an oracle).
    ratio
        Per prior kind, ``t_3 / t_3(oracle)`` over the wave's users (empty without an oracle).
    """

    wave: int
    first: int
    stop: int
    types: dict[str, int | None]
    top3: dict[str, Interval]
    oracle_top3: Interval | None
    ratio: dict[str, Interval]

    @property
    def users(self) -> int:
        """The number of users in the wave."""
        return self.stop - self.first

    @property
    def mid(self) -> float:
        """The wave's mid user index, ``(first + stop - 1) / 2``."""
        return (self.first + self.stop - 1) / 2


@dataclass(frozen=True)
class Span:
    """``t_3`` and the ratio per prior kind over a range of users (all, or a later half).

    Attributes
    ----------
    first, stop
        The users: trial indices ``first .. stop - 1``.
    top3, oracle_top3, ratio
        As in :class:`WaveRow`, over these users.
    """

    first: int
    stop: int
    top3: dict[str, Interval]
    oracle_top3: Interval | None
    ratio: dict[str, Interval]


@dataclass(frozen=True)
class PopulationGroup:
    """Conditions that differ only in their population prior, and their users' waves.

    Attributes
    ----------
    title
        What the members share, e.g. ``"reduced QMDP ISVR t_c=1 n=100 population(types=4,
        type_noise=0.1) (grid reduced)"`` (stored ``n=`` form; also in the figure's file name).
    wave
        Users per wave.
    members
        Per prior kind (in :data:`~apomdp.priors.population.PRIOR_KINDS` order), its stored
        condition.
    oracle
        The oracle on the same users (``None``: the grid has none).
    users
        Users compared (the members' trials, at most the oracle's).
    waves
        One row per wave.
    overall, second_half
        The same numbers over all users, and over the last ``ceil(W / 2)`` waves.
    """

    title: str
    wave: int
    members: dict[str, StoredCondition]
    oracle: StoredCondition | None
    users: int
    waves: tuple[WaveRow, ...]
    overall: Span
    second_half: Span

    @property
    def kinds(self) -> list[str]:
        """The members' prior kinds, in order."""
        return list(self.members)

    @property
    def ids(self) -> tuple[str, ...]:
        """The members' ids in prior-kind order, then the oracle's (if any)."""
        own = tuple(c.id for c in self.members.values())
        return own if self.oracle is None else (*own, self.oracle.id)

    @property
    def fitted(self) -> list[str]:
        """The kinds with a fitted prior (not ``none``)."""
        return [k for k in self.members if k != FLAT]


def _group_key(c: StoredCondition) -> str:
    rest = {k: v for k, v in c.params.items() if k != "population_prior"}
    return json.dumps([c.grid, rest], sort_keys=True, default=str)


def _bounds(members: dict[str, StoredCondition], users: int, wave: int) -> list[tuple[int, int]]:
    """The stored waves' bounds (the first member's with waves), else computed."""
    for c in members.values():
        starts = [int(w["first_trial"]) for w in c.waves]
        if starts and starts[0] == 0 and all(s < users for s in starts):
            return list(zip(starts, [*starts[1:], users], strict=True))
    return wave_bounds(users, wave)


def _types(c: StoredCondition) -> dict[int, int | None]:
    """The number of types of each stored wave's prior, by first trial."""
    out: dict[int, int | None] = {}
    for w in c.waves:
        prior = w.get("prior")
        out[int(w["first_trial"])] = None if not prior else int(prior["types"])
    return out


def _span(first: int, stop: int, top3: dict[str, FloatArray], oracle: FloatArray | None) -> Span:
    t = {k: mean_interval(v[first:stop]) for k, v in top3.items()}
    if oracle is None:
        return Span(first, stop, t, None, {})
    o = oracle[first:stop]
    ratio = {k: ratio_interval(v[first:stop], o) for k, v in top3.items()}
    return Span(first, stop, t, mean_interval(o), ratio)


def _title(c: StoredCondition) -> str:
    words = [w for w in c.label.split() if not w.startswith(f"prior={prior_kind(c.params)}")]
    return " ".join(words) + (f" (grid {c.grid})" if c.grid else "")


def population_groups(
    run: StoredRun, oracle_groups: Sequence[OracleGroup] = ()
) -> list[PopulationGroup]:
    """Every group of complete conditions with a population prior, in spec order.

    A group holds the conditions of one grid whose stored parameters differ only in their
    population prior (and, for ``none``, lack one), with the same wave size; a group is formed
    only around at least one condition with a fitted prior.

    Parameters
    ----------
    run
        The stored run.
    oracle_groups
        Its oracle groups (:func:`~apomdp.report.oracle.oracle_groups`); a group whose members
        have an oracle there is measured against it.
    """
    done = [c for c in run.conditions if c.complete and not is_oracle(c)]
    by_key: dict[tuple[str, int], dict[str, StoredCondition]] = {}
    for c in done:
        wave = prior_wave(c.params)
        if wave is not None:
            by_key.setdefault((_group_key(c), wave), {}).setdefault(prior_kind(c.params), c)
    flat = {_group_key(c): c for c in reversed(done) if prior_kind(c.params) == FLAT}
    stored = {c.id: c for c in run.conditions}
    out: list[PopulationGroup] = []
    for (key, wave), fitted in by_key.items():
        found = dict(fitted)
        if key in flat:
            found[FLAT] = flat[key]
        members = {k: found[k] for k in (*PRIOR_KINDS, *sorted(found)) if k in found}
        first = next(iter(fitted.values()))
        metrics = {k: c.metrics()["top3_percent"] for k, c in members.items()}
        users = min(v.size for v in metrics.values())
        oracle: StoredCondition | None = None
        oracle_top3: FloatArray | None = None
        for c in members.values():
            m = member_of(oracle_groups, c.id)
            if m is not None:
                oracle = stored[m.oracle_id]
                oracle_top3 = oracle.metrics()["top3_percent"]
                users = min(users, int(oracle_top3.size))
                break
        top3 = {k: v[:users] for k, v in metrics.items()}
        types = {k: _types(c) for k, c in members.items()}
        rows = []
        for index, (a, b) in enumerate(_bounds(members, users, wave)):
            span = _span(a, b, top3, oracle_top3)
            rows.append(
                WaveRow(
                    index,
                    a,
                    b,
                    {k: types[k].get(a) for k in members},
                    span.top3,
                    span.oracle_top3,
                    span.ratio,
                )
            )
        half = rows[len(rows) // 2].first
        out.append(
            PopulationGroup(
                _title(first),
                wave,
                members,
                oracle,
                users,
                tuple(rows),
                _span(0, users, top3, oracle_top3),
                _span(half, users, top3, oracle_top3),
            )
        )
    return out


# ------------------------------------------------------------------ tables
def _iv(iv: Interval | None, suffix: str = "") -> str:
    if iv is None or not math.isfinite(iv.mean):
        return "—"
    if not (math.isfinite(iv.low) and math.isfinite(iv.high)):
        return f"{iv.mean:.3f}{suffix}"
    return f"{iv.mean:.3f}{suffix} [{iv.low:.3f}, {iv.high:.3f}]"


def _types_text(n: int | None) -> str:
    return "flat" if n is None else str(n)


def wave_columns(g: PopulationGroup) -> list[str]:
    """The by-wave table's headings: wave, users, prior types per fitted kind, ``t_3`` per
    kind, the oracle's ``t_3`` and the ratio per kind (the last two with an oracle only)."""
    cols = ["Wave", "Users"]
    cols += [f"Prior types ({k})" for k in g.fitted]
    cols += [f"t_3 % {k} [95% CI]" for k in g.kinds]
    if g.oracle is not None:
        cols.append("t_3 % oracle [95% CI]")
        cols += [f"t_3 / t_3(oracle) {k} [95% CI]" for k in g.kinds]
    return cols


def _cells(g: PopulationGroup, row: WaveRow | Span, first: str, users: str) -> list[str]:
    cells = [first, users]
    if isinstance(row, WaveRow):
        cells += [_types_text(row.types.get(k)) for k in g.fitted]
    else:
        cells += [""] * len(g.fitted)
    cells += [_iv(row.top3[k], "%") for k in g.kinds]
    if g.oracle is not None:
        cells.append(_iv(row.oracle_top3, "%"))
        cells += [_iv(row.ratio.get(k)) for k in g.kinds]
    return cells


def _users_text(first: int, stop: int) -> str:
    return f"{first}–{stop - 1} ({stop - first})"


def wave_table(g: PopulationGroup) -> list[list[str]]:
    """The by-wave table's rows (:func:`wave_columns`), then the second half and all users."""
    rows = [_cells(g, w, str(w.wave), _users_text(w.first, w.stop)) for w in g.waves]
    n_half = len(g.waves) - len(g.waves) // 2
    for span, name in ((g.second_half, f"last {n_half} waves"), (g.overall, "all")):
        rows.append(_cells(g, span, name, _users_text(span.first, span.stop)))
    return rows


def group_heading(g: PopulationGroup) -> str:
    """``"<what the members share>, waves of <W> users"`` (the reader's ``iterations=`` form)."""
    return f"{display_label(g.title)}, waves of {g.wave} users"


LEARNING_NOTE = (
    "Users arrive in waves; before each wave, the pooled or mixture prior is fit from every "
    "earlier user (the first wave learns from the flat prior). none: the paper's flat prior, "
    "its users cut into the same waves (user i is the same simulated user under every prior). "
    "t_3: mean over the wave's users with a 95 % CI (1.96·s/√N); t_3 / t_3(oracle): mean t_3 "
    "over the oracle's mean t_3 on the same users, delta-method 95 % CI. Prior types: the "
    "number of user types of the prior the wave's users started from (pooled: 1; flat: none "
    "fitted yet). The last two rows pool the users of the second half of the waves, and all "
    "users."
)


def learning_markdown(groups: Sequence[PopulationGroup]) -> str:
    """The section ``## Learning across users``: one by-wave table per group (Markdown)."""
    from apomdp.report.tables import markdown_table

    parts = ["## Learning across users", "", LEARNING_NOTE]
    for g in groups:
        parts += ["", f"### {group_heading(g)}", "", markdown_table(wave_columns(g), wave_table(g))]
    return "\n".join(parts)


LEARNING_CSV_HEADER = (
    "group",
    "wave",
    "first_user",
    "users",
    "prior",
    "condition_id",
    "prior_types",
    "top3_percent_mean",
    "top3_percent_low",
    "top3_percent_high",
    "oracle_id",
    "oracle_top3_percent_mean",
    "top3_ratio_mean",
    "top3_ratio_low",
    "top3_ratio_high",
)


def _num(x: float | None) -> str:
    return "" if x is None or not math.isfinite(x) else repr(float(x))


def learning_csv(groups: Sequence[PopulationGroup]) -> str:
    """``learning.csv``: one row per group, wave and prior kind, at full precision (wave
    ``second_half`` and ``all`` rows summarise the group)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(LEARNING_CSV_HEADER)
    for g in groups:
        spans: list[tuple[str, WaveRow | Span]] = [(str(r.wave), r) for r in g.waves]
        spans += [("second_half", g.second_half), ("all", g.overall)]
        for name, row in spans:
            for k, c in g.members.items():
                t, r = row.top3[k], row.ratio.get(k)
                types = row.types.get(k) if isinstance(row, WaveRow) else None
                o = row.oracle_top3
                w.writerow(
                    [
                        g.title,
                        name,
                        row.first,
                        row.stop - row.first,
                        k,
                        c.id,
                        "" if types is None else types,
                        _num(t.mean),
                        _num(t.low),
                        _num(t.high),
                        "" if g.oracle is None else g.oracle.id,
                        _num(o.mean if o else None),
                        _num(r.mean if r else None),
                        _num(r.low if r else None),
                        _num(r.high if r else None),
                    ]
                )
    return buf.getvalue()
