import time

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.problem.model import TabularPOMDP
from apomdp.solvers.mdp import PolicyIteration, ValueIteration
from apomdp.solvers.qmdp import QMDPSolver
from tests.models import tiger


def test_qmdp_on_tiger_hand_computed():
    # Knowing the state, open the other door every step: V*(s) = 10 / (1 - 0.95) = 200.
    # Q(s, listen) = -1 + 0.95 * 200 = 189; Q(tiger-left, open-left) = -100 + 190 = 90.
    res = QMDPSolver(PolicyIteration()).solve(tiger())
    q = res.policy.alphas.T
    np.testing.assert_allclose(q, [[189, 90, 200], [189, 200, 90]], atol=1e-9)
    assert float(res.policy.value([0.5, 0.5])) == pytest.approx(189.0)
    assert int(res.policy.action([0.5, 0.5])) == 0  # listen
    assert int(res.policy.action([0.02, 0.98])) == 1


def test_qmdp_equals_value_iteration_on_fully_observable_models():
    rng = np.random.default_rng(11)
    n_s, n_a = 7, 3
    t = rng.dirichlet(np.ones(n_s), size=(n_a, n_s))
    r = rng.normal(size=(n_s, n_a))
    model = TabularPOMDP(t, r, discount=0.9)
    exact = QMDPSolver(ValueIteration(1e-12, 10_000)).solve(model)
    auto = QMDPSolver().solve(model)  # exact policy iteration at this size
    np.testing.assert_allclose(auto.policy.alphas, exact.policy.alphas, atol=1e-9)
    for s in range(n_s):
        point = np.eye(n_s)[s]
        assert float(auto.policy.value(point)) == pytest.approx(
            float(exact.mdp.values[s]), abs=1e-9
        )
    # the paper's QMDP: value iteration from zero until the residual is below 1e-3;
    # then |Q - Q*| <= gamma / (1 - gamma) * residual.
    paper = QMDPSolver(ValueIteration(), warm_start=False).solve(model)
    assert paper.mdp.residual < 1e-3
    bound = 0.9 / (1 - 0.9) * float(paper.mdp.residual)
    assert 0 < np.abs(paper.policy.alphas - exact.policy.alphas).max() <= bound


def test_warm_start_is_used_only_when_enabled():
    model = tiger()
    vi = ValueIteration(1e-6, 10_000)
    first = QMDPSolver(vi).solve(model)
    warm = QMDPSolver(vi).solve(model, previous=first)
    cold = QMDPSolver(vi, warm_start=False).solve(model, previous=first)
    assert warm.mdp.iterations == 1
    assert cold.mdp.iterations == first.mdp.iterations


def test_qmdp_says_why_it_stopped():
    m = tiger()
    # value iteration from zero on Tiger: after k sweeps the change is ~0.95^k times the first
    # sweep's (10 here), so the paper's 100-sweep cap (0.95^100 * 10 ~ 0.06) stops it before
    # its 1e-3 tolerance
    capped = QMDPSolver(ValueIteration(tolerance=1e-3, max_iterations=100)).solve(m)
    assert capped.stopped == "max_iterations"
    info = capped.info()
    assert info["solver"] == "qmdp" and info["stopped"] == "max_iterations"
    assert info["iterations"] == 100 and info["residual"] >= 1e-3
    assert info["seconds"] == capped.seconds
    # with room it converges: log(1e-3 / 10) / log(0.95) ~ 180 sweeps
    free = QMDPSolver(ValueIteration(tolerance=1e-3, max_iterations=1000)).solve(m)
    assert free.stopped == "converged" and 150 < free.info()["iterations"] < 250
    assert free.info()["residual"] < 1e-3
    exact = QMDPSolver(PolicyIteration()).solve(m)
    assert exact.stopped == "converged" and exact.info()["residual"] < 1e-9
    assert QMDPSolver(PolicyIteration(max_iterations=1)).solve(m).stopped == "max_iterations"


def test_a_time_limit_stops_qmdp_with_its_last_iterate():
    m = tiger()
    slow = ValueIteration(tolerance=1e-300, max_iterations=10_000_000)  # hours without a limit
    t0 = time.perf_counter()
    res = QMDPSolver(slow, time_limit=0.2).plan(m.operator, m.rewards, 0.9999999999)
    took = time.perf_counter() - t0
    assert res.stopped == "timeout" and res.info()["stopped"] == "timeout"
    assert 0.2 <= took < 5.0 and 1 < res.info()["iterations"] < 10_000_000
    # within its limit a solve is the same as without one
    free = QMDPSolver(ValueIteration(1e-3, 1000)).solve(m)
    limited = QMDPSolver(ValueIteration(1e-3, 1000), time_limit=3600.0).solve(m)
    np.testing.assert_array_equal(free.policy.alphas, limited.policy.alphas)
    assert limited.stopped == "converged"


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), "10"])
def test_a_time_limit_must_be_positive_seconds(bad):
    with pytest.raises(ValidationError, match=r"^time_limit: must be > 0 seconds"):
        QMDPSolver(time_limit=bad)
