"""The CLI on hostile input: every refusal is exit code 2 and one line, fast, writing nothing."""

import json
import math
import time
from pathlib import Path

import pytest

from apomdp.cli.main import main
from apomdp.cli.output import strict_json
from apomdp.errors import ValidationError
from apomdp.formats.pomdp_file import write_pomdp
from apomdp.simulation.pomdp_rollout import MAX_SIMULATION_CELLS, MAX_SIMULATION_WORK
from tests.models import tiger

#: A place nobody may create files in, even root (sysfs).
UNWRITABLE = Path("/sys/apomdp-test-output")


def run(capsys, *argv):
    """``apomdp ARGV`` in-process: (exit code, stdout, stderr, seconds)."""
    t0 = time.perf_counter()
    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:  # argparse-level errors
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err, time.perf_counter() - t0


def refused(capsys, *argv, seconds: float = 10.0) -> str:
    """Run ``argv``, check it is refused with exit 2 and one line; return that line."""
    code, out, err, took = run(capsys, *argv)
    assert code == 2, err
    assert out == ""
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith(("apomdp: error: ", f"apomdp {argv[0]}: error: ")), err
    assert took < seconds
    return err.rstrip("\n")


def strict_loads(text: str):
    """``json.loads`` that refuses ``NaN``, ``Infinity`` and ``-Infinity``."""

    def bad(name: str):
        raise AssertionError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=bad)


@pytest.fixture
def tiger_file(tmp_path) -> Path:
    path = tmp_path / "tiger.pomdp"
    path.write_text(write_pomdp(tiger()))
    return path


def left_behind(folder: Path, keep: set[str]) -> list[str]:
    """Files in ``folder`` other than ``keep`` (temporary files included)."""
    return sorted(p.name for p in folder.iterdir() if p.name not in keep)


# ------------------------------------------------------------------ .pomdp files (A, E)
@pytest.mark.parametrize(
    ("declarations", "line", "needle"),
    [
        # (T alone would be read sparse: the observations' dense O is what does not fit)
        ("states: 1000000\nactions: 1\nobservations: 1000", 2, "over the reader's memory limit"),
        ("states: 30000\nactions: 2\nobservations: 30000", 2, "28.5 GiB"),
        ("states: 1" + "0" * 5000 + "\nactions: 1\nobservations: 1", 2, "more than 18 digits"),
    ],
    ids=["a million states", "30000 states x 2 actions", "5001 digits"],
)
def test_info_refuses_sizes_over_the_memory_limit(tmp_path, capsys, declarations, line, needle):
    path = tmp_path / "big.pomdp"
    path.write_text(f"discount: 0.9\n{declarations}\n")
    err = refused(capsys, "info", path)
    assert err.startswith(f"apomdp info: error: {path}:{line}: states: ")
    assert needle in err and len(err) < 300


def test_info_refuses_dev_zero(capsys):
    assert refused(capsys, "info", "/dev/zero", seconds=5) == (
        "apomdp info: error: /dev/zero: not a text file (a NUL byte at offset 0)"
    )


def test_solve_refuses_rewards_whose_value_bound_overflows(tmp_path, capsys):
    text = write_pomdp(tiger()).replace("R: 1 : 0 : * : * -100.0", "R: 1 : 0 : * : * -1e+308")
    line = next(i for i, x in enumerate(text.splitlines(), 1) if "-1e+308" in x)
    path = tmp_path / "t.pomdp"
    path.write_text(text)
    for solver in ("sarsop", "pbvi", "qmdp"):
        err = refused(capsys, "solve", path, "--solver", solver, "--json", "--timeout", "5")
        assert f"{path}:{line}: R: reward '-1e+308' is too large for discount 0.95" in err
        assert "value bound |R| / (1 - discount) overflows" in err


def test_solve_json_is_strict_when_the_simulated_returns_overflow(tmp_path, capsys):
    # the value bound (1.78e308) is finite, but the spread of the returns is not
    text = """\
discount: 0.95
states: 3
actions: 2
observations: 2
start: 0.5 0.5 0
T: 0 identity
T: 1
0 0 1
0 0 1
0 0 1
O: * : 0 : 0 1
O: * : 1 : 1 1
O: * : 2 : 0 1
R: 0 : 0 : * : * 8.9e306
R: 0 : 1 : * : * -8.9e306
"""
    path = tmp_path / "spread.pomdp"
    path.write_text(text)
    code, out, err, _ = run(capsys, "solve", path, "--solver", "qmdp", "--json")
    assert code == 0, err
    assert math.isfinite(strict_loads(out)["upper"])
    err = refused(capsys, "solve", path, "--solver", "qmdp", "--json", "--simulate", "50")
    assert "simulated_return.ci95: is inf, not a finite number" in err
    assert "rescale" in err


