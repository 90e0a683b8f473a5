"""``apomdp simulate`` with exploration strategies, the oracle, harder users and learners."""

import json

import pytest

from apomdp.cli.main import main
from apomdp.config import registry

FAST = ["--trials", "6", "--iterations", "12", "--workers", "1"]


def run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as e:  # argparse-level errors
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def strict_json(text):
    """``json.loads`` that refuses NaN / Infinity (not JSON)."""

    def bad(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=bad)


def test_simulate_beb_with_a_param_reports_its_knobs(capsys):
    code, out, err = run(
        capsys, "simulate", "--reward", "beb", "--param", "beta_v=5", "--json", *FAST
    )
    assert code == 0, err
    data = strict_json(out)
    assert data["reward"] == "beb" and data["trials"] == 6
    assert data["reward_params"]["beta_v"] == 5.0
    assert data["reward_params"]["beta"] == pytest.approx(5.0 * (1 - 0.95))
    assert "learning" not in data and "oracle" not in data
    _, out2, _ = run(capsys, "simulate", "--reward", "beb", "--param", "beta-v=5", "--json", *FAST)
    assert strict_json(out2)["top3_percent"] == data["top3_percent"]  # dashes work too
    _, out3, _ = run(capsys, "simulate", "--reward", "beb", "--json", *FAST)
    tuned = registry.TUNED_DEFAULTS["beb"]["beta_v"]
    assert strict_json(out3)["reward_params"]["beta_v"] == tuned


@pytest.mark.parametrize("reward", ["rmax", "mbie-eb", "psrl", "isvr-ig", "egreedy", "oracle"])
def test_every_strategy_runs(capsys, reward):
    code, out, err = run(capsys, "simulate", "--reward", reward, "--json", *FAST)
    assert code == 0, err
    assert strict_json(out)["reward"] == reward


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--reward", "beb", "--param", "beta=5"], "beta: unknown parameter for beb"),
        (
            ["--reward", "beb", "--param", "beta_v=-1"],
            "beta_v: must be a number in [0, 1e+06], got -1",
        ),
        (["--reward", "egreedy", "--param", "epsilon=2"], "epsilon: must be a number in [0, 1]"),
        (["--reward", "rmax", "--param", "m=0"], "m: must be a number in [1, 1e+06]"),
        (
            ["--reward", "psrl", "--param", "pseudo_count=inf"],
            "pseudo_count: must be a number in (0",
        ),
        (["--reward", "beb", "--param", "beta_v"], "--param: must be KEY=VALUE, got 'beta_v'"),
        (["--reward", "beb", "--param", "=3"], "--param: must be KEY=VALUE, got '=3'"),
        (["--reward", "beb", "--param", "beta_v=abc"], "beta_v: must be a number, got 'abc'"),
        (["--reward", "beb", "--param", "beta_v=1", "--param", "beta_v=2"], "given twice"),
        (["--reward", "svr", "--param", "m=2"], "m: unknown parameter for svr (allowed: none)"),
        (["--reward", "rmax", "--info-weight", "1"], "--info-weight: only applies to rewards with"),
        (["--scenario", "chain", "--users", "noisy"], "scenario 'chain' has its own dynamics"),
        (["--users", "deterministic", "--drift", "0.1"], "--drift: only applies to drifting"),
        (
            ["--users", "noisy", "--noise-share", "1.5"],
            "--noise-share: must be a number in [0, 1], got 1.5",
        ),
        (["--forgetting", "0"], "--forgetting: must be a number in (0, 1], got 0"),
        (["--window", "0"], "--window: must be an integer >= 1, got 0"),
        (["--window", "3", "--forgetting", "0.5"], "a window and forgetting < 1 exclude"),
    ],
)
def test_bad_strategy_options_exit_2_with_one_line(capsys, argv, needle):
    code, out, err = run(capsys, "simulate", *argv, *FAST)
    assert code == 2 and out == ""
    assert needle in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err


def test_vs_oracle_reports_regret_and_the_t3_ratio(capsys):
    code, out, err = run(capsys, "simulate", "--reward", "svr", "--vs-oracle", "--json", *FAST)
    assert code == 0, err
    cmp = strict_json(out)["oracle"]
    assert set(cmp) == {"regret", "top3_ratio", "top3_gap", "oracle_top3"}
    for mean, low, high in cmp.values():
        assert low <= mean <= high
    assert cmp["regret"][0] > 0
    code, out, _ = run(capsys, "simulate", "--reward", "oracle", "--vs-oracle", "--json", *FAST)
    same = strict_json(out)["oracle"]
    assert same["regret"] == [0.0, 0.0, 0.0] and same["top3_ratio"][0] == 1.0
    code, out, _ = run(capsys, "simulate", "--reward", "msvr", "--vs-oracle", *FAST)
    assert code == 0 and "vs oracle (same users): regret" in out and "t_3 / t_3(oracle)" in out


def test_vs_oracle_with_one_trial_is_still_valid_json(capsys):
    code, out, err = run(
        capsys,
        "simulate",
        "--vs-oracle",
        "--json",
        "--trials",
        "1",
        "--iterations",
        "5",
        "--workers",
        "1",
    )
    assert code == 0, err
    cmp = strict_json(out)["oracle"]
    assert cmp["regret"][1] is None and cmp["regret"][2] is None


@pytest.mark.parametrize(
    ("argv", "users"),
    [
        (
            ["--users", "noisy", "--noise-share", "0.5", "--noise-support", "2"],
            "noisy(share=0.5, support=2)",
        ),
        (["--users", "drifting", "--drift", "0.05"], "drifting(q=0.05)"),
        (["--users", "abrupt", "--change-at", "6"], "abrupt(t=6)"),
    ],
)
def test_harder_users(capsys, argv, users):
    code, out, err = run(capsys, "simulate", "--reward", "isvr-ig", *argv, "--json", *FAST)
    assert code == 0, err
    assert strict_json(out)["users"] == users


def test_learning_options_are_reported(capsys):
    cases = [
        (["--forgetting", "0.9"], {"forgetting": 0.9, "forgetting_mode": "pair"}),
        (
            ["--forgetting", "0.9", "--forgetting-mode", "global"],
            {"forgetting": 0.9, "forgetting_mode": "global"},
        ),
        (["--window", "5"], {"window": 5}),
        (["--factored"], {"factored": True}),
    ]
    for argv, learning in cases:
        code, out, err = run(capsys, "simulate", "--reward", "mbie-eb", *argv, "--json", *FAST)
        assert code == 0, err
        assert strict_json(out)["learning"] == learning


def test_benchmark_scenario_with_the_oracle(capsys):
    code, out, err = run(
        capsys,
        "simulate",
        "--scenario",
        "chain",
        "--reward",
        "rmax",
        "--vs-oracle",
        "--json",
        *FAST,
    )
    assert code == 0, err
    data = strict_json(out)
    assert data["scenario"] == "chain" and data["users"] == "scenario dynamics"
    # On a benchmark the true value per step is the expected reward R(s, a) <= 8.4 on Chain.
    assert 0 < data["mean_value"][0] <= 8.4
