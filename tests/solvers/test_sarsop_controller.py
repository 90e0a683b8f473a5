"""Alpha vectors as a plan: the policy graph from the root, valued exactly (and the solver's
use of it during a solve)."""

import numpy as np
import pytest

from apomdp.problem.model import TabularPOMDP
from apomdp.solvers.sarsop import SARSOPSolver, controller
from apomdp.solvers.sarsop import solver as solver_mod
from apomdp.solvers.sarsop.controller import Controller, policy_graph, policy_graph_vectors
from tests.models import tiger
from tests.solvers.test_sarsop import EXACT_CASES, TIGER_OPTIMUM, random_pomdp
from tests.solvers.test_sarsop_warm import exact_on_grid


def flip_stay() -> TabularPOMDP:
    """2 states, observed exactly; ``stay`` (a0) keeps the state, ``flip`` (a1) swaps it.
    R(0, stay) = 0, R(1, stay) = 1, R(0, flip) = 0.5, R(1, flip) = 0; gamma = 0.9."""
    t = np.array([np.eye(2), np.eye(2)[::-1]])
    z = np.broadcast_to(np.eye(2), (2, 2, 2)).copy()
    r = np.array([[0.0, 0.5], [1.0, 0.0]])
    return TabularPOMDP(t, r, z, 0.9, np.array([1.0, 0.0]))


def test_the_policy_graph_and_its_value_by_hand():
    # At b0 = (1, 0) the best vector is "flip" [9.5, 0] (9.5 > 0): node 0. Flipping reaches
    # state 1 for sure (o = 1), where "stay" [0, 10] is best: node 1, whose successor on o = 1
    # is itself; o = 0 is impossible from both witnesses (node 0 then).
    m = flip_stay()
    alphas = np.array([[0.0, 10.0], [9.5, 0.0]])
    actions = np.array([0, 1])
    nodes, succ = policy_graph(m, alphas, actions, m.b0, max_nodes=10)
    assert nodes.tolist() == [1, 0]
    assert succ.tolist() == [[0, 1], [0, 1]]
    # V0 (flip): from 0, 0.5 + 0.9 V1(1); from 1, 0.9 V0(0) (flips to 0, sees o = 0: node 0).
    # V1 (stay): from 1, 1 + 0.9 V1(1) = 10; from 0, 0.9 V0(0) (sees o = 0: node 0).
    # So V0 = [9.5, 8.55], V1 = [8.55, 10]; V0(b0) = 9.5 is the optimum at b0.
    vectors, acts = policy_graph_vectors(m, alphas, actions, m.b0)
    np.testing.assert_allclose(vectors, [[9.5, 8.55], [8.55, 10.0]], rtol=0, atol=1e-12)
    assert acts.tolist() == [1, 0]
    assert np.all(vectors <= np.array([[9.5, 8.55], [8.55, 10.0]]) + 1e-15)  # certified below


def test_a_full_graph_routes_new_successors_to_the_best_node_it_has():
    m = flip_stay()
    alphas = np.array([[0.0, 10.0], [9.5, 0.0]])
    nodes, succ = policy_graph(m, alphas, np.array([0, 1]), m.b0, max_nodes=1)
    # only node 0 (flip): its successor at (0, 1) would be "stay", a new node; it is node 0
    assert nodes.tolist() == [1] and succ.tolist() == [[0, 0]]
    vectors, _ = policy_graph_vectors(m, alphas, np.array([0, 1]), m.b0)
    one = Controller.on(m, np.array([1]), succ).value()
    # always flip: V(0) = 0.5 + 0.9 V(1), V(1) = 0.9 V(0): V(0) = 0.5 / 0.19
    np.testing.assert_allclose(one, [[0.5 / 0.19, 0.45 / 0.19]], rtol=1e-12)
    assert float(vectors[0] @ m.b0) > float(one[0] @ m.b0)  # two nodes are worth more


def test_sparse_and_dense_solves_agree_on_the_fixed_point(monkeypatch):
    rng = np.random.default_rng(3)
    n_s, n_a, n_o, n_k = 30, 3, 4, 20  # 600 unknowns: above the dense limit
    t = rng.dirichlet(np.ones(n_s) * 0.3, size=(n_a, n_s))
    z = rng.dirichlet(np.ones(n_o), size=(n_a, n_s))
    r = rng.normal(size=(n_s, n_a))
    acts = rng.integers(0, n_a, n_k)
    succ = rng.integers(0, n_k, (n_k, n_o))
    assert n_k * n_s > controller.DENSE_UNKNOWNS
    ctl = Controller(t, z, r, 0.95, acts, succ)
    sparse = ctl.value()
    monkeypatch.setattr(controller, "DENSE_UNKNOWNS", 10_000)
    dense = ctl.value()
    np.testing.assert_allclose(sparse, dense, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ctl.backup(dense), dense, atol=1e-10)  # the fixed point
    assert np.all(ctl.certify(dense) <= dense + 1e-12)


