"""The report against the oracle: regret, t_3 / t_3(oracle), regret curves, from storage only."""

import base64
import csv
import io
import math

import numpy as np
import pyarrow.parquet as pq
import pytest

from apomdp.config.spec import parse_spec
from apomdp.experiments import grid as grid_mod
from apomdp.experiments import runner as runner_mod
from apomdp.experiments.grid import run_grid
from apomdp.experiments.oracle import Z95
from apomdp.experiments.results import ResultStore
from apomdp.experiments.runner import LocalRunner
from apomdp.experiments.stored import load_run
from apomdp.report import build_report
from apomdp.report.oracle import oracle_groups, short_names, true_values
from apomdp.report.tables import ORACLE_COLUMNS
from apomdp.simulation import episode

SPEC = """
name = "oracle-tiny"
seed = 3

[[grid]]
name = "explore"
reward = ["isvr", "beb"]
trials = 6
iterations = 15
oracle = true

[[grid]]
name = "alone"
reward = "svr"
trials = 3
iterations = 10
"""


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    path = tmp_path_factory.mktemp("oracle-results")
    spec = parse_spec(SPEC, "oracle.toml")
    with LocalRunner(1) as runner, ResultStore(path, {"spec": spec.info()}) as store:
        run_grid(spec.entries, runner, store)
    report = build_report(path)
    return path, report


def csv_rows(report):
    return {r["reward"]: r for r in csv.DictReader(io.StringIO(report.table1_csv.read_text()))}


def stored_true_values(path, cid, n_trials, n_iter):
    """``true_value`` of the step rows, as (trials, iterations), read with pyarrow alone."""
    t = pq.read_table(path / "data" / "steps" / f"{cid}.parquet")
    trial = t.column("trial").to_numpy().astype(np.int64)
    it = t.column("iteration").to_numpy().astype(np.int64)
    out = np.full((n_trials, n_iter), np.nan)
    out[trial, it] = t.column("true_value").to_numpy()
    assert not np.isnan(out).any()
    return out


def stored_top3(path, cid):
    t = pq.read_table(path / "data" / "trials" / f"{cid}.parquet")
    order = np.argsort(t.column("trial").to_numpy())
    return t.column("top3_percent").to_numpy()[order]


def test_regret_is_the_oracles_cumulative_true_value_minus_the_agents(results):
    path, report = results
    rows = csv_rows(report)
    oracle = stored_true_values(path, rows["oracle"]["condition_id"], 6, 15)
    for reward in ("isvr", "beb"):
        r = rows[reward]
        assert r["oracle_id"] == rows["oracle"]["condition_id"] and r["oracle_pairs"] == "6"
        agent = stored_true_values(path, r["condition_id"], 6, 15)
        per_trial = [oracle[i].sum() - agent[i].sum() for i in range(6)]
        assert math.isclose(float(r["regret_mean"]), np.mean(per_trial), rel_tol=1e-12)
        half = Z95 * np.std(per_trial, ddof=1) / math.sqrt(6)
        assert math.isclose(float(r["regret_low"]), np.mean(per_trial) - half, rel_tol=1e-9)
        assert math.isclose(float(r["regret_high"]), np.mean(per_trial) + half, rel_tol=1e-9)
        assert float(r["regret_mean"]) > 0  # the oracle knows the dynamics, on 15 steps
    assert rows["oracle"]["regret_mean"] == "0.0" and rows["oracle"]["top3_ratio_mean"] == "1.0"


def test_the_ratio_is_mean_t3_over_the_oracles_mean_t3(results):
    path, report = results
    rows = csv_rows(report)
    o_t3 = stored_top3(path, rows["oracle"]["condition_id"])
    for reward in ("isvr", "beb"):
        r = rows[reward]
        t3 = stored_top3(path, r["condition_id"])
        assert math.isclose(float(r["top3_ratio_mean"]), t3.mean() / o_t3.mean(), rel_tol=1e-12)
        assert (
            float(r["top3_ratio_low"]) < float(r["top3_ratio_mean"]) < float(r["top3_ratio_high"])
        )
        assert float(r["oracle_top3_percent_mean"]) == o_t3.mean()
        # mean true V per step is the stored metric, i.e. the mean of the stored true values
        tv = stored_true_values(path, r["condition_id"], 6, 15)
        assert math.isclose(float(r["mean_value_mean"]), tv.mean(axis=1).mean(), rel_tol=1e-12)


def test_conditions_without_an_oracle_show_a_dash(results):
    _, report = results
    svr = csv_rows(report)["svr"]
    assert svr["oracle_id"] == "" and svr["regret_mean"] == "" and svr["top3_ratio_mean"] == ""
    md = report.table1_md.read_text()
    header_line = next(line for line in md.splitlines() if line.startswith("| Scenario"))
    header = [c.strip() for c in header_line.strip("|").split("|")]
    assert "t_3 / t_3(oracle) [95% CI]" in header and "Regret [95% CI]" in header
    svr_line = next(line for line in md.splitlines() if "| SVR |" in line)
    cells = [c.strip() for c in svr_line.strip("|").split("|")]
    assert len(cells) == len(header)
    assert cells[header.index("Regret [95% CI]")] == "—"
    assert cells[header.index("t_3 / t_3(oracle) [95% CI]")] == "—"
    beb_line = next(line for line in md.splitlines() if "| BEB(" in line)
    regret_cell = beb_line.strip("|").split("|")[header.index("Regret [95% CI]")]
    assert regret_cell.strip().count("[") == 1


