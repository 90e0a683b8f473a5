import itertools
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apomdp.errors import ValidationError
from apomdp.learning.counts import TransitionCounts
from apomdp.problem.transitions import DenseTransitions
from apomdp.solvers.mdp import PolicyIteration, ValueIteration


def random_mdp(rng, n_s, n_a):
    t = rng.dirichlet(np.ones(n_s) * 0.5, size=(n_a, n_s))
    r = rng.normal(size=(n_s, n_a)) * 10
    return t, r


def brute_force(t, r, gamma):
    """Optimal V by enumerating every deterministic policy (independent of the solvers)."""
    n_a, n_s, _ = t.shape
    best = np.full(n_s, -np.inf)
    for pi in itertools.product(range(n_a), repeat=n_s):
        p = t[list(pi), range(n_s)]
        v = np.linalg.solve(np.eye(n_s) - gamma * p, r[range(n_s), list(pi)])
        best = np.maximum(best, v)
    return best


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 100_000), st.integers(1, 4), st.integers(1, 3))
def test_policy_iteration_is_exact(seed, n_s, n_a):
    rng = np.random.default_rng(seed)
    t, r = random_mdp(rng, n_s, n_a)
    sol = PolicyIteration().solve(DenseTransitions(t), r, 0.95)
    np.testing.assert_allclose(sol.values, brute_force(t, r, 0.95), atol=1e-8)
    # Bellman optimality of Q.
    q = r + 0.95 * np.einsum("ast,t->sa", t, sol.q.max(axis=1))
    np.testing.assert_allclose(sol.q, q, atol=1e-8)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 100_000), st.integers(1, 4), st.integers(1, 3))
def test_value_iteration_converges_to_the_optimum(seed, n_s, n_a):
    rng = np.random.default_rng(seed)
    t, r = random_mdp(rng, n_s, n_a)
    sol = ValueIteration(tolerance=1e-10, max_iterations=5000).solve(DenseTransitions(t), r, 0.9)
    np.testing.assert_allclose(sol.values, brute_force(t, r, 0.9), atol=1e-7)
    assert sol.residual < 1e-10


def test_value_iteration_from_zero_is_the_finite_horizon_value():
    rng = np.random.default_rng(7)
    t, r = random_mdp(rng, 5, 3)
    sol = ValueIteration(tolerance=1e-12, max_iterations=7).solve(DenseTransitions(t), r, 0.95)
    v = np.zeros(5)
    for _ in range(7):
        q = r + 0.95 * np.einsum("ast,t->sa", t, v)
        v = q.max(axis=1)
    np.testing.assert_allclose(sol.values, v, atol=1e-12)
    np.testing.assert_allclose(sol.q, q, atol=1e-12)
    assert sol.iterations == 7


def test_single_state_hand_computed():
    t = np.ones((2, 1, 1))
    r = np.array([[1.0, 2.0]])
    sol = PolicyIteration().solve(DenseTransitions(t), r, 0.95)
    assert float(sol.values[0]) == pytest.approx(2 / 0.05)
    np.testing.assert_allclose(sol.q, [[1 + 0.95 * 40, 2 + 0.95 * 40]])
    assert int(sol.policy[0]) == 1
    vi = ValueIteration().solve(DenseTransitions(t), r, 0.95)
    assert vi.iterations == 100  # the paper's cap: from zero, 1e-3 is not reached in 100 sweeps
    assert float(vi.values[0]) == pytest.approx(2 * (1 - 0.95**100) / 0.05)


def test_warm_start_and_tolerance():
    rng = np.random.default_rng(1)
    t, r = random_mdp(rng, 6, 3)
    op = DenseTransitions(t)
    vi = ValueIteration(tolerance=1e-6, max_iterations=10_000)
    cold = vi.solve(op, r, 0.95)
    warm = vi.solve(op, r + 1e-3, 0.95, previous=cold)
    assert warm.iterations < cold.iterations / 2
    pi = PolicyIteration()
    exact = pi.solve(op, r, 0.95)
    again = pi.solve(op, r, 0.95, previous=exact)
    assert int(again.iterations) == 1
    np.testing.assert_allclose(again.q, exact.q, atol=1e-9)


