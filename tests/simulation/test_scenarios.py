import numpy as np
import pytest

from apomdp.errors import ParseError, ValidationError
from apomdp.simulation.scenarios import builtin, full, real, reduced, scenario_from_mapping


def test_builtin_scenarios_match_the_paper():
    r = reduced()
    assert r.space.variables == ("satisfaction", "volume")
    assert r.n_states == 9 and r.n_actions == 3 and r.random_values
    f = full()
    assert f.n_states == 243 and f.n_actions == 8
    assert f.space.variables == ("satisfaction", "volume", "distance", "health", "time_of_day")
    assert f.actions.names[0] == "ask_question" and f.actions.names[-1] == "do_nothing"
    re = real()
    assert re.n_states == 27 and re.n_actions == 5 and not re.random_values
    np.testing.assert_array_equal(re.values[0].values, 10 * re.space.grid()[:, 0])
    with pytest.raises(ValidationError, match="unknown scenario"):
        builtin("huge")


VALID = {
    "name": "demo",
    "actions": ["joke", "wait"],
    "variables": {"mood": 3, "energy": 2},
    "values": [{"expression": "10*mood", "weight": 0.5}, {"table": [1, 2, 3, 4, 5, 6]}],
}


def test_valid_mapping():
    sc = scenario_from_mapping(VALID)
    assert sc.name == "demo" and sc.n_states == 6 and sc.actions.names == ("joke", "wait")
    assert sc.weights == (0.5, 1.0)
    np.testing.assert_array_equal(sc.values[0].values, [10, 10, 20, 20, 30, 30])
    single = scenario_from_mapping({**VALID, "values": "mood + energy"})
    np.testing.assert_array_equal(single.values[0].values, [2, 3, 3, 4, 4, 5])
    assert scenario_from_mapping({k: v for k, v in VALID.items() if k != "values"}).random_values


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"colour": 1}, "s.colour"),
        ({"variables": {}}, "s.variables"),
        ({"variables": {"mood": 0}}, "s.variables.mood"),
        ({"variables": {"mood": "3"}}, "s.variables.mood"),
        ({"actions": []}, "s.actions"),
        ({"actions": ["a", "a"]}, "s.actions"),
        ({"values": [{"expression": "10*happiness"}]}, "s.values[0].expression"),
        ({"values": [{"table": [1, 2]}]}, "s.values[0].values"),
        ({"values": [{"expression": "mood", "table": [1]}]}, "s.values[0]"),
        ({"values": [{"expression": "mood", "weight": -1}]}, "s.values[0].weight"),
        ({"values": [{"expression": "mood", "scale": 2}]}, "s.values[0].scale"),
        ({"values": [{"expression": "mood", "weight": 0}]}, "s.values"),
    ],
)
def test_invalid_mappings_name_the_field(patch, field):
    with pytest.raises(ParseError) as e:
        scenario_from_mapping({**VALID, **patch}, source="s")
    assert e.value.field == field, str(e.value)
