import numpy as np
import pytest

from apomdp.core.values import state_ranks, top_k_mask
from apomdp.experiments.metrics import summarize, trial_metrics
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
