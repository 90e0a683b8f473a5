import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from apomdp.errors import ValidationError
from apomdp.problem.spaces import ActionSpace, StateSpace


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


PAPER = StateSpace(("satisfaction", "volume", "distance"), (3, 3, 3))
KNOWN = "(variables: satisfaction, volume, distance)"


def test_a_state_by_name_is_the_same_state_in_any_order():
    by_name = {"distance": 3, "satisfaction": 2, "volume": 1}
    assert PAPER.validate_state(by_name, "observation") == (2, 1, 3)
    # (2, 1, 3) is index (2-1)*9 + (1-1)*3 + (3-1) = 11, by name as by position
    assert PAPER.index(by_name) == PAPER.index((2, 1, 3)) == 11
    assert PAPER.validate_state({"satisfaction": np.int64(3), "volume": 3, "distance": 1}) == (
        3,
        3,
        1,
    )


@pytest.mark.parametrize(
    ("state", "message"),
    [
        (
            {"satisfaction": 2, "distance": 1},
            f"observation.volume: required variable missing {KNOWN}",
        ),
        (
            {"satisfaction": 2, "volume": 1, "distance": 1, "colour": 2},
            f"observation.colour: unknown variable {KNOWN}",
        ),
        # the unknown name first: usually the misspelling of the missing one
        (
            {"satisfaction": 2, "volum": 1, "distance": 1},
            f"observation.volum: unknown variable {KNOWN}",
        ),
        (
            {"satisfaction": 2, "volume": 7, "distance": 1},
            "observation.volume: must be in 1..3, got 7",
        ),
        (
            {"satisfaction": 0, "volume": 1, "distance": 1},
            "observation.satisfaction: must be in 1..3, got 0",
        ),
        (
            {"satisfaction": 2, "volume": True, "distance": 1},
            "observation.volume: must be an integer, got True",
        ),
        (
            {"satisfaction": 2, "volume": 1.0, "distance": 1},
            "observation.volume: must be an integer, got 1.0",
        ),
        ({}, f"observation.satisfaction: required variable missing {KNOWN}"),
        # a key that is no variable name is shown quoted, not as a field
        ({"satisfaction": 2, "a b": 1}, f"observation: unknown variable 'a b' {KNOWN}"),
        ({"satisfaction": 2, 3: 1}, f"observation: unknown variable 3 {KNOWN}"),
        ({"x" * 100: 1}, f"observation: unknown variable '{'x' * 36}... {KNOWN}"),
    ],
)
def test_a_bad_state_by_name_names_the_variable(state, message):
    with pytest.raises(ValidationError) as e:
        PAPER.validate_state(state, "observation")
    assert str(e.value) == message


@pytest.mark.parametrize(
    ("state", "message"),
    [
        ((1, 2), "observation: expected 3 levels (satisfaction, volume, distance), got 2"),
        ((1, 2, 4), "observation.distance: must be in 1..3, got 4"),
        ((1, "2", 2), "observation.volume: must be an integer, got '2'"),
        ("122", "observation: must be a list of 3 integers"),
        (7, "observation: must be a list of 3 integers"),
    ],
)
def test_the_messages_for_sequences_are_unchanged(state, message):
    with pytest.raises(ValidationError) as e:
        PAPER.validate_state(state, "observation")
    assert str(e.value) == message


# ------------------------------------------------------------------ level labels
def _labelled() -> StateSpace:
    return StateSpace.from_mapping({"satisfaction": 3, "distance": ["near", "ok", "far"]})


def test_labels_name_levels_in_order_and_leave_the_indexing_alone():
    space = _labelled()
    plain = StateSpace.from_mapping({"satisfaction": 3, "distance": 3})
    assert space.levels == (3, 3) and space.labels == (None, ("near", "ok", "far"))
    assert space.labelled and not plain.labelled and plain.labels == (None, None)
    assert [space.index(s) for s in space] == [plain.index(s) for s in plain] == list(range(9))
    assert space.level_label(1, 1) == "near" and space.level_label(0, 3) == "3"
    assert space.format_state((2, 3)) == "satisfaction=2, distance=far"
    assert space != plain  # the labels are part of the space


def test_a_label_is_accepted_wherever_a_level_is():
    space = _labelled()
    assert space.validate_state([2, "ok"]) == (2, 2)
    assert space.validate_state([2, 2]) == (2, 2)
    assert space.validate_state({"distance": "far", "satisfaction": 1}) == (1, 3)
    assert space.index({"distance": "near", "satisfaction": 3}) == 6
    assert space.level_of(1, "far") == 3 and space.level_of(1, 2) == 2


@pytest.mark.parametrize(
    ("state", "message"),
    [
        (
            [2, "close"],
            "observation.distance: unknown label 'close' (levels: near, ok, far, or 1..3)",
        ),
        ([2, 4], "observation.distance: must be in 1..3, got 4"),
        (
            [2, 1.5],
            "observation.distance: must be an integer in 1..3 or one of near, ok, far, got 1.5",
        ),
        (["ok", 1], "observation.satisfaction: must be an integer, got 'ok'"),
        ({"satisfaction": 1, "distance": "Near"}, "observation.distance: unknown label 'Near'"),
    ],
)
def test_unknown_labels_are_refused_naming_the_variable(state, message):
    with pytest.raises(ValidationError) as e:
        _labelled().validate_state(state, "observation")
    assert str(e.value).startswith(message)


@pytest.mark.parametrize(
    ("labels", "message"),
    [
        (["near", "near", "far"], "variables.distance: duplicate label 'near'"),
        (["near", "far"], None),  # two labels: two levels (from_mapping counts them)
        (["1", "2", "3"], "variables.distance: '1' is not a valid level label"),
        (["near", " ok", "far"], "variables.distance: ' ok' is not a valid level label"),
        (["near", 'o"k', "far"], "variables.distance: 'o\"k' is not a valid level label"),
        (["near", "", "far"], "variables.distance: '' is not a valid level label"),
    ],
)
def test_bad_labels_are_refused(labels, message):
    if message is None:
        assert StateSpace.from_mapping({"distance": labels}).levels == (2,)
        return
    with pytest.raises(ValidationError) as e:
        StateSpace.from_mapping({"distance": labels})
    assert str(e.value).startswith(message)


def test_label_lists_must_match_the_levels():
    with pytest.raises(ValidationError, match=r"^variables\.d: 2 labels given for 3 levels$"):
        StateSpace(("d",), (3,), (("a", "b"),))
    with pytest.raises(ValidationError, match=r"^labels: 1 label lists given for 2 variables$"):
        StateSpace(("d", "e"), (2, 2), (("a", "b"),))
    assert StateSpace(("d", "e"), (2, 2), (None, ("x y", "z"))).level_label(1, 1) == "x y"
