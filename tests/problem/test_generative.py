"""The sparse generative model: its rows are T and Z, its samples follow them, no S x S array."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.stats import chisquare

from apomdp.errors import ValidationError
from apomdp.formats.pomdp_file import read_pomdp
from apomdp.problem.generative import GenerativeModel, TabularGenerative
from apomdp.problem.model import TabularPOMDP
from tests.models import tiger
from tests.paths import BENCHMARKS

TIGER_FILE = BENCHMARKS / "Tiger.pomdp"
ROCK_FILE = BENCHMARKS / "RockSample_5_5.pomdp"


def two_state() -> TabularPOMDP:
    """A hand-built model with uneven rows: 2 states, 2 actions, 3 observations."""
    t = np.array([[[0.7, 0.3], [0.2, 0.8]], [[1.0, 0.0], [0.45, 0.55]]])
    z = np.array([[[0.6, 0.3, 0.1], [0.0, 0.25, 0.75]], [[0.5, 0.5, 0.0], [0.1, 0.1, 0.8]]])
    r = np.array([[1.0, -2.0], [0.5, 3.0]])
    return TabularPOMDP(t, r, z, 0.9, np.array([0.25, 0.75]))


def dense_rows(g: TabularGenerative) -> tuple[np.ndarray, np.ndarray]:
    """T and Z rebuilt densely from the compressed rows (small models only)."""
    t = np.zeros((g.n_actions * g.n_states, g.n_states))
    z = np.zeros((g.n_actions * g.n_states, g.n_observations))
    for row in range(g.n_actions * g.n_states):
        lo, hi = g.t_indptr[row], g.t_indptr[row + 1]
        t[row, g.t_states[lo:hi]] = g.t_probs[lo:hi]
        lo, hi = g.z_indptr[row], g.z_indptr[row + 1]
        z[row, g.z_obs[lo:hi]] = g.z_probs[lo:hi]
    shape = (g.n_actions, g.n_states)
    return t.reshape(*shape, g.n_states), z.reshape(*shape, g.n_observations)


def test_the_rows_are_the_model_and_the_cumulative_sums_end_at_one():
    m = two_state()
    g = TabularGenerative.from_model(m)
    assert (g.n_states, g.n_actions, g.n_observations) == (2, 2, 3)
    t, z = dense_rows(g)
    np.testing.assert_allclose(t, m.transitions, atol=1e-15)
    np.testing.assert_allclose(z, m.Z, atol=1e-15)
    # zeros are not stored: T has 7 non-zeros of 8, Z 10 of 12
    assert g.t_states.size == 7 and g.z_obs.size == 10
    assert g.t_indptr.tolist() == [0, 2, 4, 5, 7]
    ends = g.t_cumulative[g.t_indptr[1:] - 1]
    assert ends.tolist() == [1.0] * 4
    assert g.z_cumulative[g.z_indptr[1:] - 1].tolist() == [1.0] * 4
    np.testing.assert_allclose(g.t_cumulative[:2], [0.7, 1.0])
    assert isinstance(g, GenerativeModel)
    assert not g.t_probs.flags.writeable


@pytest.mark.parametrize("which", ["two_state", "tiger_file"])
def test_samples_follow_t_and_z(which):
    if which == "tiger_file":
        if not TIGER_FILE.exists():
            pytest.skip(f"{TIGER_FILE} missing")
        m = read_pomdp(TIGER_FILE).model
    else:
        m = two_state()
    g = TabularGenerative.from_model(m)
    rng = np.random.default_rng(2024)
    n = 20_000
    for a in range(m.n_actions):
        for s in range(m.n_states):
            # joint (s', o) frequencies against T[a, s, s'] Z[a, s', o]
            expected = (m.transitions[a, s][:, None] * m.Z[a]).ravel()
            counts = np.zeros(expected.size)
            for _ in range(n):
                s2, o, r = g.step(s, a, rng)
                counts[s2 * m.n_observations + o] += 1
                assert r == m.rewards[s, a]
            keep = expected > 0
            assert counts[~keep].sum() == 0  # impossible outcomes never drawn
            stat = chisquare(counts[keep], expected[keep] * n)
            assert stat.pvalue > 1e-3, (a, s, counts / n, expected)


def test_the_initial_state_follows_b0():
    g = TabularGenerative.from_model(two_state())
    draws = g.sample_initial_many(40_000, np.random.default_rng(5))
    assert chisquare(np.bincount(draws, minlength=2), [10_000, 30_000]).pvalue > 1e-3
    assert g.sample_initial(np.random.default_rng(5)) in (0, 1)


def test_triples_and_sparse_matrices_build_the_same_model():
    m = two_state()
    dense = TabularGenerative.from_model(m)
    a, s, s2 = np.nonzero(m.transitions)
    za, zs, zo = np.nonzero(m.Z)
    trip = TabularGenerative.from_triples(
        2, 3, (a, s, s2, m.transitions[a, s, s2]), (za, zs, zo, m.Z[za, zs, zo]), m.rewards, 0.9,
        m.b0,
    )  # fmt: skip
    mats = TabularGenerative.from_sparse(
        [sp.csr_matrix(m.transitions[k]) for k in range(2)],
        [sp.csr_matrix(m.Z[k]) for k in range(2)],
        m.rewards, 0.9, m.b0,
    )  # fmt: skip
    for other in (trip, mats):
        for name in ("t_indptr", "t_states", "z_indptr", "z_obs"):
            assert np.array_equal(getattr(other, name), getattr(dense, name)), name
        for name in ("t_probs", "t_cumulative", "z_probs", "z_cumulative", "rewards"):
            np.testing.assert_allclose(getattr(other, name), getattr(dense, name), atol=1e-15)


def test_duplicate_triples_are_summed_and_unsorted_input_is_sorted():
    # T[0, 0] = (0.5 split into 0.2 + 0.3, 0.5) given backwards; one action, one observation
    g = TabularGenerative.from_triples(
        2, 1, ([0, 0, 0, 0], [1, 0, 0, 0], [1, 1, 0, 0], [1.0, 0.5, 0.2, 0.3]),
        ([0, 0], [0, 1], [0, 0], [1.0, 1.0]), np.zeros((2, 1)), 0.5,
    )  # fmt: skip
    assert g.t_indptr.tolist() == [0, 2, 3]
    assert g.t_states.tolist() == [0, 1, 1]
    np.testing.assert_allclose(g.t_probs, [0.5, 0.5, 1.0])


@pytest.mark.skipif(not ROCK_FILE.exists(), reason="RockSample_5_5.pomdp missing")
def test_rocksample_from_sparse_matrices_equals_from_the_dense_model():
    m = read_pomdp(ROCK_FILE).model
    dense = TabularGenerative.from_model(m)
    mats = TabularGenerative.from_sparse(
        [sp.csr_matrix(m.transitions[a]) for a in range(m.n_actions)],
        [sp.csr_matrix(m.Z[a]) for a in range(m.n_actions)],
        m.rewards, m.discount, m.b0, m.action_names,
    )  # fmt: skip
    assert dense.n_states == 801 and dense.n_actions == 10
    assert dense.t_states.size == np.count_nonzero(m.transitions)  # sparse: about A S entries
    assert dense.t_states.size < 3 * m.n_actions * m.n_states
    assert np.array_equal(mats.t_states, dense.t_states)
    assert np.array_equal(mats.z_obs, dense.z_obs)
    np.testing.assert_allclose(mats.t_cumulative, dense.t_cumulative, atol=1e-15)
    assert mats.action_names == m.action_names


def test_a_large_sparse_model_never_forms_s_by_s():
    # 200,000 states: a dense S x S per action would be 320 GB; the triples take a few MB
    n = 200_000
    s = np.arange(n)
    g = TabularGenerative.from_triples(
        n, 2,
        (np.zeros(2 * n, dtype=np.int64), np.repeat(s, 2), np.stack([s, (s + 1) % n], 1).ravel(),
         np.full(2 * n, 0.5)),
        (np.zeros(n, dtype=np.int64), s, s % 2, np.ones(n)),
        np.zeros((n, 1)), 0.95,
    )  # fmt: skip
    assert g.t_states.size == 2 * n
    s2, o, _ = g.step(n - 1, 0, np.random.default_rng(0))
    assert s2 in (n - 1, 0) and o == s2 % 2


def test_bayes_update_is_the_exact_posterior():
    for m in (two_state(), tiger()):
        g = TabularGenerative.from_model(m)
        rng = np.random.default_rng(3)
        for _ in range(5):
            b = rng.dirichlet(np.ones(m.n_states))
            for a in range(m.n_actions):
                for o in range(m.n_observations):
                    joint = (b @ m.transitions[a]) * m.Z[a, :, o]
                    want = joint / joint.sum() if joint.sum() > 0 else joint
                    np.testing.assert_allclose(g.bayes_update(b, a, o), want, atol=1e-12)
    g = TabularGenerative.from_model(two_state())
    # from state 1, action 1 reaches (0.45, 0.55); observation 2 is impossible in state 0
    assert g.bayes_update([0.0, 1.0], 1, 2).tolist() == [0.0, 1.0]
    # from state 0 action 1 stays in 0, where observation 2 is impossible: zero mass, as is
    assert g.bayes_update([1.0, 0.0], 1, 2).tolist() == [0.0, 0.0]


def test_bad_input_names_the_field():
    m = two_state()
    a, s, s2 = np.nonzero(m.transitions)
    za, zs, zo = np.nonzero(m.Z)
    good_t = (a, s, s2, m.transitions[a, s, s2])
    good_z = (za, zs, zo, m.Z[za, zs, zo])

    def build(t=good_t, z=good_z, r=m.rewards, discount=0.9, b0=None):
        return TabularGenerative.from_triples(2, 3, t, z, r, discount, b0)

    bad_p = m.transitions[a, s, s2].copy()
    bad_p[0] = 0.5
    with pytest.raises(ValidationError, match=r"^T: row 0 \(action 0, state 0\) sums to 0.8"):
        build(t=(a, s, s2, bad_p))
    with pytest.raises(ValidationError, match=r"^T.column: must be integers in 0..1"):
        build(t=(a, s, s2 + 1, m.transitions[a, s, s2]))
    with pytest.raises(ValidationError, match=r"^Z: contains negative"):
        build(z=(za, zs, zo, -m.Z[za, zs, zo]))
    with pytest.raises(ValidationError, match=r"^Z.column: must be integers in 0..2"):
        build(z=(za, zs, zo + 3, m.Z[za, zs, zo]))
    with pytest.raises(ValidationError, match=r"^R: must have shape"):
        build(r=np.zeros(2))
    with pytest.raises(ValidationError, match=r"^discount: must be in \[0, 1\]"):
        build(discount=1.5)
    with pytest.raises(ValidationError, match=r"^initial_belief"):
        build(b0=[0.5, 0.6])
    with pytest.raises(ValidationError, match=r"^T\[1\]: must have shape \(2, 2\)"):
        TabularGenerative.from_sparse(
            [sp.csr_matrix(m.transitions[0]), sp.csr_matrix(np.eye(3))],
            [sp.csr_matrix(m.Z[k]) for k in range(2)], m.rewards, 0.9,
        )  # fmt: skip
