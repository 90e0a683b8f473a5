"""Comparisons between two conditions, checked against independent computations by hand."""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from collections.abc import Iterator

import numpy as np
import pytest
import scipy.stats

from apomdp.errors import ValidationError
from apomdp.studies.statistics import Comparison, adjust_p, compare_between, compare_within

R = 2000  # bootstrap resamples in tests

A = [3.1, 4.5, 2.2, 5.0, 3.8]
B = [4.9, 5.5, 6.1, 4.2, 7.0, 5.8]


@pytest.fixture
def strict() -> Iterator[None]:
    """Turn every warning into an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


def nan_fields(c: Comparison) -> set[str]:
    """The fields of ``c`` that are nan (an interval if either bound is)."""
    out = set()
    for field in dataclasses.fields(c):
        value = getattr(c, field.name)
        bounds = value if isinstance(value, tuple) else (value,)
        if any(isinstance(v, float) and math.isnan(v) for v in bounds):
            out.add(field.name)
    return out


T_TEST = {"statistic", "df", "p", "difference_ci"}
RANK = {"rank_statistic", "rank_p", "rank_effect_size"}
EFFECT = {"effect_size", "effect_ci"}


# --- between subjects ---------------------------------------------------------------------------


def test_welch_matches_the_textbook_formula() -> None:
    a, b = np.array(A), np.array(B)
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    t = (b.mean() - a.mean()) / math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))  # Welch-Satterthwaite
    p = 2 * scipy.stats.t.sf(abs(t), df)
    half = scipy.stats.t.ppf(0.975, df) * math.sqrt(va + vb)

    c = compare_between("ease", "fixed", A, "adaptive", B, resamples=R)
    assert (c.outcome, c.design, c.a, c.b, c.n_a, c.n_b) == (
        "ease",
        "between",
        "fixed",
        "adaptive",
        5,
        6,
    )
    assert c.test == "Welch's t"
    assert c.statistic == pytest.approx(t, abs=1e-10)
    assert c.df == pytest.approx(df, abs=1e-10)
    assert c.p == pytest.approx(p, abs=1e-10)
    assert c.difference == pytest.approx(b.mean() - a.mean(), abs=1e-12)
    assert c.difference_ci == pytest.approx(
        (b.mean() - a.mean() - half, b.mean() - a.mean() + half), abs=1e-10
    )
    assert (c.mean_a, c.sd_a) == pytest.approx((3.72, a.std(ddof=1)), abs=1e-12)
    assert (c.mean_b, c.sd_b) == pytest.approx((5.583333333333333, b.std(ddof=1)), abs=1e-12)
    assert c.note == ""
    assert nan_fields(c) == set()


def test_hedges_g_by_hand() -> None:
    # a = 1 2 3: mean 2, var 1; b = 2 4 6: mean 4, var 4
    # pooled var = (2 * 1 + 2 * 4) / (3 + 3 - 2) = 2.5; d = (4 - 2) / sqrt(2.5)
    # J = 1 - 3 / (4 * 6 - 9) = 0.8; g = 1.6 / sqrt(2.5) = 1.01192885...
    c = compare_between("x", "a", [1, 2, 3], "b", [2, 4, 6], resamples=R)
    assert c.effect == "Hedges' g"
    assert c.effect_size == pytest.approx(1.6 / math.sqrt(2.5), abs=1e-12)
    swapped = compare_between("x", "b", [2, 4, 6], "a", [1, 2, 3], resamples=R)
    assert swapped.effect_size == pytest.approx(-1.6 / math.sqrt(2.5), abs=1e-12)


def test_mann_whitney_by_counting_pairs() -> None:
    a, b = [1, 3, 5], [2, 4, 6, 8]
    # pairs with x_a > x_b: 3 > 2; 5 > 2, 5 > 4 -> U_a = 3 of 3 * 4 = 12 pairs
    # rank-biserial r = 1 - 2 * 3 / 12 = 0.5 (b tends to be larger)
    # exact p: every choice of 3 of the 7 values as a's is equally likely under H0
    pooled = a + b

    def u_of(chosen: tuple[int, ...]) -> int:
        rest = [v for v in pooled if v not in chosen]
        return sum(x > y for x in chosen for y in rest)

    us = [u_of(chosen) for chosen in itertools.combinations(pooled, 3)]
    p = 2 * min(sum(u <= 3 for u in us), sum(u >= 3 for u in us)) / len(us)

    c = compare_between("x", "a", a, "b", b, resamples=R)
    assert c.rank_test == "Mann-Whitney U"
    assert c.rank_statistic == 3
    assert c.rank_p == pytest.approx(p, abs=1e-12)
    assert c.rank_effect == "rank-biserial r"
    assert c.rank_effect_size == pytest.approx(0.5, abs=1e-12)


def test_mann_whitney_counts_ties_as_half() -> None:
    # a = 1 2 2, b = 2 3: 2 vs 2 twice (ties, 0.5 each), nothing else in a is larger: U_a = 1
    # r = 1 - 2 * 1 / 6 = 2/3
    c = compare_between("x", "a", [1, 2, 2], "b", [2, 3], resamples=R)
    assert c.rank_statistic == 1
    assert c.rank_effect_size == pytest.approx(2 / 3, abs=1e-12)


def test_effect_interval_is_deterministic_for_a_seed(strict: None) -> None:
    first = compare_between("x", "a", A, "b", B, seed=7, resamples=R)
    again = compare_between("x", "a", A, "b", B, seed=7, resamples=R)
    other = compare_between("x", "a", A, "b", B, seed=8, resamples=R)
    low, high = first.effect_ci
    assert low < first.effect_size < high
    assert first == again
    assert other.effect_ci != first.effect_ci
    assert other.effect_size == first.effect_size


def test_percentile_interval_when_bca_fails(strict: None) -> None:
    # with 2 values in a, every jackknife sample of a has 1 value: BCa cannot be computed
    c = compare_between("x", "a", [1, 2], "b", list(range(1, 11)), resamples=R)
    assert "percentile" in c.note
    low, high = c.effect_ci
    assert low < c.effect_size < high


def test_too_few_values(strict: None) -> None:
    c = compare_between("x", "a", [1.0], "b", [2.0, 4.0], resamples=R)
    assert c.note == "too few values (at least 2 per condition are needed)"
    assert (c.n_a, c.n_b, c.mean_a, c.mean_b, c.difference) == (1, 2, 1.0, 3.0, 2.0)
    assert nan_fields(c) == {"sd_a"} | T_TEST | RANK | EFFECT
    empty = compare_between("x", "a", [], "b", [], resamples=R)
    means = {"mean_a", "mean_b", "sd_a", "sd_b", "difference"}
    assert nan_fields(empty) == means | T_TEST | RANK | EFFECT


def test_no_variance(strict: None) -> None:
    c = compare_between("x", "a", [1, 1, 1], "b", [2, 2, 2], resamples=R)
    assert c.note == "no variance within either condition"
    assert nan_fields(c) == T_TEST | EFFECT
    assert (c.sd_a, c.sd_b, c.difference) == (0.0, 0.0, 1.0)
    assert (c.rank_statistic, c.rank_effect_size) == (0.0, 1.0)  # every b is larger


def test_one_constant_group_still_has_a_t_test(strict: None) -> None:
    # Welch's t with s_a = 0: t = (7/3 - 1) / sqrt(1/3 / 3) = 4, df = n_b - 1 = 2
    c = compare_between("x", "a", [1, 1, 1], "b", [2, 3, 2], resamples=R)
    assert (c.statistic, c.df) == pytest.approx((4.0, 2.0), abs=1e-12)
    # half of b's resamples are constant too: infinite effects, no finite interval
    assert c.note == "no bootstrap interval (degenerate resamples)"
    assert nan_fields(c) == {"effect_ci"}


@pytest.mark.parametrize("bad", [[1.0, float("nan")], [float("inf"), 1.0], ["x", 1.0]])
def test_non_finite_values_are_refused(bad: list[float]) -> None:
    with pytest.raises(ValidationError) as info:
        compare_between("ease", "a", bad, "b", [1.0, 2.0])
    assert str(info.value) == "ease: values must be finite numbers"


def test_resamples_are_checked() -> None:
    with pytest.raises(ValidationError, match=r"^resamples: must be an integer in 100\.\."):
        compare_between("x", "a", A, "b", B, resamples=10)


# --- within subjects ----------------------------------------------------------------------------

PAIRS = [(3.0, 4.0), (5.0, 7.0), (4.0, 4.0), (6.0, 8.0), (2.0, 5.0)]


def test_paired_t_by_hand() -> None:
    # d = b - a = 1 2 0 2 3: mean 1.6, squared deviations .36 .16 2.56 .16 1.96 = 5.2,
    # var 1.3; t = 1.6 / sqrt(1.3 / 5), df 4; d_z = 1.6 / sqrt(1.3)
    se = math.sqrt(1.3 / 5)
    t = 1.6 / se
    half = scipy.stats.t.ppf(0.975, 4) * se
    c = compare_within("ease", "fixed", "adaptive", PAIRS, resamples=R)
    assert (c.design, c.n_a, c.n_b, c.test) == ("within", 5, 5, "paired t")
    assert c.statistic == pytest.approx(t, abs=1e-10)
    assert c.df == 4
    assert c.p == pytest.approx(2 * scipy.stats.t.sf(t, 4), abs=1e-10)
    assert c.difference == pytest.approx(1.6, abs=1e-12)
    assert c.difference_ci == pytest.approx((1.6 - half, 1.6 + half), abs=1e-10)
    assert (c.mean_a, c.mean_b) == pytest.approx((4.0, 5.6), abs=1e-12)
    assert c.effect == "Cohen's d_z"
    assert c.effect_size == pytest.approx(1.6 / math.sqrt(1.3), abs=1e-12)
    # signed ranks without the zero: |d| = 1 2 2 3 -> ranks 1 2.5 2.5 4, all positive:
    # W+ = 10, W- = 0, statistic min = 0, rank-biserial (10 - 0) / 10 = 1
    assert c.rank_test == "Wilcoxon signed-rank"
    assert c.rank_statistic == 0
    assert c.rank_effect_size == 1
    assert nan_fields(c) == set()


def test_wilcoxon_by_hand() -> None:
    # d = 1 -2 3 4 -0.5 5; ranks of |d| (0.5 1 2 3 4 5 -> 1..6): 2 3 4 5 1 6
    # W+ = 2 + 4 + 5 + 6 = 17, W- = 3 + 1 = 4: statistic 4; r = (17 - 4) / 21 = 13/21
    # exact p: of the 2**6 sign patterns, those with W- <= 4 are {}, {1}, {2}, {3}, {4},
    # {1, 2}, {1, 3}: 7, so p = 2 * 7 / 64
    b = [11, 8, 13, 14, 9.5, 15]
    c = compare_within("x", "a", "b", [(10.0, v) for v in b], resamples=R)
    assert c.rank_statistic == 4
    assert c.rank_p == pytest.approx(14 / 64, abs=1e-12)
    assert c.rank_effect_size == pytest.approx(13 / 21, abs=1e-12)
    mirrored = compare_within("x", "b", "a", [(v, 10.0) for v in b], resamples=R)
    assert mirrored.rank_effect_size == pytest.approx(-13 / 21, abs=1e-12)
    assert mirrored.effect_size == pytest.approx(-c.effect_size, abs=1e-12)


def test_within_interval_contains_the_estimate_and_is_deterministic(strict: None) -> None:
    pairs = [(3, 4), (2, 3), (3, 3), (4, 5), (2, 4), (3, 4), (4, 4), (2, 3), (5, 4), (1, 3)]
    first = compare_within("x", "a", "b", pairs, seed=1, resamples=R)
    low, high = first.effect_ci
    assert low < first.effect_size < high
    assert compare_within("x", "a", "b", pairs, seed=1, resamples=R) == first
    assert compare_within("x", "a", "b", pairs, seed=2, resamples=R).effect_ci != first.effect_ci


def test_identical_pairs(strict: None) -> None:
    c = compare_within("x", "a", "b", [(1, 1), (2, 2), (4, 4)], resamples=R)
    assert c.note == (
        "the paired differences have no variance; "
        "every paired difference is zero (no signed-rank test)"
    )
    assert c.difference == 0
    assert nan_fields(c) == T_TEST | RANK | EFFECT


def test_constant_differences_keep_the_signed_rank_test(strict: None) -> None:
    c = compare_within("x", "a", "b", [(1, 2), (2, 3), (3, 4)], resamples=R)
    assert c.note == "the paired differences have no variance"
    assert nan_fields(c) == T_TEST | EFFECT
    # W+ = 1 + 2 + 3 = 6 (ties: 2 each), W- = 0; exact two-sided p = 2 / 2**3
    assert (c.rank_statistic, c.rank_p, c.rank_effect_size) == (0, 0.25, 1)


@pytest.mark.parametrize("pairs", [[], [(1.0, 2.0)]])
def test_too_few_pairs(strict: None, pairs: list[tuple[float, float]]) -> None:
    c = compare_within("x", "a", "b", pairs, resamples=R)
    assert c.note == "too few pairs (at least 2 are needed)"
    assert (c.n_a, c.n_b) == (len(pairs), len(pairs))
    means = {"mean_a", "mean_b", "difference"} if not pairs else set()
    assert nan_fields(c) == means | {"sd_a", "sd_b"} | T_TEST | RANK | EFFECT


@pytest.mark.parametrize("bad", [[(1.0, float("nan"))], [(1.0, 2.0, 3.0)], [1.0, 2.0]])
def test_bad_pairs_are_refused(bad: list[tuple[float, float]]) -> None:
    with pytest.raises(ValidationError, match=r"^ease: values must be finite numbers"):
        compare_within("ease", "a", "b", bad)


def test_comparison_is_frozen() -> None:
    c = compare_within("x", "a", "b", PAIRS, resamples=R)
    assert isinstance(c, Comparison)
    with pytest.raises(AttributeError):
        c.p = 0.0  # type: ignore[misc]


# --- Benjamini-Hochberg -------------------------------------------------------------------------


def test_adjust_p_by_hand_and_against_scipy() -> None:
    # sorted 0.01 0.03 0.04 0.2 -> p * 4 / rank: 0.04 0.06 0.0533 0.2; running minimum from
    # the top: 0.2, 0.0533, 0.0533, 0.04
    p = [0.01, 0.04, 0.03, 0.2]
    assert adjust_p(p) == pytest.approx([0.04, 0.16 / 3, 0.16 / 3, 0.2], abs=1e-12)
    assert adjust_p(p) == pytest.approx(list(scipy.stats.false_discovery_control(p)), abs=1e-15)


def test_adjust_p_keeps_nan_out() -> None:
    nan = float("nan")
    got = adjust_p([0.01, nan, 0.04, 0.03, nan, 0.2])
    assert math.isnan(got[1]) and math.isnan(got[4])
    assert [got[i] for i in (0, 2, 3, 5)] == pytest.approx(
        [0.04, 0.16 / 3, 0.16 / 3, 0.2], abs=1e-12
    )
    assert adjust_p([]) == []
    assert all(math.isnan(v) for v in adjust_p([nan, nan]))


@pytest.mark.parametrize("bad", [[0.5, 1.5], [-0.1], [float("inf")], [[0.1, 0.2]]])
def test_adjust_p_refuses_bad_values(bad: list[float]) -> None:
    with pytest.raises(ValidationError, match=r"^p_values: must be numbers in 0\.\.1"):
        adjust_p(bad)
