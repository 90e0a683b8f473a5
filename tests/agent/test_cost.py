"""The solve estimate (issue 33, item 3): the sweep bound, the estimates, the time limit."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apomdp.agent.cost import (
    EXPECTED_EVALUATIONS,
    evaluation_seconds,
    limited,
    solve_cost,
    vi_sweeps,
)
from apomdp.config.session import SessionConfig
from apomdp.config.session_setup import pin_defaults, resolve, with_seed
from apomdp.problem.observation import FactoredObservationModel
from apomdp.problem.transitions import DenseTransitions
from apomdp.solvers.mdp import ValueIteration
from apomdp.solvers.qmdp import QMDPSolver
from apomdp.solvers.sarsop import SARSOPSolver

RUINOUS = {
    "scenario": "full", "mdp_solver": "vi", "vi_tolerance": 1e-300,
    "vi_max_iterations": 10_000_000, "discount": 0.9999999999, "replan": "sync",
}  # fmt: skip


def setup_of(config):
    return resolve(pin_defaults(with_seed(SessionConfig.from_mapping(config))))


def test_the_sweep_bound_by_hand():
    # 1 + ln(1e-3) / ln(0.5) = 10.97: sweep 11 changes V by at most 0.5**10 < 1e-3
    assert vi_sweeps(1e-3, 10**6, 0.5, 1.0) == 11
    assert vi_sweeps(1e-3, 5, 0.5, 1.0) == 5  # the cap binds
    assert vi_sweeps(1e-3, 10**6, 0.95, 0.5e-3) == 1  # the first sweep is within tolerance
    assert vi_sweeps(1e-3, 10**6, 0.0, 10.0) == 2  # gamma = 0: V_2 = V_1
    # the ruinous create: only the cap stops it
    assert vi_sweeps(1e-300, 10**7, 0.9999999999, 99.0) == 10**7


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10**6), st.integers(1, 6), st.integers(1, 3),
       st.sampled_from([0.0, 0.3, 0.9, 0.99]), st.sampled_from([1e-2, 1e-4, 1e-8]))  # fmt: skip
def test_cold_value_iteration_never_needs_more_sweeps_than_the_bound(seed, n_s, n_a, gamma, tol):
    rng = np.random.default_rng(seed)
    t = rng.dirichlet(np.ones(n_s), size=(n_a, n_s))
    r = rng.normal(size=(n_s, n_a)) * 10
    sol = ValueIteration(tolerance=tol, max_iterations=100_000).solve(DenseTransitions(t), r, gamma)
    bound = vi_sweeps(tol, 100_000, gamma, float(np.abs(r).max()))
    assert int(sol.iterations) <= bound


def test_the_estimates_of_the_paper_and_of_the_ruinous_create():
    paper = setup_of({"scenario": "full"})
    cost = solve_cost(paper.agent, paper.scheme(), 99.0)
    assert cost.seconds is not None and cost.seconds < 1.0
    assert cost.what.startswith("value iteration: up to 100 sweeps of ")
    ruin = setup_of(RUINOUS)
    cost = solve_cost(ruin.agent, ruin.scheme(), 99.0)
    # ten million sweeps of the full model: a sweep is far above a microsecond
    assert cost.seconds is not None and cost.seconds > 60
    assert cost.limits[0] == "max_iterations"
    assert "up to 10000000 sweeps" in cost.what


def test_policy_iteration_is_estimated_from_timed_evaluations():
    s = setup_of({"scenario": "full", "mdp_solver": "pi"})
    cost = solve_cost(s.agent, s.scheme(), 99.0)
    each = evaluation_seconds(243)
    assert cost.seconds == pytest.approx(EXPECTED_EVALUATIONS * each)
    assert cost.limits == ("mdp_solver", "n_states")
    # above the timed size the cost grows with S**3
    assert evaluation_seconds(3072) == pytest.approx(evaluation_seconds(384) * 8**3)


#: 343 states: above SARSOP's exact-MDP size (observed exactly: value iteration).
BIG = {"variables": {"a": 7, "b": 7, "c": 7}, "actions": ["x", "y"], "values": "a + b - c"}


def noisy(setup):
    """``setup``'s agent with a sensor that misreads each variable 10 % of the time."""
    space = setup.agent.space
    mats = tuple(
        np.full((n, n), 0.1 / (n - 1)) + np.eye(n) * (0.9 - 0.1 / (n - 1)) for n in space.levels
    )
    return dataclasses.replace(setup.agent, observation=FactoredObservationModel(space, mats))


def test_sarsop_is_bounded_by_its_timeout_or_not_at_all():
    timed = setup_of({"scenario": BIG, "solver": "sarsop", "timeout": 60})
    cost = solve_cost(noisy(timed), timed.scheme(), 19.0)
    assert (cost.seconds, cost.limits) == (60, ("timeout",))
    free = setup_of({"scenario": BIG, "solver": "sarsop"})
    assert solve_cost(noisy(free), free.scheme(), 19.0).seconds is None
    # observed exactly above the exact size: value iteration to SARSOP's precision, timed
    observed = solve_cost(timed.agent, timed.scheme(), 19.0)
    assert observed.seconds is not None and observed.seconds < 1.0
    assert observed.limits == ("precision", "discount", "timeout")
    assert observed.what.startswith("SARSOP observed exactly: value iteration: up to ")
    # a timeout below that estimate bounds it instead
    short = setup_of({"scenario": BIG, "solver": "sarsop", "timeout": 1e-6})
    assert solve_cost(short.agent, short.scheme(), 19.0).seconds == 1e-6
    exact = setup_of({"scenario": "full", "solver": "sarsop", "timeout": 60})
    assert solve_cost(exact.agent, exact.scheme(), 99.0).limits[0] == "mdp_solver"


def test_limited_sets_the_tighter_time_limit():
    assert limited(QMDPSolver(), 30.0) == QMDPSolver(time_limit=30.0)
    assert limited(QMDPSolver(time_limit=5.0), 30.0) == QMDPSolver(time_limit=5.0)
    assert limited(SARSOPSolver(timeout=60.0), 30.0).time_limit == 30.0
    assert limited(QMDPSolver(), None) == QMDPSolver()

    class Own:  # a planner of one's own is left alone
        name = "own"

    own = Own()
    assert limited(own, 30.0) is own  # type: ignore[arg-type]


def test_a_time_limit_stops_the_first_solve_of_a_ruinous_session():
    config = pin_defaults(with_seed(SessionConfig.from_mapping(RUINOUS)))
    s = resolve(config, time_limit=0.3)
    t0 = time.perf_counter()
    agent = s.build_agent()  # solves the initial policy: ten minutes without the limit
    took = time.perf_counter() - t0
    info = agent.plan_result.info()
    assert info["stopped"] == "timeout" and 0.3 <= took < 5.0
    assert math.isfinite(info["residual"]) and info["iterations"] > 1
