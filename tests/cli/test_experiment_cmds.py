import pytest

import apomdp.cli.main as main_mod
from apomdp.cli import experiment_cmds
from apomdp.config.spec import parse_spec
from apomdp.experiments.grid import run_grid as real_run_grid

TINY = """
name = "cli-tiny"
seed = 4
[[grid]]
solver = "qmdp"
reward = ["svr", "isvr"]
trials = 6
iterations = 10
"""


@pytest.fixture
def cli(capsys):
    """``apomdp ...`` through the real ``main``."""

    def call(*argv):
        try:
            code = main_mod.main([str(a) for a in argv])
        except SystemExit as e:  # argparse errors
            code = e.code
        out, err = capsys.readouterr()
        return code, out, err

    return call


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


BAD = [
    (
        "[[grid]]\n[[grid]]\nreplan_every = [-3]\n",
        "grid[1].replan_every[0]: must be an integer >= 0, got -3",
    ),
    ("[[grid]]\nrewards = ['svr']\n", "grid[0].rewards: unknown key (did you mean 'reward'?"),
    (
        "[[grid]]\niterations = 'ten'\n",
        "grid[0].iterations: must be an integer in 1..10000000, got 'ten'",
    ),
    ("[[grid]]\nprior = -1\n", "grid[0].prior: must be a number in (0, 1e+06], got -1"),
    (
        "[[grid]]\nsolver = 'pomcp'\n",
        "grid[0].solver: unknown solver 'pomcp' (choose from qmdp, sarsop)",
    ),
    ("[[grid]]\nreward = 'xsvr'\n", "grid[0].reward: unknown reward 'xsvr'"),
    ("[[grid]]\nscenario = 'mars'\n", "grid[0].scenario: unknown scenario 'mars'"),
    ("[[grid]]\nsolver = []\n", "grid[0].solver: must not be an empty list"),
    ("[[grid]]\ntrials = = 3\n", "invalid TOML: Invalid value (at line 2, column 10)"),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_invalid_specs_exit_2_with_one_line(cli, tmp_path, text, message):
    spec = tmp_path / "paper.toml"
    spec.write_text(text)
    code, out, err = cli("run", spec, "--out", tmp_path / "out")
    assert code == 2 and out == ""
    assert err.startswith(f"apomdp run: error: paper.toml: {message}")
    assert err.count("\n") == 1 and err.endswith("\n")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "missing.toml", "--out", "x"], "apomdp run: error: spec: file not found: missing"),
        (["run", "{tiny}"], "the following arguments are required: --out"),
        (["run", "{tiny}", "--out", "x", "--backend", "mpi"], "invalid choice: 'mpi'"),
        (
            ["run", "{tiny}", "--out", "x", "--workers", "0"],
            "--workers: must be an integer in 1..1024, got '0'",
        ),
        (["run", "{tiny}", "--out", "x", "--address", "auto"], "--address: only applies with"),
        (["run", "{tiny}", "--out", "x", "--solver", "pomcp"], "--solver: unknown solver 'pomcp'"),
        (["plot", "nowhere"], "apomdp plot: error: DIR: not a directory: nowhere"),
    ],
)
def test_bad_options_exit_2_with_one_line(cli, tiny, tmp_path, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    code, _, err = cli(*[a.format(tiny=tiny) for a in argv])
    assert code == 2 and needle in err and err.count("\n") == 1


def test_run_then_rerun_then_plot(cli, tiny, tmp_path):
    out = tmp_path / "out"
    code, stdout, _ = cli("run", tiny, "--out", out, "--workers", "1")
    assert code == 0
    assert "reduced QMDP ISVR t_c=1 iterations=10 seed=4" in stdout and " n=10" not in stdout
    assert "top-value %" in stdout.splitlines()[0]
    assert "2 computed, 0 already stored, 0 unavailable, 0 skipped" in stdout
    for name in ("table1.md", "table1.csv", "timings.md", "timings.csv", "index.html"):
        assert (out / name).stat().st_size > 100, name
    pngs = sorted((out / "figures").glob("*.png"))
    assert len(pngs) == 3
    table = (out / "table1.csv").read_bytes()

    code, stdout, _ = cli("run", tiny, "--out", out, "--workers", "2")
    assert code == 0 and "0 computed, 2 already stored" in stdout
    assert (out / "table1.csv").read_bytes() == table

    for p in pngs:
        p.unlink()
    (out / "index.html").unlink()
    (out / "table1.csv").unlink()
    code, stdout, _ = cli("plot", out)
    assert code == 0 and "2 of 2 conditions have results" in stdout
    assert sorted((out / "figures").glob("*.png")) == pngs
    assert (out / "table1.csv").read_bytes() == table
    assert (out / "index.html").exists()

    code, _, err = cli("plot", tmp_path)
    assert code == 2 and "has no manifest.json" in err


def test_ctrl_c_exits_130_and_the_rerun_resumes(cli, tiny, tmp_path, monkeypatch):
    def interrupted(entries, runner, sink, bars, on_outcome):
        def after_first(outcome):
            on_outcome(outcome)
            raise KeyboardInterrupt

        return real_run_grid(entries, runner, sink, bars, after_first)

    monkeypatch.setattr(experiment_cmds, "run_grid", interrupted)
    out = tmp_path / "out"
    code, _, err = cli("run", tiny, "--out", out, "--workers", "1")
    assert code == 130
    assert "interrupted; 1 of 2 conditions are stored" in err and "again to resume" in err
    monkeypatch.setattr(experiment_cmds, "run_grid", real_run_grid)
    code, stdout, _ = cli("run", tiny, "--out", out, "--workers", "1")
    assert code == 0 and "1 computed, 1 already stored" in stdout


def test_reproduce_runs_the_packaged_grid(cli, tmp_path, monkeypatch):
    seen = {}

    def small_paper_spec():
        spec = parse_spec(
            TINY.replace('solver = "qmdp"', 'solver = ["qmdp", "sarsop"]'), "paper.toml"
        )
        seen["n"] = len(spec.entries)
        return spec

    monkeypatch.setattr(experiment_cmds, "paper_spec", small_paper_spec)
    monkeypatch.chdir(tmp_path)
    code, stdout, _ = cli("reproduce", "--trials", "3", "--workers", "1", "--solver", "qmdp")
    assert code == 0 and seen["n"] == 4
    assert "2 computed, 0 already stored, 0 unavailable, 2 skipped" in stdout
    csv = (tmp_path / "apomdp-results" / "table1.csv").read_text()
    assert csv.count("skipped: not selected (--solver qmdp)") == 4  # status + verdict, 2 rows
    assert ",3,4,done," in csv  # trials overridden to 3, seed 4
