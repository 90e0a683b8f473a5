"""SARSOP's warm start across re-plans: the previous plan re-valued under the new model."""

import numpy as np
import pytest

from apomdp.problem.model import TabularPOMDP
from apomdp.solvers.sarsop import SARSOPSolver, warm
from apomdp.solvers.sarsop.warm import controller_vectors
from tests.models import tiger
from tests.solvers.test_sarsop import (
    EXACT_CASES,
    TIGER_OPTIMUM,
    exact_value_2states,
    random_pomdp,
    tail,
)

HORIZON = 20


def nudged(m: TabularPOMDP, rng: np.random.Generator, size: float) -> TabularPOMDP:
    """A nearby model, as a re-plan sees: transitions mixed with random rows, rewards moved."""
    t = (1 - size) * m.transitions + size * rng.dirichlet(np.ones(2), size=m.transitions.shape[:2])
    r = m.rewards + size * rng.normal(size=m.rewards.shape) * 5
    return TabularPOMDP(t, r, m.Z, m.discount, m.b0)


def exact_on_grid(m: TabularPOMDP) -> tuple[np.ndarray, np.ndarray, float]:
    """Beliefs on a grid of the 2-state simplex, V*'s horizon-20 value there, and its error."""
    p = np.linspace(0.0, 1.0, 101)
    grid = np.stack([1 - p, p], axis=1)
    return grid, (grid @ exact_value_2states(m, HORIZON).T).max(axis=1), tail(m, HORIZON)


@pytest.mark.parametrize(("n_a", "n_o", "seed"), EXACT_CASES[:5])
def test_bounds_bracket_the_exact_value_after_every_warm_replan(n_a, n_o, seed):
    rng = np.random.default_rng(100 + seed)
    m = random_pomdp(seed, n_a, n_o, gamma=0.5)
    solver = SARSOPSolver(precision=1e-4, max_iterations=40)
    prev = solver.solve(m)
    used = 0
    for _ in range(6):
        m = nudged(m, rng, 0.15)
        grid, exact, eps = exact_on_grid(m)
        v_exact = float((exact_value_2states(m, HORIZON) @ m.b0).max())
        # the re-valued plan alone: every vector is below V* everywhere on the simplex
        vecs, acts, wit = controller_vectors(
            m, prev.policy.alphas, prev.policy.actions, prev.beliefs, 1e-4
        )
        used += len(vecs)
        assert len(vecs) == len(acts) == len(wit) >= 1
        assert np.all(grid @ vecs.T <= exact[:, None] + eps + 1e-9)
        # and the warm-started solve: its bounds bracket V*(b0), its policy is below V*
        res = solver.solve(m, previous=prev)
        assert res.lower <= v_exact + eps + 1e-9
        assert res.upper >= v_exact - eps - 1e-9
        assert np.all(grid @ res.policy.alphas.T <= exact[:, None] + eps + 1e-9)
        prev = res
    assert used >= 6


def test_an_unchanged_model_keeps_its_value_from_the_start():
    # Tiger: the previous solve converged, so its plan re-valued under the same model is worth
    # at least what it was at the root (within the certified shift, a tenth of the precision),
    # before any new backup (its exact value, below the optimum); a cold start begins from
    # the blind "listen forever" value, -20
    m = tiger()
    solver = SARSOPSolver(precision=1e-4)
    prev = solver.solve(m)
    assert prev.converged
    vecs, _, _ = controller_vectors(m, prev.policy.alphas, prev.policy.actions, prev.beliefs, 1e-4)
    revalued = float((vecs @ m.b0).max())
    assert prev.lower - 1e-5 <= revalued <= TIGER_OPTIMUM + 1e-6
    warm = solver.solve(m, previous=prev)
    cold = solver.solve(m)
    assert warm.history[0].lower >= prev.lower - 1e-5  # before the first trial
    assert cold.history[0].lower < 0.0
    # the upper bound sets the pace on Tiger (40 trials either way since trials back up on
    # the way down too): the warm start must not cost trials
    assert warm.iterations <= cold.iterations
    assert warm.lower <= TIGER_OPTIMUM + 1e-6 <= warm.upper + 2e-6


def test_the_certified_shift_is_hand_checkable_on_a_one_state_chain(monkeypatch):
    # one state, one action, one observation, reward 1, gamma 0.9: V* = 10
    m = TabularPOMDP(np.ones((1, 1, 1)), np.ones((1, 1)), np.ones((1, 1, 1)), 0.9)
    old, act, where = np.array([[12.0]]), np.array([0]), np.ones((1, 1))
    # a small controller is solved exactly: 1 / (1 - 0.9) = 10, and B(10) = 10: no shift
    vecs, acts, wit = controller_vectors(m, old, act, where, 1.0)
    assert acts.tolist() == [0] and wit.tolist() == [[1.0]]
    assert float(vecs[0, 0]) == pytest.approx(10.0, abs=1e-12)
    # iterated instead (as large controllers are): an old vector valued 12 (too high for this
    # model) iterates down, 1 + 0.9 * 12 = 11.8 (it fell 0.2); after n steps V_n = 10 + 2 *
    # 0.9**n, the n-th step fell 0.2 * 0.9**(n-1), and the certified value is V_n - (0.9 /
    # 0.1) * fall = 10 + 2 * 0.9**n - 1.8 * 0.9**(n-1) < 10
    monkeypatch.setattr(warm, "EXACT_UNKNOWNS", 0)
    v = float(controller_vectors(m, old, act, where, 1.0)[0][0, 0])
    assert v <= 10.0 + 1e-12
    # it stops once the shift 9 * fall is at most 0.1 (precision 1): fall = 0.2 * 0.9**(n-1)
    n = next(k for k in range(1, 100) if 9 * 0.2 * 0.9 ** (k - 1) <= 0.1)
    assert v == pytest.approx(10 + 2 * 0.9**n - 9 * 0.2 * 0.9 ** (n - 1), abs=1e-12)
    # a vector valued too low only rises: no shift, and it is below V* as it stands
    low = float(controller_vectors(m, np.array([[5.0]]), act, where, 1.0)[0][0, 0])
    assert low == pytest.approx(1 + 0.9 * 5.0) and low < 10.0


def test_a_previous_plan_of_other_sizes_is_ignored():
    m = random_pomdp(0, 2, 2, gamma=0.5)
    rng = np.random.default_rng(0)
    other = TabularPOMDP(  # 3 states
        rng.dirichlet(np.ones(3), size=(2, 3)),
        rng.normal(size=(3, 2)),
        rng.dirichlet(np.ones(2), size=(2, 3)),
        0.5,
    )
    solver = SARSOPSolver(precision=1e-4)
    prev = solver.solve(other)
    res = solver.solve(m, previous=prev)
    cold = solver.solve(m)
    assert (res.lower, res.upper, res.iterations) == (cold.lower, cold.upper, cold.iterations)
