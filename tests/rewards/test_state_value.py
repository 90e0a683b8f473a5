import math

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.learning.counts import TransitionCounts
from apomdp.problem.spaces import StateSpace
from apomdp.problem.transitions import DenseTransitions
from apomdp.problem.values import ValueFunction
from apomdp.rewards.state_value import ISVR, MSVR, SVR, FixedReward, StateValueFamily

# The original plotter's illustration: 2x2 states, V = {(1,1):10, (1,2):5, (2,1):2, (2,2):20}.
SPACE = StateSpace(("s1", "s2"), (2, 2))
V = ValueFunction.from_mapping(SPACE, {(1, 1): 10, (1, 2): 5, (2, 1): 2, (2, 2): 20})


def test_svr_isvr_on_uniform_rows():
    counts = TransitionCounts(4, 2)
    r = SVR(V).matrix(counts)
    # E[V] under a uniform row is 37/4 = 9.25; R(s, a) = 9.25 - V(s) for every action.
    np.testing.assert_allclose(r, np.repeat([[-0.75], [4.25], [7.25], [-10.75]], 2, axis=1))
    ri = ISVR(V).matrix(counts)
    np.testing.assert_allclose(ri, r + 2.0)  # log2(4) = 2 bits


def test_svr_isvr_after_the_plotter_sample():
    # The plotter starts each cell at 1 and adds one sample (1,1) -a1-> (2,2): P = [.2,.2,.2,.4].
    counts = TransitionCounts(4, 2, prior=1.0)
    counts.record(SPACE.index((1, 1)), 0, SPACE.index((2, 2)))
    r = SVR(V).matrix(counts)
    assert r[0, 0] == pytest.approx(57 / 5 - 10)  # E[V] = (10 + 5 + 2 + 2*20)/5 = 11.4
    assert r[0, 1] == pytest.approx(-0.75)
    h = 3 * 0.2 * math.log2(5) + 0.4 * math.log2(2.5)
    assert h == pytest.approx(1.9219280949)
    assert ISVR(V).matrix(counts)[0, 0] == pytest.approx(1.4 + h)
    assert ISVR(V, info_weight=20.0).matrix(counts)[0, 0] == pytest.approx(1.4 + 20 * h)


def test_msvr_is_weighted_sum_of_svrs_plus_entropy():
    counts = TransitionCounts(4, 2, prior=1.0)
    counts.record(0, 0, 3)
    counts.record(2, 1, 1)
    v2 = ValueFunction.from_array(SPACE, [1.0, 0.0, 4.0, 3.0])
    w = np.array([0.25, 0.75])
    got = MSVR([V, v2], w).matrix(counts)
    want = 0.25 * SVR(V).matrix(counts) + 0.75 * SVR(v2).matrix(counts) + counts.entropy()
    np.testing.assert_allclose(got, want, atol=1e-12)
    # Hand check of one cell: row (s=2, a=1) is [1, 2, 1, 1]/5.
    p = np.array([1, 2, 1, 1]) / 5
    hand = 0.25 * (p @ V.values - 2) + 0.75 * (p @ v2.values - 4) - (p * np.log2(p)).sum()
    assert got[2, 1] == pytest.approx(hand)


def test_rewards_on_dense_model_and_batches():
    t = np.zeros((1, 2, 2))
    t[0] = [[0.0, 1.0], [0.5, 0.5]]
    op = DenseTransitions(t)
    r = ISVR([0.0, 10.0]).matrix(op)
    np.testing.assert_allclose(r, [[10.0], [-5.0 + 1.0]])
    batch = StateValueFamily("isvr", 1, 1.0).build([[[0.0, 10.0]], [[10.0, 0.0]]], [[1.0], [1.0]])
    rb = batch.matrix(DenseTransitions(np.stack([t, t])))
    np.testing.assert_allclose(rb[0], r)
    np.testing.assert_allclose(rb[1], [[-10.0], [5.0 + 1.0]])


def test_fixed_reward_and_validation():
    counts = TransitionCounts(2, 3)
    fixed = FixedReward(np.arange(6.0).reshape(2, 3))
    np.testing.assert_array_equal(fixed.matrix(counts), np.arange(6.0).reshape(2, 3))
    with pytest.raises(ValidationError):
        FixedReward(np.ones((3, 3))).matrix(counts)
    with pytest.raises(ValidationError, match="states"):
        SVR([1.0, 2.0, 3.0]).matrix(counts)
    with pytest.raises(ValidationError, match="info_weight"):
        ISVR([1.0, 2.0], info_weight=-1)