def test_strict_json_names_the_non_finite_field():
    assert strict_json({"a": [1.0, None]}) == '{"a": [1.0, null]}'
    with pytest.raises(ValidationError, match=r"^rows\[1\]\.gap: is nan, not a finite number$"):
        strict_json({"rows": [{"gap": 1.0}, {"gap": math.nan}]})
    with pytest.raises(ValidationError, match=r"^x: is -inf, not a finite number \(why\)$"):
        strict_json({"x": -math.inf}, "why")


def test_every_json_the_model_verbs_print_is_strict(tiger_file, tmp_path, capsys):
    for argv in (
        ["info", tiger_file, "--json"],
        ["solve", tiger_file, "--json", "--solver", "qmdp", "--simulate", "20"],
        ["scenario", "full", "--json"],
    ):
        code, out, err, _ = run(capsys, *argv)
        assert code == 0, err
        strict_loads(out)


# ------------------------------------------------------------------ output paths (C)
def bad_output_cases(tmp: Path, name: str) -> list[tuple[Path, str]]:
    """(bad output file, the start of its message): a missing folder, a folder, a path under
    a file and (with sysfs) a place that refuses new files."""
    cases = [
        (tmp / "missing" / name, f"cannot write {tmp}/missing/{name}: the folder {tmp}/missing "),
        (tmp, f"{tmp} is a folder, expected a file name"),
        (tmp / "tiger.pomdp" / name, f"cannot write {tmp}/tiger.pomdp/{name}: {tmp}/tiger.pomdp"),
    ]
    if Path("/sys/kernel").is_dir():
        target = Path("/sys") / f"apomdp-test-{name}"
        cases.append((target, f"cannot write {target}: Permission denied"))
    return cases


@pytest.mark.parametrize("case", range(4), ids=["missing folder", "folder", "under a file", "sys"])
def test_convert_to_a_bad_path_is_one_line_naming_it(tiger_file, tmp_path, capsys, case):
    cases = bad_output_cases(tmp_path, "out.pomdp")
    if case >= len(cases):
        pytest.skip("no sysfs")
    target, needle = cases[case]
    err = refused(capsys, "convert", tiger_file, target)
    assert err.startswith(f"apomdp convert: error: output: {needle}"), err
    assert left_behind(tmp_path, {"tiger.pomdp"}) == []


@pytest.mark.parametrize("case", range(4), ids=["missing folder", "folder", "under a file", "sys"])
@pytest.mark.parametrize("suffix", [".json", ".policy"])
def test_policy_out_to_a_bad_path_is_refused_before_solving(
    tiger_file, tmp_path, capsys, monkeypatch, case, suffix
):
    cases = bad_output_cases(tmp_path, f"p{suffix}")
    if case >= len(cases):
        pytest.skip("no sysfs")
    target, needle = cases[case]
    import apomdp.solvers.sarsop as sarsop

    def no_solve(*args, **kwargs):
        raise AssertionError("solved before checking --policy-out")

    monkeypatch.setattr(sarsop.SARSOPSolver, "solve", no_solve)
    err = refused(capsys, "solve", tiger_file, "--policy-out", target)
    assert err.startswith(f"apomdp solve: error: --policy-out: {needle}"), err
    assert left_behind(tmp_path, {"tiger.pomdp"}) == []


def test_convert_replaces_its_output_atomically(tiger_file, tmp_path, capsys):
    out = tmp_path / "out.pomdp"
    out.write_text("old content\n")
    bad = tmp_path / "bad.pomdp"
    bad.write_text("discount: 0.9\nstates: 2\n")
    refused(capsys, "convert", bad, out)
    assert out.read_text() == "old content\n"  # a failed conversion leaves it alone
    code, _, err, _ = run(capsys, "convert", tiger_file, out)
    assert code == 0, err
    assert out.read_text() == tiger_file.read_text()
    assert left_behind(tmp_path, {"tiger.pomdp", "bad.pomdp", "out.pomdp"}) == []


