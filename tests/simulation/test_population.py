"""Populations of simulated users: shared types, each user a noisy copy of one."""

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.simulation.population import (
    DeterministicPopulationUser,
    PopulationUsers,
    StochasticPopulationUser,
)
from apomdp.simulation.users import DeterministicUser


def gens(seed, n):
    return [np.random.default_rng([seed, i]) for i in range(n)]


def population_rng(seed):
    """The documented population stream, spelled out independently."""
    seq = np.random.SeedSequence(seed, spawn_key=(0x706F70, 0x747970))
    return np.random.Generator(np.random.PCG64(seq))


S, A = 9, 3


def test_types_are_drawn_from_the_documented_population_stream():
    rng = population_rng(7)
    expected = np.stack([rng.integers(0, S, size=(S, A)) for _ in range(5)])
    np.testing.assert_array_equal(PopulationUsers(5, population_seed=7).type_tables(S, A), expected)
    other = PopulationUsers(5, population_seed=8).type_tables(S, A)
    assert not np.array_equal(other, expected)


def test_a_user_is_its_own_generators_type_and_pairs_spelled_out():
    """One user by hand: type, then the permutation's first round(0.1*27)=3 pairs, then shifts."""
    model = PopulationUsers(types=4, type_noise=0.1, population_seed=3)
    user = model.build(gens(11, 1), S, A, 10)
    assert isinstance(user, DeterministicPopulationUser)
    g = gens(11, 1)[0]
    k = int(g.integers(0, 4))
    pairs = g.permutation(S * A)[:3]
    shift = 1 + g.integers(0, S - 1, size=3)
    table = model.type_tables(S, A)[k].copy()
    s, a = pairs // A, pairs % A
    table[s, a] = (table[s, a] + shift) % S
    assert user.types.tolist() == [k]
    np.testing.assert_array_equal(user.table[0], table)


def test_types_are_common_to_trials_and_users_ignore_their_batch_mates():
    model = PopulationUsers(types=3, type_noise=0.2, population_seed=5)
    five = model.build(gens(1, 5), S, A, 10)
    two = model.build(gens(1, 2), S, A, 10)
    np.testing.assert_array_equal(five.table[:2], two.table)
    np.testing.assert_array_equal(five.types[:2], two.types)
    # Another batch of trials (other generators) meets the same three types.
    np.testing.assert_array_equal(model.type_tables(S, A), model.type_tables(S, A))
    noiseless = PopulationUsers(types=3, type_noise=0.0, population_seed=5)
    for batch in (gens(1, 6), gens(2, 6)):
        u = noiseless.build(batch, S, A, 10)
        np.testing.assert_array_equal(u.table, model.type_tables(S, A)[u.types])


@pytest.mark.parametrize(("share", "pairs"), [(0.1, 3), (0.5, 14), (0.25, 7), (1.0, 27)])
def test_exactly_the_requested_share_of_pairs_differs_from_the_type(share, pairs):
    # round(share * 27): 2.7 -> 3, 13.5 -> 14 (half to even), 6.75 -> 7, 27.
    model = PopulationUsers(types=4, type_noise=share, population_seed=1)
    u = model.build(gens(3, 50), S, A, 10)
    differ = (u.table != model.type_tables(S, A)[u.types]).sum(axis=(1, 2))
    np.testing.assert_array_equal(differ, pairs)


def test_without_noise_every_user_is_its_types_table():
    model = PopulationUsers(types=4, type_noise=0.0, population_seed=2)
    u = model.build(gens(4, 40), S, A, 10)
    np.testing.assert_array_equal(u.table, model.type_tables(S, A)[u.types])
    # 40 users meet all four types; a single type makes every noiseless user the same.
    assert set(u.types.tolist()) == {0, 1, 2, 3}
    one = PopulationUsers(types=1, type_noise=0.0, population_seed=2).build(gens(4, 3), S, A, 1)
    np.testing.assert_array_equal(one.types, [0, 0, 0])
    assert np.array_equal(one.table[0], one.table[1]) and np.array_equal(one.table[1], one.table[2])


