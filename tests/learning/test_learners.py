"""The Learning recipe (core/learners)."""

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.learning.counts import TransitionCounts
from apomdp.learning.factored import FactoredCounts
from apomdp.learning.forgetting import DecayingCounts, WindowedCounts
from apomdp.learning.learners import Learning
from apomdp.problem.spaces import StateSpace


def entropy_bits(p):
    p = np.asarray(p, dtype=float)
    return -(p * np.log2(p)).sum(-1)


# ---------------------------------------------------------------------------- Learning
def test_learning_builds_the_right_learner():
    space = StateSpace(("x", "y"), (2, 3))
    assert type(Learning().build(6, 2)) is TransitionCounts
    assert Learning().is_default and Learning().describe() == {}
    d = Learning(forgetting=0.9, forgetting_mode="global").build(6, 2, batch=2)
    assert isinstance(d, DecayingCounts) and d.decay == 0.9 and d.mode == "global"
    wdw = Learning(window=5).build(6, 2)
    assert isinstance(wdw, WindowedCounts) and wdw.window == 5
    f = Learning(factored=True, parents=((0, 1), (1,))).build(6, 2, space=space)
    assert isinstance(f, FactoredCounts) and f.parents == ((0, 1), (1,))
    assert Learning(factored=True, parents=((0, 1), (1,))).describe() == {
        "factored": True,
        "parents": [[0, 1], [1]],
    }
    assert Learning(forgetting=0.5).describe() == {"forgetting": 0.5, "forgetting_mode": "pair"}
    assert Learning(window=4).describe() == {"window": 4} and not Learning(window=4).is_default
    with pytest.raises(ValidationError, match="needs the state space"):
        Learning(factored=True).build(6, 2)
    with pytest.raises(ValidationError, match="space"):
        Learning(factored=True).build(7, 2, space=space)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"forgetting": 0.0}, "forgetting"),
        ({"forgetting": 1.5}, "forgetting"),
        ({"forgetting_mode": "row"}, "forgetting_mode"),
        ({"window": 0}, "window"),
        ({"window": True}, "window"),
        ({"window": 3, "forgetting": 0.9}, "window"),
        ({"parents": ((0,),)}, "parents"),
        ({"prior": 0.0}, "prior"),
    ],
)
def test_learning_rejects_bad_options(kwargs, field):
    with pytest.raises(ValidationError) as e:
        Learning(**kwargs)
    assert e.value.field == field


def test_decaying_and_windowed_counts_validate():
    with pytest.raises(ValidationError, match="forgetting"):
        DecayingCounts(3, 2, 0.0)
    with pytest.raises(ValidationError, match="forgetting_mode"):
        DecayingCounts(3, 2, 0.5, "row")
    with pytest.raises(ValidationError, match="window"):
        WindowedCounts(3, 2, 0)