def spec_file(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text('[[grid]]\nsolver = "qmdp"\nreward = "svr"\ntrials = 2\niterations = 3\n')
    return path


@pytest.mark.parametrize("verb", ["run", "reproduce"])
def test_run_out_to_a_bad_path_is_refused_before_running(tmp_path, capsys, monkeypatch, verb):
    import apomdp.cli.experiment_cmds as cmds

    def no_run(*args, **kwargs):
        raise AssertionError("ran before checking --out")

    monkeypatch.setattr(cmds, "run_grid", no_run)
    spec = spec_file(tmp_path)
    head = ["run", spec] if verb == "run" else ["reproduce"]
    cases = [
        (tmp_path / "no" / "out", f"cannot create {tmp_path}/no/out: the folder {tmp_path}/no "),
        (spec, f"{spec} is a file, expected a folder"),
    ]
    if Path("/sys/kernel").is_dir():
        cases.append((UNWRITABLE, f"cannot create {UNWRITABLE}: "))
        cases.append((Path("/sys/kernel"), "cannot write in /sys/kernel: "))
    for target, needle in cases:
        err = refused(capsys, *head, "--out", target)
        assert err.startswith(f"apomdp {verb}: error: --out: {needle}"), err
    assert left_behind(tmp_path, {"tiny.toml"}) == []


# ------------------------------------------------------------------ simulations (D)
def test_simulate_limit_is_refused_before_solving(tiger_file, capsys, monkeypatch):
    import apomdp.solvers.sarsop as sarsop

    def no_solve(*args, **kwargs):
        raise AssertionError("solved before checking --simulate")

    monkeypatch.setattr(sarsop.SARSOPSolver, "solve", no_solve)
    err = refused(capsys, "solve", tiger_file, "--simulate", str(10**13), seconds=5)
    assert err == (
        "apomdp solve: error: --simulate: 10000000000000 runs x horizon 283 x 2 states is "
        "5.66e+15 belief updates, over the limit of 2e+09: at most 3533568 runs for this model"
    )
    err = refused(capsys, "solve", tiger_file, "--simulate", "1" + "0" * 5000, seconds=5)
    assert err.endswith("--simulate: must be an integer >= 2, got a 5001-digit number")


def test_simulate_memory_limit(tmp_path, capsys):
    # a short horizon keeps the work small; the beliefs of 10^7 runs do not fit
    m = tiger()
    text = write_pomdp(m).replace("discount: 0.95", "discount: 0.001")
    path = tmp_path / "short.pomdp"
    path.write_text(text)
    runs = MAX_SIMULATION_CELLS // 4 + 1
    assert runs * 2 * 2 < MAX_SIMULATION_WORK
    err = refused(capsys, "solve", path, "--solver", "qmdp", "--simulate", str(runs))
    assert "(2 states + 2 observations) is 1.68e+07 cells, over the memory limit" in err


def test_seed_range(tiger_file, capsys):
    err = refused(capsys, "solve", tiger_file, "--simulate", "10", "--seed", str(2**63))
    assert err.endswith(f"argument --seed: must be an integer in 0..2^63-1, got '{2**63}'"), err
    err = refused(capsys, "solve", tiger_file, "--seed", "9" * 5000)
    assert err.endswith("--seed: must be an integer in 0..2^63-1, got a 5000-digit number")
    code, out, err, _ = run(
        capsys, "solve", tiger_file, "--solver", "qmdp", "--simulate", "2", "--seed", 2**63 - 1
    )
    assert code == 0 and "simulated " in out, err


def test_simulate_help_names_the_limits(capsys):
    with pytest.raises(SystemExit):
        main(["solve", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "N x horizon x states must be at most 2e+09" in text
    assert f"N x (states + observations) at most {MAX_SIMULATION_CELLS}" in text
    assert "0..2^63-1" in text


# ------------------------------------------------------------------ TOML files (B)
@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (
            'actions = ["a"]\n[variables]\nx = 1000\ny = 1000\n',
            "s.toml.variables: the levels multiply to more than 16,384 states (at 'y')",
        ),
        (
            'actions = ["a"]\n[variables]\nx = 1' + "0" * 5000 + "\n",
            "s.toml: invalid TOML: an integer of more than 4300 digits (at line 3)",
        ),
        (
            'actions = ["a"]\n[variables]\nx = 2\n[parents]\nx = ' + "[" * 10**5 + "]" * 10**5,
            "s.toml: invalid TOML: arrays or inline tables nested more than 64 deep (at line 5)",
        ),
    ],
    ids=["10^6 states", "5001 digits", "deep nesting"],
)
def test_scenario_refuses_hostile_files(tmp_path, capsys, text, needle):
    path = tmp_path / "s.toml"
    path.write_text(text)
    err = refused(capsys, "scenario", path, seconds=5)
    assert err.startswith("apomdp scenario: error: ") and needle in err


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[[grid]]\ntrials = 1" + "0" * 5000 + "\n", "an integer of more than 4300 digits"),
        ("[[grid]]\nname = " + "{a = " * 10**5 + "1" + "}" * 10**5, "nested more than 64"),
    ],
    ids=["5001 digits", "deep nesting"],
)
def test_run_refuses_hostile_specs(tmp_path, capsys, text, needle):
    path = tmp_path / "spec.toml"
    path.write_text(text)
    err = refused(capsys, "run", path, "--out", tmp_path / "out", seconds=5)
    assert err.startswith("apomdp run: error: spec.toml: invalid TOML: ") and needle in err
    assert not (tmp_path / "out").exists()


