"""The report's main table (verdict first, blank columns left out, the paper's columns only for
the paper's spec), the top-value share in the report, and the figures' helpers."""

import csv
import io
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from apomdp.config.spec import parse_spec
from apomdp.experiments.grid import display_label, run_grid
from apomdp.experiments.metrics import Summary
from apomdp.experiments.oracle import Interval
from apomdp.experiments.results import ResultStore
from apomdp.experiments.runner import LocalRunner
from apomdp.experiments.stored import StepSeries, StoredCondition, load_run
from apomdp.report import build_report
from apomdp.report.figures import _same_as, comparison_groups, series_stats
from apomdp.report.tables import (
    CSV_HEADER,
    Diff,
    Table1Row,
    TimingRow,
    _verdict,
    main_table,
    percent_interval,
    timing_cells,
    verdict_cell,
)

# the paper's spec in miniature: its name makes it "the paper's own spec"
PAPER = """
name = "paper"
seed = 1
[[grid]]
name = "reduced"
reward = ["svr", "isvr"]
replan_every = 1
trials = 6
iterations = 100

[[grid]]
name = "full"
scenario = "real"
reward = "isvr"
trials = 3
iterations = 12
"""

#: table1.csv's columns before the top-value share was added (the data's contract).
OLD_CSV_HEADER = (
    "condition_id", "grid", "label", "scenario", "solver", "reward", "iterations",
    "replan_every", "value_period", "observation_accuracy", "trials", "seed", "status",
    "cumulative_reward_mean", "cumulative_reward_std", "top3_percent_mean", "top3_percent_std",
    "final_entropy_mean", "final_entropy_std", "true_impact_mean", "true_impact_std",
    "mean_value_mean", "mean_value_std", "paper_cumulative_reward_mean",
    "paper_cumulative_reward_std", "paper_top3_percent_mean", "paper_top3_percent_std",
    "paper_final_entropy_mean", "paper_final_entropy_std", "diff_cumulative_reward",
    "se_diff_cumulative_reward", "z_cumulative_reward", "diff_top3_percent",
    "se_diff_top3_percent", "z_top3_percent", "diff_final_entropy", "se_diff_final_entropy",
    "z_final_entropy", "matches", "verdict", "oracle_id", "oracle_pairs",
    "oracle_top3_percent_mean", "top3_ratio_mean", "top3_ratio_low", "top3_ratio_high",
    "regret_mean", "regret_low", "regret_high",
)  # fmt: skip


@pytest.fixture(scope="module")
def paper_dir(tmp_path_factory):
    path = tmp_path_factory.mktemp("paper-results")
    spec = parse_spec(PAPER, "paper.toml")
    with LocalRunner(1) as runner, ResultStore(path, {"spec": spec.info()}) as store:
        run_grid(spec.entries, runner, store)
    return path, build_report(path)


def test_the_papers_table_reads_verdict_then_t3_H_Rc_and_drops_blank_columns(paper_dir):
    _, report = paper_dir
    columns, cells = main_table(report.run, report.rows)
    assert [c.key for c in columns] == [
        "scenario", "solver", "reward", "iterations", "t_c", "trials", "verdict",
        "t3", "t3_paper", "t3_diff", "top_value", "h", "h_paper", "h_diff",
        "rc", "rc_paper", "rc_diff", "impact", "value",
    ]  # fmt: skip
    # left out, blank in every row: users, t_V(s), obs. acc., other settings, the oracle's
    md = report.table1_md.read_text()
    assert md.startswith("# Table 1 — ours beside the paper's\n")
    header = next(x for x in md.splitlines() if x.startswith("| Scenario"))
    first = "| Scenario | Solver | Reward | iterations | t_c | trials | vs paper | t_3 % (ours) |"
    assert header.startswith(first)
    assert "t_V(s)" not in header and "Regret" not in header and "| n |" not in header
    assert "Columns left out, the same for every row: Users" in md
    isvr = report.rows[1]
    assert str(cells[1][columns.index(next(c for c in columns if c.key == "t3_paper"))]) == (
        "71.069% ± 19.727"
    )
    assert str(cells[1][6]) == isvr.verdict and isvr.verdict in md
    assert str(cells[2][6]) == "no paper row" and cells[2][6].blank
    stored = isvr.condition.metrics()["top_value_percent"]
    top_value = cells[1][[c.key for c in columns].index("top_value")]
    assert (top_value.text, top_value.detail) == (
        f"{np.mean(stored):.3f}%",
        f"± {np.std(stored):.3f}",
    )
    html = report.index_html.read_text()
    assert "<h2>Table 1: ours beside the paper&#x27;s</h2>" in html
    assert '<th colspan="3">t_3 %</th>' in html and '<th rowspan="2">Top-value %</th>' in html
    assert '<th rowspan="2">iterations</th>' in html
    assert f'{top_value.text}<span class="d">{top_value.detail}</span>' in html