@pytest.mark.parametrize("solver", [ValueIteration(), PolicyIteration()])
def test_batched_solutions_equal_individual_ones_bitwise(solver):
    rng = np.random.default_rng(5)
    b, n_s, n_a = 6, 9, 3
    counts = TransitionCounts(n_s, n_a, batch=b)
    for _ in range(30):
        counts.record(
            rng.integers(n_s, size=b), rng.integers(n_a, size=b), rng.integers(n_s, size=b)
        )
    r = rng.normal(size=(b, n_s, n_a)) * 20
    whole = solver.solve(counts, r, 0.95)
    for i in range(b):
        one = solver.solve(counts.subset([i]), r[i : i + 1], 0.95)
        assert np.array_equal(one.q[0], whole.q[i])
        assert int(one.iterations[0]) == int(whole.iterations[i])
    # and equal to the dense model's solution
    dense = solver.solve(DenseTransitions(counts.probabilities()), r, 0.95)
    np.testing.assert_allclose(dense.q, whole.q, atol=1e-9)


def test_invalid_inputs():
    op = DenseTransitions(np.ones((1, 1, 1)))
    with pytest.raises(ValidationError, match="discount"):
        PolicyIteration().solve(op, np.zeros((1, 1)), 1.0)
    with pytest.raises(ValidationError, match="rewards"):
        ValueIteration().solve(op, np.zeros((2, 1)), 0.9)
    with pytest.raises(ValidationError, match="tolerance"):
        ValueIteration(tolerance=0)


# ------------------------------------------------------------------ deadlines (issue 33)
def test_a_passed_deadline_stops_value_iteration_after_one_sweep():
    rng = np.random.default_rng(3)
    t, r = random_mdp(rng, 6, 3)
    op = DenseTransitions(t)
    vi = ValueIteration(tolerance=1e-12, max_iterations=10_000)
    cut = vi.solve(op, r, 0.99, deadline=time.perf_counter() - 1.0)
    one = ValueIteration(tolerance=1e-12, max_iterations=1).solve(op, r, 0.99)
    assert cut.timed_out and int(cut.iterations) == 1 and not vi.converged(cut)
    np.testing.assert_array_equal(cut.q, one.q)  # the last iterate, exactly
    np.testing.assert_array_equal(cut.values, r.max(axis=1))  # V_1 = max_a R, by hand


def test_a_passed_deadline_stops_policy_iteration_after_one_evaluation():
    rng = np.random.default_rng(4)
    t, r = random_mdp(rng, 6, 3)
    op = DenseTransitions(t)
    pi = PolicyIteration()
    cut = pi.solve(op, r, 0.95, deadline=time.perf_counter() - 1.0)
    assert cut.timed_out and int(cut.iterations) == 1 and not pi.converged(cut)
    # the greedy policy of R, evaluated exactly (independently: a dense linear solve)
    greedy = r.argmax(axis=1)
    p = t[greedy, np.arange(6)]
    v = np.linalg.solve(np.eye(6) - 0.95 * p, r[np.arange(6), greedy])
    np.testing.assert_allclose(cut.values, v, atol=1e-12)


@pytest.mark.parametrize("solver", [ValueIteration(1e-9, 5000), PolicyIteration()])
def test_a_distant_deadline_changes_nothing(solver):
    rng = np.random.default_rng(5)
    t, r = random_mdp(rng, 7, 3)
    op = DenseTransitions(t)
    free = solver.solve(op, r, 0.97)
    timed = solver.solve(op, r, 0.97, deadline=time.perf_counter() + 3600)
    assert not free.timed_out and not timed.timed_out
    np.testing.assert_array_equal(free.q, timed.q)
    np.testing.assert_array_equal(free.iterations, timed.iterations)
