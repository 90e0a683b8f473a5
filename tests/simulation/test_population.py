"""Populations of simulated users: shared types, each user a noisy copy of one."""

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.simulation.population import (
    DeterministicPopulationUser,
    PopulationStructure,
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


# --- Structured types ------------------------------------------------------------------------
# Two variables: v0 with 3 levels, v1 with 2 (flat s = 2*l0 + l1, 0-based levels); three
# actions: a0 changes v0 only, a1 changes both, a2 nothing. v0's parents are (v0, v1), so its
# parent configuration is 2*l0 + l1 (6 of them); v1's parent is itself (2 configurations).
STRUCT = PopulationStructure((3, 2), ((0,), (1, 0, 1), ()), ((1, 0), (1,)))
SS, SA = 6, 3


def spelled_dirichlet_rows(g, n, levels, support, concentration):
    """``dirichlet_rows`` spelled out: the weights of every row, then the keys choosing states."""
    w = g.dirichlet(np.full(support, concentration), size=(n,))
    p = np.zeros((n, levels))
    if support == levels:
        return w
    idx = np.argsort(g.random((n, levels)), axis=-1)[:, :support]
    for i in range(n):
        p[i, idx[i]] = w[i]
    return p


def spelled_deterministic_types(seed, types):
    rng = population_rng(seed)
    out = np.zeros((types, SS, SA), dtype=np.int64)
    for k in range(types):
        f00 = rng.integers(0, 3, size=6)  # a0, v0: next l0 per (l0, l1)
        f10 = rng.integers(0, 3, size=6)  # a1, v0
        f11 = rng.integers(0, 2, size=2)  # a1, v1: next l1 per l1
        for l0 in range(3):
            for l1 in range(2):
                s = 2 * l0 + l1
                out[k, s, 0] = 2 * f00[2 * l0 + l1] + l1
                out[k, s, 1] = 2 * f10[2 * l0 + l1] + f11[l1]
                out[k, s, 2] = s
    return out


def test_a_structure_is_normalised_and_knows_its_pairs():
    assert STRUCT.effects == ((0,), (0, 1), ()) and STRUCT.parents == ((0, 1), (1,))
    assert (STRUCT.n_states, STRUCT.n_actions) == (6, 3)
    assert [STRUCT.n_configs(v) for v in (0, 1)] == [6, 2]
    assert [STRUCT.outcomes(a) for a in range(3)] == [3, 6, 1]
    np.testing.assert_array_equal(STRUCT.can_differ(), [0, 1, 3, 4, 6, 7, 9, 10, 12, 13, 15, 16])
    np.testing.assert_array_equal(STRUCT.grid(), [[0, 0], [0, 1], [1, 0], [1, 1], [2, 0], [2, 1]])
    np.testing.assert_array_equal(STRUCT.strides(), [2, 1])
    assert PopulationStructure((3, 2), ((0,), ())).parents == ((0,), (1,))
    assert STRUCT.table_entries() == 6 + 6 + 2 and STRUCT.table_rows() == 18 + 18 + 4


def test_structured_deterministic_types_follow_the_documented_stream():
    model = PopulationUsers(types=3, population_seed=7, structure=STRUCT)
    expected = spelled_deterministic_types(7, 3)
    np.testing.assert_array_equal(model.type_tables(SS, SA), expected)
    # a2 changes nothing; a0 never changes v1.
    np.testing.assert_array_equal(expected[:, :, 2], np.tile(np.arange(6), (3, 1)))
    np.testing.assert_array_equal(expected[:, :, 0] % 2, np.tile([0, 1, 0, 1, 0, 1], (3, 1)))
    # The unstructured streams are untouched by the option.
    plain = PopulationUsers(types=3, population_seed=7)
    rng = population_rng(7)
    np.testing.assert_array_equal(
        plain.type_tables(SS, SA), np.stack([rng.integers(0, SS, size=(SS, SA)) for _ in range(3)])
    )


def test_a_structured_deterministic_user_spelled_out():
    """Type, then a permutation of the 12 pairs that can differ, then one array of shifts."""
    model = PopulationUsers(types=2, type_noise=0.25, population_seed=3, structure=STRUCT)
    assert model.n_redrawn(SS, SA) == 3  # round(0.25 * 12)
    users = model.build(gens(11, 4), SS, SA, 10)
    assert isinstance(users, DeterministicPopulationUser)
    base = spelled_deterministic_types(3, 2)
    can = np.array([s * 3 + a for s in range(6) for a in (0, 1)])
    for b, g in enumerate(gens(11, 4)):
        k = int(g.integers(0, 2))
        chosen = can[g.permutation(12)][:3]
        outcomes = np.array([3 if p % 3 == 0 else 6 for p in chosen])
        r = g.integers(0, outcomes - 1)
        table = base[k].copy()
        for p, shift in zip(chosen, r, strict=True):
            s, a = divmod(int(p), 3)
            l0, l1 = divmod(int(table[s, a]), 2)
            if a == 0:  # only l0 is re-drawn, among the 2 other levels
                table[s, a] = 2 * ((l0 + 1 + shift) % 3) + l1
            else:  # (l0, l1) numbered 2*l0 + l1: one of the 5 other joint levels
                table[s, a] = (2 * l0 + l1 + 1 + shift) % 6
        assert users.types[b] == k
        np.testing.assert_array_equal(users.table[b], table)
        differ = users.table[b] != base[k]
        assert differ.sum() == 3 and not differ[:, 2].any()
    # Even re-drawn pairs keep what their action does not change.
    np.testing.assert_array_equal(users.table[:, :, 2], np.tile(np.arange(6), (4, 1)))
    np.testing.assert_array_equal(users.table[:, :, 0] % 2, np.tile([0, 1] * 3, (4, 1)))


def test_structured_stochastic_types_and_users_spelled_out():
    model = PopulationUsers(2, 0.5, 2, 0.5, 4, STRUCT)
    rng = population_rng(4)
    expected = np.zeros((2, SS, SA, SS))
    for k in range(2):
        f00 = spelled_dirichlet_rows(rng, 6, 3, 2, 0.5)
        f10 = spelled_dirichlet_rows(rng, 6, 3, 2, 0.5)
        f11 = spelled_dirichlet_rows(rng, 2, 2, 2, 0.5)  # support 2 = all of v1's levels
        for s in range(6):
            l1 = s % 2
            for t in range(6):
                m0, m1 = divmod(t, 2)
                expected[k, s, 0, t] = f00[s, m0] * (m1 == l1)
                expected[k, s, 1, t] = f10[s, m0] * f11[l1, m1]
                expected[k, s, 2, t] = float(t == s)
    base = model.type_tables(SS, SA)
    np.testing.assert_allclose(base, expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(base.sum(-1), 1.0)
    assert (base[:, :, 0] > 0).sum(-1).max() == 2 and (base[:, :, 1] > 0).sum(-1).max() == 4

    users = model.build(gens(8, 3), SS, SA, 5)
    assert isinstance(users, StochasticPopulationUser) and model.n_redrawn(SS, SA) == 6
    can = np.array([s * 3 + a for s in range(6) for a in (0, 1)])
    for b, g in enumerate(gens(8, 3)):
        k = int(g.integers(0, 2))
        chosen = can[g.permutation(12)][:6]
        rows = base[k].copy()
        fresh0 = spelled_dirichlet_rows(g, 6, 3, 2, 0.5)  # every chosen pair changes v0
        hit1 = [p for p in chosen if p % 3 == 1]  # ... and those of a1 also v1
        fresh1 = spelled_dirichlet_rows(g, len(hit1), 2, 2, 0.5)
        for j, p in enumerate(chosen):
            s, a = divmod(int(p), 3)
            l1 = s % 2
            for t in range(6):
                m0, m1 = divmod(t, 2)
                if a == 0:
                    rows[s, a, t] = fresh0[j, m0] * (m1 == l1)
                else:
                    rows[s, a, t] = fresh0[j, m0] * fresh1[hit1.index(p), m1]
        assert users.types[b] == k
        np.testing.assert_allclose(users.probabilities[b], rows, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(users.uniforms[b], g.random(5))
        own = np.any(users.probabilities[b] != base[k], axis=-1)
        assert own.sum() == 6 and not own[:, 2].any()


def test_structured_users_on_the_full_scenario():
    from apomdp.scenarios import full

    st = PopulationStructure.of(full())
    assert st is not None and st.levels == (3,) * 5 and st.parents == tuple((v,) for v in range(5))
    model = PopulationUsers(types=4, type_noise=0.1, population_seed=0, structure=st)
    # 7 of the 8 actions can change something: round(0.1 * 243 * 7) = round(170.1) pairs.
    assert model.n_redrawn(243, 8) == 170
    users = model.build(gens(2, 6), 243, 8, 10)
    base = model.type_tables(243, 8)
    np.testing.assert_array_equal((users.table != base[users.types]).sum(axis=(1, 2)), 170)
    grid = st.grid()
    nxt = grid[users.table]  # (B, S, A, V) next levels
    for a, vs in enumerate(full().effects):
        for v in range(5):
            if v not in vs:  # every user (re-drawn pairs too) keeps what a does not change
                np.testing.assert_array_equal(nxt[:, :, a, v], np.tile(grid[:, v], (6, 1)))
    # A type's next level of an affected variable is a function of that variable's level.
    tnext = grid[base]  # (types, S, A, V)
    for a, vs in enumerate(full().effects):
        for v in vs:
            for level in range(3):
                at = tnext[:, grid[:, v] == level, a, v]
                assert np.all(at == at[:, :1])
    # The factor tables are 4 types x 13 (action, variable) pairs x 3 levels.
    assert st.table_entries() == 13 * 3


def test_structured_populations_validate_pickle_describe_and_size_themselves():
    import pickle

    for kwargs, field in [
        ({"levels": (), "effects": ()}, "levels"),
        ({"levels": (0,), "effects": ((0,),)}, "levels"),
        ({"levels": (2,), "effects": ((1,),)}, "effects"),
        ({"levels": (2,), "effects": 3}, "effects"),
        ({"levels": (2, 2), "effects": ((0,),), "parents": ((0,),)}, "parents"),
    ]:
        with pytest.raises(ValidationError) as e:
            PopulationStructure(**kwargs)
        assert e.value.field == field
    model = PopulationUsers(types=2, structure=STRUCT)
    with pytest.raises(ValidationError) as e:
        model.build(gens(1, 1), 9, 3, 1)
    assert e.value.field == "structure" and "6 states and 3 actions, got 9 and 3" in e.value.message
    with pytest.raises(ValidationError) as e:
        PopulationUsers(structure="full")
    assert e.value.field == "structure"
    assert pickle.loads(pickle.dumps(model)) == model
    assert model != PopulationUsers(types=2)
    assert model.describe() == "population(types=2, type_noise=0.1, structured)"
    stoch = PopulationUsers(2, 0.25, 3, 0.5, 0, STRUCT)
    assert stoch.describe() == (
        "population(types=2, type_noise=0.25, support=3, concentration=0.5, structured)"
    )
    # The unstructured sizes plus 14 factor entries per type, the (6, 2) grid, the 18 pairs.
    pairs = 18
    assert (
        model.memory_bytes(10, SS, SA, 100)
        == (((2 + 10 + 1) * pairs + 10) + (2 * 14 + 12 + pairs)) * 8
    )
    # ... stochastic: 40 factor numbers per type and one (6, 6) product.
    rows = pairs * SS
    assert (
        stoch.memory_bytes(10, SS, SA, 100)
        == (((2 + 20 + 1) * rows + 10 * 101 + pairs) + (2 * 40 + 12 + pairs + 36)) * 8
    )
