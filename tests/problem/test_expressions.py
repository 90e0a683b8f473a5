import time

import numpy as np
import pytest

from apomdp.errors import ParseError, ValidationError
from apomdp.problem.expressions import MAX_NESTING, evaluate_expression, parse_expression
from apomdp.problem.spaces import StateSpace
from apomdp.problem.values import ValueFunction

# 27 states; flat index = 9*(satisfaction-1) + 3*(volume-1) + (distance-1)
SPACE = StateSpace.from_mapping({"satisfaction": 3, "volume": 3, "distance": ["near", "ok", "far"]})


def at(expr, **levels):
    """The expression's value at one state (labels or levels)."""
    return float(evaluate_expression(expr, SPACE)[SPACE.index(levels)])


def test_the_companion_value_by_hand():
    expr = '10*(distance == "ok") + 3*satisfaction - abs(volume - 2)'
    v = evaluate_expression(expr, SPACE)
    assert v.shape == (27,)
    assert v[0] == 2.0  # (1, 1, near): 0 + 3 - 1
    assert v[1] == 12.0  # (1, 1, ok): 10 + 3 - 1
    assert v[22] == 19.0  # (3, 2, ok): 10 + 9 - 0
    assert v[17] == 5.0  # (2, 3, far): 0 + 6 - 1
    assert at(expr, satisfaction=2, volume=2, distance="near") == 6.0
    assert v.max() == 19.0 and int(np.argmax(v)) == 22


@pytest.mark.parametrize(
    ("expr", "value"),
    [
        ("-2**2", -4.0),
        ("2**3**2", 512.0),
        ("2**-1", 0.5),
        ("(-2)**2", 4.0),
        ("7/2", 3.5),
        ("2+3*4", 14.0),
        ("(2+3)*4", 20.0),
        ("10 - 4 - 3", 3.0),
        ("64/4/2", 8.0),
        ("+-+3", -3.0),
        ("1.5e1 + .5", 15.5),
        ("abs(-3) + min(4, 2, 3) + max(-1, -5)", 4.0),
        ("3 < 2", 0.0),
        ("2 <= 2", 1.0),
        ("1 < 2 < 3", 1.0),
        ("1 < 3 < 2", 0.0),  # not (1 < 3) < 2, which would be 1
        ("3 > 2 > 1 != 0", 1.0),
        ("2 and 0", 0.0),
        ("0 or -3", 1.0),
        ("not 0", 1.0),
        ("not 2", 0.0),
        ("not 1 - 1", 1.0),  # not (1 - 1)
        ("1 or 0 and 0", 1.0),  # and binds tighter: 1 or (0 and 0)
        ("(1 or 0) and 0", 0.0),
    ],
)
def test_constant_expressions_follow_python_precedence(expr, value):
    v = evaluate_expression(expr, SPACE)
    assert v.shape == (27,) and np.all(v == value)


def test_not_binds_looser_than_comparison():
    assert np.all(evaluate_expression("not 0 == 1", SPACE) == 1.0)  # not (0 == 1)


def test_variables_labels_and_chains_at_states():
    assert at("satisfaction", satisfaction=3, volume=1, distance=1) == 3.0
    assert at("distance", satisfaction=1, volume=1, distance="far") == 3.0
    assert at('distance == "ok"', satisfaction=1, volume=1, distance="ok") == 1.0
    assert at("distance == 'ok'", satisfaction=1, volume=1, distance="far") == 0.0
    assert at("distance != 'ok'", satisfaction=1, volume=1, distance="far") == 1.0
    # labels are ordered like their levels
    assert at('"near" < distance', satisfaction=1, volume=1, distance="near") == 0.0
    assert at('"near" < distance', satisfaction=1, volume=1, distance="ok") == 1.0
    assert at('distance >= "far"', satisfaction=1, volume=1, distance="far") == 1.0
    chain = evaluate_expression('"near" < distance <= 3', SPACE)
    assert chain[:3].tolist() == [0.0, 1.0, 1.0]
    both = evaluate_expression("satisfaction == 2 == volume", SPACE)  # (s == 2) and (2 == v)
    assert np.flatnonzero(both).tolist() == [12, 13, 14]  # (2, 2, *)
    mixed = evaluate_expression('satisfaction > 1 and volume < 3 or distance == "far"', SPACE)
    assert mixed[SPACE.index((2, 2, 1))] == 1.0  # and-part true
    assert mixed[SPACE.index((1, 1, 3))] == 1.0  # or-part true
    assert mixed[SPACE.index((1, 1, 2))] == 0.0
    assert mixed[SPACE.index((3, 3, 2))] == 0.0
    assert at("(distance) == 'ok'", satisfaction=1, volume=1, distance="ok") == 1.0
    minmax = "min(satisfaction, volume, 2) * max(volume, distance)"
    assert at(minmax, satisfaction=3, volume=1, distance="far") == 3.0
    assert at("(satisfaction - 2) and 1", satisfaction=2, volume=1, distance=1) == 0.0
    assert at("(satisfaction - 2) and 1", satisfaction=3, volume=1, distance=1) == 1.0


