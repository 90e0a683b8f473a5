"""Experiment specs on hostile input: huge integers, deep nesting, huge files and scenarios."""

import time

import pytest

from apomdp.config.spec import SpecError, load_spec, parse_spec
from apomdp.errors import ValidationError
from apomdp.formats.toml_file import MAX_TOML_BYTES, MAX_TOML_NESTING


def spec_error(text: str) -> str:
    t0 = time.perf_counter()
    with pytest.raises(SpecError) as info:
        parse_spec(text, "bad.toml")
    assert time.perf_counter() - t0 < 5.0
    message = str(info.value)
    assert "\n" not in message and len(message) < 1000, message
    return message


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ("[[grid]]\ntrials = 1" + "0" * 5000 + "\n", 2),
        ("seed = 7\n\n[[grid]]\nreplan_every = [1, 2" + "0" * 4400 + "]\n", 4),
    ],
)
def test_integers_over_4300_digits_are_invalid_toml_naming_the_line(text, line):
    assert spec_error(text) == (
        f"bad.toml: invalid TOML: an integer of more than 4300 digits (at line {line})"
    )


def test_integers_outside_64_bits_are_invalid_toml():
    assert spec_error("[[grid]]\ntrials = 0x" + "f" * 3000 + "\n") == (
        "bad.toml: invalid TOML: grid[0].trials: integers must be in -2^63..2^63-1 (TOML's range)"
    )


@pytest.mark.parametrize(
    "value", ["[" * 100_000 + "]" * 100_000, "{a = " * 100_000 + "1" + "}" * 100_000]
)
def test_deep_nesting_is_invalid_toml_naming_the_line(value):
    assert spec_error(f"[[grid]]\nname = {value}\n") == (
        f"bad.toml: invalid TOML: arrays or inline tables nested more than {MAX_TOML_NESTING} "
        "deep (at line 2)"
    )


def test_nesting_up_to_the_limit_reaches_the_spec_checks():
    value = "[" * MAX_TOML_NESTING + "]" * MAX_TOML_NESTING
    assert spec_error(f"[[grid]]\nname = {value}\n").startswith("bad.toml: grid[0].name: ")


def test_a_spec_file_over_the_size_limit_is_refused(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text("[[grid]]\n" + ("# padding " * 100 + "\n") * (MAX_TOML_BYTES // 1000))
    with pytest.raises(ValidationError, match=r"^spec: .*big.toml is larger than 16 MiB$"):
        load_spec(path)


def test_a_scenario_over_the_size_limits_names_the_grid_field(tmp_path):
    (tmp_path / "huge.toml").write_text('actions = ["a"]\n[variables]\nx = 1000\ny = 1000\n')
    (tmp_path / "spec.toml").write_text("[[grid]]\nscenario = 'huge.toml'\n")
    with pytest.raises(SpecError) as info:
        load_spec(tmp_path / "spec.toml")
    assert str(info.value).startswith(
        "spec.toml: grid[0].scenario: huge.toml.variables: the levels multiply to more than "
        "16,384 states"
    )


@pytest.mark.parametrize(
    ("text", "start"),
    [
        ('"a\\nb" = 1\n[[grid]]\n', "bad.toml: a\\nb: unknown key"),
        ('[[grid]]\n"a\\u2028b" = 1\n', "bad.toml: grid[0].a\\u2028b: unknown key"),
        (
            '[[grid]]\n[grid.params]\nrmax = {"m\\rq" = 2}\n',
            "bad.toml: grid[0].params.rmax.m\\rq: ",
        ),
    ],
)
def test_keys_with_line_breaks_are_shown_escaped(text, start):
    # found by the property test of the scenario reader: TOML's quoted keys may hold any
    # character, and the field path used to carry them into the message raw
    assert spec_error(text).startswith(start)
