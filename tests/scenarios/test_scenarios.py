from pathlib import Path

import numpy as np
import pytest

from apomdp.errors import ParseError, ValidationError
from apomdp.scenarios import (
    builtin,
    full,
    load_scenario,
    real,
    reduced,
    scenario_from_mapping,
)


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


LABELLED = {
    "actions": ["approach", "retreat"],
    "variables": {"satisfaction": 3, "distance": ["near", "ok", "far"]},
    "values": '10*(distance == "ok") + satisfaction',
}


def test_labelled_levels_in_a_mapping():
    sc = scenario_from_mapping(LABELLED, "my.toml")
    assert sc.space.levels == (3, 3)
    assert sc.space.labels == (None, ("near", "ok", "far"))
    # flat order: (1, near), (1, ok), (1, far), (2, near), ...
    np.testing.assert_array_equal(sc.values[0].values, [1, 11, 1, 2, 12, 2, 3, 13, 3])
    assert sc.space.validate_state({"satisfaction": 2, "distance": "far"}) == (2, 3)
    assert sc.space.format_state((2, 3)) == "satisfaction=2, distance=far"


@pytest.mark.parametrize(
    ("variables", "message"),
    [
        (
            {"distance": ["near", "near", "far"]},
            "my.toml.variables.distance: duplicate label 'near'",
        ),
        ({"distance": []}, "my.toml.variables.distance: must list 1..1000 level labels, got 0"),
        (
            {"distance": ["near", 2]},
            "my.toml.variables.distance[1]: must be a level label (a string), got 2",
        ),
        ({"distance": ["1", "2"]}, "my.toml.variables.distance: '1' is not a valid level label"),
        (
            {"distance": "far"},
            "my.toml.variables.distance: must be an integer number of levels in 1..1000 or a "
            "list of level labels, got 'far'",
        ),
    ],
)
def test_bad_labels_name_the_variable(variables, message):
    with pytest.raises(ParseError) as e:
        scenario_from_mapping({**LABELLED, "variables": variables, "values": []}, "my.toml")
    assert str(e.value).startswith(message), str(e.value)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        (
            "10/(distance-2)",
            'my.toml.values[0].expression: "10/(distance-2)" divides by zero at satisfaction=1, '
            "distance=ok",
        ),
        (
            [{"expression": "1"}, {"expression": "distance == 'okay'"}],
            "my.toml.values[1].expression: unknown label 'okay' at 13 for distance (labels: "
            "near, ok, far)",
        ),
        (
            "satisfaction == 'high'",
            "my.toml.values[0].expression: label 'high' at 17 compared with satisfaction, which "
            "has no labels",
        ),
    ],
)
def test_value_expression_errors_name_the_key(values, message):
    with pytest.raises(ParseError) as e:
        scenario_from_mapping({**LABELLED, "values": values}, "my.toml")
    assert str(e.value).startswith(message), str(e.value)


def test_the_companion_example():
    path = Path(__file__).resolve().parents[2] / "examples" / "companion.toml"
    sc = load_scenario(str(path))
    assert sc.name == "companion" and sc.n_states == 27 and sc.n_actions == 5
    assert sc.space.labels == (None, ("quiet", "normal", "loud"), ("near", "ok", "far"))
    assert sc.parents == ((0, 1, 2), (1,), (2,))
    v = sc.values[0].values
    # V = 10*(distance == ok) + 3*satisfaction - |volume - 2|, flat index 9(s-1) + 3(v-1) + (d-1)
    assert v[0] == 2.0  # satisfaction=1, quiet, near: 0 + 3 - 1
    assert v[sc.space.index((1, "quiet", "ok"))] == 12.0  # 10 + 3 - 1
    assert v[22] == 19.0 and sc.space.state(22) == (3, 2, 2)  # normal, ok: 10 + 9 - 0
    assert v[sc.space.index((2, "loud", "far"))] == 5.0  # 0 + 6 - 1
    assert v.max() == 19.0 and v.min() == 2.0
