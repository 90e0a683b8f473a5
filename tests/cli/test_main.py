import json
import re
import shutil
import subprocess
import sys

import pytest

import apomdp
from apomdp.cli.main import main

FAST = ["--trials", "20", "--iterations", "15", "--workers", "1"]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_simulate_json_keys(capsys):
    code, out, _ = run(capsys, "simulate", "--reward", "msvr", "--json", *FAST)
    assert code == 0
    data = json.loads(out)
    for key in (
        "cumulative_reward",
        "top3_percent",
        "final_entropy",
        "true_impact",
        "trial_seconds",
        "top_value_percent",
    ):
        assert len(data[key]) == 2
    assert data["wall_seconds"] > 0
    assert data["trials"] == 20 and data["reward"] == "msvr"
    assert data["top_value_percent"][0] >= data["top3_percent"][0]


def test_simulate_shows_the_top_value_share_beside_t3(capsys):
    code, out, _ = run(capsys, "simulate", "--scenario", "real", *FAST)
    assert code == 0
    header, _, row = out.splitlines()[:3]
    names = header.split()
    assert names[:4] == ["Solver", "Reward", "iterations", "t_c"]
    assert names.index("top-value") == names.index("t_3") + 1
    _, out_json, _ = run(capsys, "simulate", "--scenario", "real", "--json", *FAST)
    data = json.loads(out_json)
    t3, top_value = data["top3_percent"][0], data["top_value_percent"][0]
    # the real scenario: nine states tie for the best value; t_3 counts three of them
    assert top_value > t3
    assert f"{t3:.3f}%" in row and f"{top_value:.3f}%" in row
    assert "ties included" in out


def test_simulate_table_and_same_seed_same_numbers(capsys):
    code, out, _ = run(capsys, "simulate", *FAST)
    assert code == 0 and "ISVR" in out and "±" in out
    _, out_json1, _ = run(capsys, "simulate", "--json", *FAST)
    _, out_json2, _ = run(capsys, "simulate", "--json", *FAST, "--workers", "2")
    a, b = json.loads(out_json1), json.loads(out_json2)
    assert a["top3_percent"] == b["top3_percent"]
    assert a["cumulative_reward"] == b["cumulative_reward"]


def test_table1_small(capsys):
    code, out, _ = run(capsys, "table1", "--trials", "10", "--iterations", "10", "--workers", "1")
    assert code == 0
    assert out.count("paper") >= 6 and "71.069%" in out
    # 10 iterations is not the paper's setup: shown beside it, but not compared
    assert out.count("not compared: the setup differs from the paper's") == 6
    assert "Δ (SE)" not in out


