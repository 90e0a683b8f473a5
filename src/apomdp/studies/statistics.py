"""Comparisons of one outcome between two conditions of a user study.

Every test, degree of freedom, p value and confidence interval comes from :mod:`scipy.stats`;
only the effect sizes' point estimates (definitions) are computed here.

Between subjects (:func:`compare_between`), two independent samples ``a`` and ``b``:

* Welch's t test (``ttest_ind(b, a, equal_var=False)``):
  ``t = (m_b - m_a) / sqrt(s_a**2 / n_a + s_b**2 / n_b)`` with the Welch-Satterthwaite degrees
  of freedom, and the 95 % confidence interval of ``m_b - m_a``.
* Mann-Whitney U (``mannwhitneyu(a, b)``, two-sided): ``U`` of condition ``a``, the number of
  pairs ``(x_a, x_b)`` with ``x_a > x_b`` plus half the ties; the rank-biserial correlation
  ``r = 1 - 2 U / (n_a n_b)`` is positive when ``b`` tends to be larger.
* Hedges' g: ``J (m_b - m_a) / s_p`` with the pooled SD
  ``s_p**2 = ((n_a - 1) s_a**2 + (n_b - 1) s_b**2) / (n_a + n_b - 2)`` and the small-sample
  correction ``J = 1 - 3 / (4 (n_a + n_b) - 9)``.

Within subjects (:func:`compare_within`), pairs ``(a_i, b_i)`` and differences
``d_i = b_i - a_i``:

* paired t test (``ttest_rel(b, a)``): ``t = mean(d) / (sd(d) / sqrt(n))``, ``n - 1`` degrees
  of freedom, and the 95 % confidence interval of ``mean(d)``.
* Wilcoxon signed-rank (``wilcoxon(d)``, two-sided, zero differences dropped): the statistic is
  ``min(W+, W-)``, the smaller of the rank sums of the positive and negative differences (ranks
  of ``|d|``); the matched-pairs rank-biserial correlation ``r = (W+ - W-) / (W+ + W-)`` is
  positive when ``b`` tends to be larger.
* Cohen's d_z: ``mean(d) / sd(d)``.

Standard deviations are sample ones (``ddof=1``). The effect sizes' 95 % confidence intervals
are bootstrap ones (``scipy.stats.bootstrap``, BCa, or percentile where BCa fails), resampling
each condition independently (between) or the differences (within), from a seeded generator:
the same seed gives the same interval. A resample without variance has an infinite effect (0
if its mean difference is 0 too); an interval that is not finite is reported as ``nan``.

Degenerate input (fewer than 2 values per condition or 2 pairs, no variance, only zero
differences) never raises: what cannot be computed is ``nan`` and :attr:`Comparison.note` says
why. :func:`adjust_p` applies the Benjamini-Hochberg false discovery rate adjustment.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.stats

from apomdp.errors import ValidationError

FloatArray = npt.NDArray[np.float64]

#: Confidence level of every interval.
CONFIDENCE = 0.95
#: Most bootstrap resamples.
MAX_RESAMPLES = 1_000_000
#: Fewest bootstrap resamples.
MIN_RESAMPLES = 100

_NAN = float("nan")
_NO_CI = (_NAN, _NAN)


@dataclass(frozen=True)
class Comparison:
    """One outcome compared between two conditions.

    Attributes
    ----------
    outcome
        What was compared.
    design
        ``"between"`` (independent samples) or ``"within"`` (paired).
    a, b
        The conditions' names; differences and effects are ``b`` minus ``a``.
    n_a, n_b
        Sample sizes used (within: both the number of pairs).
    mean_a, mean_b, sd_a, sd_b
        Each condition's mean and sample SD (``ddof=1``; ``nan`` with fewer than 2 values).
    difference
        ``mean_b - mean_a`` (within: the mean of the paired differences ``b - a``).
    difference_ci
        95 % confidence interval of ``difference`` from the t test.
    test
        ``"Welch's t"`` or ``"paired t"``.
    statistic, df, p
        The t test's statistic (positive when ``b`` is larger), degrees of freedom and
        two-sided p value.
    rank_test
        ``"Mann-Whitney U"`` or ``"Wilcoxon signed-rank"``.
    rank_statistic, rank_p
        Its statistic (``U`` of condition ``a``; ``min(W+, W-)``) and two-sided p value.
    effect
        ``"Hedges' g"`` (between) or ``"Cohen's d_z"`` (within).
    effect_size
        Its value, positive when ``b`` is larger.
    effect_ci
        Its 95 % bootstrap confidence interval (BCa, or percentile where BCa fails).
    rank_effect
        ``"rank-biserial r"``.
    rank_effect_size
        The rank-biserial correlation, in -1..1, positive when ``b`` tends to be larger.
    note
        Why something is ``nan``, or which interval was used instead of BCa; ``""`` if nothing
        is to be said.
    """

    outcome: str
    design: str
    a: str
    b: str
    n_a: int
    n_b: int
    mean_a: float
    mean_b: float
    sd_a: float
    sd_b: float
    difference: float
    difference_ci: tuple[float, float]
    test: str
    statistic: float
    df: float
    p: float
    rank_test: str
    rank_statistic: float
    rank_p: float
    effect: str
    effect_size: float
    effect_ci: tuple[float, float]
    rank_effect: str
    rank_effect_size: float
    note: str = ""


@dataclass(frozen=True)
class _TTest:
    """A t test's result (``nan`` where it could not be computed)."""

    statistic: float = _NAN
    df: float = _NAN
    p: float = _NAN
    ci: tuple[float, float] = _NO_CI


