"""Property-based test of the scenario reader: any mapping is a scenario or a typed error.

:func:`scenario_from_mapping` on generated mappings (the keys of the format with values of
every TOML type, valid and invalid, plus unknown keys) either builds a :class:`Scenario` or
raises a one-line :class:`ParseError` / :class:`ValidationError`; never another exception,
never slow. Derandomized, with a deadline per example.
"""

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from apomdp.errors import ValidationError
from apomdp.scenarios import MAX_SCENARIO_STATES, Scenario, scenario_from_mapping

PROPERTY = settings(
    max_examples=300,
    derandomize=True,
    deadline=2000,
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)

VARIABLES = ["mood", "energy", "volume", "x"]
#: Scalars of every TOML type, with the awkward ones (huge, non-finite, empty, reserved).
SCALARS = st.one_of(
    st.integers(-3, 1002),
    st.sampled_from([2**63 - 1, -(2**63), 10**30, 0]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(VARIABLES),
)
ANY = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=10,
)
EXPRESSION = st.lists(
    st.sampled_from(
        [*VARIABLES, "+", "-", "*", "/", "(", ")", "2", "10", "0.5", "1e308", "**", " ", "x1"]
    ),
    max_size=8,
).map("".join)


@st.composite
def valid_mappings(draw: st.DrawFn) -> dict:
    """A valid scenario mapping: variables, actions, maybe values and parents."""
    names = draw(st.lists(st.sampled_from(VARIABLES), min_size=1, max_size=4, unique=True))
    levels = {v: draw(st.integers(1, 6)) for v in names}
    n_states = math.prod(levels.values())
    data: dict = {
        "variables": levels,
        "actions": draw(
            st.lists(
                st.sampled_from(["a", "b", "ask", "joke"]), min_size=1, max_size=4, unique=True
            )
        ),
    }
    if draw(st.booleans()):
        data["name"] = draw(st.text(min_size=1, max_size=8))
    items = []
    for _ in range(draw(st.integers(0, 2))):
        if draw(st.booleans()):
            terms = [f"{draw(st.integers(0, 20))}*{v}" for v in names]
            item: dict = {"expression": " + ".join(terms)}
        else:
            item = {
                "table": draw(st.lists(st.floats(-1e6, 1e6), min_size=n_states, max_size=n_states))
            }
        if draw(st.booleans()):
            item["weight"] = draw(st.floats(0.1, 5))
        items.append(item)
    if items:
        data["values"] = items
    if draw(st.booleans()):
        data["parents"] = {names[0]: draw(st.lists(st.sampled_from(names), max_size=3))}
    return data


#: Paths into a mapping that a corruption may replace.
FIELDS = [
    ("name",),
    ("description",),
    ("variables",),
    ("actions",),
    ("values",),
    ("parents",),
    ("junk",),
    ("variables", "mood"),
    ("variables", "x"),
    ("values", 0),
    ("values", 0, "table"),
    ("values", 0, "expression"),
    ("values", 0, "weight"),
    ("values", 0, "junk"),
    ("parents", "mood"),
    ("actions", 0),
]


@st.composite
def mappings(draw: st.DrawFn) -> dict:
    """A valid mapping with up to three fields replaced by arbitrary values."""
    data = draw(valid_mappings())
    for _ in range(draw(st.integers(0, 3))):
        path = draw(st.sampled_from(FIELDS))
        value = draw(st.one_of(ANY, EXPRESSION, st.integers(-5, 2000)))
        target = data
        try:
            for key in path[:-1]:
                target = target[key]
            target[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue
    return data


@PROPERTY
@given(mappings())
def test_any_mapping_is_a_scenario_or_a_one_line_error(data: dict) -> None:
    try:
        sc = scenario_from_mapping(data, "fuzz.toml")
    except ValidationError as e:  # ParseError included
        assert "\n" not in str(e) and len(str(e)) < 2000, str(e)
        return
    assert isinstance(sc, Scenario)
    assert 1 <= sc.n_states <= MAX_SCENARIO_STATES and sc.n_actions >= 1
    for v in sc.values:
        assert v.values.shape == (sc.n_states,)
        assert all(math.isfinite(x) for x in v.values)