def test_table1_prints_the_verdict_and_the_differences_in_standard_errors(capsys):
    from apomdp.experiments.paper import paper_row
    from apomdp.report.tables import MATCH_SE

    argv = ("table1", "--trials", "8", "--workers", "1")  # the paper's 100 iterations
    code, out, _ = run(capsys, *argv)
    assert code == 0
    _, out_json, _ = run(capsys, *argv, "--json")
    rows = json.loads(out_json)["rows"]
    lines = out.splitlines()
    header = lines[0]
    assert header.rstrip().endswith("vs paper")
    ours = [x for x in lines if x.startswith("ours ")]
    deltas = [x for x in lines if x.startswith("Δ (SE) ")]
    assert len(ours) == len(deltas) == len(rows) == 6
    for row, ours_line, delta_line in zip(rows, ours, deltas, strict=True):
        prow = paper_row("qmdp", row["reward"], int(row["replan"].split()[-1]))
        vs = row["vs_paper"]
        t3 = vs["top3_percent"]
        # ours − paper, and its standard error sqrt(σ²/N + σ_paper²/1000), as reproduce does
        assert t3["diff"] == pytest.approx(row["top3_percent"][0] - prow.top3_percent[0])
        se = (row["top3_percent"][1] ** 2 / 8 + prow.top3_percent[1] ** 2 / 1000) ** 0.5
        assert t3["se_diff"] == pytest.approx(se)
        assert t3["z"] == pytest.approx(t3["diff"] / se)
        assert f"{t3['diff']:+.3f} ({t3['z']:+.1f} SE)" in delta_line
        ok = all(
            abs(vs[m]["diff"]) <= MATCH_SE * vs[m]["se_diff"]
            for m in ("top3_percent", "final_entropy")
        )
        if ok:
            assert vs["verdict"] == "matches"
        else:
            assert re.fullmatch(r"differs: .+ SE\); tolerance 3 SE", vs["verdict"])
        assert ours_line.rstrip().endswith(vs["verdict"])
    assert "SE_diff" in out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["simulate", "--trials", "-5"], "--trials: must be an integer in 1..10000000, got -5"),
        (["simulate", "--reward", "bogus"], "--reward: unknown reward 'bogus' (choose from svr,"),
        (["simulate", "--replan-every", "x"], "--replan-every"),
        (["simulate", "--discount", "1"], "--discount: must be a number in [0, 1), got 1"),
        (["simulate", "--scenario", "nowhere.toml"], "file not found: nowhere.toml"),
        (["simulate", "--scenario", "galaxy"], "unknown scenario 'galaxy'"),
        (["simulate", "--reward", "svr", "--info-weight", "2"], "svr has no information term"),
        (["frobnicate"], "invalid choice"),
        # Mistyped words get the nearest one suggested.
        (
            ["simlate"],
            "apomdp: error: argument COMMAND: invalid choice: 'simlate' (did you mean "
            "'simulate'? choose from 'simulate', ",
        ),
        (
            ["simulate", "--trials", "3", "--trails", "4"],
            "apomdp simulate: error: unrecognized arguments: --trails 4 (--trails: did you mean "
            "'--trials'?)",
        ),
        (
            ["simulate", "--replan-evry=3"],
            "unrecognized arguments: --replan-evry=3 (--replan-evry: did you mean "
            "'--replan-every'?)",
        ),
        (["simulate", "--reward", "isvrr"], "unknown reward 'isvrr' (did you mean 'isvr'? choose"),
        (["solve", "x.pomdp", "--solver", "pbvii"], "(did you mean 'pbvi'? choose from 'sarsop'"),
        (["simulate", "--solver", "qmpd"], "unknown solver 'qmpd' (did you mean 'qmdp'? choose"),
        (["simulate", "--zzz"], "apomdp simulate: error: unrecognized arguments: --zzz\n"),
        # An option of the verb given before it (the quick top-level parser hands it on).
        (["--json", "simulate"], "unrecognized arguments: --json (--json: put it after the verb)"),
        ([], "apomdp: error: the following arguments are required: COMMAND"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, needle):
    try:
        code = main(argv)
    except SystemExit as e:  # argparse-level errors
        code = e.code
    assert code == 2
    err = capsys.readouterr().err
    assert needle in err
    assert len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("variables = {mood = 3\n", "invalid TOML"),
        (
            'actions = ["a"]\n[variables]\nmood = 3\n[[values]]\nexpression = "2*happiness"\n',
            "bad.toml.values[0].expression: unknown variable 'happiness'",
        ),
        ('actions = ["a"]\n[variables]\nmood = -1\n', "bad.toml.variables.mood"),
    ],
)
def test_bad_scenario_files(tmp_path, capsys, content, needle):
    path = tmp_path / "bad.toml"
    path.write_text(content)
    code, out, err = run(capsys, "simulate", "--scenario", str(path), *FAST)
    assert code == 2 and out == ""
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_custom_scenario_file_runs(tmp_path, capsys):
    path = tmp_path / "robot.toml"
    path.write_text(
        'name = "robot"\nactions = ["joke", "wait", "ask"]\n[variables]\nmood = 3\nenergy = 2\n'
        '[[values]]\nexpression = "10*mood + 2*energy"\n'
    )
    code, out, _ = run(capsys, "scenario", str(path), "--json")
    assert code == 0 and json.loads(out)["n_states"] == 6
    code, out, _ = run(capsys, "simulate", "--scenario", str(path), "--json", *FAST)
    assert code == 0 and json.loads(out)["scenario"] == "robot"


@pytest.mark.parametrize("verb", ["simulate", "table1", "scenario"])
def test_help(verb, capsys):
    with pytest.raises(SystemExit) as e:
        main([verb, "--help"])
    assert e.value.code == 0
    assert "usage: apomdp" in capsys.readouterr().out


