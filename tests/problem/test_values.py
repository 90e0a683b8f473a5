import numpy as np
import pytest

from apomdp.errors import ParseError, ValidationError
from apomdp.problem.expressions import MAX_EXPRESSION_LENGTH
from apomdp.problem.spaces import StateSpace
from apomdp.problem.values import (
    MAX_VALUE_FUNCTIONS,
    ValueFunction,
    ValueTables,
    normalized_weights,
    parse_linear_form,
)

SPACE = StateSpace(("satisfaction", "volume", "health"), (3, 3, 3))


def test_linear_form_values():
    v = ValueFunction.from_expression(SPACE, "10*satisfaction + 5*health")
    assert v.values[SPACE.index((1, 1, 1))] == 15
    assert v.values[SPACE.index((3, 2, 1))] == 35
    assert v.values[SPACE.index((2, 3, 3))] == 35
    assert v.label == "10*satisfaction + 5*health"


@pytest.mark.parametrize(
    ("expr", "const", "coefs"),
    [
        ("satisfaction", 0.0, {"satisfaction": 1.0}),
        ("satisfaction*10 - 3 + volume", -3.0, {"satisfaction": 10.0, "volume": 1.0}),
        ("-2.5*health+1e1", 10.0, {"health": -2.5}),
        ("volume + volume - 0.5 * volume", 0.0, {"volume": 1.5}),
        ("2 * 3 * satisfaction", 0.0, {"satisfaction": 6.0}),
        ("- -satisfaction", 0.0, {"satisfaction": 1.0}),
    ],
)
def test_parse_linear_form(expr, const, coefs):
    c, k = parse_linear_form(expr, SPACE.variables)
    assert c == pytest.approx(const)
    assert k == pytest.approx(coefs)


@pytest.mark.parametrize(
    ("expr", "message"),
    [
        ("10*happiness", "unknown variable 'happiness' at 4"),
        ("10 satisfaction", "expected an operator before 'satisfaction' at 4"),
        ("10*", "ends after '\\*' at 3"),
        ("", "empty"),
        ("__import__('os').system('true')", "unknown function '__import__' at 1"),
        ("3 +", "ends after '\\+' at 3"),
    ],
)
def test_parse_errors_are_clear(expr, message):
    with pytest.raises(ParseError, match=message):
        ValueFunction.from_expression(SPACE, expr)


@pytest.mark.parametrize(
    ("expr", "message"),
    [
        ("satisfaction*volume", "product of two variables"),
        ("satisfaction ** 2", "unexpected"),
        ("10 satisfaction", r"expected '\+' or '-'"),
    ],
)
def test_parse_linear_form_still_refuses_non_linear_forms(expr, message):
    with pytest.raises(ParseError, match=message):
        parse_linear_form(expr, SPACE.variables)


def test_non_linear_expressions_are_values_now():
    v = ValueFunction.from_expression(SPACE, "satisfaction*volume + health**2")
    assert v.values[SPACE.index((2, 3, 1))] == 7.0
    assert v.values[SPACE.index((3, 3, 3))] == 18.0


# Values the linear-form evaluation gave before the expression language (pinned; the general
# evaluator would round these two differently in the last bit).
PINNED = [
    (
        "- 0.7 - 0.3*health + 0.2 - 0.3",
        [0, 1, 2, 3, 6],
        [-1.0999999999999999, -1.4, -1.6999999999999997, -1.0999999999999999, -1.0999999999999999],
    ),
    (
        "0.1 + 1.1 + 0.3*volume - 0.7*volume",
        [0, 3, 6],
        [0.8000000000000003, 0.40000000000000024, 2.220446049250313e-16],
    ),
    (
        "0.1*satisfaction + 0.2*satisfaction + 0.3",
        [0, 13, 26],
        [0.6000000000000001, 0.9000000000000001, 1.2000000000000002],
    ),
    (
        "0.7*volume - 0.1 + 0.2*health - 0.3*satisfaction",
        [0, 13, 26],
        [0.5, 1.0999999999999996, 1.6999999999999997],
    ),
    ("10*satisfaction + 5*health", [0, 13, 26], [15.0, 30.0, 45.0]),
    ("-2.5*health+1e1", [0, 13, 26], [7.5, 5.0, 2.5]),
]


@pytest.mark.parametrize(("expr", "states", "values"), PINNED)
def test_linear_forms_keep_their_values_bit_for_bit(expr, states, values):
    v = ValueFunction.from_expression(SPACE, expr).values
    assert [float(v[i]) for i in states] == values  # == on floats: bit-identical


