"""The step's reply written by hand is byte for byte ``json.dumps`` of its payload."""

from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from apomdp.http.payloads import step_json, step_payload
from apomdp.service.views import Explanation, StepResult

names = st.lists(st.text(min_size=1, max_size=12), min_size=1, max_size=6, unique=True)
numbers = st.floats(allow_nan=True, allow_infinity=True)


@st.composite
def results(draw: st.DrawFn) -> StepResult:
    actions = tuple(draw(names))
    n = len(actions)
    index = st.integers(0, n - 1)
    top = tuple(draw(st.lists(st.tuples(index, numbers), max_size=3)))
    why = None
    if draw(st.booleans()):
        why = Explanation(top, draw(index), draw(st.booleans()), draw(numbers), draw(numbers),
                          actions)  # fmt: skip
    a = draw(index)
    return StepResult(a, actions[a], draw(st.integers(1, 10**9)), draw(st.integers(1, 10**6)),
                      draw(numbers), draw(numbers), draw(st.booleans()), why)  # fmt: skip


@given(results())
def test_the_hand_written_reply_is_json_dumps_of_the_payload(r: StepResult) -> None:
    payload = step_payload(r)
    try:
        want = json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()
    except ValueError:  # a number that is not finite: refused, as json.dumps refuses it
        with pytest.raises(ValueError):
            step_json(r)
        return
    got = step_json(r)
    assert got == want
    assert json.loads(got) == payload
