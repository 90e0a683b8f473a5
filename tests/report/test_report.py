import base64
import csv
import io
import math
import re
import sys

import numpy as np
import pytest

from apomdp.config.spec import parse_spec
from apomdp.experiments import grid as grid_mod
from apomdp.experiments import runner as runner_mod
from apomdp.experiments.grid import run_grid
from apomdp.experiments.results import ResultStore, condition_id
from apomdp.experiments.runner import LocalRunner
from apomdp.experiments.stored import load_run
from apomdp.report import build_report
from apomdp.report.figures import comparison_groups, paper_figure
from apomdp.report.tables import Diff, _verdict, published_row
from apomdp.simulation import episode

# 100 iterations on the reduced scenario with QMDP: comparable with the paper's rows
SPEC = """
name = "report-tiny"
seed = 2
[[grid]]
name = "paper-like"
reward = ["svr", "isvr"]
replan_every = 1
trials = 6
iterations = 100

[[grid]]
name = "other"
scenario = "real"
reward = "isvr"
trials = 4
iterations = 10
"""


@pytest.fixture(scope="module")
def results_dir(tmp_path_factory):
    path = tmp_path_factory.mktemp("results")
    spec = parse_spec(SPEC, "report.toml")
    with LocalRunner(1) as runner, ResultStore(path, {"spec": spec.info()}) as store:
        run_grid(spec.entries, runner, store)
    return path, spec


def png_pixels(path):
    from matplotlib.image import imread

    return imread(path)


def test_plot_rebuilds_everything_from_stored_results_only(results_dir, monkeypatch):
    path, _ = results_dir

    def no_simulation(*args, **kwargs):
        raise AssertionError("the report must not simulate")

    monkeypatch.setattr(episode, "run_episodes", no_simulation)
    monkeypatch.setattr(runner_mod, "run_chunk", no_simulation)
    monkeypatch.setattr(grid_mod, "run_grid", no_simulation)
    report = build_report(path)
    names = sorted(f.path.name for f in report.figures)
    assert len(names) == 4  # 3 conditions + SVR vs ISVR
    assert sum(n.startswith("compare-reward-") for n in names) == 1
    for f in report.figures:
        data = f.path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert len(data) > 5_000
        rgba = (png_pixels(f.path) * 255).astype(np.uint8)
        assert rgba.shape[-1] == 4
        colours = np.unique(np.ascontiguousarray(rgba).view(np.uint32))
        assert len(colours) > 50  # not a single colour
    html = report.index_html.read_text()
    assert html.count('src="data:image/png;base64,') == 4
    assert not re.search(r'(src|href)="(https?:)?//', html)  # no external assets
    first = re.search(r'src="data:image/png;base64,([^"]+)"', html).group(1)
    assert base64.b64decode(first)[:4] == b"\x89PNG"
    needles = ("<h2>Results</h2>", "apomdp", "numpy", "python", "cores", "platform", "seed")
    for needle in (*needles, "[[grid]]"):
        assert needle in html
    assert "report-tiny" in html and "paper&#x27;s Fig. 4" in html


def test_table1_beside_the_paper_with_the_stated_tolerance(results_dir):
    path, spec = results_dir
    report = build_report(path, figures=False)
    rows = list(csv.DictReader(io.StringIO(report.table1_csv.read_text())))
    assert [r["condition_id"] for r in rows] == [condition_id(c) for c in spec.conditions]
    svr, isvr, other = rows
    stored = load_run(path).conditions[1].metrics()
    t3 = stored["top3_percent"]
    assert float(isvr["top3_percent_mean"]) == float(np.mean(t3))
    assert float(isvr["top3_percent_std"]) == float(np.std(t3))
    assert float(isvr["paper_top3_percent_mean"]) == 71.069
    se = math.sqrt(np.std(t3) ** 2 / 6 + 19.727**2 / 1000)
    assert math.isclose(float(isvr["se_diff_top3_percent"]), se, rel_tol=1e-12)
    assert math.isclose(float(isvr["diff_top3_percent"]), np.mean(t3) - 71.069, rel_tol=1e-12)
    z_t3 = abs(float(isvr["z_top3_percent"]))
    z_h = abs(float(isvr["z_final_entropy"]))
    assert isvr["matches"] == str(z_t3 <= 3 and z_h <= 3).lower()
    assert float(svr["paper_final_entropy_mean"]) == 2.4
    assert other["verdict"] == "no paper row" and other["paper_top3_percent_mean"] == ""
    assert "trial_seconds" not in report.table1_csv.read_text()
    md = report.table1_md.read_text()
    assert "|Δt_3| ≤ 3·SE_diff and |ΔH| ≤ 3·SE_diff" in md
    # not the paper's own spec: the verdict, but the paper's values only in table1.csv
    assert md.startswith("# Results\n") and "71.069" not in md
    assert isvr["verdict"] in md
    timings = report.timings_md.read_text()
    assert "1477.554 ± 410.262" in timings  # the paper's seconds per trial, ISVR t_c = 1