@dataclass(frozen=True)
class _Rank:
    """A rank test's result and its rank-biserial correlation."""

    statistic: float = _NAN
    p: float = _NAN
    effect: float = _NAN


@dataclass(frozen=True)
class _Effect:
    """An effect size and its bootstrap interval."""

    size: float = _NAN
    ci: tuple[float, float] = _NO_CI


@contextmanager
def _quiet() -> Iterator[None]:
    """Silence runtime warnings (constant groups, degenerate resamples): ``note`` tells."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


def _sample(values: Sequence[float], outcome: str) -> FloatArray:
    try:
        x = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValidationError(outcome, "values must be finite numbers") from None
    if x.ndim != 1 or not np.isfinite(x).all():
        raise ValidationError(outcome, "values must be finite numbers")
    return x


def _pairs(pairs: Sequence[tuple[float, float]], outcome: str) -> FloatArray:
    message = "values must be finite numbers in (a, b) pairs"
    try:
        x = np.asarray(pairs, dtype=float) if len(pairs) else np.empty((0, 2))
    except (TypeError, ValueError):
        raise ValidationError(outcome, message) from None
    if x.ndim != 2 or x.shape[1] != 2 or not np.isfinite(x).all():
        raise ValidationError(outcome, message)
    return x


def _check_resamples(resamples: int) -> None:
    if (
        not isinstance(resamples, int)
        or isinstance(resamples, bool)
        or not MIN_RESAMPLES <= resamples <= MAX_RESAMPLES
    ):
        raise ValidationError(
            "resamples",
            f"must be an integer in {MIN_RESAMPLES}..{MAX_RESAMPLES}, got {resamples!r}",
        )


def _mean(x: FloatArray) -> float:
    return float(x.mean()) if x.size else _NAN


def _sd(x: FloatArray) -> float:
    return float(x.std(ddof=1)) if x.size >= 2 else _NAN


def _constant(x: FloatArray) -> bool:
    return bool(np.ptp(x) == 0)


def _ratio(num: FloatArray, den: FloatArray) -> FloatArray:
    """``num / den``, where a zero ``den`` gives ``±inf``, or 0 if ``num`` is 0 too.

    A bootstrap resample without variance then has an infinite effect (no effect if its mean
    difference is 0 too) rather than ``nan``, which would spoil every interval.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        degenerate = np.where(num == 0, 0.0, np.copysign(np.inf, num))
        return np.asarray(np.where(den == 0, degenerate, num / den), dtype=float)


def _hedges_g(x: FloatArray, y: FloatArray, axis: int = -1) -> FloatArray:
    """Hedges' g of ``y`` against ``x`` along ``axis`` (vectorised for the bootstrap)."""
    n_x, n_y = x.shape[axis], y.shape[axis]
    squares = (n_x - 1) * x.var(axis=axis, ddof=1) + (n_y - 1) * y.var(axis=axis, ddof=1)
    d = _ratio(y.mean(axis=axis) - x.mean(axis=axis), np.sqrt(squares / (n_x + n_y - 2)))
    return np.asarray(d * (1 - 3 / (4 * (n_x + n_y) - 9)), dtype=float)