def test_convert_writes_through_a_symbolic_link(tiger_file, tmp_path, capsys):
    target = tmp_path / "real.pomdp"
    target.write_text("old\n")
    link = tmp_path / "link.pomdp"
    link.symlink_to(target)
    code, _, err, _ = run(capsys, "convert", tiger_file, link)
    assert code == 0, err
    assert link.is_symlink() and target.read_text() == tiger_file.read_text()


@pytest.mark.parametrize("verb", [("simulate",), ("table1",), ("run", "spec.toml")])
def test_absurd_worker_counts_are_refused_up_front(capsys, verb):
    # 10^13 workers used to reach the memory budget and be reported as "0 B a worker may use"
    err = refused(capsys, *verb, "--workers", "10000000000000")
    assert err == (
        f"apomdp {verb[0]}: error: argument --workers: must be an integer in 1..1024, "
        "got '10000000000000'"
    )


def test_the_runner_refuses_them_too():
    from apomdp.experiments.runner import LocalRunner

    with pytest.raises(ValidationError, match=r"workers: must be in 1\.\.1024, got 1025"):
        LocalRunner(1025)


def test_a_named_pipe_nobody_writes_to_is_refused_not_waited_on(tmp_path, capsys, monkeypatch):
    import os

    from apomdp.formats import files

    monkeypatch.setattr(files, "FIFO_WAIT", 0.3)
    pipe = tmp_path / "model.pomdp"
    os.mkfifo(pipe)
    err = refused(capsys, "info", pipe, seconds=3.0)
    assert err.endswith("cannot read the file: a named pipe no writer connected to within 0.3 s")
    spec = tmp_path / "spec.toml"
    os.mkfifo(spec)
    err = refused(capsys, "run", spec, "--out", tmp_path / "out", seconds=3.0)
    assert "a named pipe no writer connected to within 0.3 s" in err
    assert not (tmp_path / "out").exists()


def test_a_named_pipe_with_a_writer_is_read(tmp_path, capsys):
    import os
    import threading

    pipe = tmp_path / "model.pomdp"
    os.mkfifo(pipe)
    body = "discount: 0.9\nvalues: reward\nstates: 2\nactions: 1\nobservations: 1\n"
    body += "T: * identity\nO: * : * : * 1.0\nR: * : * : * : * 1\n"

    def write() -> None:  # races the reader's open, as a shell pipeline does
        with open(pipe, "w") as f:
            f.write(body)

    t = threading.Thread(target=write)
    t.start()
    code, out, err, _ = run(capsys, "info", pipe, "--json")
    t.join(5)
    assert code == 0, err
    info = json.loads(out)
    assert (info["states"], info["actions"], info["observations"]) == (2, 1, 1)


_ESCAPES = """name = "robot"
actions = ["up", "down"]
[variables]
level = ["low", "mid\\u001b]0;pwned\\u0007", "high"]
[[values]]
expression = "level"
"""


@pytest.mark.parametrize("verb", ["scenario", "interact"])
def test_terminal_escapes_in_a_scenario_file_never_reach_the_terminal(
    tmp_path, capsys, monkeypatch, verb
):
    path = tmp_path / "esc.toml"
    path.write_text(_ESCAPES)
    monkeypatch.setattr("sys.stdin", open("/dev/null"))  # noqa: SIM115
    args = [verb, str(path)] if verb == "scenario" else [verb, "--scenario", str(path)]
    if verb == "interact":
        args += ["--db", str(tmp_path / "s.db")]
    assert main(args) == 2
    out, err = capsys.readouterr()
    assert "\x1b" not in out + err and "\x07" not in out + err
    assert err.count("\n") == 1 and "'mid\\x1b]0;pwned\\x07' is not a valid level label" in err


def test_what_interact_prints_is_escaped(capsys):
    from apomdp.frontends.interact import _stdout

    _stdout("robot: up\x1b]0;pwned\x07 (user at \u202ex)\nsecond line")
    assert (
        capsys.readouterr().out == "robot: up\\x1b]0;pwned\\x07 (user at \\u202ex)\nsecond line\n"
    )
