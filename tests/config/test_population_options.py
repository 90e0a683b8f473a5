"""``--users population`` and its knobs, on the command line and in specs; other users unchanged."""

from __future__ import annotations

import json

import pytest

from apomdp.cli.main import build_parser, main
from apomdp.cli.options import condition_from_args
from apomdp.config import registry
from apomdp.config.fields import BY_NAME
from apomdp.config.spec import SpecError, parse_spec
from apomdp.simulation.population import PopulationUsers


def test_registry_builds_a_population_with_the_tables_defaults():
    d = {k: BY_NAME[k].default for k in ("types", "type_noise", "support", "concentration")}
    assert d == {"types": 4, "type_noise": 0.1, "support": None, "concentration": 1.0}
    assert registry.users("population") == PopulationUsers(4, 0.1, None, 1.0, 0)
    assert "population" in registry.USERS
    assert registry.users(
        "population", 3, 0.5, types=2, type_noise=0.3, population_seed=7
    ) == PopulationUsers(2, 0.3, 3, 0.5, 7)


def test_the_command_line_builds_a_population_seeded_by_the_condition_seed(capsys):
    argv = ["simulate", "--users", "population", "--types", "3", "--type-noise", "0.2"]
    args = build_parser().parse_args([*argv, "--seed", "9", "--support", "2"])
    assert condition_from_args(args).users == PopulationUsers(3, 0.2, 2, 1.0, 9)
    assert main([*argv, "--trials", "4", "--iterations", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["users"] == "population(types=3, type_noise=0.2)" and out["trials"] == 4


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--types", "3"], "--types: only applies to population users"),
        (["--type-noise", "0.2"], "--type-noise: only applies to population users"),
        (["--users", "noisy", "--types", "2"], "--types: only applies to population users"),
        (
            ["--users", "population", "--types", "0"],
            "--types: must be an integer in 1..1000000, got 0",
        ),
        (
            ["--users", "population", "--type-noise", "2"],
            "--type-noise: must be a number in [0, 1], got 2",
        ),
        (
            ["--users", "population", "--support", "99"],
            "--support: must be <= 9 (the states of 'reduced')",
        ),
    ],
)
def test_population_knobs_are_refused_where_they_do_not_apply(argv, needle, capsys):
    try:
        code = main(["simulate", *argv])
    except SystemExit as e:  # a value the flag's own parser refuses
        code = e.code
    assert code == 2
    assert needle in capsys.readouterr().err


def test_a_spec_grid_of_populations_uses_its_seed():
    spec = parse_spec(
        "seed = 5\ntrials = 2\niterations = 3\n[[grid]]\nusers = 'population'\n"
        "types = [1, 6]\ntype_noise = 0.0\n"
    )
    assert [e.condition.users for e in spec.entries] == [
        PopulationUsers(1, 0.0, None, 1.0, 5),
        PopulationUsers(6, 0.0, None, 1.0, 5),
    ]
    with pytest.raises(SpecError, match=r"grid\[0\]\.types: only applies to population users"):
        parse_spec("[[grid]]\nusers = 'deterministic'\ntypes = 2\n")


# Recorded with the code before population users existed (``apomdp simulate --json --trials 8
# --iterations 30 --seed 3 --users ...``): cumulative_reward and final_entropy, mean and sd.
BEFORE = {
    ("deterministic",): (
        [54.29597578156942, 131.93751078028615],
        [0.808409333015926, 0.15972494449746402],
    ),
    ("stochastic", "--support", "3"): (
        [159.6507818677839, 79.77661064229756],
        [0.8082444724324733, 0.204247227339917],
    ),
    ("noisy",): (
        [42.016949430505846, 79.11803491686972],
        [0.7422993911656063, 0.16567659523591],
    ),
    ("drifting",): (
        [145.96158913356828, 168.15310307953396],
        [0.7351236182692327, 0.15893088934028918],
    ),
    ("abrupt", "--change-at", "10"): (
        [-18.545745919641973, 118.90517664605223],
        [0.9972545531873164, 0.42281406978015346],
    ),
}


@pytest.mark.parametrize("users", list(BEFORE))
def test_every_other_user_model_gives_bit_identical_results(users, capsys):
    argv = ["simulate", "--json", "--trials", "8", "--iterations", "30", "--seed", "3"]
    assert main([*argv, "--users", *users]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["cumulative_reward"], out["final_entropy"]) == BEFORE[users]