def test_nothing_a_reader_sees_says_n_for_the_iterations(paper_dir):
    _, report = paper_dir
    html = report.index_html.read_text()
    visible = re.sub(r"<pre>.*?</pre>", "", html, flags=re.S)  # the spec's own text
    visible = re.sub(r'src="data:[^"]*"', "", visible)
    assert not re.search(r"(?<![\w-])n=\d", visible)
    assert "iterations=100" in visible and "trials × iterations" in visible
    for f in report.figures:
        assert not re.search(r"(?<![\w-])n=\d", f.title + f.caption), f.title
    for text in (report.table1_md.read_text(), report.timings_md.read_text()):
        assert not re.search(r"(?<![\w-])n=\d", text)
    # file names keep the stored form
    assert any("-n-100-" in f.path.name for f in report.figures)
    label = "reduced QMDP ISVR t_c=1 n=100"
    assert display_label(label) == "reduced QMDP ISVR t_c=1 iterations=100"
    assert display_label("BEB(n=3) n=5") == "BEB(n=3) iterations=5"


def test_table1_csv_keeps_its_columns_and_appends_the_top_value_share(paper_dir):
    path, report = paper_dir
    added = ("top_value_percent_mean", "top_value_percent_std")
    assert CSV_HEADER[: len(OLD_CSV_HEADER)] == OLD_CSV_HEADER and CSV_HEADER[-2:] == added
    rows = list(csv.DictReader(io.StringIO(report.table1_csv.read_text())))
    for row, stored in zip(rows, load_run(path).conditions, strict=True):
        tv = stored.metrics()["top_value_percent"]
        assert float(row["top_value_percent_mean"]) == float(np.mean(tv))
        assert float(row["top_value_percent_std"]) == float(np.std(tv))
        assert float(row["top_value_percent_mean"]) >= float(row["top3_percent_mean"])
    # the real scenario: nine states tie for the best value, so more than t_3 counts
    real = rows[2]
    assert float(real["top_value_percent_mean"]) > float(real["top3_percent_mean"])


def test_results_stored_before_the_top_value_share_still_report(paper_dir, tmp_path):
    path, report = paper_dir
    old = tmp_path / "old"
    shutil.copytree(path, old)
    for f in (old / "data" / "trials").glob("*.parquet"):
        t = pq.read_table(f)
        pq.write_table(t.drop(["top_value_percent"]), f)
    run = load_run(old)
    assert "top_value_percent" not in run.conditions[0].metrics()
    again = build_report(old, figures=False)
    rows = list(csv.DictReader(io.StringIO(again.table1_csv.read_text())))
    assert rows[0]["top_value_percent_mean"] == "" and rows[0]["top3_percent_mean"] != ""
    new_rows = list(csv.DictReader(io.StringIO(report.table1_csv.read_text())))
    assert [{k: v for k, v in r.items() if not k.startswith("top_value")} for r in rows] == [
        {k: v for k, v in r.items() if not k.startswith("top_value")} for r in new_rows
    ]
    columns, _ = main_table(again.run, again.rows)
    assert "top_value" not in [c.key for c in columns]  # blank everywhere: left out


def test_another_specs_table_is_headed_results_without_the_papers_columns(paper_dir, tmp_path):
    path, _ = paper_dir
    other = tmp_path / "other"
    shutil.copytree(path, other)
    manifest = other / "manifest.json"
    manifest.write_text(manifest.read_text().replace('"name": "paper"', '"name": "mine"', 1))
    report = build_report(other, figures=False)
    columns, _ = main_table(report.run, report.rows)
    keys = [c.key for c in columns]
    assert "verdict" in keys and not any(c.paper for c in columns)
    assert keys.index("verdict") < keys.index("t3") < keys.index("top_value") < keys.index("h")
    assert keys.index("h") < keys.index("rc") < keys.index("impact")
    md = report.table1_md.read_text()
    assert md.startswith("# Results\n") and "| t_3 % | Top-value % | Final H(T) |" in md
    assert "<h2>Results</h2>" in report.index_html.read_text()


def _row(diffs, ours=True):
    cond = StoredCondition(Path("."), "x", "l", "", "done", {}, {}, {})
    summary = {"top3_percent": Summary(1.0, 0.0, 2)} if ours else None
    return Table1Row(cond, summary, None, diffs, _verdict(diffs) if diffs else "no paper row")