def test_whole_table_in_flat_order():
    v = evaluate_expression("100*satisfaction + 10*volume + distance", SPACE)
    expected = [100 * s + 10 * w + d for s in (1, 2, 3) for w in (1, 2, 3) for d in (1, 2, 3)]
    assert v.tolist() == expected


def test_evaluate_on_given_states():
    e = parse_expression("satisfaction * distance", SPACE)
    assert e.evaluate(np.array([[2, 1, 3], [3, 3, 1]])).tolist() == [6.0, 3.0]


@pytest.mark.parametrize(
    ("expr", "message"),
    [
        (
            "10/(distance-2)",
            'values: "10/(distance-2)" divides by zero at satisfaction=1, volume=1, distance=ok',
        ),
        (
            "1/(satisfaction - 3) + 1",
            'values: "1/(satisfaction - 3) + 1" divides by zero at satisfaction=3, volume=1, '
            "distance=near",
        ),
        (
            "10**(200*distance)",
            'values: "10**(200*distance)" overflows (is not a finite number) at satisfaction=1, '
            "volume=1, distance=ok",
        ),
        (
            "1e308 * volume",
            'values: "1e308 * volume" overflows (is not a finite number) at satisfaction=1, '
            "volume=2, distance=near",
        ),
        (
            "(volume - 2)**0.5",
            'values: "(volume - 2)**0.5" raises a negative number to a fractional power at '
            "satisfaction=1, volume=1, distance=near",
        ),
        (
            "(distance - 1)**-1",
            'values: "(distance - 1)**-1" divides by zero (0 to a negative power) at '
            "satisfaction=1, volume=1, distance=near",
        ),
    ],
)
def test_arithmetic_failures_name_the_first_state_with_labels(expr, message):
    with pytest.raises(ValidationError) as e:
        evaluate_expression(expr, SPACE)
    assert str(e.value) == message
    assert not isinstance(e.value, ParseError)


def test_no_short_circuit_a_guarded_division_still_fails():
    message = "divides by zero at satisfaction=1, volume=1, distance=ok"
    with pytest.raises(ValidationError, match=message):
        evaluate_expression("distance != 2 and 1/(distance - 2) > 0", SPACE)


