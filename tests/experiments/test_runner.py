import math

import numpy as np
import pytest

from apomdp.agent.schedule import Every
from apomdp.experiments.condition import Condition
from apomdp.experiments.runner import LocalRunner, chunks
from apomdp.rewards.state_value import StateValueFamily
from apomdp.scenarios import real, reduced
from apomdp.simulation.episode import run_episodes
from apomdp.simulation.setup import agent_setup
from apomdp.simulation.users import StochasticUsers
from apomdp.solvers.mdp import ValueIteration
from apomdp.solvers.qmdp import QMDPSolver

ISVR = StateValueFamily("isvr", 1, 1.0)
MSVR = StateValueFamily("msvr", 3, 1.0)


def cond(**kw):
    base = dict(scenario=reduced(), reward=ISVR, trials=24, iterations=30, seed=42)
    base.update(kw)
    return Condition(**base)


def same(a, b):
    for name in ("states", "actions", "rewards", "entropy", "values", "weights"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for k in a.metrics:
        if k != "trial_seconds":
            assert np.array_equal(a.metrics[k], b.metrics[k]), k


def test_chunks_cover_every_trial():
    assert chunks(10, 3) == [(0, 3), (3, 7), (7, 10)]
    assert chunks(2, 4) == [(0, 1), (1, 2)]
    assert chunks(1200, 2, 500) == [(0, 400), (400, 800), (800, 1200)]


@pytest.mark.parametrize("reward", [ISVR, MSVR])
def test_results_do_not_depend_on_batching_or_workers(reward):
    c = cond(reward=reward)
    with LocalRunner(workers=1) as r1:
        one = r1.run(c)
    with LocalRunner(workers=1, max_chunk=5) as r5:
        small = r5.run(c)
    with LocalRunner(workers=2) as r2:
        two = r2.run(c)
    same(one, small)
    same(one, two)


def test_same_seed_same_results_other_seed_other_results():
    with LocalRunner(workers=1) as r:
        a, b, c = r.run(cond()), r.run(cond()), r.run(cond(seed=43))
    same(a, b)
    assert not np.array_equal(a.states, c.states)


def test_vi_and_stochastic_users_are_seeded_too():
    c = cond(planner=QMDPSolver(ValueIteration()), users=StochasticUsers(support=2))
    with LocalRunner(workers=1) as r1, LocalRunner(workers=1, max_chunk=7) as r7:
        same(r1.run(c), r7.run(c))


def test_episode_series_are_consistent():
    seeds = [np.random.SeedSequence(1, spawn_key=(i,)) for i in range(5)]
    eb = run_episodes(agent_setup(reduced(), ISVR, QMDPSolver(), Every(1)), reduced(), 20, seeds)
    assert eb.states.shape == (5, 21) and eb.actions.shape == (5, 20)
    np.testing.assert_allclose(eb.entropy[:, 0], math.log2(9))  # prior-only model
    assert np.all(np.diff(eb.entropy, axis=1) <= 1e-12)  # deterministic users: entropy never grows
    assert eb.replans == 19  # every step but the last
    # fixed-V scenario: every trial has V = 10 * satisfaction
    fixed = run_episodes(agent_setup(real(), ISVR, QMDPSolver(), Every(5)), real(), 10, seeds)
    np.testing.assert_array_equal(fixed.values[:, 0], np.broadcast_to(fixed.values[0, 0], (5, 27)))


def test_isvr_reproduces_the_paper_within_sampling_error():
    # Paper Table 1, QMDP ISVR t_c=1: t_3 = 71.069 ± 19.727 %, final H(T) = 0.697 ± 0.477.
    with LocalRunner(workers=1) as r:
        res = r.run(cond(trials=400, iterations=100, seed=7))
    s = res.summary()
    assert abs(s["top3_percent"].mean - 71.069) < 4 * math.hypot(
        s["top3_percent"].sem, 19.727 / 31.6
    )
    assert abs(s["final_entropy"].mean - 0.697) < 0.1
    with LocalRunner(workers=1) as r:
        svr = r.run(cond(trials=400, iterations=100, seed=7, reward=StateValueFamily("svr")))
    assert svr.summary()["top3_percent"].mean < s["top3_percent"].mean - 5
    assert svr.summary()["final_entropy"].mean > 2.0


def test_per_step_series_match_an_independent_computation():
    with LocalRunner(workers=1) as r:
        res = r.run(cond(reward=MSVR, trials=10))
    rows = np.arange(10)[:, None]
    n = res.actions.shape[1]
    rank_sum = res.values.sum(axis=1)
    objective = (res.weights[:, :, None] * res.values).sum(axis=1)
    for b in range(10):
        order = sorted(range(9), key=lambda s: (rank_sum[b, s], s), reverse=True)
        np.testing.assert_array_equal(res.ranks[b], [order.index(s) for s in res.states[b, :n]])
    v_path = objective[rows, res.states]
    np.testing.assert_allclose(res.true_values, v_path[:, :n])
    np.testing.assert_allclose(res.metrics["true_impact"], v_path[:, -1] - v_path[:, 0], atol=1e-9)


def test_value_period_redraws_the_value_functions():
    with LocalRunner(workers=1) as r:
        fixed = r.run(cond(trials=10))
        moving = r.run(cond(trials=10, value_period=10))
    # identical until the first redraw, then the objective of a state changes
    np.testing.assert_array_equal(fixed.actions[:, :10], moving.actions[:, :10])
    assert not np.array_equal(fixed.true_values[:, 10:], moving.true_values[:, 10:])
    with pytest.raises(Exception, match="value_period"):
        cond(value_period=-1)
