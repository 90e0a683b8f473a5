import dataclasses
import math

import pytest

from apomdp.agent.schedule import Every, Never
from apomdp.config import registry
from apomdp.config.spec import SpecError, load_spec, paper_spec, parse_spec
from apomdp.errors import ParseError, ValidationError
from apomdp.experiments.grid import UnavailablePlanner, condition_params
from apomdp.solvers.qmdp import QMDPSolver

GRID = """
name = "demo"
seed = 7
trials = 6

[[grid]]
name = "small"
solver = "qmdp"
reward = ["svr", "isvr", "msvr"]
replan_every = [1, 20]
iterations = 10

[[grid]]
scenario = "real"
reward = "isvr"
replan_every = 0
trials = 4
iterations = 5
info_weight = 2.5
"""


def test_grids_expand_to_the_cross_product_in_order():
    spec = parse_spec(GRID, "demo.toml")
    assert spec.name == "demo" and spec.grids == ("small", "grid1")
    conds = spec.conditions
    assert len(conds) == 7
    small = [(c.reward.name, c.schedule) for c in conds[:6]]
    assert small == [
        ("svr", Every(1)),
        ("svr", Every(20)),
        ("isvr", Every(1)),
        ("isvr", Every(20)),
        ("msvr", Every(1)),
        ("msvr", Every(20)),
    ]
    assert all(c.trials == 6 and c.iterations == 10 and c.seed == 7 for c in conds[:6])
    assert [c.reward.info_weight for c in conds[:6]] == [0.0, 0.0, 1.0, 1.0, 1.0, 1.0]
    assert [c.reward.n_functions for c in conds[:6]] == [1, 1, 1, 1, 3, 3]
    last = conds[6]
    assert last.scenario.name == "real" and last.scenario.n_states == 27
    assert last.schedule == Never() and last.trials == 4 and last.iterations == 5
    assert last.reward.info_weight == 2.5
    assert isinstance(last.planner, QMDPSolver)
    assert [e.grid for e in spec.entries] == ["small"] * 6 + ["grid1"]


def test_defaults_match_the_cli_and_the_paper():
    (c,) = parse_spec("[[grid]]\n", "one.toml").conditions
    assert c.scenario.name == "reduced" and c.reward.name == "isvr" and c.solver_name == "qmdp"
    assert (c.trials, c.iterations, c.seed) == (1000, 100, 0)
    assert c.schedule == Every(1) and c.value_period == 0 and c.observation_accuracy == 1.0
    assert c.discount == 0.95 and c.prior == 1e-3 and c.users.describe() == "deterministic"


def test_value_period_accuracy_and_users_are_carried_through():
    spec = parse_spec(
        """
[[grid]]
value_period = [0, 25]
observation_accuracy = [1.0, 0.9]
users = "stochastic"
support = 2
concentration = 0.5
""",
        "x.toml",
    )
    got = [(c.value_period, c.observation_accuracy) for c in spec.conditions]
    assert got == [(0, 1.0), (0, 0.9), (25, 1.0), (25, 0.9)]
    assert spec.conditions[0].users.describe() == "stochastic(support=2, concentration=0.5)"


def test_scenario_files_resolve_against_the_spec_folder(tmp_path):
    (tmp_path / "robot.toml").write_text(
        'name = "robot"\nactions = ["a", "b"]\n[variables]\nmood = 2\nenergy = 3\n'
    )
    (tmp_path / "spec.toml").write_text('[[grid]]\nscenario = "robot.toml"\ntrials = 2\n')
    (c,) = load_spec(tmp_path / "spec.toml").conditions
    assert c.scenario.name == "robot" and c.scenario.n_states == 6


def test_paper_spec_is_the_papers_grid():
    spec = paper_spec()
    assert spec.source == "paper.toml" and spec.grids == ("reduced", "full")
    reduced = [e.condition for e in spec.entries if e.grid == "reduced"]
    full = [e.condition for e in spec.entries if e.grid == "full"]
    assert len(reduced) == 12 and len(full) == 2
    keys = {(c.solver_name, c.reward.name, c.schedule.describe()) for c in reduced}
    assert keys == {
        (s, r, f"every {t}")
        for s in ("qmdp", "sarsop")
        for r in ("svr", "isvr", "msvr")
        for t in (1, 20)
    }
    assert all((c.trials, c.iterations, c.scenario.name) == (1000, 100, "reduced") for c in reduced)
    assert [c.schedule for c in full] == [Every(200), Every(1)]
    assert all((c.trials, c.iterations, c.scenario.n_states) == (100, 1000, 243) for c in full)
    assert all(c.reward.name == "isvr" and c.solver_name == "qmdp" for c in full)
    assert spec.info()["seed"] == 0 and "[[grid]]" in spec.info()["text"]


def test_a_solver_the_registry_cannot_build_is_unavailable_not_an_error(monkeypatch):
    real = registry.planner

    def planner(name, *args, **kwargs):
        if name == "sarsop":
            raise ValidationError("solver", "unknown solver 'sarsop' (choose from qmdp)")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(registry, "planner", planner)
    spec = paper_spec()
    unavailable = [e for e in spec.entries if e.unavailable]
    assert len(unavailable) == 6
    assert all(e.condition.solver_name == "sarsop" for e in unavailable)
    assert unavailable[0].unavailable == "unknown solver 'sarsop' (choose from qmdp)"
    assert isinstance(unavailable[0].condition.planner, UnavailablePlanner)
    with pytest.raises(ValidationError, match="unknown solver 'sarsop'"):
        unavailable[0].condition.planner.plan(None, None, 0.95)


