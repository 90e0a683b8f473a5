"""The strategy families in the loop (core/strategies)."""

import numpy as np
import pytest

from apomdp.agent.schedule import Every
from apomdp.errors import ValidationError
from apomdp.experiments.runner import trial_seeds
from apomdp.exploration.optimistic import RMaxReward
from apomdp.exploration.schemes import (
    PosteriorSamplingReward,
    TrueModelReward,
)
from apomdp.exploration.strategies import (
    CountBonusFamily,
    EpsilonGreedyFamily,
    InformationGainFamily,
    OracleFamily,
    PosteriorSamplingFamily,
    RMaxFamily,
)
from apomdp.learning.counts import TransitionCounts
from apomdp.rewards.bonuses import BEBBonus, MBIEBonus, ShapedReward
from apomdp.rewards.state_value import FixedReward, StateValueFamily
from apomdp.scenarios import builtin
from apomdp.simulation.episode import run_episodes
from apomdp.simulation.setup import agent_setup
from apomdp.solvers.qmdp import QMDPSolver

# --------------------------------------------------------------- strategies in the loop
SEEDS = trial_seeds(3, 0, 6)


def episodes(family, seeds=SEEDS, iterations=25):
    sc = builtin("reduced")
    return run_episodes(agent_setup(sc, family, QMDPSolver(), Every(1)), sc, iterations, seeds)


def test_zero_knobs_reduce_to_svr_exactly():
    svr = episodes(StateValueFamily("svr", 1, 0.0))
    for fam in (
        EpsilonGreedyFamily(0.0),
        CountBonusFamily(MBIEBonus(), 0.0),
        CountBonusFamily(BEBBonus(), 0.0),
        InformationGainFamily(0.0),
    ):
        got = episodes(fam)
        np.testing.assert_array_equal(got.actions, svr.actions, err_msg=fam.name)
        np.testing.assert_array_equal(got.states, svr.states, err_msg=fam.name)
        np.testing.assert_array_equal(got.true_values, svr.true_values)


def test_random_strategies_are_reproducible_and_batch_independent():
    for fam in (EpsilonGreedyFamily(0.3), PosteriorSamplingFamily(0.01)):
        a = episodes(fam)
        b = episodes(fam)
        np.testing.assert_array_equal(a.actions, b.actions)
        solo = episodes(fam, seeds=SEEDS[4:5])
        np.testing.assert_array_equal(a.actions[4], solo.actions[0], err_msg=fam.name)
        # The strategy's own draws do not shift the users or start states (paired with SVR).
        svr = episodes(StateValueFamily("svr", 1, 0.0))
        np.testing.assert_array_equal(a.states[:, 0], svr.states[:, 0])
        np.testing.assert_array_equal(a.values, svr.values)
    eg = episodes(EpsilonGreedyFamily(1.0), iterations=60)
    # epsilon = 1 acts uniformly at random: each of the 3 actions about a third of the time.
    freq = np.bincount(eg.actions.ravel(), minlength=3) / eg.actions.size
    np.testing.assert_allclose(freq, 1 / 3, atol=0.06)


VALUES = np.array([3.0, 10.0, 1.0, 7.0, 5.0])


def test_strategy_families_build_their_schemes():
    vals, w = VALUES[None, :], np.ones(1)
    assert isinstance(RMaxFamily(2.0, 0.9).build(vals, w), RMaxReward)
    assert RMaxFamily(2.0).params() == {"m": 2.0} and RMaxFamily().name == "rmax"
    assert isinstance(CountBonusFamily(BEBBonus(), 3.0).build(vals, w), ShapedReward)
    assert isinstance(
        PosteriorSamplingFamily(0.2).build_fixed(np.zeros((5, 2))), PosteriorSamplingReward
    )
    assert PosteriorSamplingFamily(0.2).params() == {"pseudo_count": 0.2}
    oracle = OracleFamily()
    assert oracle.name == "oracle" and oracle.needs_true_model
    scheme = oracle.build(vals, w)
    assert isinstance(scheme, TrueModelReward) and scheme.cold_start and not scheme.stochastic
    with pytest.raises(ValidationError, match="dynamics"):
        scheme.planning_model(TransitionCounts(5, 2), 0.9, None)
    for fam in (RMaxFamily(), CountBonusFamily(), InformationGainFamily(), EpsilonGreedyFamily()):
        assert fam.n_functions == 1 and fam.info_weight == 0.0 and not fam.needs_true_model
    assert isinstance(RMaxFamily().build_fixed(np.ones((5, 2))).base, FixedReward)
