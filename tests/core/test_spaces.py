import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from apomdp.core.spaces import ActionSpace, StateSpace
from apomdp.errors import ValidationError


def test_row_major_order_and_paper_levels():
    space = StateSpace(("satisfaction", "volume"), (3, 3))
    assert space.n_states == 9
    assert space.index((1, 1)) == 0
    assert space.index((1, 2)) == 1
    assert space.index((2, 1)) == 3
    assert space.index((3, 3)) == 8
    assert space.state(5) == (2, 3)
    assert list(space)[:4] == [(1, 1), (1, 2), (1, 3), (2, 1)]
    np.testing.assert_array_equal(space.grid()[3], [2, 1])


@st.composite
def space_and_state(draw):
    levels = draw(st.lists(st.integers(1, 5), min_size=1, max_size=5))
    names = tuple(f"v{i}" for i in range(len(levels)))
    state = tuple(draw(st.integers(1, n)) for n in levels)
    return StateSpace(names, tuple(levels)), state


@given(space_and_state())
def test_tuple_index_round_trip(arg):
    space, state = arg
    i = space.index(state)
    assert 0 <= i < space.n_states
    assert space.state(i) == state
    assert int(space.indices(np.array([state]))[0]) == i
    assert tuple(space.levels_of(np.array([i]))[0]) == state


@given(st.lists(st.integers(1, 4), min_size=1, max_size=4))
def test_every_index_round_trips_and_order_is_lexicographic(levels):
    space = StateSpace(tuple(f"x{i}" for i in range(len(levels))), tuple(levels))
    states = [space.state(i) for i in range(space.n_states)]
    assert states == sorted(states)
    assert [space.index(s) for s in states] == list(range(space.n_states))


@pytest.mark.parametrize(
    ("state", "field"),
    [
        ((1,), "state"),
        ((0, 1), "state.a"),
        ((1, 4), "state.b"),
        ((1.5, 1), "state.a"),
        ("ab", "state"),
    ],
)
def test_invalid_states_name_the_field(state, field):
    space = StateSpace(("a", "b"), (2, 3))
    with pytest.raises(ValidationError) as e:
        space.index(state)
    assert e.value.field == field


def test_invalid_spaces():
    with pytest.raises(ValidationError, match="duplicate"):
        StateSpace(("a", "a"), (2, 2))
    with pytest.raises(ValidationError, match=r"levels\.b"):
        StateSpace(("a", "b"), (2, 0))
    with pytest.raises(ValidationError, match="not a valid name"):
        StateSpace(("1a",), (2,))
    with pytest.raises(ValidationError):
        StateSpace(("a",), (2, 3))


def test_action_space():
    acts = ActionSpace(("ask_question", "do_nothing"))
    assert acts.n_actions == 2
    assert acts.index("do_nothing") == 1
    assert acts.name(0) == "ask_question"
    with pytest.raises(ValidationError, match="unknown action"):
        acts.index("dance")
    assert ActionSpace.of_size(3).names == ("a0", "a1", "a2")