@pytest.mark.parametrize(
    ("expr", "message"),
    [
        ("", "expression is empty"),
        ("   ", "expression is empty"),
        (
            "10*happiness",
            "unknown variable 'happiness' at 4 (known: satisfaction, volume, distance)",
        ),
        ("sqrt(volume)", "unknown function 'sqrt' at 1 (functions: abs, min, max)"),
        ("2*volume(1)", "volume at 3 is a variable, not a function (functions: abs, min, max; a"),
        ("\u0663 + 1", "unexpected character '\u0663' at 1"),
        ("__import__('os')", "unknown function '__import__' at 1 (functions: abs, min, max)"),
        ("volume.real", "unexpected character '.' at 7"),
        ("distance == 'okay'", "unknown label 'okay' at 13 for distance (labels: near, ok, far)"),
        (
            "satisfaction == 'high'",
            "label 'high' at 17 compared with satisfaction, which has no labels: compare it "
            "with a level 1..3",
        ),
        (
            "distance + 1 == 'ok'",
            "label 'ok' at 17 must be compared with a labelled variable itself (e.g. distance "
            "== \"ok\"), not with an expression ('==' at 14)",
        ),
        (
            "'ok' * 2",
            "label 'ok' at 1 is not a number: a label can only be compared with a labelled "
            'variable (e.g. distance == "ok")',
        ),
        ("abs('ok')", "label 'ok' at 5 is not a number"),
        ("'ok'", "label 'ok' at 1 is not a number"),
        ("'ok' == 'far'", "two labels compared at 6 ('ok' == 'far')"),
        ('distance == "ok', 'unterminated label "..." at 13'),
        ("10 satisfaction", "expected an operator before 'satisfaction' at 4"),
        ("(1 + 2) 3", "expected an operator before '3' at 9"),
        ("10*", "expression ends after '*' at 3"),
        ("3 +", "expression ends after '+' at 3"),
        ("1 and", "expression ends after 'and' at 3"),
        ("(1 + 2", "'(' at 1 is never closed"),
        ("1 + 2)", "unmatched ')' at 6"),
        ("max(1, 2", "'max(' at 1 is never closed"),
        ("max(1 2)", "expected ',' or ')' before '2' at 7"),
        ("abs(1, 2)", "abs at 1 takes one argument, got 2"),
        ("min()", "min at 1 needs at least one argument"),
        ("volume = 2", "unexpected character '=' at 8 (equality is '==')"),
        ("2 ** * 3", "unexpected '*' at 6"),
        ("and 1", "unexpected 'and' at 1"),
        ("1 == not 0", "unexpected 'not' at 6"),
    ],
)
def test_parse_errors_are_one_line_with_the_position(expr, message):
    with pytest.raises(ParseError) as e:
        parse_expression(expr, SPACE, "my.toml.values[0].expression")
    text = str(e.value)
    assert text.startswith("my.toml.values[0].expression: ")
    assert text.removeprefix("my.toml.values[0].expression: ").startswith(message), text
    assert "\n" not in text


def test_nesting_and_length_limits():
    ok = "(" * MAX_NESTING + "volume" + ")" * MAX_NESTING
    assert evaluate_expression(ok, SPACE)[3] == 2.0
    with pytest.raises(ParseError, match=f"nested too deeply at {MAX_NESTING + 1}"):
        parse_expression("(" * (MAX_NESTING + 1) + "1" + ")" * (MAX_NESTING + 1), SPACE)
    with pytest.raises(ParseError, match="nested too deeply"):
        parse_expression("-" * 1000 + "1", SPACE)
    with pytest.raises(ParseError, match="nested too deeply"):
        parse_expression("not " * 1000 + "1", SPACE)
    # a long flat sum is not nesting (evaluated iteratively)
    long = "+".join(["volume"] * 1400)
    assert len(long) < 10_000 and evaluate_expression(long, SPACE)[3] == 2800.0
    with pytest.raises(ParseError, match="expression is 10,001 characters long"):
        parse_expression("1" + " " * 10_000, SPACE)


def test_a_16k_state_space_is_evaluated_at_once():
    big = StateSpace.from_mapping(
        {"a": 16, "b": 16, "c": 8, "d": ["lo", "mid", "hi", "top", "x5", "x6", "x7", "x8"]}
    )
    assert big.n_states == 16_384
    expr = '10*(d == "mid") + 3*a - abs(b - 2) + max(c, 4)**2 / 8 - (a > b and not c == 1)'
    t0 = time.perf_counter()
    v = evaluate_expression(expr, big)
    assert time.perf_counter() - t0 < 2.0
    i = big.index((5, 1, 3, "mid"))  # 10 + 15 - 1 + 16/8 - 1
    assert v[i] == 25.0
    assert v[big.index((1, 16, 8, "top"))] == 0 + 3 - 14 + 8 - 0


def test_value_function_uses_the_language_and_keeps_the_label():
    f = ValueFunction.from_expression(SPACE, ' 10*(distance == "ok") - volume**2 ')
    assert f.label == '10*(distance == "ok") - volume**2'
    assert f.values[SPACE.index((1, 3, "ok"))] == 1.0 and f.values[0] == -1.0
    assert not f.values.flags.writeable