@pytest.mark.parametrize(("n_a", "n_o", "seed"), EXACT_CASES[:5])
def test_the_graph_of_any_vectors_is_below_the_optimum_everywhere(n_a, n_o, seed):
    # vectors from short solves (a few trials: far from optimal) and plain random ones
    m = random_pomdp(seed, n_a, n_o, gamma=0.8)
    grid, exact, eps = exact_on_grid(m)
    rng = np.random.default_rng(seed)
    sets = [SARSOPSolver(max_iterations=k).solve(m).policy for k in (1, 3, 10)]
    for policy in sets:
        alphas, actions = policy.alphas, policy.actions
        for root in (m.b0, np.array([0.9, 0.1]), np.array([0.0, 1.0])):
            vectors, _ = policy_graph_vectors(m, alphas, actions, root)
            assert np.all(grid @ vectors.T <= exact[:, None] + eps + 1e-9)
    alphas = rng.normal(scale=5.0, size=(6, 2))
    vectors, _ = policy_graph_vectors(m, alphas, rng.integers(0, n_a, 6), m.b0)
    assert np.all(grid @ vectors.T <= exact[:, None] + eps + 1e-9)


def ring() -> TabularPOMDP:
    """2 states visited in turn by the right action (reward 1); the wrong one costs 1 and
    stays. A noisy sensor (90 %), so SARSOP solves it as a POMDP; gamma = 0.9, V*(b0) = 10."""
    t = np.zeros((2, 2, 2))
    t[0, 0, 1] = t[0, 1, 1] = 1.0  # a0: from 0 to 1 (right); in 1 it stays (wrong)
    t[1, 1, 0] = t[1, 0, 0] = 1.0  # a1: from 1 to 0 (right); in 0 it stays (wrong)
    r = np.array([[1.0, -1.0], [-1.0, 1.0]])
    z = np.broadcast_to(np.array([[0.9, 0.1], [0.1, 0.9]]), (2, 2, 2)).copy()
    return TabularPOMDP(t, r, z, 0.9, np.array([1.0, 0.0]))


def test_the_solver_values_the_plan_and_converges_at_once_on_a_cycle(monkeypatch):
    # The trials' backups lift the bound a step of lookahead at a time; the plan's exact
    # value (alternate the actions forever, 1 / (1 - 0.9) = 10) is the optimum
    m = ring()
    res = SARSOPSolver(precision=1e-6).solve(m)
    assert res.converged and res.iterations <= 2
    assert res.lower == pytest.approx(10.0, abs=1e-9) and res.upper >= 10.0 - 1e-9
    monkeypatch.setattr(solver_mod, "GRAPH_MAX_STATES", 0)  # without it
    slow = SARSOPSolver(precision=1e-6).solve(m)
    assert slow.converged and slow.iterations > 10 * res.iterations
    assert slow.lower == pytest.approx(10.0, abs=1e-5)


def test_tiger_still_brackets_its_optimum():
    res = SARSOPSolver(precision=1e-4).solve(tiger())
    assert res.converged
    assert res.lower - 1e-6 <= TIGER_OPTIMUM <= res.upper + 1e-6


def test_how_trials_are_batched_never_changes_a_solve(monkeypatch):
    # growth of the arrays and compaction of the upper bound's points happen between trials
    # by counts, so a solve of n trials gives the same bits in batches of 1 or all at once
    rng = np.random.default_rng(7)
    n_s, n_a, n_o = 12, 3, 3
    t = rng.dirichlet(np.ones(n_s) * 0.2, size=(n_a, n_s))
    z = rng.dirichlet(np.ones(n_o), size=(n_a, n_s))
    m = TabularPOMDP(t, rng.normal(size=(n_s, n_a)), z, 0.95, np.full(n_s, 1.0 / n_s))
    runs = []
    for step in (lambda b, e: 1, lambda b, e: 1 << 16, solver_mod._next_batch):
        monkeypatch.setattr(solver_mod, "_next_batch", step)
        runs.append(SARSOPSolver(precision=1e-9, max_iterations=300).solve(m))
    first = runs[0]
    assert first.history[-1].beliefs > 1000  # past the initial capacity: the arrays grew
    for other in runs[1:]:
        assert other.iterations == first.iterations == 300
        np.testing.assert_array_equal(other.policy.alphas, first.policy.alphas)
        assert (other.lower, other.upper, other.backups) == (
            first.lower,
            first.upper,
            first.backups,
        )
