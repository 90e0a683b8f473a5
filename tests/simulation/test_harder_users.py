"""Noisy, drifting and abruptly changing users."""

import math

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.learning.counts import TransitionCounts
from apomdp.simulation.users import (
    ChangingUser,
    ChangingUsers,
    DeterministicUser,
    DeterministicUsers,
    NoisyUsers,
    SparseUser,
    StochasticUsers,
)


def gens(seed, n):
    return [np.random.default_rng([seed, i]) for i in range(n)]


def row_entropy(t):
    with np.errstate(divide="ignore", invalid="ignore"):
        return -np.where(t > 0, t * np.log2(np.where(t > 0, t, 1)), 0).sum(-1)


# ----------------------------------------------------------------------------- noisy
def test_noisy_users_have_the_given_share_of_high_entropy_pairs():
    users = NoisyUsers(share=0.3, support=3).build(gens(1, 200), 9, 3, 5)
    assert isinstance(users, SparseUser) and users.n_users == 200
    t = users.transition_tensor()  # (B, A, S, S)
    np.testing.assert_allclose(t.sum(-1), 1.0)
    h = row_entropy(t)
    noisy = np.isclose(h, math.log2(3))
    deterministic = np.isclose(h, 0.0)
    assert np.all(noisy | deterministic)  # nothing in between
    # Noisy rows are uniform over 3 distinct states.
    assert np.all((t > 0).sum(-1)[noisy] == 3)
    np.testing.assert_allclose(t[noisy][t[noisy] > 0], 1 / 3)
    share = noisy.mean()
    se = math.sqrt(0.3 * 0.7 / noisy.size)
    assert abs(share - 0.3) < 4 * se
    # Deterministic pairs react like the paper's user drawn from the same seed.
    paper = DeterministicUsers().build(gens(1, 200), 9, 3, 5)
    assert isinstance(paper, DeterministicUser)
    dest = np.swapaxes(t.argmax(-1), 1, 2)  # (B, S, A)
    det = np.swapaxes(deterministic, 1, 2)
    np.testing.assert_array_equal(dest[det], paper.table[det])


def test_noisy_pairs_sample_uniformly_over_their_support():
    n = 6000
    users = NoisyUsers(share=1.0, support=4).build(gens(2, 1), 6, 2, n)
    t = users.transition_tensor()[0]
    assert np.all(np.isclose(row_entropy(t), 2.0))  # log2(4) bits everywhere
    s, a = np.array([3]), np.array([1])
    seen = np.bincount([int(users.step(s, a)[0]) for _ in range(n)], minlength=6) / n
    support = t[1, 3] > 0
    np.testing.assert_allclose(seen[support], 0.25, atol=4 * math.sqrt(0.25 * 0.75 / n))
    assert seen[~support].sum() == 0
    none = NoisyUsers(share=0.0).build(gens(3, 4), 9, 3, 1).transition_tensor()
    assert np.all(row_entropy(none) == 0)


def test_noisy_tv_entropy_stays_while_information_gain_vanishes():
    users = NoisyUsers(share=0.5, support=3).build(gens(4, 1), 9, 3, 3000)
    t = users.transition_tensor()[0]
    noisy = np.isclose(row_entropy(t), math.log2(3)).T  # (S, A)
    counts = TransitionCounts(9, 3)
    rng = np.random.default_rng(0)
    for _ in range(3000):
        s, a = np.array([rng.integers(9)]), np.array([rng.integers(3)])
        counts.record(s, a, users.step(s, a))
    h, ig = counts.entropy(), counts.information_gain()
    assert np.all(h[noisy] > 1.5) and np.all(h[~noisy] < 0.01)
    assert np.all(ig < 0.02)  # ~110 samples per pair: I ~ 1 / (n ln 2) bits


def test_noisy_users_validate():
    for kwargs in ({"share": 1.5}, {"share": -0.1}, {"support": 0}, {"support": True}):
        with pytest.raises(ValidationError):
            NoisyUsers(**kwargs)
    with pytest.raises(ValidationError, match="noise_support"):
        NoisyUsers(support=10).build(gens(0, 1), 9, 3, 1)
    assert NoisyUsers(0.25, 2).describe() == "noisy(share=0.25, support=2)"


# -------------------------------------------------------------------------- changing
def react(user, s, a, n):
    """``n`` reactions to the same (s, a) per user; the tables after each reaction."""
    out, tables = [], []
    for _ in range(n):
        out.append(user.step(s, a))
        tables.append(user.table.copy())
    return np.array(out), tables