def test_types_are_uniform_over_many_users():
    u = PopulationUsers(types=4, type_noise=0.0).build(gens(9, 4000), 3, 2, 1)
    share = np.bincount(u.types, minlength=4) / 4000
    assert share.shape == (4,) and np.all((share > 0.2) & (share < 0.3)), share


def test_the_users_step_true_model_and_tensor_are_their_tables():
    u = PopulationUsers(types=2, type_noise=0.3).build(gens(5, 4), S, A, 10)
    s, a = np.array([0, 1, 2, 8]), np.array([2, 0, 1, 1])
    np.testing.assert_array_equal(u.step(s, a), u.table[np.arange(4), s, a])
    np.testing.assert_array_equal(
        u.transition_tensor(), DeterministicUser(u.table).transition_tensor()
    )
    np.testing.assert_array_equal(u.true_model().dense(), u.transition_tensor())


def test_stochastic_types_have_the_support_and_exactly_the_share_of_own_rows():
    model = PopulationUsers(types=3, type_noise=0.2, support=2, concentration=0.5)
    base = model.type_tables(S, A)
    assert base.shape == (3, S, A, S)
    np.testing.assert_array_equal((base > 0).sum(-1), 2)
    np.testing.assert_allclose(base.sum(-1), 1.0)
    u = model.build(gens(6, 20), S, A, 7)
    assert isinstance(u, StochasticPopulationUser) and u.uniforms.shape == (20, 7)
    p = np.asarray(u.probabilities)
    np.testing.assert_array_equal((p > 0).sum(-1), 2)
    np.testing.assert_allclose(p.sum(-1), 1.0)
    own = np.any(p != base[u.types], axis=-1).sum(axis=(1, 2))
    np.testing.assert_array_equal(own, 5)  # round(0.2 * 27) = 5.4 -> 5
    # Without noise, each user's rows are its type's; its uniforms come after its type and
    # pairs from its own generator.
    quiet = PopulationUsers(types=3, type_noise=0.0, support=2, concentration=0.5)
    q = quiet.build(gens(6, 2), S, A, 4)
    np.testing.assert_array_equal(q.probabilities, base[q.types])
    g = gens(6, 1)[0]
    g.integers(0, 3)
    g.permutation(S * A)
    g.dirichlet(np.full(2, 0.5), size=(0,))
    g.random((0, S))
    np.testing.assert_array_equal(q.uniforms[0], g.random(4))


def test_population_users_validate_and_describe_themselves():
    for kwargs, field in [
        ({"types": 0}, "types"),
        ({"types": True}, "types"),
        ({"type_noise": 1.5}, "type_noise"),
        ({"type_noise": float("nan")}, "type_noise"),
        ({"support": 0}, "support"),
        ({"concentration": 0.0}, "concentration"),
        ({"population_seed": -1}, "population_seed"),
    ]:
        with pytest.raises(ValidationError) as e:
            PopulationUsers(**kwargs)
        assert e.value.field == field
    with pytest.raises(ValidationError) as e:
        PopulationUsers(support=10).build(gens(1, 1), S, A, 1)
    assert e.value.field == "support"
    assert PopulationUsers().describe() == "population(types=4, type_noise=0.1)"
    stoch = PopulationUsers(2, 0.25, 3, 0.5)
    assert stoch.describe() == "population(types=2, type_noise=0.25, support=3, concentration=0.5)"
    # (types + users + 1 permutation) tables of S*A integers, plus the types array.
    assert PopulationUsers(types=4).memory_bytes(10, S, A, 100) == ((4 + 10 + 1) * 27 + 10) * 8
    rows = 27 * S
    assert stoch.memory_bytes(10, S, A, 100) == ((2 + 20 + 1) * rows + 10 * 101 + 27) * 8