def test_the_oracle_tables_show_the_top_value_share_clipped_to_100_percent(results):
    _, report = results
    (group,) = report.groups
    md = report.table1_md.read_text().split("## Against the oracle", 1)[1]
    rows = [x.strip("|").split("|") for x in md.splitlines() if x.startswith("| ")]
    header = [c.strip() for c in rows[0]]
    assert header == list(ORACLE_COLUMNS)
    assert header[3] == "Top-value % [95% CI]"
    by_name = {r[0].strip().removesuffix(" (reference)"): r for r in rows[1:]}
    for m in group.members:
        top_value = m.condition.metrics()["top_value_percent"]
        assert m.top_value is not None and m.top_value.mean == pytest.approx(np.mean(top_value))
        assert by_name[m.name][3].strip().startswith(f"{np.mean(top_value):.3f}%")
        for cell in (by_name[m.name][2], by_name[m.name][3]):  # t_3 and top-value intervals
            low, high = (float(x) for x in cell.split("[")[1].rstrip(" ]").split(","))
            assert 0.0 <= low <= high <= 100.0


def test_one_comparison_table_per_group_sorted_by_t3(results):
    _, report = results
    md = report.table1_md.read_text()
    section = md.split("## Against the oracle", 1)[1]
    assert section.count("### ") == 1  # the "alone" grid has no oracle
    lines = [x for x in section.splitlines() if x.startswith("| ") and "Strategy" not in x]
    names = [x.strip("|").split("|")[0].strip() for x in lines]
    assert len(names) == 3 and {"ISVR", "ORACLE (reference)"} < set(names)
    assert any(n.startswith("BEB(beta_v=") for n in names)
    t3 = [float(x.strip("|").split("|")[2].split("%")[0]) for x in lines]
    assert t3 == sorted(t3, reverse=True)
    (group,) = report.groups
    assert [m.name for m in group.ranked()] == [n.removesuffix(" (reference)") for n in names]
    assert len(ORACLE_COLUMNS) == len(lines[0].strip("|").split("|"))


def test_the_regret_figure_is_drawn_and_embedded(results):
    from matplotlib.image import imread

    _, report = results
    (fig,) = [f for f in report.figures if f.kind == "regret"]
    data = fig.path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    rgba = (imread(fig.path) * 255).astype(np.uint8)
    assert len(np.unique(np.ascontiguousarray(rgba).view(np.uint32))) > 50
    assert fig.ids[0] == report.groups[0].oracle.id and len(fig.ids) == 3
    html = report.index_html.read_text()
    assert base64.b64encode(data).decode("ascii") in html
    assert "Against the oracle" in html and "t_3 / t_3(oracle) [95% CI]" in html


def test_regret_curves_start_at_the_first_step_and_end_at_the_final_regret(results):
    path, report = results
    (group,) = report.groups
    oracle_tv = true_values(group.oracle)
    for m in group.members:
        assert m.regret_mean.shape == (15,)
        assert m.regret_low[-1] <= m.regret_mean[-1] <= m.regret_high[-1]
        assert math.isclose(m.regret_mean[-1], m.comparison.regret.mean, rel_tol=1e-12)
        expected = np.cumsum(oracle_tv - true_values(m.condition), axis=1).mean(axis=0)
        np.testing.assert_allclose(m.regret_mean, expected, rtol=1e-12)
    assert oracle_groups(load_run(path))[0].members[0].comparison == group.members[0].comparison


def test_plot_from_storage_rebuilds_identical_tables(results, monkeypatch):
    path, report = results
    md, table = report.table1_md.read_bytes(), report.table1_csv.read_bytes()

    def no_simulation(*args, **kwargs):
        raise AssertionError("the report must not simulate")

    monkeypatch.setattr(episode, "run_episodes", no_simulation)
    monkeypatch.setattr(runner_mod, "run_chunk", no_simulation)
    monkeypatch.setattr(grid_mod, "run_grid", no_simulation)
    for f in (
        report.table1_md,
        report.table1_csv,
        report.index_html,
        *(f.path for f in report.figures),
    ):
        f.unlink()
    again = build_report(path)
    assert again.table1_md.read_bytes() == md and again.table1_csv.read_bytes() == table
    assert sorted(f.path.name for f in again.figures) == sorted(f.path.name for f in report.figures)
    assert again.index_html.read_text().count('src="data:image/png;base64,') == len(again.figures)


def test_short_names_drop_the_words_every_label_shares():
    labels = ["reduced QMDP ISVR t_c=1 n=15", "reduced QMDP BEB(beta_v=20) t_c=1 n=15"]
    assert short_names(labels) == ["ISVR", "BEB(beta_v=20)"]
    assert short_names(["a b", "a b", "a c"]) == ["b #1", "b #2", "c"]
    assert short_names(["only one"]) == ["only one"]
