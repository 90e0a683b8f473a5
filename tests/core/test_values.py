import numpy as np
import pytest

from apomdp.core.spaces import StateSpace
from apomdp.core.values import ValueFunction, normalized_weights, parse_linear_form
from apomdp.errors import ParseError, ValidationError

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
        ("10*happiness", "unknown variable 'happiness'"),
        ("satisfaction*volume", "product of two variables"),
        ("10 satisfaction", r"expected '\+' or '-'"),
        ("10*", "ends"),
        ("", "empty"),
        ("__import__('os').system('true')", "unexpected"),
        ("satisfaction ** 2", "unexpected"),
        ("3 +", "ends with an operator"),
    ],
)
def test_parse_errors_are_clear(expr, message):
    with pytest.raises(ParseError, match=message):
        ValueFunction.from_expression(SPACE, expr)


def test_from_mapping_and_array():
    space = StateSpace(("a", "b"), (2, 2))
    v = ValueFunction.from_mapping(space, {(1, 1): 10, (1, 2): 5, (2, 1): 2, (2, 2): 20})
    np.testing.assert_array_equal(v.values, [10, 5, 2, 20])
    with pytest.raises(ValidationError, match=r"no value for state \(2, 2\)"):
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