def test_linear_forms_are_computed_as_before():
    """Constant first, then each variable's summed coefficient times its level."""
    rng = np.random.default_rng(5)
    coefs = ["0.1", "0.2", "0.3", "0.7", "1.1", "3", "2.5e-1", "0.15"]
    names = [*SPACE.variables, ""]
    grid = SPACE.grid().astype(np.float64)
    for _ in range(200):
        terms = []
        for _ in range(int(rng.integers(1, 6))):
            c, name = str(rng.choice(coefs)), str(rng.choice(names))
            terms.append(f"{rng.choice(['+', '-'])} {c}*{name}" if name else f"- {c}")
        expr = " ".join(terms)
        const, k = parse_linear_form(expr, SPACE.variables)
        expected = np.full(SPACE.n_states, const)
        for name, c in k.items():
            expected += c * grid[:, SPACE.variable_index(name)]
        got = ValueFunction.from_expression(SPACE, expr).values
        assert got.tobytes() == expected.tobytes(), expr


def test_overflowing_linear_form_names_the_state():
    with pytest.raises(ValidationError) as e:
        ValueFunction.from_expression(SPACE, "1e308*satisfaction + 1e308*volume")
    assert str(e.value) == (
        'values: "1e308*satisfaction + 1e308*volume" overflows (is not a finite number) at '
        "satisfaction=1, volume=1, health=1"
    )


def test_from_mapping_and_array():
    space = StateSpace(("a", "b"), (2, 2))
    v = ValueFunction.from_mapping(space, {(1, 1): 10, (1, 2): 5, (2, 1): 2, (2, 2): 20})
    np.testing.assert_array_equal(v.values, [10, 5, 2, 20])
    with pytest.raises(ValidationError, match=r"no value for state a=2, b=2 and no default"):
        ValueFunction.from_mapping(space, {(1, 1): 1, (1, 2): 1, (2, 1): 1})
    v2 = ValueFunction.from_mapping(space, {(2, 2): 3}, default=0)
    np.testing.assert_array_equal(v2.values, [0, 0, 0, 3])
    np.testing.assert_array_equal(
        ValueFunction.from_array(space, [[1, 2], [3, 4]]).values, [1, 2, 3, 4]
    )
    with pytest.raises(ValidationError, match="4 entries"):
        ValueFunction.from_array(space, [1, 2, 3])
    with pytest.raises(ValidationError, match="finite"):
        ValueFunction.from_array(space, [1, 2, 3, np.nan])
    assert not v.values.flags.writeable


def test_normalized_weights():
    np.testing.assert_allclose(normalized_weights([1, 3]), [0.25, 0.75])
    with pytest.raises(ValidationError):
        normalized_weights([0, 0])
    with pytest.raises(ValidationError):
        normalized_weights([-1, 2])


@pytest.mark.parametrize(
    "text",
    ["١٠*satisfaction", "10*satisfaction + ٣", "１０*satisfaction", "10*satisfaction ⁵", "²"],
)
def test_numbers_in_expressions_are_ascii_digits_only(text):
    space = StateSpace.from_mapping({"satisfaction": 3})
    with pytest.raises(ParseError, match=r"^values: unexpected character"):
        ValueFunction.from_expression(space, text)


def test_the_linear_form_obeys_the_expression_length_limit():
    space = StateSpace.from_mapping({"satisfaction": 3})
    at_limit = "+".join(["1"] * (MAX_EXPRESSION_LENGTH // 2 - 1)) + "+00"
    assert len(at_limit) == MAX_EXPRESSION_LENGTH
    assert ValueFunction.from_expression(space, at_limit).values.tolist() == [4999.0] * 3
    with pytest.raises(ParseError, match=r"^values: expression is 10,002 characters long"):
        parse_linear_form(at_limit + "+1", space.variables)
    with pytest.raises(ParseError, match=r"^values: expression is 10,002 characters long"):
        ValueFunction.from_expression(space, at_limit + "+1")


def test_at_most_64_value_functions():
    ValueTables(((1.0, 2.0),) * MAX_VALUE_FUNCTIONS, (1.0,) * MAX_VALUE_FUNCTIONS)
    with pytest.raises(ValidationError, match=r"^values.functions: at most 64 value functions"):
        ValueTables(((1.0, 2.0),) * 65, (1.0,) * 65)