def _d_z(d: FloatArray, axis: int = -1) -> FloatArray:
    """Cohen's d_z of the differences ``d`` along ``axis`` (vectorised for the bootstrap)."""
    return _ratio(d.mean(axis=axis), d.std(axis=axis, ddof=1))


def _t_test(result: Any) -> _TTest:
    """The fields of a scipy ``TtestResult``, with its 95 % interval."""
    ci = result.confidence_interval(CONFIDENCE)
    return _TTest(
        float(result.statistic),
        float(result.df),
        float(result.pvalue),
        (float(ci.low), float(ci.high)),
    )


def _bootstrap_ci(
    data: tuple[FloatArray, ...],
    statistic: Callable[..., FloatArray],
    seed: int,
    resamples: int,
    notes: list[str],
) -> tuple[float, float]:
    """95 % bootstrap interval of ``statistic``: BCa, else percentile, else ``nan``."""
    for method in ("BCa", "percentile"):
        with _quiet():
            result = scipy.stats.bootstrap(
                data,
                statistic,
                n_resamples=resamples,
                vectorized=True,
                paired=False,
                confidence_level=CONFIDENCE,
                method=method,
                random_state=np.random.default_rng(seed),
            )
        low, high = float(result.confidence_interval.low), float(result.confidence_interval.high)
        if np.isfinite(low) and np.isfinite(high):
            if method != "BCa":
                notes.append("BCa interval failed, percentile bootstrap interval used")
            return low, high
    notes.append("no bootstrap interval (degenerate resamples)")
    return _NO_CI


def _mann_whitney(x: FloatArray, y: FloatArray) -> _Rank:
    with _quiet():
        result = scipy.stats.mannwhitneyu(x, y, alternative="two-sided")
    u = float(result.statistic)
    return _Rank(u, float(result.pvalue), 1 - 2 * u / (x.size * y.size))


def _wilcoxon(d: FloatArray, notes: list[str]) -> _Rank:
    nonzero = d[d != 0]
    if not nonzero.size:
        notes.append("every paired difference is zero (no signed-rank test)")
        return _Rank()
    with _quiet():
        result = scipy.stats.wilcoxon(d, zero_method="wilcox", alternative="two-sided")
    ranks = scipy.stats.rankdata(np.abs(nonzero))
    w_plus, w_minus = float(ranks[nonzero > 0].sum()), float(ranks[nonzero < 0].sum())
    effect = (w_plus - w_minus) / (w_plus + w_minus)
    return _Rank(float(result.statistic), float(result.pvalue), effect)


def _comparison(
    outcome: str,
    design: str,
    names: tuple[str, str],
    x: FloatArray,
    y: FloatArray,
    difference: float,
    t: _TTest,
    rank: _Rank,
    effect: _Effect,
    notes: list[str],
) -> Comparison:
    within = design == "within"
    return Comparison(
        outcome=outcome,
        design=design,
        a=names[0],
        b=names[1],
        n_a=int(x.size),
        n_b=int(y.size),
        mean_a=_mean(x),
        mean_b=_mean(y),
        sd_a=_sd(x),
        sd_b=_sd(y),
        difference=difference,
        difference_ci=t.ci,
        test="paired t" if within else "Welch's t",
        statistic=t.statistic,
        df=t.df,
        p=t.p,
        rank_test="Wilcoxon signed-rank" if within else "Mann-Whitney U",
        rank_statistic=rank.statistic,
        rank_p=rank.p,
        effect="Cohen's d_z" if within else "Hedges' g",
        effect_size=effect.size,
        effect_ci=effect.ci,
        rank_effect="rank-biserial r",
        rank_effect_size=rank.effect,
        note="; ".join(notes),
    )