def test_verdicts_say_by_how_much_a_row_differs():
    ok = {"top3_percent": Diff(1.0, 0.5), "final_entropy": Diff(-0.02, 0.01)}
    assert _verdict(ok) == "matches"
    bad = {"top3_percent": Diff(4.6, 1.1), "final_entropy": Diff(0.02, 0.01)}
    assert _verdict(bad) == "differs: t_3 +4.600 pp (+4.2 SE); tolerance 3 SE"


def test_paper_rows_and_figures_only_for_the_papers_setup():
    p = {
        "scenario": "reduced",
        "solver": "qmdp",
        "reward": "isvr",
        "replan_every": 1,
        "iterations": 100,
        "users": "deterministic",
        "value_period": 0,
    }
    assert published_row(p).top3_percent == (71.069, 19.727)
    assert published_row({**p, "iterations": 50}) is None
    assert published_row({**p, "scenario": "full"}) is None
    assert published_row({**p, "value_period": 5}) is None
    assert published_row({**p, "solver": "sarsop", "reward": "msvr"}).final_entropy == (
        0.425,
        0.422,
    )
    assert paper_figure(p) == "Fig. 4"
    full = {**p, "scenario": "full", "replan_every": 200, "iterations": 1000}
    assert paper_figure(full) == "Fig. 7"


def test_comparison_groups_pair_conditions_differing_in_one_factor(results_dir):
    path, _ = results_dir
    groups = comparison_groups(load_run(path).conditions)
    assert [(g.factor, len(g.members)) for g in groups] == [("reward", 2)]
    assert groups[0].title == "SVR vs ISVR (reduced QMDP iterations=100 t_c=1 seed=2)"
    # the file name keeps the stored form (n=, without the shared settings)
    assert groups[0].stem == "compare-reward-svr-vs-isvr-reduced-qmdp-n-100-t-c-1"


def test_unavailable_rows_say_so(tmp_path):
    import dataclasses

    from apomdp.experiments.grid import GridEntry, UnavailablePlanner

    spec = parse_spec(SPEC, "report.toml")
    base = spec.conditions[1]
    gone = dataclasses.replace(base, planner=UnavailablePlanner("sarsop", "no SARSOP here"))
    with LocalRunner(1) as runner, ResultStore(tmp_path) as store:
        run_grid([GridEntry(base), GridEntry(gone)], runner, store)
    report = build_report(tmp_path, figures=False)
    rows = list(csv.DictReader(io.StringIO(report.table1_csv.read_text())))
    assert rows[1]["status"] == "unavailable: no SARSOP here"
    assert rows[1]["verdict"] == "unavailable: no SARSOP here"
    assert rows[1]["top3_percent_mean"] == "" and rows[1]["paper_top3_percent_mean"] == "70.589"
    assert "unavailable: no SARSOP here" in report.table1_md.read_text()
    assert 'class="unavailable"' in report.index_html.read_text()


def test_a_missing_matplotlib_is_a_clear_error(monkeypatch):
    from apomdp.errors import MissingExtraError
    from apomdp.report.figures import SeriesStats, condition_figure

    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    monkeypatch.setitem(sys.modules, "matplotlib.backends.backend_agg", None)
    z = np.zeros(3)
    with pytest.raises(MissingExtraError, match=re.escape("pip install 'apomdp[report]'")):
        condition_figure("x", SeriesStats(z, z, z, z, z, z, z, 1))


def test_the_package_imports_without_the_optional_extras():
    import subprocess

    code = (
        "import sys\n"
        "for m in ('pyarrow', 'matplotlib', 'ray'): sys.modules[m] = None\n"
        "import apomdp.cli.experiment_cmds, apomdp.report, apomdp.experiments.results\n"
        "import apomdp.experiments.ray_runner, apomdp.config.spec\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout == "ok\n"


def test_a_dollar_in_a_grid_or_scenario_name_is_shown_not_parsed_as_a_formula(tmp_path):
    scenario = tmp_path / "dollars.toml"
    scenario.write_text(
        'name = "a $x^$ robot"\nactions = ["up", "down"]\n[variables]\nlevel = 3\n'
        '[[values]]\nexpression = "level"\n'
    )
    spec_text = f"""
name = "cost $\\frac{{$ study"
seed = 1
[[grid]]
name = "a $x^$ grid"
scenario = "{scenario}"
reward = ["svr", "isvr"]
trials = 2
iterations = 5
"""
    spec = parse_spec(spec_text, str(tmp_path / "spec.toml"))
    out = tmp_path / "out"
    with LocalRunner(1) as runner, ResultStore(out, {"spec": spec.info()}) as store:
        run_grid(spec.entries, runner, store)
    files = build_report(out)  # mathtext would fail on "$x^$" and "$\frac{$"
    assert len(files.figures) >= 3 and all(f.path.stat().st_size > 1000 for f in files.figures)
    assert any("a $x^$ robot" in f.title for f in files.figures)
    assert "a $x^$ grid" in (out / "index.html").read_text()