def test_the_verdict_cell_is_short_in_html_and_the_full_verdict_in_one_line():
    bad = {"top3_percent": Diff(4.6, 1.1), "final_entropy": Diff(0.02, 0.01)}
    cell = verdict_cell(_row(bad))
    assert (cell.text, cell.detail) == ("differs", "t_3 +4.2 SE")
    assert str(cell) == "differs: t_3 +4.600 pp (+4.2 SE); tolerance 3 SE"
    ok = {"top3_percent": Diff(1.0, 0.5), "final_entropy": Diff(-0.02, 0.01)}
    assert str(verdict_cell(_row(ok))) == "matches" and not verdict_cell(_row(ok)).blank
    assert verdict_cell(_row({})).blank  # no paper row
    assert str(verdict_cell(_row({}, ours=False))) == "no paper row"  # not run: its status


def test_percent_intervals_are_clipped_to_0_100():
    iv = percent_interval(Interval(97.0, 91.0, 103.0, 6))
    assert (iv.mean, iv.low, iv.high, iv.n) == (97.0, 91.0, 100.0, 6)
    assert percent_interval(Interval(2.0, -1.5, 5.5, 6)).low == 0.0
    single = percent_interval(Interval(50.0, math.nan, math.nan, 1))
    assert math.isnan(single.low) and math.isnan(single.high)


def test_timings_show_no_rounding_noise_as_a_spread():
    params = {"trials": 100, "iterations": 100}
    label = "reduced QMDP SVR t_c=1 n=100"
    cond = StoredCondition(Path("."), "x", label, "", "done", params, {}, {"wall_seconds": 0.1})
    cells = timing_cells(TimingRow(cond, Summary(0.000804, 5.4e-20, 100), None, 0.1))
    assert cells[:3] == ["reduced QMDP SVR t_c=1 iterations=100", "100 × 100", "0.000804 ± 0"]
    cells = timing_cells(TimingRow(cond, Summary(0.002, 0.00011, 100), None, 0.1))
    assert cells[2] == "0.002 ± 0.00011"


def test_entropy_bands_are_percentiles_over_trials():
    entropy = np.array([[0.0, 1.0], [1.0, 1.0], [2.0, 1.0], [3.0, 1.0], [4.0, 1.0]])
    series = StepSeries(np.zeros((5, 2)), entropy, np.zeros((5, 2), dtype=np.int64))
    s = series_stats(series, 3, {"top3_percent": np.array([50.0, 100.0])})
    # numpy's linear percentiles of 0..4: 10th = 0.4, 90th = 3.6; never below the data
    np.testing.assert_allclose(s.entropy_low, [0.4, 1.0])
    np.testing.assert_allclose(s.entropy_high, [3.6, 1.0])
    assert s.entropy_mean[0] - 2 * s.entropy_std[0] < 0 <= s.entropy_low[0]  # μ - 2σ would not
    assert (s.top3_percent, s.top_value_percent) == (75.0, None)


def test_identical_curves_are_named_in_the_legend():
    a, b = np.array([1.0, 2.0]), np.array([1.0, 3.0])
    assert _same_as(["QMDP", "SARSOP", "X"], [(a,), (a.copy(),), (b,)]) == [
        "QMDP",
        "SARSOP (same as QMDP)",
        "X",
    ]


def test_comparisons_that_differ_only_in_the_users_get_their_own_files(tmp_path):
    spec = parse_spec(
        """
name = "users"
[[grid]]
name = "u"
reward = ["svr", "isvr"]
users = ["deterministic", "stochastic"]
trials = 2
iterations = 8
""",
        "users.toml",
    )
    with LocalRunner(1) as runner, ResultStore(tmp_path, {"spec": spec.info()}) as store:
        run_grid(spec.entries, runner, store)
    groups = comparison_groups(load_run(tmp_path).conditions)
    assert [g.stem for g in groups] == [
        "compare-reward-svr-vs-isvr-reduced-qmdp-n-8-t-c-1",
        "compare-reward-svr-vs-isvr-reduced-qmdp-n-8-t-c-1-stochastic-support-all-concentration-1",
    ]
    assert groups[1].title == (
        "SVR vs ISVR (reduced QMDP iterations=8 t_c=1 stochastic(support=all, concentration=1))"
    )
    report = build_report(tmp_path)
    compare = [f for f in report.figures if f.kind == "compare-reward"]
    assert len({f.path for f in compare}) == 2 and all(f.path.exists() for f in compare)
