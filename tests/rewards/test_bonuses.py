"""Count and information bonuses (core/bonuses) and the V-unit conversions they use."""

import math

import numpy as np
import pytest
from scipy.special import digamma

from apomdp.errors import ValidationError
from apomdp.exploration.schemes import (
    reward_units,
    v_units,
)
from apomdp.exploration.strategies import (
    CountBonusFamily,
    InformationGainFamily,
)
from apomdp.learning.counts import TransitionCounts
from apomdp.problem.transitions import DenseTransitions
from apomdp.rewards.bonuses import BEBBonus, MBIEBonus
from apomdp.rewards.state_value import SVR
from tests.learned import PRIOR, V, hand_svr, small_counts


def test_reward_units_convert_v_units_by_one_minus_gamma():
    assert reward_units(20.0, 0.95) == pytest.approx(1.0)
    assert reward_units(10.0, 0.9) == pytest.approx(1.0)
    assert v_units(1.0, 0.95) == pytest.approx(20.0)
    assert v_units(reward_units(7.5, 0.8), 0.8) == pytest.approx(7.5)


def test_hand_svr_matches_the_learned_model():
    c = small_counts()
    np.testing.assert_allclose(c.visits(), [[4, 0], [0, 1], [0, 0]])
    # (0, 0): P = (1e-3 + [0, 3, 1]) / 4.003 -> E[V] = (1e-3*7 + 3*2 + 4) / 4.003
    assert hand_svr()[0, 0] == pytest.approx((0.007 + 10.0) / 4.003 - 1.0)
    np.testing.assert_allclose(SVR(V).matrix(c), hand_svr(), rtol=1e-12)


def test_mbie_eb_bonus_is_beta_over_sqrt_n_with_beta_in_v_units():
    c = small_counts()
    fam = CountBonusFamily(MBIEBonus(), beta_v=10.0, discount=0.9)
    assert fam.name == "mbie-eb"
    assert fam.beta == pytest.approx(1.0)  # 10 V points * (1 - 0.9)
    assert fam.params() == {"beta_v": 10.0, "beta": fam.beta}
    r = fam.build(V[None, :], np.ones(1)).matrix(c)
    # n = 4 -> 1/2; n = 1 -> 1; n = 0 counts as a single visit -> 1.
    bonus = np.array([[0.5, 1.0], [1.0, 1.0], [1.0, 1.0]])
    np.testing.assert_allclose(r, hand_svr() + fam.beta * bonus, rtol=1e-12)
    # beta_v = 40 at gamma = 0.95 is 2 reward units: (0, 0) gets 2 / sqrt(4) = 1.
    fam2 = CountBonusFamily(MBIEBonus(), beta_v=40.0, discount=0.95)
    r2 = fam2.build(V[None, :], np.ones(1)).matrix(c)
    assert r2[0, 0] - hand_svr()[0, 0] == pytest.approx(1.0)


def test_beb_bonus_is_beta_over_one_plus_n():
    c = small_counts()
    fam = CountBonusFamily(BEBBonus(), beta_v=20.0, discount=0.95)
    assert fam.beta == pytest.approx(1.0)
    r = fam.build(V[None, :], np.ones(1)).matrix(c)
    bonus = np.array([[1 / 5, 1.0], [1.0, 1 / 2], [1.0, 1.0]])
    np.testing.assert_allclose(r, hand_svr() + bonus, rtol=1e-9)
    # The bonus alone, on a batch of two learners.
    b = TransitionCounts(3, 2, batch=2)
    b.record([0, 0, 2], [1, 1, 0], [2, 2, 2], trial=[0, 0, 1])
    np.testing.assert_allclose(
        BEBBonus().values(b)[:, [0, 2], [1, 0]], [[1 / 3, 1.0], [1.0, 1 / 2]]
    )


def test_count_bonus_on_a_known_reward_and_zero_beta_is_the_base():
    c = small_counts()
    rew = np.arange(6.0).reshape(3, 2)
    r = CountBonusFamily(MBIEBonus(), 20.0, 0.95).build_fixed(rew).matrix(c)
    np.testing.assert_allclose(r, rew + np.array([[0.5, 1.0], [1.0, 1.0], [1.0, 1.0]]))
    r0 = CountBonusFamily(BEBBonus(), 0.0).build(V[None, :], np.ones(1)).matrix(c)
    np.testing.assert_allclose(r0, hand_svr(), rtol=1e-12)
    with pytest.raises(ValidationError, match="bonus: must be a count bonus"):
        CountBonusFamily("ucb")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="beta_v"):
        CountBonusFamily(BEBBonus(), beta_v=-1.0)
    with pytest.raises(ValidationError, match="needs a learned model"):
        BEBBonus().values(DenseTransitions(np.full((2, 3, 3), 1 / 3)))


def dirichlet_gain_bits(alpha):
    """``H(E theta) - E[H(theta)]`` for ``Dir(alpha)``, written out independently (bits)."""
    a = np.asarray(alpha, dtype=float)
    a0 = a.sum()
    p = a / a0
    h_pred = -(p * np.log(p)).sum()
    e_h = digamma(a0 + 1) - (p * digamma(a + 1)).sum()
    return (h_pred - e_h) / math.log(2)


def test_isvr_ig_bonus_is_weight_per_bit_times_the_dirichlet_gain():
    c = small_counts()
    fam = InformationGainFamily(info_weight_v=20.0, discount=0.95)
    assert fam.name == "isvr-ig" and fam.weight_per_bit == pytest.approx(1.0)
    assert fam.params() == {"info_weight_v": 20.0, "weight_per_bit": fam.weight_per_bit}
    r = fam.build(V[None, :], np.ones(1)).matrix(c)
    n = c.counts()  # (A, S, S)
    gain = np.array([[dirichlet_gain_bits(PRIOR + n[a, s]) for a in range(2)] for s in range(3)])
    # An unvisited row with a tiny prior: one sample nearly reveals theta, gain ~ log2(3).
    assert gain[2, 0] == pytest.approx(math.log2(3), abs=0.02)
    np.testing.assert_allclose(r, hand_svr() + gain, rtol=1e-9, atol=1e-12)
    r3 = InformationGainFamily(60.0, 0.95).build(V[None, :], np.ones(1)).matrix(c)
    np.testing.assert_allclose(r3 - hand_svr(), 3 * gain, rtol=1e-9, atol=1e-12)
