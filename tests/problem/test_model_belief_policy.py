import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apomdp.beliefs.bayes import PointBeliefSmoothing, update
from apomdp.errors import ValidationError
from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.problem.model import TabularPOMDP
from apomdp.problem.transitions import DenseTransitions
from tests.models import tiger


def test_model_defaults_and_validation():
    m = TabularPOMDP(np.broadcast_to(np.eye(3), (2, 3, 3)), np.zeros((3, 2)))
    np.testing.assert_array_equal(m.Z[1], np.eye(3))
    np.testing.assert_allclose(m.b0, 1 / 3)
    assert m.discount == 0.95
    bad_t = np.full((2, 3, 3), 0.3)
    with pytest.raises(ValidationError, match=r"T: row \(0, 0\) sums to 0.9"):
        TabularPOMDP(bad_t, np.zeros((3, 2)))
    with pytest.raises(ValidationError, match="R"):
        TabularPOMDP(np.broadcast_to(np.eye(3), (2, 3, 3)), np.zeros((2, 3)))
    with pytest.raises(ValidationError, match="discount"):
        TabularPOMDP(np.broadcast_to(np.eye(3), (2, 3, 3)), np.zeros((3, 2)), discount=1.5)
    with pytest.raises(ValidationError, match="initial_belief"):
        TabularPOMDP(
            np.broadcast_to(np.eye(3), (2, 3, 3)), np.zeros((3, 2)), initial_belief=[1, 1, 0]
        )
    assert not m.transitions.flags.writeable


def test_tiger_belief_update_hand_computed():
    m = tiger()
    b = update([0.5, 0.5], 0, 0, m.operator, m.Z)  # listen, hear "left"
    np.testing.assert_allclose(b, [0.85, 0.15])
    b2 = update(b, 0, 0, m.operator, m.Z)
    np.testing.assert_allclose(b2, [0.85**2 / (0.85**2 + 0.15**2), 0.15**2 / (0.85**2 + 0.15**2)])
    b3 = update(b2, 1, 1, m.operator, m.Z)  # opening resets
    np.testing.assert_allclose(b3, [0.5, 0.5])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 6), st.integers(1, 3), st.integers(1, 4))
def test_belief_update_is_normalised_bayes(seed, n_s, n_a, n_o):
    rng = np.random.default_rng(seed)
    t = rng.dirichlet(np.ones(n_s), size=(n_a, n_s))
    z = rng.dirichlet(np.ones(n_o), size=(n_a, n_s))
    b = rng.dirichlet(np.ones(n_s))
    a, o = int(rng.integers(n_a)), int(rng.integers(n_o))
    post = update(b, a, o, DenseTransitions(t), z)
    assert post.sum() == pytest.approx(1.0)
    manual = z[a, :, o] * (b @ t[a])
    np.testing.assert_allclose(post, manual / manual.sum(), rtol=1e-12)


def test_impossible_observation():
    t = np.broadcast_to(np.eye(2), (1, 2, 2))
    z = np.broadcast_to(np.eye(2), (1, 2, 2))
    with pytest.raises(ValidationError, match="probability zero"):
        update([1.0, 0.0], 0, 1, DenseTransitions(t), z)


def test_point_belief_smoothing_is_the_original():
    b = PointBeliefSmoothing().belief(2, 4)
    z = 1000 + 3e-3
    np.testing.assert_allclose(b, [1e-3 / z, 1e-3 / z, 1000 / z, 1e-3 / z])
    batch = PointBeliefSmoothing(mass=1.0, floor=0.0).belief(np.array([0, 1]), 2)
    np.testing.assert_array_equal(batch, [[1, 0], [0, 1]])


def test_policy_actions_values_and_ties():
    q = np.array([[1.0, 3.0, 3.0], [5.0, 0.0, 5.0]])
    p = AlphaVectorPolicy.from_q(q)
    assert p.n_vectors == 3
    assert int(p.action([1.0, 0.0])) == 1  # tie between 1 and 2 -> lowest index
    assert int(p.action([0.0, 1.0])) == 0
    assert float(p.value([0.5, 0.5])) == pytest.approx(4.0)
    batch = AlphaVectorPolicy.from_q(np.stack([q, -q]))
    np.testing.assert_array_equal(batch.action(np.array([[1.0, 0.0], [1.0, 0.0]])), [1, 0])
    with pytest.raises(ValidationError):
        AlphaVectorPolicy(np.ones((2, 3)), np.zeros(3, dtype=int))