def test_abrupt_users_become_a_new_random_user_after_change_at_reactions():
    b, s_n, a_n = 50, 9, 3
    users = ChangingUsers(change_at=5).build(gens(5, b), s_n, a_n, 10)
    assert isinstance(users, ChangingUser)
    paper = DeterministicUsers().build(gens(5, b), s_n, a_n, 10)
    first = users.table.copy()
    np.testing.assert_array_equal(first, paper.table)  # the same users as the paper's, at first
    s, a = np.arange(b) % s_n, np.arange(b) % a_n
    out, tables = react(users, s, a, 8)
    rows = np.arange(b)
    np.testing.assert_array_equal(out[:5], np.broadcast_to(first[rows, s, a], (5, b)))
    for k in range(4):
        np.testing.assert_array_equal(tables[k], first)  # unchanged through reaction 4
    second = tables[4]  # changed right after the 5th reaction
    np.testing.assert_array_equal(out[5:], np.broadcast_to(second[rows, s, a], (3, b)))
    for k in range(5, 8):
        np.testing.assert_array_equal(tables[k], second)
    np.testing.assert_array_equal(users.changes, s_n * a_n)  # every pair re-drawn once
    # A re-draw is uniform: about 1/9 of the pairs keep their old destination.
    same = (first == second).mean()
    assert abs(same - 1 / 9) < 4 * math.sqrt(1 / 9 * 8 / 9 / first.size)
    np.testing.assert_allclose(users.true_model().dense(), users.transition_tensor())
    # No change if change_at is not reached within the steps.
    late = ChangingUsers(change_at=10).build(gens(5, 2), s_n, a_n, 10)
    react(late, np.zeros(2, dtype=int), np.zeros(2, dtype=int), 10)
    assert late.changes.sum() == 0


def test_true_model_is_the_same_object_until_the_dynamics_change():
    users = ChangingUsers(change_at=2).build(gens(6, 3), 4, 2, 5)
    zeros = np.zeros(3, dtype=int)
    m0 = users.true_model()
    users.step(zeros, zeros)
    assert users.true_model() is m0
    users.step(zeros, zeros)  # the change happens after this reaction
    m1 = users.true_model()
    assert m1 is not m0 and users.true_model() is m1
    np.testing.assert_array_equal(m1.next_states[..., 0], users.table)


def test_drifting_users_redraw_each_pair_with_the_given_probability():
    b, s_n, a_n, steps, q = 20, 9, 3, 301, 0.05
    users = ChangingUsers(drift=q).build(gens(7, b), s_n, a_n, steps)
    np.testing.assert_array_equal(
        users.table, DeterministicUsers().build(gens(7, b), s_n, a_n, steps).table
    )
    step, user, state, action, dest = users._events
    assert step.min() >= 1 and step.max() <= steps - 1  # after reactions 1 .. n - 1
    trials = b * s_n * a_n * (steps - 1)
    rate = step.size / trials
    assert abs(rate - q) < 4 * math.sqrt(q * (1 - q) / trials)
    # Follow the reactions: after reaction t exactly the events of step t have applied.
    table = users.table.copy()
    zeros = np.zeros(b, dtype=int)
    for t in range(1, 40):
        users.step(zeros, zeros)
        sel = step == t
        table[user[sel], state[sel], action[sel]] = dest[sel]
        np.testing.assert_array_equal(users.table, table)
    none = ChangingUsers().build(gens(7, 2), s_n, a_n, steps)
    assert none._events[0].size == 0
    assert ChangingUsers(drift=0.01).describe() == "drifting(q=0.01)"
    assert ChangingUsers(change_at=50).describe() == "abrupt(t=50)"


def test_changing_users_validate():
    for kwargs in (
        {"drift": 1.5},
        {"drift": -0.1},
        {"change_at": 0},
        {"change_at": True},
        {"change_at": 2.5},
    ):
        with pytest.raises(ValidationError):
            ChangingUsers(**kwargs)


def test_stochastic_users_rows_are_distributions_over_their_support():
    users = StochasticUsers(support=2, concentration=0.5).build(gens(8, 3), 6, 2, 10)
    t = users.transition_tensor()
    np.testing.assert_allclose(t.sum(-1), 1.0)
    assert np.all((t > 0).sum(-1) == 2)
    np.testing.assert_allclose(users.true_model().dense(), t)
