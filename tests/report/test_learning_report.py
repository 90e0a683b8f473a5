"""Learning across users: t_3 and t_3 / t_3(oracle) per wave, from the stored trials only."""

import csv
import io
import json
import math
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from apomdp.config.spec import packaged_spec_text, parse_spec
from apomdp.experiments.grid import condition_params, run_grid
from apomdp.experiments.results import ResultStore
from apomdp.experiments.runner import LocalRunner
from apomdp.experiments.stored import load_run
from apomdp.report import build_report
from apomdp.report.population import population_groups, wave_columns, wave_table
from apomdp.report.tables import main_table

# 2 waves of 5 users; a grid with an oracle, and one without
SPEC = """
name = "learning-tiny"
seed = 1
[[grid]]
name = "versus"
users = "population"
types = 2
population_prior = ["none", "pooled", "mixture"]
wave = 5
trials = 10
iterations = 15
oracle = true

[[grid]]
name = "alone"
users = "population"
types = 2
population_prior = ["none", "mixture"]
wave = 5
trials = 10
iterations = 8
"""

Z95 = 1.959963984540054


@pytest.fixture(scope="module")
def learning(tmp_path_factory):
    path = tmp_path_factory.mktemp("learning")
    spec = parse_spec(SPEC, "learning.toml")
    with LocalRunner(1) as runner, ResultStore(path, {"spec": spec.info()}) as store:
        run_grid(spec.entries, runner, store)
    return path, build_report(path)


def top3(path, cid):
    """Per-trial t_3 in trial order, read with pyarrow alone."""
    t = pq.read_table(path / "data" / "trials" / f"{cid}.parquet")
    order = np.argsort(t.column("trial").to_numpy())
    return t.column("top3_percent").to_numpy()[order]


def delta_ratio(a, o):
    """mean(a) / mean(o) and its delta-method 95 % interval, written out."""
    n = a.size
    ma, mo = a.mean(), o.mean()
    r = ma / mo
    va, vo = a.var(ddof=1), o.var(ddof=1)
    cov = ((a - ma) * (o - mo)).sum() / (n - 1)
    half = Z95 * math.sqrt((va - 2 * r * cov + r * r * vo) / (mo * mo * n))
    return r, r - half, r + half


def mean_ci(a):
    half = Z95 * a.std(ddof=1) / math.sqrt(a.size)
    return a.mean(), a.mean() - half, a.mean() + half


def csv_rows(report):
    return list(csv.DictReader(io.StringIO(report.learning_csv.read_text())))


def test_each_group_holds_the_conditions_differing_only_in_their_prior(learning):
    path, report = learning
    versus, alone = report.population
    assert versus.kinds == ["none", "pooled", "mixture"] and alone.kinds == ["none", "mixture"]
    assert versus.oracle is not None and alone.oracle is None
    assert (versus.wave, versus.users, alone.users) == (5, 10, 10)
    assert [(w.first, w.stop) for w in versus.waves] == [(0, 5), (5, 10)]
    run = load_run(path)
    stored = {c.id: c for c in run.conditions}
    assert all(stored[c.id].grid == "versus" for c in versus.members.values())
    # the types found: the flat prior for wave 0, then each fitted prior's stored types
    w1 = versus.waves[1]
    assert w1.types["none"] is None and w1.types["pooled"] == 1
    assert w1.types["mixture"] == versus.members["mixture"].waves[1]["prior"]["types"]
    assert all(v is None for v in versus.waves[0].types.values())


def test_the_by_wave_numbers_equal_a_computation_from_the_stored_trials(learning):
    path, report = learning
    g = report.population[0]
    o = top3(path, g.oracle.id)
    rows = csv_rows(report)
    seen = 0
    for k, c in g.members.items():
        a = top3(path, c.id)
        for wave, (lo, hi) in (("0", (0, 5)), ("1", (5, 10)), ("second_half", (5, 10)),
                               ("all", (0, 10))):  # fmt: skip
            row = next(r for r in rows if r["prior"] == k and r["wave"] == wave
                       and r["condition_id"] == c.id)  # fmt: skip
            assert (int(row["first_user"]), int(row["users"])) == (lo, hi - lo)
            m, low, high = mean_ci(a[lo:hi])
            assert float(row["top3_percent_mean"]) == pytest.approx(m, abs=1e-12)
            assert float(row["top3_percent_low"]) == pytest.approx(low, abs=1e-9)
            assert float(row["top3_percent_high"]) == pytest.approx(high, abs=1e-9)
            assert float(row["oracle_top3_percent_mean"]) == pytest.approx(o[lo:hi].mean())
            r, rl, rh = delta_ratio(a[lo:hi], o[lo:hi])
            assert float(row["top3_ratio_mean"]) == pytest.approx(r, rel=1e-12)
            assert float(row["top3_ratio_low"]) == pytest.approx(rl, rel=1e-9)
            assert float(row["top3_ratio_high"]) == pytest.approx(rh, rel=1e-9)
            seen += 1
    assert seen == 12
    # wave 0: the same users from the same flat prior under every kind, so the same numbers
    first = [r for r in rows if r["wave"] == "0" and r["group"] == g.title]
    assert len({r["top3_percent_mean"] for r in first}) == 1
    assert len({r["top3_ratio_mean"] for r in first}) == 1
    # the tables show the same numbers, rounded
    cols = wave_columns(g)
    table = wave_table(g)
    assert [r[0] for r in table] == ["0", "1", "last 1 waves", "all"]
    assert table[1][1] == "5–9 (5)"
    a = top3(path, g.members["mixture"].id)
    m, low, high = mean_ci(a[5:10])
    assert table[1][cols.index("t_3 % mixture [95% CI]")] == f"{m:.3f}% [{low:.3f}, {high:.3f}]"
    r, rl, rh = delta_ratio(a[5:10], o[5:10])
    cell = table[1][cols.index("t_3 / t_3(oracle) mixture [95% CI]")]
    assert cell == f"{r:.3f} [{rl:.3f}, {rh:.3f}]"
    assert table[1][cols.index("Prior types (pooled)")] == "1"
    md = report.table1_md.read_text()
    assert "## Learning across users" in md and cell in md


