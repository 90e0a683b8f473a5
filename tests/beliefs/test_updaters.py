"""Belief updaters: the paper's exact observation and the noisy observation, by hand."""

from __future__ import annotations

import numpy as np
import pytest

from apomdp.beliefs.bayes import PointBeliefSmoothing
from apomdp.beliefs.updaters import ExactObservation, NoisyObservation
from apomdp.errors import ValidationError
from apomdp.learning.counts import TransitionCounts


def test_exact_observation_learns_the_transition_and_smooths_the_state():
    up = ExactObservation(3, PointBeliefSmoothing(1000.0, 1e-3))
    model = TransitionCounts(3, 2)
    b0 = up.start(np.asarray(1), 3)
    np.testing.assert_allclose(b0, np.array([1e-3, 1000, 1e-3]) / 1000.002)
    step = up.update(model, b0, np.asarray(1), np.asarray(0), np.asarray(2))
    s = step.samples
    assert (int(s.state), int(s.action), int(s.next_state), s.weight) == (1, 0, 2, 1.0)
    np.testing.assert_allclose(step.belief, np.array([1e-3, 1e-3, 1000]) / 1000.002)
    r = np.arange(6.0).reshape(3, 2)
    assert float(up.expected_reward(r, step.belief, np.asarray(2), np.asarray(1))) == 5.0
    assert up.observations is None
    with pytest.raises(ValidationError, match=r"observation: must have shape \(2,\)"):
        up.check([0, 1, 2], (2,))


def test_noisy_observation_posterior_and_expected_counts_on_a_batch():
    # Two users, 2 states, 1 action; the sensor of action 0 reads correctly with p = 0.9.
    z = np.array([[[0.9, 0.1], [0.1, 0.9]]])
    up = NoisyObservation(z, min_weight=0.05)
    model = TransitionCounts(2, 1, prior=1.0, batch=2)
    model.record([0, 0], [0, 0], [1, 1])  # each user saw 0 -> 1 once: T(.|0) = (1/3, 2/3)
    belief = np.array([[1.0, 0.0], [0.5, 0.5]])
    step = up.update(model, belief, np.array([0, 0]), np.array([0, 0]), np.array([1, 0]))
    t = np.array([[1 / 3, 2 / 3], [1 / 2, 1 / 2]])  # P(s' | s), rows s
    for b, o in ((0, 1), (1, 0)):
        joint = belief[b][:, None] * t * z[0, :, o][None, :]
        joint /= joint.sum()
        np.testing.assert_allclose(step.belief[b], joint.sum(axis=0))
        kept = np.where(joint >= 0.05, joint, 0.0)
        kept /= kept.sum()
        mine = step.samples.trial == b
        cells = np.zeros((2, 2))
        np.add.at(cells, (step.samples.state[mine], step.samples.next_state[mine]),
                  np.asarray(step.samples.weight)[mine])  # fmt: skip
        np.testing.assert_allclose(cells, kept)


def test_noisy_observation_refuses_bad_models_and_impossible_readings():
    with pytest.raises(ValidationError, match="observations: must have shape"):
        NoisyObservation(np.eye(2))
    with pytest.raises(ValidationError, match="observations: row"):
        NoisyObservation(np.array([[[0.5, 0.6], [0.5, 0.5]]]))
    up = NoisyObservation(np.array([[[1.0, 0.0], [1.0, 0.0]]]))  # reading 1 never happens
    model = TransitionCounts(2, 1)
    with pytest.raises(ValidationError, match="observation: has probability zero"):
        up.update(model, np.array([0.5, 0.5]), np.asarray(0), np.asarray(0), np.asarray(1))
