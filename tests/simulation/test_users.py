import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.simulation.users import DeterministicUser, DeterministicUsers, StochasticUsers


def gens(seed, n):
    return [np.random.default_rng([seed, i]) for i in range(n)]


def test_deterministic_users_are_seeded_and_uniform():
    u1 = DeterministicUsers().build(gens(1, 3), 9, 3, 10)
    u2 = DeterministicUsers().build(gens(1, 3), 9, 3, 10)
    assert isinstance(u1, DeterministicUser)
    assert np.array_equal(u1.table, u2.table)
    s, a = np.array([0, 4, 8]), np.array([2, 1, 0])
    np.testing.assert_array_equal(u1.step(s, a), u1.table[np.arange(3), s, a])
    t = u1.transition_tensor()
    np.testing.assert_allclose(t.sum(-1), 1)
    big = DeterministicUsers().build(gens(2, 200), 9, 3, 1)
    freq = np.bincount(big.table.ravel(), minlength=9) / big.table.size
    np.testing.assert_allclose(freq, 1 / 9, atol=0.01)
    with pytest.raises(ValidationError):
        DeterministicUser(np.full((1, 2, 2), 5))


def test_stochastic_users_sample_their_distributions():
    users = StochasticUsers(support=3).build(gens(3, 1), 5, 2, 20_000)
    p = users.transition_tensor()[0]  # (A, S, S')
    assert ((p > 0).sum(-1) == 3).all()
    counts = np.zeros(5)
    for _ in range(20_000):
        counts[int(users.step(np.array([2]), np.array([1]))[0])] += 1
    np.testing.assert_allclose(counts / counts.sum(), p[1, 2], atol=0.015)
    with pytest.raises(ValidationError, match="pre-drawn"):
        users.step(np.array([0]), np.array([0]))
    with pytest.raises(ValidationError, match="support"):
        StochasticUsers(support=9).build(gens(0, 1), 5, 2, 1)