def compare_between(
    outcome: str,
    a: str,
    values_a: Sequence[float],
    b: str,
    values_b: Sequence[float],
    seed: int = 0,
    resamples: int = 9999,
) -> Comparison:
    """Compare an outcome between two independent groups (a between-subjects design).

    Parameters
    ----------
    outcome
        What is compared (names the field in errors).
    a, values_a
        The first condition and its values.
    b, values_b
        The second condition and its values; differences and effects are ``b`` minus ``a``.
    seed
        Seed of the bootstrap's generator.
    resamples
        Bootstrap resamples (100..1,000,000).

    Returns
    -------
    Comparison
        Welch's t, Mann-Whitney U, Hedges' g with its bootstrap interval and the rank-biserial
        correlation; ``nan`` fields, with a ``note``, where the data do not allow them.

    Raises
    ------
    ValidationError
        Naming ``outcome`` if a value is not a finite number; ``resamples`` if out of range.
    """
    x, y = _sample(values_a, outcome), _sample(values_b, outcome)
    _check_resamples(resamples)
    notes: list[str] = []
    t, rank, effect = _TTest(), _Rank(), _Effect()
    if min(x.size, y.size) < 2:
        notes.append("too few values (at least 2 per condition are needed)")
    else:
        rank = _mann_whitney(x, y)
        if _constant(x) and _constant(y):
            notes.append("no variance within either condition")
        else:
            with _quiet():
                t = _t_test(scipy.stats.ttest_ind(y, x, equal_var=False))
            g = float(_hedges_g(x, y))
            effect = _Effect(g, _bootstrap_ci((x, y), _hedges_g, seed, resamples, notes))
    difference = _mean(y) - _mean(x)
    return _comparison(outcome, "between", (a, b), x, y, difference, t, rank, effect, notes)


def compare_within(
    outcome: str,
    a: str,
    b: str,
    pairs: Sequence[tuple[float, float]],
    seed: int = 0,
    resamples: int = 9999,
) -> Comparison:
    """Compare an outcome between two conditions met by the same people (within subjects).

    Parameters
    ----------
    outcome
        What is compared (names the field in errors).
    a, b
        The conditions; differences and effects are ``b`` minus ``a``.
    pairs
        ``(value under a, value under b)``, one pair per participant.
    seed
        Seed of the bootstrap's generator.
    resamples
        Bootstrap resamples (100..1,000,000).

    Returns
    -------
    Comparison
        The paired t test, Wilcoxon's signed-rank test, Cohen's d_z with its bootstrap interval
        and the matched-pairs rank-biserial correlation; ``nan`` fields, with a ``note``, where
        the data do not allow them.

    Raises
    ------
    ValidationError
        Naming ``outcome`` if a value is not a finite number or an entry is not a pair;
        ``resamples`` if out of range.
    """
    table = _pairs(pairs, outcome)
    _check_resamples(resamples)
    x, y = table[:, 0], table[:, 1]
    d = y - x
    notes: list[str] = []
    t, rank, effect = _TTest(), _Rank(), _Effect()
    if d.size < 2:
        notes.append("too few pairs (at least 2 are needed)")
    else:
        if _constant(d):
            notes.append("the paired differences have no variance")
        else:
            with _quiet():
                t = _t_test(scipy.stats.ttest_rel(y, x))
            effect = _Effect(float(_d_z(d)), _bootstrap_ci((d,), _d_z, seed, resamples, notes))
        rank = _wilcoxon(d, notes)
    return _comparison(outcome, "within", (a, b), x, y, _mean(d), t, rank, effect, notes)


def adjust_p(p_values: Sequence[float]) -> list[float]:
    """Benjamini-Hochberg adjusted p values (``scipy.stats.false_discovery_control``).

    Parameters
    ----------
    p_values
        p values in 0..1; ``nan`` entries (tests that could not be computed) are left out of
        the adjustment and stay ``nan``.

    Returns
    -------
    list[float]
        The adjusted p values, in the given order.

    Raises
    ------
    ValidationError
        Naming ``p_values`` if an entry is neither ``nan`` nor a number in 0..1.
    """
    try:
        p = np.asarray(p_values, dtype=float)
    except (TypeError, ValueError):
        raise ValidationError("p_values", "must be numbers in 0..1 (or nan)") from None
    known = ~np.isnan(p)
    if p.ndim != 1 or not ((p[known] >= 0) & (p[known] <= 1)).all():
        raise ValidationError("p_values", "must be numbers in 0..1 (or nan)")
    adjusted = np.full(p.shape, _NAN)
    if known.any():
        adjusted[known] = scipy.stats.false_discovery_control(p[known], method="bh")
    return [float(v) for v in adjusted]
