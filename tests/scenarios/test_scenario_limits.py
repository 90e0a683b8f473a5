"""Scenario files on hostile input: huge integers, deep nesting, unreasonable sizes."""

import time
import tracemalloc

import pytest

from apomdp.errors import ParseError, ValidationError
from apomdp.formats.toml_file import MAX_TOML_BYTES, MAX_TOML_NESTING
from apomdp.scenarios import (
    BUILTIN,
    MAX_SCENARIO_ACTIONS,
    MAX_SCENARIO_STATES,
    load_scenario,
    scenario_from_mapping,
)

GOOD = 'actions = ["a", "b"]\n[variables]\nmood = 3\n'


def refused(tmp_path, text: str) -> ValidationError:
    """The error of loading ``text`` as a scenario file: fast, small, one short line."""
    path = tmp_path / "s.toml"
    path.write_text(text)
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(ValidationError) as info:
            load_scenario(str(path))
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert time.perf_counter() - t0 < 5.0 and peak < 64 * 2**20
    message = str(info.value)
    assert "\n" not in message and len(message) < 300, message
    return info.value


def test_the_limits_admit_every_builtin():
    for make in BUILTIN.values():
        sc = make()
        assert sc.n_states <= MAX_SCENARIO_STATES and sc.n_actions <= MAX_SCENARIO_ACTIONS


def test_a_million_states_is_refused_with_the_limit(tmp_path):
    e = refused(tmp_path, 'actions = ["a"]\n[variables]\nx = 1000\ny = 1000\n')
    assert isinstance(e, ParseError)
    assert str(e) == (
        "s.toml.variables: the levels multiply to more than 16,384 states (at 'y'); a scenario "
        "file may have at most 16,384"
    )


def test_too_many_actions(tmp_path):
    names = ", ".join(f'"a{i}"' for i in range(MAX_SCENARIO_ACTIONS + 1))
    e = refused(tmp_path, f"actions = [{names}]\n[variables]\nx = 2\n")
    assert str(e) == "s.toml.actions: 1,001 actions; a scenario file may have at most 1,000"


def test_a_dense_model_is_refused_where_it_is_needed_not_when_reading(tmp_path, capsys):
    from apomdp.cli.main import main

    path = tmp_path / "wide.toml"
    actions = ", ".join(f'"a{i}"' for i in range(8))
    path.write_text(f"actions = [{actions}]\n[variables]\nx = 100\ny = 60\n")
    assert load_scenario(str(path)).n_states == 6000  # QMDP needs S x A arrays only
    assert main(["simulate", "--scenario", str(path), "--trials", "2", "--iterations", "2"]) == 0
    capsys.readouterr()
    # SARSOP on a noisy sensor needs the dense 8 x 6000 x 6000 model: refused by the budget
    argv = ["simulate", "--scenario", str(path), "--solver", "sarsop", "--trials", "2",
            "--iterations", "2", "--observation-accuracy", "0.9", "--max-memory", "2G"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--scenario: 'custom' (6000 states x 8 actions): one trial needs about" in err


def test_the_state_limit_itself_is_allowed():
    data = {"actions": ["a"], "variables": {"x": 128, "y": 128}}
    assert scenario_from_mapping(data, "s.toml").n_states == MAX_SCENARIO_STATES
    data["variables"] = {"x": 128, "y": 128, "z": 2}
    with pytest.raises(ParseError, match="more than 16,384 states"):
        scenario_from_mapping(data, "s.toml")


@pytest.mark.parametrize(
    "text",
    [
        "x = 1" + "0" * 5000 + "\n",
        "[variables]\nmood = 1" + "0" * 5000 + "\n",
        'actions = ["a"]\n[values]\ntable = [1' + "0" * 4400 + "]\n",
    ],
    ids=["top level", "levels", "value table"],
)
def test_integers_over_4300_digits_are_invalid_toml_naming_the_line(tmp_path, text):
    e = refused(tmp_path, text)
    line = text.count("\n", 0, text.index("0000")) + 1
    assert str(e).startswith(f"{tmp_path}/s.toml: invalid TOML: an integer of more than 4300 ")
    assert str(e).endswith(f"(at line {line})")


def test_integers_outside_64_bits_are_invalid_toml(tmp_path):
    e = refused(tmp_path, GOOD.replace("mood = 3", "mood = 0x" + "f" * 3000))
    assert str(e).endswith(
        "invalid TOML: variables.mood: integers must be in -2^63..2^63-1 (TOML's range)"
    )


@pytest.mark.parametrize("opening", ["[", "{a = "], ids=["arrays", "inline tables"])
def test_deep_nesting_is_invalid_toml_naming_the_line(tmp_path, opening):
    n = 100_000
    closing = "]" if opening == "[" else "}"
    text = GOOD + f"[parents]\nmood = {opening * n}{'1' if opening != '[' else ''}{closing * n}\n"
    e = refused(tmp_path, text)
    assert str(e) == (
        f"{tmp_path}/s.toml: invalid TOML: arrays or inline tables nested more than "
        f"{MAX_TOML_NESTING} deep (at line 5)"
    )


def test_brackets_in_strings_and_comments_do_not_nest(tmp_path):
    deep = "[" * (MAX_TOML_NESTING + 1)
    name = "[" * 64  # the longest name
    text = f'name = "{name}"\n# {deep}\ndescription = """\n{deep}\n"""\n' + GOOD
    path = tmp_path / "s.toml"
    path.write_text(text)
    sc = load_scenario(str(path))
    assert sc.name == name and sc.description.strip() == deep and sc.n_states == 3


def test_a_file_over_the_size_limit_is_refused(tmp_path):
    path = tmp_path / "big.toml"
    with open(path, "w") as f:
        f.write(GOOD)
        f.write(("# padding " * 100 + "\n") * (MAX_TOML_BYTES // 1000))
    with pytest.raises(ValidationError, match=r"^scenario: .*big.toml is larger than 16 MiB$"):
        load_scenario(str(path))


def test_keys_with_line_breaks_are_shown_escaped():
    # found by the property test: {'variables': {'\n': 0}} gave a two-line message
    with pytest.raises(ParseError) as info:
        scenario_from_mapping({"variables": {"\n": 0}, "actions": ["a"]}, "s.toml")
    assert str(info.value) == (
        "s.toml.variables.\\n: must be an integer number of levels in 1..1000 or a list of "
        "level labels, got 0"
    )
    with pytest.raises(ParseError) as info:
        scenario_from_mapping({"variables": {"x": 2}, "actions": ["a"], "e\x00\x85": 1}, "s")
    assert "\n" not in str(info.value) and len(str(info.value).splitlines()) == 1
    assert str(info.value).startswith("s.e\\x00\\x85: unknown key")