def test_the_top_level_help_is_the_full_parsers_without_importing_a_verb(capsys):
    from apomdp.cli.main import build_parser

    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    quick = capsys.readouterr().out
    assert quick == build_parser().format_help()  # every verb module registered: the same text
    assert "solve     solve a .pomdp file (SARSOP, QMDP or PBVI)" in quick
    probe = (
        "import sys\n"
        "from apomdp.cli.main import main\n"
        "try:\n"
        "    main(['--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'scipy', 'numba')\n"
        "               or m.startswith(('apomdp.cli.', 'apomdp.agent', 'apomdp.config')))\n"
        "assert heavy == ['apomdp.cli.blas', 'apomdp.cli.main', 'apomdp.cli.verbs'], heavy\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_version_answers_without_a_verb(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out == f"apomdp {apomdp.__version__}\n"


def test_console_script_entry_point():
    exe = shutil.which("apomdp") or f"{sys.prefix}/bin/apomdp"
    proc = subprocess.run(
        [exe, "simulate", "--json", *FAST], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["iterations"] == 15
    bad = subprocess.run(
        [exe, "simulate", "--trials", "0"], capture_output=True, text=True, timeout=60
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


def test_dead_worker_is_one_line_not_a_traceback(monkeypatch, capsys):
    from concurrent.futures.process import BrokenProcessPool

    from apomdp.experiments.runner import LocalRunner

    def boom(self, *args, **kwargs):
        raise BrokenProcessPool("A process in the process pool was terminated abruptly")

    monkeypatch.setattr(LocalRunner, "run", boom)
    assert main(["simulate", "--trials", "2", "--iterations", "2"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("apomdp simulate: error: a worker process died")
    assert "finished conditions are kept" not in err[0]


def test_noisy_sarsop_without_a_bound_gets_a_note(capsys):
    base = ("simulate", "--solver", "sarsop", "--observation-accuracy", "0.9", "--trials", "1")
    base += ("--iterations", "3", "--workers", "1", "--json")
    code, out, err = run(capsys, *base)
    assert code == 0 and json.loads(out)["trials"] == 1
    assert "apomdp: note: SARSOP with a noisy sensor" in err and "--max-trials N" in err
    code, out, err = run(capsys, *base, "--max-trials", "50")
    assert code == 0 and "note:" not in err
    code, out, err = run(capsys, *base[:3], *base[5:])
    assert code == 0 and "note:" not in err  # exact observation: the MDP shortcut, bounded


@pytest.mark.parametrize("module", ["apomdp.cli.main", "apomdp.server.__main__"])
def test_entry_points_run_blas_on_one_thread_unless_told(module):
    import os

    probe = f"import os, {module}; print(os.environ['OPENBLAS_NUM_THREADS'])"
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "1", out.stderr
    env["OPENBLAS_NUM_THREADS"] = "3"
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "3", out.stderr


def test_every_option_of_every_verb_says_its_default():
    import argparse

    verbs = build_parser_verbs(None)
    switches = (argparse._StoreTrueAction, argparse._StoreConstAction, argparse._HelpAction)
    silent = [
        f"{verb} {action.option_strings[0]}"
        for verb, parser in verbs.items()
        for action in parser._actions
        if action.option_strings
        and not isinstance(action, switches)
        and "default" not in (action.help or "")
        and "required" not in (action.help or "")
    ]
    assert silent == []


def test_each_verb_is_registered_by_the_module_the_table_names():
    import argparse
    import importlib

    from apomdp.cli.main import VERBS, _Parser

    for module in set(VERBS.values()):
        sub = _Parser(prog="apomdp").add_subparsers()
        importlib.import_module(f"apomdp.cli.{module}").register(sub)
        assert {v for v, m in VERBS.items() if m == module} == set(sub.choices), module
    every = build_parser_verbs(None)
    assert list(every) == list(VERBS)  # --help lists them all, in the table's order
    assert list(build_parser_verbs("solve")) == ["solve", "convert", "info"]
    assert isinstance(every["simulate"], argparse.ArgumentParser)


def build_parser_verbs(verb):
    import argparse

    from apomdp.cli.main import build_parser

    parser = build_parser(verb)
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices


def tiger_file(tmp_path):
    from apomdp.formats.pomdp_file import write_pomdp
    from tests.models import tiger

    path = tmp_path / "tiger.pomdp"
    path.write_text(write_pomdp(tiger()))
    return path


def test_solve_loads_no_simulator_and_a_mistyped_verb_still_gets_a_suggestion(tmp_path):
    probe = (
        "import sys\n"
        "from apomdp.cli.main import main\n"
        f"main(['info', {str(tiger_file(tmp_path))!r}])\n"
        "assert 'apomdp.simulation.episode' not in sys.modules\n"
        "assert 'apomdp.experiments.runner' not in sys.modules\n"
        "assert 'apomdp.service.sessions' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True)
    exe = shutil.which("apomdp") or f"{sys.prefix}/bin/apomdp"
    bad = subprocess.run([exe, "slove"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "did you mean 'solve'" in bad.stderr, bad.stderr


def test_the_console_script_exits_quickly_without_losing_output(tmp_path):
    exe = shutil.which("apomdp") or f"{sys.prefix}/bin/apomdp"
    out = tmp_path / "t.policy"
    proc = subprocess.run(
        [
            exe,
            "solve",
            str(tiger_file(tmp_path)),
            "--solver",
            "qmdp",
            "--policy-out",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["solver"] == "qmdp"  # stdout flushed before the exit
    assert out.read_text().rstrip().endswith("</Policy>")  # the file complete
    usage = subprocess.run([exe, "solve"], capture_output=True, text=True, timeout=60)
    assert usage.returncode == 2 and "required: file" in usage.stderr
    assert subprocess.run([exe, "--version"], capture_output=True, timeout=60).returncode == 0
