"""A scenario's ``effects``: which variables each action may change."""

import numpy as np
import pytest

from apomdp.errors import ParseError, ValidationError
from apomdp.problem.spaces import ActionSpace, StateSpace
from apomdp.scenarios import (
    BUILTIN,
    FULL_EFFECTS,
    Scenario,
    full,
    load_scenario,
    scenario_from_mapping,
)

BASE = {
    "name": "demo",
    "actions": ["joke", "wait", "approach"],
    "variables": {"mood": 3, "energy": 2, "distance": ["near", "far"]},
}


def test_the_full_scenario_declares_its_actions_effects():
    f = full()
    # satisfaction 0, volume 1, distance 2, health 3, time_of_day 4.
    assert f.effects == ((0,), (0, 2), (0, 2), (0, 1), (0, 1), (0, 3), (0, 3), ())
    assert FULL_EFFECTS["do_nothing"] == () and f.actions.names[7] == "do_nothing"
    # No action changes the time of day, and every action keeps to one or two variables.
    assert all(4 not in e and len(e) <= 2 for e in f.effects)
    # Parents stay undeclared (a factored learner's results on `full` are unchanged).
    assert f.parents is None


def test_the_other_builtins_declare_no_effects():
    for name in BUILTIN:
        if name != "full":
            assert BUILTIN[name]().effects is None, name


def test_effects_are_sorted_deduplicated_and_checked():
    space, actions = StateSpace(("a", "b", "c"), (2, 2, 2)), ActionSpace(("x", "y"))
    sc = Scenario("s", space, actions, effects=([2, 0, 2], ()))
    assert sc.effects == ((0, 2), ())
    for bad, needle in [
        (((0,),), "need one entry per action (2), got 1"),
        (((0,), (3,)), "action 1: variable indices must be in 0..2, got 3"),
        (((0,), (-1,)), "action 1: variable indices must be in 0..2, got -1"),
        (((True,), ()), "action 0: variable indices must be in 0..2, got True"),
        ((0, 1), "must be one list of variable indices per action"),
    ]:
        with pytest.raises(ValidationError) as e:
            Scenario("s", space, actions, effects=bad)
        assert e.value.field == "effects" and e.value.message == needle


def test_a_mapping_declares_effects_by_name_and_left_out_actions_change_everything():
    sc = scenario_from_mapping({**BASE, "effects": {"joke": ["mood"], "wait": []}})
    assert sc.effects == ((0,), (), (0, 1, 2))
    both = scenario_from_mapping(
        {**BASE, "effects": {"approach": ["distance", "mood", "distance"]}}
    )
    assert both.effects == ((0, 1, 2), (0, 1, 2), (0, 2))
    assert scenario_from_mapping(BASE).effects is None
    assert scenario_from_mapping({**BASE, "effects": {}}).effects == ((0, 1, 2),) * 3


@pytest.mark.parametrize(
    ("effects", "message"),
    [
        (
            {"jokes": ["mood"]},
            "s.effects.jokes: unknown action 'jokes' (did you mean 'joke'? actions: joke, "
            "wait, approach)",
        ),
        ({"dance": []}, "s.effects.dance: unknown action 'dance' (actions: joke, wait, approach)"),
        (
            {"joke": ["moood"]},
            "s.effects.joke: unknown variable 'moood' (did you mean 'mood'? variables: mood, "
            "energy, distance)",
        ),
        ({"joke": "mood"}, "s.effects.joke: must be a list of variable names, got 'mood'"),
        ({"joke": [1]}, "s.effects.joke: must be a list of variable names, got [1]"),
        (["joke"], "s.effects: must be a table of action = [variables it may change]"),
    ],
)
def test_bad_effects_name_the_key_on_one_line(effects, message):
    with pytest.raises(ParseError) as e:
        scenario_from_mapping({**BASE, "effects": effects}, source="s")
    assert str(e.value) == message and "\n" not in str(e.value)


def test_effects_from_a_toml_file(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(
        'actions = ["joke", "wait", "approach"]\n'
        "[variables]\nmood = 3\nenergy = 2\ndistance = ['near', 'far']\n"
        "[effects]\njoke = ['mood']\nwait = []\n"
        "[parents]\nmood = ['mood', 'distance']\n"
    )
    sc = load_scenario(str(path))
    assert sc.effects == ((0,), (), (0, 1, 2)) and sc.parents == ((0, 2), (1,), (2,))
    path.write_text('actions = ["joke"]\n[variables]\nmood = 3\n[effects]\njoke = ["mod"]\n')
    with pytest.raises(ParseError, match=r"robot\.toml\.effects\.joke: unknown variable 'mod'"):
        load_scenario(str(path))


def test_the_full_scenario_is_otherwise_the_papers():
    f = full()
    assert f.n_states == 243 and f.n_actions == 8 and f.random_values
    np.testing.assert_array_equal(f.space.levels, (3,) * 5)


def test_the_command_line_gives_a_population_the_scenarios_structure(capsys):
    import json

    from apomdp.cli.main import build_parser, main
    from apomdp.cli.options import condition_from_args
    from apomdp.config import registry
    from apomdp.simulation.population import PopulationStructure, PopulationUsers

    st = PopulationStructure.of(full())
    assert st == PopulationStructure((3,) * 5, full().effects)
    argv = ["simulate", "--scenario", "full", "--users", "population", "--seed", "4"]
    assert condition_from_args(build_parser().parse_args(argv)).users == PopulationUsers(
        4, 0.1, None, 1.0, 4, st
    )
    # Scenarios without effects (and every other kind of users) are unchanged.
    reduced = build_parser().parse_args(["simulate", "--users", "population"])
    assert condition_from_args(reduced).users == PopulationUsers(4, 0.1, None, 1.0, 0)
    assert registry.users("population", structure=st).structure is st
    assert registry.users("deterministic", structure=st) == registry.users("deterministic")
    assert main([*argv, "--trials", "2", "--iterations", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["users"] == "population(types=4, type_noise=0.1, structured)"
