import numpy as np
import pytest

from apomdp.experiments.metrics import summarize, trial_metrics
from apomdp.problem.values import state_ranks, top_k_mask
from apomdp.simulation.episode import EpisodeBatch


def test_top_k_ties_go_to_the_higher_index():
    v = np.array([[5.0, 9.0, 5.0, 5.0, 1.0]])
    np.testing.assert_array_equal(top_k_mask(v, 3)[0], [False, True, True, True, False])
    np.testing.assert_array_equal(state_ranks(v)[0], [3, 0, 2, 1, 4])


def test_trial_metrics_hand_computed():
    # one trial, 4 steps over 4 states; V1 = [1, 2, 3, 4], V2 = [4, 0, 0, 0], weights (0.5, 0.5)
    # ranking by V1 + V2 = [5, 2, 3, 4]: ranks [0, 3, 2, 1]; objective = [2.5, 1, 1.5, 2]
    values = np.array([[[1.0, 2.0, 3.0, 4.0], [4.0, 0.0, 0.0, 0.0]]])
    states = np.array([[0, 1, 3, 3, 2]])
    objective = np.array([2.5, 1.0, 1.5, 2.0])
    batch = EpisodeBatch(
        states=states,
        actions=np.zeros((1, 4), dtype=np.int64),
        rewards=np.array([[1.0, -2.0, 0.5, 3.0]]),
        entropy=np.array([[2.0, 1.5, 1.0, 0.75]]),
        ranks=np.array([[0, 3, 1, 1]]),
        true_values=objective[states[:, :4]],
        impacts=objective[states[:, 1:]] - objective[states[:, :4]],
        values=values,
        weights=np.array([[0.5, 0.5]]),
        replans=4,
        seconds=2.0,
    )
    m = trial_metrics(batch)
    assert m["cumulative_reward"][0] == pytest.approx(2.5)
    # ranking by V1 + V2 = [5, 2, 3, 4]: top 3 = {0, 3, 2}; visited 0, 1, 3, 3 -> 3 of 4
    assert m["top3_percent"][0] == pytest.approx(75.0)
    assert m["final_entropy"][0] == pytest.approx(0.75)
    # objective 0.5*V1 + 0.5*V2 = [2.5, 1, 1.5, 2]: impact V(s_end) - V(s_0) = 1.5 - 2.5
    assert m["true_impact"][0] == pytest.approx(-1.0)
    assert m["mean_value"][0] == pytest.approx((2.5 + 1 + 2 + 2) / 4)
    assert m["trial_seconds"][0] == pytest.approx(2.0)
    s = summarize({"x": np.array([1.0, 3.0])})["x"]
    assert (s.mean, s.std, s.n) == (2.0, 1.0, 2)


def test_top_value_mask_counts_every_state_tied_with_the_third_best():
    from apomdp.problem.values import top_value_mask

    v = np.array([[5.0, 5.0, 5.0, 5.0, 1.0, 0.0], [9.0, 8.0, 7.0, 7.0, 7.0, 1.0]])
    np.testing.assert_array_equal(
        top_value_mask(v),
        [[True, True, True, True, False, False], [True, True, True, True, True, False]],
    )
    # distinct values: exactly the three best (what t_3 counts)
    np.testing.assert_array_equal(top_value_mask(np.array([[3.0, 1.0, 4.0, 2.0]]))[0], [1, 0, 1, 1])
    # fewer states than 3: every state
    assert top_value_mask(np.array([[1.0, 2.0]])).all()


def test_top_value_percent_hand_computed_with_ties():
    # V = [5, 5, 5, 5, 1, 0]: the third-largest value is 5, so states 0..3 count; t_3 (ties to
    # the higher index) counts only states 3, 2, 1. Steps visit 0, 3, 4, 0, 5 -> 3 of 5 steps
    # in the top-value states (60 %), 1 of 5 among the ranked top 3 (20 %).
    values = np.array([[[5.0, 5.0, 5.0, 5.0, 1.0, 0.0]]])
    states = np.array([[0, 3, 4, 0, 5, 5]])
    ranks = state_ranks(values.sum(axis=1))
    np.testing.assert_array_equal(ranks[0], [3, 2, 1, 0, 4, 5])
    v = values[0, 0]
    kwargs = dict(
        states=states,
        actions=np.zeros((1, 5), dtype=np.int64),
        rewards=np.zeros((1, 5)),
        entropy=np.ones((1, 5)),
        ranks=ranks[0][states[:, :5]],
        true_values=v[states[:, :5]],
        impacts=v[states[:, 1:]] - v[states[:, :5]],
        values=values,
        weights=np.ones((1, 1)),
        replans=5,
        seconds=1.0,
    )
    recorded = EpisodeBatch(**kwargs, top_values=np.array([[True, True, False, True, False]]))
    derived = EpisodeBatch(**kwargs)  # not recorded: from the (never redrawn) values
    for batch in (recorded, derived):
        m = trial_metrics(batch)
        assert m["top_value_percent"][0] == pytest.approx(60.0)
        assert m["top3_percent"][0] == pytest.approx(20.0)


def test_run_episodes_records_the_top_value_states_of_the_real_scenario():
    from apomdp.config import registry
    from apomdp.experiments.condition import Condition
    from apomdp.experiments.runner import run_chunk

    sc = registry.scenario("real")  # V = 10 * satisfaction: nine states tie at 30
    cond = Condition(sc, registry.reward_family("isvr"), trials=3, iterations=20)
    batch = run_chunk(cond, 0, 3, on_step=lambda _: None)
    best = sc.values[0].values == 30.0
    assert best.sum() == 9
    visited = batch.states[:, :-1]
    np.testing.assert_array_equal(batch.top_values, best[visited])
    m = trial_metrics(batch)
    np.testing.assert_array_equal(m["top_value_percent"], 100.0 * best[visited].mean(axis=1))
    assert (m["top_value_percent"] >= m["top3_percent"]).all()


def test_top_values_follow_redrawn_value_functions():
    from apomdp.config import registry
    from apomdp.experiments.condition import Condition
    from apomdp.experiments.runner import run_chunk
    from apomdp.problem.values import top_value_mask

    sc = registry.scenario("reduced")
    cond = Condition(sc, registry.reward_family("svr"), trials=4, iterations=40, value_period=5)
    batch = run_chunk(cond, 0, 4, on_step=lambda _: None)
    assert batch.top_values is not None
    # the ranked top 3 are always among the top-value states
    assert batch.top_values[batch.ranks < 3].all()
    # the first period uses the initial V; later periods use the redrawn ones
    initial = np.take_along_axis(top_value_mask(batch.values.sum(axis=1)), batch.states, axis=1)
    np.testing.assert_array_equal(batch.top_values[:, :5], initial[:, :5])
    assert (batch.top_values[:, 5:] != initial[:, 5:40]).any()
