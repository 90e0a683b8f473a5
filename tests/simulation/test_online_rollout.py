"""Evaluating an online planner: episodes, terminal states, reproducibility, hand values."""

from __future__ import annotations

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.formats.pomdp_file import read_pomdp
from apomdp.problem.generative import TabularGenerative
from apomdp.problem.model import TabularPOMDP
from apomdp.simulation.online_rollout import evaluate_online, terminal_states
from apomdp.solvers.pomcp import POMCP
from apomdp.solvers.qmdp import QMDPSolver
from tests.paths import BENCHMARKS


def one_state(gamma: float = 0.9) -> TabularPOMDP:
    """One state, two actions: 'work' earns 1, 'rest' 0; nothing to learn."""
    return TabularPOMDP(np.ones((2, 1, 1)), np.array([[1.0, 0.0]]), discount=gamma)


def test_the_return_of_an_obvious_policy_is_the_geometric_sum():
    m = one_state()
    leaf = QMDPSolver().solve(m).policy  # exact here: V = 1 / (1 - 0.9) = 10
    planner = POMCP(m, c=1.0, simulations=50, max_depth=30, rollout=leaf, seed=0)
    ev = evaluate_online(planner, 3, seed=1)
    g = 0.9
    assert ev.returns.mean == pytest.approx((1 - g**30) / (1 - g), abs=1e-12)
    assert ev.returns.ci95 == 0.0 and ev.returns.horizon == 30
    assert ev.decisions == 3 * 30
    assert ev.simulations_per_second > 0 and ev.seconds_per_decision > 0


def test_an_episode_ends_in_a_state_nothing_more_can_be_earned_from():
    # state 1 absorbs with reward 0 whatever the action; 'go' from 0 earns 5 and ends there
    t = np.array([[[0.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]]])  # go, stay
    r = np.array([[5.0, 0.0], [0.0, 0.0]])
    m = TabularPOMDP(t, r, discount=0.95, initial_belief=np.array([1.0, 0.0]))
    assert terminal_states(TabularGenerative.from_model(m)).tolist() == [False, True]
    ev = evaluate_online(POMCP(m, c=5.0, simulations=200, seed=2), 4, seed=0)
    assert ev.returns.mean == 5.0 and ev.decisions == 4 and ev.returns.horizon == 1


@pytest.mark.skipif(not BENCHMARKS.is_dir(), reason="benchmark folder missing")
def test_rocksamples_exit_is_its_one_terminal_state_and_runs_repeat_by_seed():
    m = read_pomdp(BENCHMARKS / "RockSample_4_4.pomdp").model
    done = terminal_states(TabularGenerative.from_model(m))
    assert done.sum() == 1 and m.state_names is not None
    assert m.state_names[int(np.flatnonzero(done)[0])] == "st"
    tiger = read_pomdp(BENCHMARKS / "Tiger.pomdp").model

    def run(env_seed: int) -> tuple[float, int]:
        ev = evaluate_online(POMCP(tiger, c=40.0, simulations=300, seed=7), 5, seed=env_seed)
        return ev.returns.mean, ev.decisions

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_bad_arguments_are_refused_naming_the_field():
    planner = POMCP(one_state(), c=1.0, simulations=10, max_depth=3, seed=0)
    for bad in (1, 0, True, 2.0):
        with pytest.raises(ValidationError, match=r"^episodes: needs at least 2 episodes"):
            evaluate_online(planner, bad)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match=r"^seed: must be an integer in 0\.\."):
        evaluate_online(planner, 2, seed=-1)


def test_an_episode_whose_particles_cannot_explain_an_observation_ends_counted():
    """Two states that stay and are observed exactly; one particle: whenever it is the wrong
    state, the first observation cannot be explained (probability 0 from the belief)."""
    t = np.broadcast_to(np.eye(2), (2, 2, 2)).copy()
    m = TabularPOMDP(t, np.array([[1.0, 0.0], [0.0, 1.0]]), discount=0.9)
    planner = POMCP(m, c=1.0, simulations=20, max_depth=5, particles=1, seed=4)
    ev = evaluate_online(planner, 40, seed=5)
    assert 5 <= ev.deprived <= 35  # about half the episodes start on the wrong particle
    assert ev.decisions == 5 * (40 - ev.deprived) + ev.deprived  # deprived: one decision each
