"""One agent setup and one build_agent for the simulator and the service."""

from __future__ import annotations

import numpy as np
import pytest

from apomdp.agent.schedule import Every
from apomdp.agent.setup import build_agent
from apomdp.beliefs.updaters import ExactObservation, NoisyObservation
from apomdp.config import registry
from apomdp.errors import ValidationError
from apomdp.learning.factored import FactoredCounts
from apomdp.learning.learners import Learning
from apomdp.scenarios import reduced, scenario_from_mapping
from apomdp.simulation.setup import agent_setup
from apomdp.solvers.qmdp import QMDPSolver

WITH_PARENTS = {
    "variables": {"mood": 2, "energy": 2},
    "actions": ["talk", "rest"],
    "values": "mood + energy",
    "parents": {"energy": ["mood", "energy"]},
}


def test_a_factored_learner_takes_the_scenario_parents_once():
    sc = scenario_from_mapping(WITH_PARENTS)
    setup = agent_setup(sc, registry.reward_family("isvr"), QMDPSolver(), Every(1),
                        learning=Learning(factored=True))  # fmt: skip
    assert setup.learning.parents == ((0,), (0, 1))
    agent = build_agent(setup, setup.reward.build(sc.value_array(), np.ones(1)))
    assert isinstance(agent.counts, FactoredCounts) and agent.counts.parents == ((0,), (0, 1))
    declared = Learning(factored=True, parents=((0,), (1,)))
    kept = agent_setup(sc, setup.reward, QMDPSolver(), Every(1), learning=declared)
    assert kept.learning.parents == ((0,), (1,))  # declared parents win


def test_the_updater_follows_how_the_user_is_observed():
    sc = reduced()
    family = registry.reward_family("isvr")
    exact = agent_setup(sc, family, QMDPSolver(), Every(1))
    noisy = agent_setup(sc, family, QMDPSolver(), Every(1), observation_accuracy=0.9)
    assert isinstance(exact.updater(), ExactObservation)
    z = noisy.updater()
    assert isinstance(z, NoisyObservation)
    assert z.observations.shape == (3, 9, 9)  # Z[a, s', o]
    np.testing.assert_allclose(z.observations[0, 0, 0], 0.81)  # both variables read right
    with pytest.raises(ValidationError, match="observation_accuracy: must be in"):
        agent_setup(sc, family, QMDPSolver(), Every(1), observation_accuracy=0.0)


def test_strategies_that_draw_need_their_streams():
    sc = reduced()
    psrl = agent_setup(sc, registry.reward_family("psrl"), QMDPSolver(), Every(1))
    values = np.full((1, 1, 9), 5.0)
    scheme = psrl.reward.build(values, np.ones((1, 1)))
    assert psrl.draws(scheme).planning and not psrl.draws(scheme).acting
    with pytest.raises(ValidationError, match="rng: psrl draws at random"):
        build_agent(psrl, scheme, batch=1)
    agent = build_agent(psrl, scheme, batch=1, rng=[np.random.default_rng(0)])
    assert agent.rng is not None and agent.rng.size == 1
    svr = agent_setup(sc, registry.reward_family("svr"), QMDPSolver(), Every(1))
    quiet = build_agent(
        svr, svr.reward.build(values, np.ones((1, 1))), 1, [np.random.default_rng(0)]
    )
    assert quiet.rng is None  # it never draws: no stream is held