def test_without_an_oracle_the_table_has_t3_only(learning):
    _, report = learning
    g = report.population[1]
    assert wave_columns(g) == [
        "Wave", "Users", "Prior types (mixture)", "t_3 % none [95% CI]",
        "t_3 % mixture [95% CI]",
    ]  # fmt: skip
    fig = next(f for f in report.figures if f.kind == "learning" and f.ids == g.ids)
    assert "no oracle in this grid" in fig.caption


def test_the_figures_are_written_and_the_section_is_in_index_html(learning):
    path, report = learning
    figs = [f for f in report.figures if f.kind == "learning"]
    assert len(figs) == 2
    for f in figs:
        data = f.path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
        assert f.path.parent == path / "figures" and f.path.name.startswith("learning-")
    html = report.index_html.read_text()
    assert html.count("<h2>Learning across users</h2>") == 1
    assert html.index("<h2>Learning across users</h2>") < html.index("<h2>Timings</h2>")
    for f in figs:
        assert f'alt="{f.title}"' in html
    assert "waves of 5 users" in html and "t_3 / t_3(oracle) pooled [95% CI]" in html


def test_labels_and_the_main_table_show_the_prior(learning):
    _, report = learning
    labels = [r.condition.label for r in report.rows]
    assert sum(lab.endswith(" prior=pooled(wave=5)") for lab in labels) == 1
    assert sum(lab.endswith(" prior=mixture(wave=5)") for lab in labels) == 2
    assert len(set(labels)) == len(labels)  # no two conditions share a label any more
    columns, cells = main_table(report.run, report.rows)
    k = [c.key for c in columns].index("prior")
    shown = [(cells[i][k].text, cells[i][k].detail) for i in range(3)]
    assert shown == [("—", ""), ("pooled", "(wave 5)"), ("mixture", "(wave 5)")]
    names = [m.name for m in report.groups[0].members]
    assert "ISVR prior=mixture(wave=5)" in names and "ISVR" in names
    table1 = list(csv.DictReader(io.StringIO(report.table1_csv.read_text())))
    assert table1[2]["label"].endswith("prior=mixture(wave=5)")


def test_old_results_without_waves_still_report_the_same_t3(learning, tmp_path):
    path, report = learning
    old = tmp_path / "old"
    shutil.copytree(path, old)
    for f in (old / "data" / "conditions").glob("*.json"):
        meta = json.loads(f.read_text())
        meta.pop("waves", None)
        f.write_text(json.dumps(meta))
    again = build_report(old, figures=False)
    g, h = report.population[0], again.population[0]
    assert [(w.first, w.stop) for w in h.waves] == [(w.first, w.stop) for w in g.waves]
    assert [w.top3 for w in h.waves] == [w.top3 for w in g.waves]
    assert [w.ratio for w in h.waves] == [w.ratio for w in g.waves]
    assert all(t is None for w in h.waves for t in w.types.values())  # unknown: "flat"


def test_runs_without_a_population_prior_have_no_learning_section(tmp_path):
    spec = parse_spec("[[grid]]\ntrials = 2\niterations = 5\n", "plain.toml")
    with LocalRunner(1) as runner, ResultStore(tmp_path, {"spec": spec.info()}) as store:
        run_grid(spec.entries, runner, store)
    report = build_report(tmp_path, figures=False)
    assert report.population == () and report.learning_csv is None
    assert not (tmp_path / "learning.csv").exists()
    assert "Learning across users" not in report.index_html.read_text()
    assert population_groups(report.run) == []


def test_the_population_spec_loads_and_expands():
    spec = parse_spec(packaged_spec_text("population.toml"), "population.toml")
    assert spec.name == "population" and spec.grids == ("reduced", "reduced-unshared", "full")
    by_grid = {g: [e.condition for e in spec.entries if e.grid == g] for g in spec.grids}
    assert [len(v) for v in by_grid.values()] == [4, 4, 3]  # the priors + one oracle each
    for g, kinds in (("reduced", ["none", "pooled", "mixture", "none"]),
                     ("reduced-unshared", ["none", "pooled", "mixture", "none"]),
                     ("full", ["none", "mixture", "none"])):  # fmt: skip
        conds = by_grid[g]
        assert [c.population_prior for c in conds] == kinds
        assert [c.reward.name for c in conds][-1] == "oracle"
        assert {c.seed for c in conds} == {0}
    for g, users, trials, n in (("reduced", "population(types=4, type_noise=0.1)", 1000, 100),
                                ("reduced-unshared", "population(types=1000, type_noise=0.1)",
                                 1000, 100)):  # fmt: skip
        for c in by_grid[g]:
            p = condition_params(c)
            assert (p["scenario"], p["users"], p["trials"], p["iterations"]) == (
                "reduced",
                users,
                trials,
                n,
            )
            assert p["reward"] in ("isvr", "oracle")
    for c in by_grid["full"]:
        p = condition_params(c)
        assert (p["scenario"], p["trials"], p["iterations"]) == ("full", 300, 300)
    assert condition_params(by_grid["full"][0])["replan_every"] == 20
    assert condition_params(by_grid["reduced"][2])["population_prior"] == {
        "kind": "mixture",
        "wave": 50,
    }
