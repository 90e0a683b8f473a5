"""The report's numbers equal an independent computation from steps.csv and participants.csv."""

from __future__ import annotations

import csv
import io
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.stats

from apomdp.studies.analysis import compare_conditions, condition_series, reliability
from apomdp.studies.instruments import cronbach_alpha
from apomdp.studies.report import write_report
from apomdp.studies.simulated import simulated_series


def _rows(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def test_fig8_series_are_the_mean_and_sd_over_the_sessions_in_steps_csv(between_study):
    data, _ = between_study
    rows = _rows(data.steps.to_csv())
    for condition in ("isvr", "svr"):
        sessions: dict[str, list[dict[str, str]]] = {}
        for r in rows:
            if r["condition"] == condition and r["excluded"] == "false":
                sessions.setdefault(r["session"], []).append(r)
        cum = np.array([np.cumsum([float(r["reward"]) for r in s]) for s in sessions.values()])
        h = np.array([[float(r["mean_entropy"]) for r in s] for s in sessions.values()])
        ranks = np.array(
            [
                [sum(int(r["value_rank"]) == k for r in s) for k in (1, 2, 3)]
                for s in sessions.values()
            ]
        )
        got = condition_series(data, condition)
        assert got.sessions == len(sessions) >= 2
        np.testing.assert_allclose(got.reward_mean, cum.mean(axis=0), atol=1e-9)
        np.testing.assert_allclose(got.reward_std, cum.std(axis=0), atol=1e-9)
        np.testing.assert_allclose(got.entropy_mean, h.mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(got.entropy_std, h.std(axis=0), atol=1e-12)
        np.testing.assert_allclose(got.rank_mean, ranks.mean(axis=0))
        assert got.entropy_max == math.log2(27) and got.steps == 12
        assert got.at_step.tolist() == [len(sessions)] * 12


def _by_condition(data, column):  # type: ignore[no-untyped-def]
    out: dict[str, dict[str, float]] = {}
    for r in _rows(data.participants.to_csv()):
        if r["excluded"] == "false" and r[column] != "":
            out.setdefault(r["condition"], {})[r["participant"]] = float(r[column])
    return out


def test_between_subjects_uses_welch_and_mann_whitney_on_participants_csv(between_study):
    data, _ = between_study
    rows = compare_conditions(data, seed=1, resamples=2000)
    outcomes = {r.outcome.column for r in rows}
    assert {"mean_value", "top_value_share", "final_entropy", "cumulative_reward"} <= outcomes
    assert "godspeed_likeability" in outcomes
    for r in rows:
        c = r.result
        assert (c.design, c.test, c.rank_test) == ("between", "Welch's t", "Mann-Whitney U")
        v = _by_condition(data, r.outcome.column)
        a, b = list(v[c.a].values()), list(v[c.b].values())
        assert (c.n_a, c.n_b) == (len(a), len(b))
        with warnings.catch_warnings():  # a nearly constant outcome (final H(T)) warns
            warnings.simplefilter("ignore", RuntimeWarning)
            welch = scipy.stats.ttest_ind(b, a, equal_var=False)
        if math.isfinite(c.p):
            assert c.statistic == pytest.approx(float(welch.statistic), rel=1e-10)
            assert c.p == pytest.approx(float(welch.pvalue), rel=1e-10)
        u = scipy.stats.mannwhitneyu(a, b, alternative="two-sided")
        assert c.rank_p == pytest.approx(float(u.pvalue), rel=1e-10)
        # the only pair of conditions: the adjusted p is the p
        assert r.p_adjusted == pytest.approx(c.p, nan_ok=True)
    rc = next(r for r in rows if r.outcome.column == "cumulative_reward")
    assert not rc.comparable  # ISVR's R_c counts its information bonus, SVR's does not
    assert all(r.comparable for r in rows if r.outcome.column != "cumulative_reward")


def test_within_subjects_pairs_each_participants_two_sessions(within_study):
    data = within_study
    rows = compare_conditions(data, seed=1, resamples=2000)
    assert {r.outcome.column for r in rows} >= {"mean_value", "comfort_comfort"}
    for r in rows:
        c = r.result
        assert (c.design, c.test, c.rank_test) == ("within", "paired t", "Wilcoxon signed-rank")
        v = _by_condition(data, r.outcome.column)
        both = sorted(set(v[c.a]) & set(v[c.b]))
        a, b = [v[c.a][p] for p in both], [v[c.b][p] for p in both]
        assert c.n_a == c.n_b == len(both) == 4
        paired = scipy.stats.ttest_rel(b, a)
        if math.isfinite(c.p):
            assert c.p == pytest.approx(float(paired.pvalue), rel=1e-10)
        assert c.difference == pytest.approx(float(np.mean(np.subtract(b, a))))


def test_cronbachs_alpha_is_over_every_sheet_with_reverse_coding(within_study):
    data = within_study
    got = reliability(data)["comfort"]["comfort"]
    table = np.array([[a.answers["calm"], 8 - a.answers["tense"]] for a in data.answers])
    assert got == cronbach_alpha(table)


def test_the_report_page_holds_the_figures_the_tables_and_the_exclusions(
    between_study, tmp_path: Path
):
    pytest.importorskip("matplotlib")
    data, db = between_study
    sim = {c: simulated_series(data.spec, c, 50, 12) for c in data.spec.condition_names}
    files = write_report(data, tmp_path / "r", str(db), sim, seed=1)
    page = files.index.read_text()
    assert "1 of 6 sessions excluded" in page and "did not understand the task" in page
    assert page.count("data:image/png;base64,") == 2  # Fig. 8 for each condition
    assert "50 simulated users" in page and "Welch" in page and "Cronbach" in page
    assert "R_c is not comparable" in page
    assert sorted(p.name for p in files.figures) == [
        "fig8-isvr.pdf", "fig8-isvr.png", "fig8-svr.pdf", "fig8-svr.png"
    ]  # fmt: skip
    assert files.comparisons is not None
    table = _rows(files.comparisons.read_text())
    mv = next(r for r in table if r["outcome"] == "mean_value")
    v = _by_condition(data, "mean_value")
    expected = scipy.stats.ttest_ind(
        list(v["svr"].values()), list(v["isvr"].values()), equal_var=False
    )
    assert float(mv["p"]) == pytest.approx(float(expected.pvalue), rel=1e-9)
