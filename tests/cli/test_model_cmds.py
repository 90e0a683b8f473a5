import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from apomdp.cli.main import main
from apomdp.formats.pomdp_file import read_pomdp, write_pomdp
from apomdp.policies.files import read_policy
from apomdp.simulation.pomdp_rollout import evaluate_policy
from tests.models import tiger
from tests.paths import BENCHMARKS

needs_benchmarks = pytest.mark.skipif(not BENCHMARKS.is_dir(), reason="benchmark folder missing")
TIGER = BENCHMARKS / "Tiger.pomdp"
# Tiger's QMDP value at b0 (by hand): V_MDP = 10 / 0.05 = 200, Q(b0, listen) = -1 + 0.95 * 200.
QMDP_TIGER = 189.0
BLIND_TIGER = -20.0  # always listen: -1 / (1 - 0.95); the best blind policy
ROUNDING = 1e-4  # references.json gives APPL's bounds to 6 significant digits


def reference(name: str) -> tuple[float, float]:
    final = json.loads((BENCHMARKS / "references.json").read_text())[name]["final"]
    return final["lower"], final["upper"]


def run(capsys, *argv):
    """``apomdp ARGV`` in-process: (exit code, stdout, stderr)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:  # argparse-level errors
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def solve_json(capsys, *argv):
    code, out, err = run(capsys, "solve", *argv, "--json")
    assert code == 0, err
    assert len(out.splitlines()) == 1 and err == ""  # --json and no terminal: no progress line
    return json.loads(out)


def assert_brackets_reference(res: dict, name: str) -> None:
    """Both intervals bound the same optimum, so they must overlap."""
    ref_lower, ref_upper = reference(name)
    assert res["lower"] <= res["upper"]
    assert res["lower"] <= ref_upper + ROUNDING
    assert res["upper"] >= ref_lower - ROUNDING


# ------------------------------------------------------------------------------ solve
@needs_benchmarks
def test_solve_sarsop_json_brackets_the_reference_optimum(capsys):
    res = solve_json(capsys, TIGER)
    assert (res["states"], res["actions"], res["observations"]) == (2, 3, 2)
    assert res["discount"] == 0.95 and res["solver"] == "sarsop" and res["file"] == str(TIGER)
    assert_brackets_reference(res, "Tiger.pomdp")
    assert res["gap"] == res["upper"] - res["lower"]
    assert res["converged"] is True and res["gap"] <= res["precision"] == 1e-3
    assert res["stopped"] == "converged"
    assert res["alpha_vectors"] >= 1 and res["beliefs"] >= 1
    assert "simulated_return" not in res and "policy_out" not in res


@needs_benchmarks
def test_solve_qmdp_gives_the_hand_computed_bounds(capsys):
    qmdp = solve_json(capsys, TIGER, "--solver", "qmdp")
    sarsop = solve_json(capsys, TIGER)
    assert qmdp["upper"] == pytest.approx(QMDP_TIGER, abs=1e-6)
    assert qmdp["lower"] == pytest.approx(BLIND_TIGER, abs=1e-9)
    assert qmdp["upper"] >= sarsop["lower"] and qmdp["lower"] <= sarsop["upper"]
    assert qmdp["alpha_vectors"] == 3 and qmdp["converged"] is False
    assert qmdp["stopped"] == "stalled"  # one computation: its bounds cannot improve


@needs_benchmarks
def test_solve_pbvi_respects_its_timeout(capsys):
    t0 = time.perf_counter()
    res = solve_json(capsys, TIGER, "--solver", "pbvi", "--timeout", "2")
    wall = time.perf_counter() - t0
    assert res["solver"] == "pbvi"
    assert res["seconds"] <= 2.5 and wall < 10.0
    assert_brackets_reference(res, "Tiger.pomdp")
    assert res["stopped"] in ("stalled", "timeout")


@needs_benchmarks
def test_solve_stops_by_itself_and_says_why(capsys):
    # without --timeout: PBVI's bounds freeze on Tiger (it used to run forever), SARSOP's gap
    # cannot reach 1e-13
    pbvi = solve_json(capsys, TIGER, "--solver", "pbvi")
    assert pbvi["stopped"] == "stalled" and pbvi["converged"] is False
    assert_brackets_reference(pbvi, "Tiger.pomdp")
    sarsop = solve_json(capsys, TIGER, "--precision", "1e-13")
    assert sarsop["stopped"] == "stalled" and sarsop["converged"] is False
    _, out, _ = run(capsys, "solve", "--help")
    assert "default: 300" in " ".join(out.split())


@needs_benchmarks
@pytest.mark.parametrize("suffix", [".policy", ".json"])
def test_policy_out_reads_back_with_the_reported_vectors(tmp_path, capsys, suffix):
    path = tmp_path / f"tiger{suffix}"
    res = solve_json(capsys, TIGER, "--policy-out", path)
    assert res["policy_out"] == str(path)
    pol = read_policy(path)
    assert pol.n_vectors == res["alpha_vectors"] and pol.n_states == 2
    # the lower bound is the value of the written vectors at b0 = (0.5, 0.5)
    assert float(pol.value([0.5, 0.5])) == pytest.approx(res["lower"], abs=1e-9)


@needs_benchmarks
def test_simulate_is_consistent_with_the_bounds_and_reproducible(tmp_path, capsys):
    path = tmp_path / "tiger.json"
    res = solve_json(capsys, TIGER, "--simulate", "200", "--policy-out", path)
    mean, ci = res["simulated_return"]
    assert res["simulation_horizon"] == 283  # ceil(log(1e-3 / 2000) / log(0.95))
    # the policy's true value lies in [lower, upper]; the mean is within its CI of it (plus the
    # horizon's 1e-3 truncation)
    assert res["lower"] - ci - 1e-3 <= mean <= res["upper"] + ci + 1e-3
    assert 0 < ci < 10  # Tiger's returns have a std of ~30: 1.96 * 30 / sqrt(200) ~ 4
    # the same numbers from the library, with the written (bit-exact JSON) policy
    ev = evaluate_policy(read_pomdp(TIGER).model, read_policy(path), 200, seed=0)
    assert [ev.mean, ev.ci95] == [mean, ci]
    again = solve_json(capsys, TIGER, "--simulate", "200")
    other_seed = solve_json(capsys, TIGER, "--simulate", "200", "--seed", "1")
    assert again["simulated_return"] == [mean, ci]
    assert other_seed["simulated_return"][0] != mean


@needs_benchmarks
def test_solve_text_output_has_the_bound_lines(tmp_path, capsys):
    code, out, err = run(
        capsys, "solve", TIGER, "--quiet", "--simulate", "20", "--policy-out", tmp_path / "p.json"
    )
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[0] == "Tiger.pomdp: 2 states, 3 actions, 2 observations, discount 0.95"
    assert lines[1] == "solver     sarsop"
    res = solve_json(capsys, TIGER)  # deterministic solver: the same numbers
    assert lines[2] == f"lower      {res['lower']:.6f}"
    assert lines[3] == f"upper      {res['upper']:.6f}"
    assert lines[4].startswith(f"gap        {res['gap']:.6g} (target 0.001; reached)")
    assert lines[5] == "stopped    converged"
    assert lines[6].startswith("time ") and "iterations" in lines[6]
    assert lines[7].startswith(f"policy     {res['alpha_vectors']} alpha vectors")
    assert lines[8].startswith("simulated  ") and "(95% CI, 20 runs, horizon 283)" in lines[8]
    assert lines[9] == f"written    {tmp_path / 'p.json'}"
    assert float(lines[2].split()[1]) == pytest.approx(19.3711, abs=1e-3)


@needs_benchmarks
def test_solve_progress_lines_go_to_stderr(capsys):
    code, out, err = run(capsys, "solve", TIGER)
    assert code == 0 and "lower      " in out
    progress = err.splitlines()
    assert progress and all(p.startswith("t=") and "lower=" in p for p in progress)


# ------------------------------------------------------------------------------ convert
CONVERT_FILES = ["Tiger.pomdp", "4x4.95.POMDP", "1d.pomdp", "4x3.95.POMDP", "cheese.95.POMDP"]


@needs_benchmarks
@pytest.mark.parametrize("name", CONVERT_FILES)
def test_convert_twice_is_byte_identical(tmp_path, capsys, name):
    once, twice = tmp_path / "once.pomdp", tmp_path / "twice.pomdp"
    code, out, err = run(capsys, "convert", BENCHMARKS / name, once)
    assert code == 0, err
    m = read_pomdp(BENCHMARKS / name).model
    sizes = f"{m.n_states} states, {m.n_actions} actions, {m.n_observations} observations"
    assert out == f"{BENCHMARKS / name} -> {once}: {sizes}\n"
    code, _, err = run(capsys, "convert", once, twice)
    assert code == 0, err
    assert once.read_bytes() == twice.read_bytes()
    back = read_pomdp(once).model  # ... and the canonical file holds the same model
    for field in ("transitions", "rewards", "observations", "initial_belief"):
        np.testing.assert_array_equal(getattr(back, field), getattr(m, field), err_msg=field)
    assert back.discount == m.discount


def test_convert_without_the_benchmarks(tmp_path, capsys):
    src = tmp_path / "tiger.pomdp"
    src.write_text(write_pomdp(tiger()))
    code, _, _ = run(capsys, "convert", src, tmp_path / "a.pomdp")
    assert code == 0
    assert (tmp_path / "a.pomdp").read_text() == src.read_text()  # already canonical


# ------------------------------------------------------------------------------ info
# name -> (states, actions, observations, discount), read off the files' headers
INFO_FILES = {
    "Tiger.pomdp": (2, 3, 2, 0.95),
    "4x4.95.POMDP": (16, 4, 2, 0.95),
    "1d.pomdp": (4, 2, 2, 0.75),
    "4x3.95.POMDP": (11, 4, 6, 0.95),
    "RockSample_4_4.pomdp": (257, 9, 2, 0.95),
    "concert.POMDP": (2, 3, 2, 1.0),
}


@needs_benchmarks
@pytest.mark.parametrize("name", sorted(INFO_FILES))
def test_info_json_reports_the_sizes(capsys, name):
    code, out, err = run(capsys, "info", BENCHMARKS / name, "--json")
    assert code == 0, err
    info = json.loads(out)
    assert (info["states"], info["actions"], info["observations"], info["discount"]) == (
        INFO_FILES[name]
    )
    assert info["discounted"] is (info["discount"] < 1)
    if name == "concert.POMDP":
        assert info["checks"].startswith("discount 1: needs a finite horizon")
    else:
        assert info["checks"] == "ok"
    if name != "4x4.95.POMDP" and name != "1d.pomdp":
        assert info["warnings"] == []


@needs_benchmarks
def test_info_reports_the_renormalised_4x4_with_its_warnings(capsys, caplog):
    code, out, _ = run(capsys, "info", BENCHMARKS / "4x4.95.POMDP", "--json")
    assert code == 0
    info = json.loads(out)
    path = BENCHMARKS / "4x4.95.POMDP"
    assert info["warnings"] == [
        f"{path}:7: start: sums to 1.000005; renormalised",
        f"{path}:10: T: 4 row(s) summed to within 0.0001 of 1 and were renormalised "
        "(worst: action 'N0', state 15, sum 1.000005)",
    ]
    assert [r.getMessage() for r in caplog.records] == info["warnings"]  # logged as well
    assert info["start_support"] == 15  # "start" puts 0.066667 on 15 of the 16 states
    assert info["reward_range"] == [0.0, 1.0]


@needs_benchmarks
def test_info_text_output(capsys):
    code, out, _ = run(capsys, "info", TIGER)
    assert code == 0
    rows = dict(line.split(None, 1) for line in out.splitlines())
    assert rows["states"] == "2" and rows["actions"] == "3" and rows["observations"] == "2"
    assert rows["discount"] == "0.95" and rows["reward_range"] == "[-100.0, 10.0]"
    assert rows["absorbing_states"] == "0" and rows["checks"] == "ok"


# ------------------------------------------------------------------------------ bad input
def bad_cases() -> list[object]:
    b = BENCHMARKS
    cases = [
        (["solve", "nowhere.pomdp"], "nowhere.pomdp: cannot read the file"),
        (["info", "nowhere.pomdp"], "nowhere.pomdp: cannot read the file"),
        (["convert", "nowhere.pomdp", "out.pomdp"], "nowhere.pomdp: cannot read the file"),
        (["solve", "x.pomdp", "--bogus"], "unrecognized arguments: --bogus"),
        (["solve", "x.pomdp", "--precision", "0"], "--precision: must be in (0.0"),
        (["solve", "x.pomdp", "--timeout", "-1"], "--timeout: must be in (0.0"),
        (["solve", "x.pomdp", "--simulate", "1"], "--simulate: must be an integer >= 2, got 1"),
        (["solve", "x.pomdp", "--solver", "pomcp"], "invalid choice: 'pomcp'"),
        (["info"], "the following arguments are required: file"),
        (["convert", "x.pomdp"], "the following arguments are required: output"),
    ]
    files = [
        (
            ["solve", b / "parr95.95.pomdp"],
            "parr95.95.pomdp:16: start: unknown state 'first-state'",
        ),
        (["info", b / "parr95.95.pomdp"], "parr95.95.pomdp:16: start: unknown state"),
        (["convert", b / "parr95.95.pomdp", "o.pomdp"], "parr95.95.pomdp:16: start: unknown"),
        (
            ["solve", b / "mini-hall2.pomdp"],
            "mini-hall2.pomdp:57: T: the transition probabilities of action 0, state 12 are "
            "missing",
        ),
        (["info", b / "mini-hall2.pomdp"], "mini-hall2.pomdp:57: T:"),
        (["solve", b / "concert.POMDP"], "discount: is 1.0"),
        (["solve", b / "concert.POMDP", "--solver", "qmdp"], "discount: is 1.0"),
        (["solve", b / "concert.POMDP", "--solver", "pbvi"], "discount: is 1.0"),
        (["solve", b / "ejs1.POMDP", "--json"], "discount: is 1.0"),
        (["solve", b / "ejs1.POMDP", "--simulate", "10"], "discount: is 1.0"),
    ]
    return [pytest.param(a, n, id=case_id(a)) for a, n in cases] + [
        pytest.param(a, n, id=case_id(a), marks=needs_benchmarks) for a, n in files
    ]


def case_id(argv: list) -> str:
    return " ".join(a.name if isinstance(a, Path) else a for a in argv)


@pytest.mark.parametrize(("argv", "needle"), bad_cases())
def test_bad_input_exits_2_with_one_line(tmp_path, monkeypatch, capsys, argv, needle):
    monkeypatch.chdir(tmp_path)  # nothing is written outside tmp_path
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    assert len(err.splitlines()) == 1, err
    assert needle in err and "Traceback" not in err
    assert err.startswith(("apomdp: error: ", f"apomdp {argv[0]}: error: ")), err
    assert not (tmp_path / "o.pomdp").exists()


# ------------------------------------------------------------------------------ fixed bugs
def test_convert_to_an_unwritable_path_is_one_line(tmp_path, capsys):
    src = tmp_path / "tiger.pomdp"
    src.write_text(write_pomdp(tiger()))
    code, _, err = run(capsys, "convert", src, tmp_path / "no" / "such" / "dir.pomdp")
    assert code == 2 and len(err.splitlines()) == 1


def test_policy_out_to_an_unwritable_path_is_one_line(tmp_path, capsys):
    src = tmp_path / "tiger.pomdp"
    src.write_text(write_pomdp(tiger()))
    code, _, err = run(
        capsys, "solve", src, "--solver", "qmdp", "--policy-out", tmp_path / "no" / "p.json"
    )
    assert code == 2 and len(err.splitlines()) == 1


def test_qmdp_discount_error_names_qmdp(tmp_path, capsys):
    src = tmp_path / "undiscounted.pomdp"
    src.write_text(write_pomdp(tiger()).replace("discount: 0.95", "discount: 1"))
    code, _, err = run(capsys, "solve", src, "--solver", "qmdp")
    assert code == 2 and "discount" in err
    assert "SARSOP" not in err and "QMDP solves discounted" in err


# ------------------------------------------------------------------------------ console script
def console_script() -> str:
    return shutil.which("apomdp") or f"{sys.prefix}/bin/apomdp"


@needs_benchmarks
def test_console_script_solve_and_info(tmp_path):
    policy = tmp_path / "tiger.policy"
    proc = subprocess.run(
        [console_script(), "solve", str(TIGER), "--json", "--policy-out", str(policy)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    res = json.loads(proc.stdout)
    assert_brackets_reference(res, "Tiger.pomdp")
    assert read_policy(policy).n_vectors == res["alpha_vectors"]
    proc = subprocess.run(
        [console_script(), "info", str(BENCHMARKS / "4x4.95.POMDP"), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0
    assert len(json.loads(proc.stdout)["warnings"]) == 2
    warned = proc.stderr.splitlines()
    assert len(warned) == 2 and all(w.startswith("apomdp: warning: ") for w in warned)


@needs_benchmarks
def test_console_script_refuses_discount_1_in_one_line():
    proc = subprocess.run(
        [console_script(), "solve", str(BENCHMARKS / "concert.POMDP")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.startswith("apomdp solve: error: discount: is 1.0")
    assert len(proc.stderr.splitlines()) == 1