def test_sarsop_is_picked_up_once_the_registry_has_it():
    spec = paper_spec()
    sarsop = [e for e in spec.entries if e.condition.solver_name == "sarsop"]
    assert len(sarsop) == 6
    assert all(e.unavailable is None for e in sarsop)
    assert "SARSOPSolver" in condition_params(sarsop[0].condition)["planner"]


def test_with_trials_and_select_solvers():
    spec = paper_spec().with_trials(3)
    assert {c.trials for c in spec.conditions} == {3}
    sel = spec.select_solvers(["qmdp"])
    skipped = [e for e in sel.entries if e.skip]
    assert len(skipped) == 6 and all(e.condition.solver_name == "sarsop" for e in skipped)
    assert skipped[0].skip == "not selected (--solver qmdp)"
    with pytest.raises(ValidationError, match="--solver: unknown solver 'pomcp'"):
        spec.select_solvers(["pomcp"])
    with pytest.raises(ValidationError, match="trials: must be an integer >= 1, got 0"):
        spec.with_trials(0)


def test_condition_params_are_plain_data():
    spec = parse_spec(GRID, "demo.toml")
    p = condition_params(spec.conditions[2])
    assert p["reward"] == "isvr" and p["replan_every"] == 1 and p["trials"] == 6
    assert p["n_states"] == 9 and p["n_actions"] == 3 and p["seed"] == 7
    assert math.isclose(p["info_weight"], 1.0)
    other = condition_params(dataclasses.replace(spec.conditions[2], trials=7))
    assert {k for k in p if p[k] != other[k]} == {"trials"}


INVALID = [
    # (spec text, expected message after "bad.toml: ")
    (
        "[[grid]]\n[[grid]]\nreplan_every = [-3]\n",
        "grid[1].replan_every[0]: must be an integer >= 0, got -3",
    ),
    ("[[grid]]\nsolvers = ['qmdp']\n", "grid[0].solvers: unknown key (did you mean 'solver'?"),
    ("colour = 1\n[[grid]]\n", "colour: unknown key"),
    (
        "[[grid]]\ntrials = 'many'\n",
        "grid[0].trials: must be an integer in 1..10000000, got 'many'",
    ),
    ("[[grid]]\ntrials = 2.5\n", "grid[0].trials: must be an integer in 1..10000000, got 2.5"),
    ("[[grid]]\ntrials = true\n", "grid[0].trials: must be an integer in 1..10000000, got True"),
    ("[[grid]]\ntrials = 0\n", "grid[0].trials: must be an integer in 1..10000000, got 0"),
    ("[[grid]]\ndiscount = 1.0\n", "grid[0].discount: must be a number in [0, 1), got 1"),
    (
        "[[grid]]\nobservation_accuracy = [1.0, 0]\n",
        "grid[0].observation_accuracy[1]: must be a number in (0, 1], got 0",
    ),
    ("[[grid]]\nseed = -1\n", "grid[0].seed: must be an integer in 0..9223372036854775807"),
    ("seed = -1\n[[grid]]\n", "seed: must be an integer in 0..9223372036854775807, got -1"),
    (
        "[[grid]]\nsolver = ['qmdp', 'pomcp']\n",
        "grid[0].solver[1]: unknown solver 'pomcp' (choose from qmdp, sarsop)",
    ),
    (
        "[[grid]]\nreward = 'bonus'\n",
        "grid[0].reward: unknown reward 'bonus' (choose from svr, isvr, msvr, rmax",
    ),
    ("[[grid]]\nscenario = 'galaxy'\n", "grid[0].scenario: unknown scenario 'galaxy'"),
    ("[[grid]]\nscenario = 'nowhere.toml'\n", "grid[0].scenario: file not found:"),
    ("[[grid]]\nreward = []\n", "grid[0].reward: must not be an empty list"),
    ("[[grid]]\nreplan_every = [1, 1]\n", "grid[0].replan_every[1]: duplicate value 1"),
    ("[[grid]]\nreward = {a = 1}\n", "grid[0].reward: must be a value or a list of values"),
    ("[[grid]\n", "invalid TOML:"),
    ("name = 'x'\n", "grid: missing: add at least one [[grid]] table"),
    ("grid = []\n", "grid: must be a non-empty list of [[grid]] tables"),
    ("grid = [1]\n", "grid[0]: must be a table ([[grid]]), got 1"),
    ("[[grid]]\nname = 'a'\n[[grid]]\nname = 'a'\n", "grid[1].name: duplicate grid name 'a'"),
    (
        "[[grid]]\nreward = ['svr', 'isvr']\ninfo_weight = 2\n",
        "grid[0].info_weight: svr has no information term; use isvr",
    ),
    (
        "[[grid]]\nscenario = 'real'\nvalue_period = 10\n",
        "grid[0].value_period: scenario 'real' has fixed value functions",
    ),
    ("[[grid]]\nusers = 'stochastic'\nsupport = 10\n", "grid[0].support: must be <= 9"),
    ("[[grid]]\nwarm_start = 1\n", "grid[0].warm_start: must be true or false, got 1"),
    ("[[grid]]\nname = ''\n", "grid[0].name: must be a non-empty string, got ''"),
]


@pytest.mark.parametrize(("text", "message"), INVALID)
def test_every_kind_of_invalid_spec_names_the_field(text, message):
    with pytest.raises(SpecError) as info:
        parse_spec(text, "bad.toml")
    err = info.value
    assert isinstance(err, ParseError)
    assert str(err).startswith(f"bad.toml: {message}")
    assert "\n" not in str(err)


def test_missing_file(tmp_path):
    with pytest.raises(ValidationError, match=r"spec: file not found: .*nope\.toml"):
        load_spec(tmp_path / "nope.toml")
