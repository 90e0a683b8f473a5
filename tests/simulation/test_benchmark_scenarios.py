"""RiverSwim, SixArms and Chain against their published definitions."""

import numpy as np
import pytest

from apomdp.agent.schedule import Every
from apomdp.errors import ValidationError
from apomdp.experiments.runner import trial_seeds
from apomdp.exploration.strategies import EpsilonGreedyFamily, OracleFamily
from apomdp.problem.spaces import ActionSpace, StateSpace
from apomdp.scenarios import (
    BUILTIN,
    Scenario,
    builtin,
    chain,
    riverswim,
    sixarms,
)
from apomdp.simulation.episode import optimal_values, run_episodes, scenario_users
from apomdp.simulation.setup import agent_setup
from apomdp.simulation.users import NoisyUsers, ScenarioUsers
from apomdp.solvers.qmdp import QMDPSolver


def from_edges(n_states, n_actions, edges):
    """``T[a, s, s']`` and ``R[s, a]`` from ``{(s, a): ([(s', p), ...], expected reward)}``."""
    t = np.zeros((n_actions, n_states, n_states))
    r = np.zeros((n_states, n_actions))
    for (s, a), (moves, reward) in edges.items():
        for s2, p in moves:
            t[a, s, s2] += p
        r[s, a] = reward
    return t, r


def q_iteration(t, r, gamma):
    q = np.zeros_like(r)
    for _ in range(20_000):
        new = r + gamma * np.einsum("ast,t->sa", t, q.max(1))
        if np.abs(new - q).max() < 1e-12:
            break
        q = new
    return new


def test_riverswim_is_the_osband_russo_van_roy_parameterisation():
    # Osband, Russo & Van Roy (2013), Fig. 2 / TabulaRL make_riverSwim with six states:
    # left (0) swims with the current; right (1) against it.
    left, right = 0, 1
    edges = {}
    for s in range(6):
        edges[(s, left)] = ([(max(s - 1, 0), 1.0)], 5 / 1000 if s == 0 else 0.0)
    edges[(0, right)] = ([(0, 0.4), (1, 0.6)], 0.0)
    for s in range(1, 5):
        edges[(s, right)] = ([(s - 1, 0.05), (s, 0.6), (s + 1, 0.35)], 0.0)
    edges[(5, right)] = ([(4, 0.4), (5, 0.6)], 1.0)
    t, r = from_edges(6, 2, edges)
    sc = riverswim()
    assert sc.is_mdp and not sc.random_values
    assert (sc.n_states, sc.n_actions) == (6, 2) and sc.actions.names == ("left", "right")
    np.testing.assert_allclose(sc.dynamics, t, atol=1e-15)
    np.testing.assert_allclose(sc.rewards, r, atol=1e-15)
    np.testing.assert_array_equal(sc.start, np.eye(6)[0])  # starts at the left end
    q = q_iteration(t, r, 0.95)
    assert list(q.argmax(1)) == [1] * 6  # swimming right everywhere is optimal at gamma .95
    np.testing.assert_allclose(optimal_values(sc, 0.95), q.max(1), atol=1e-9)


def test_sixarms_is_strehl_and_littman():
    entry = [1.0, 0.15, 0.10, 0.05, 0.03, 0.01]
    pay = [50.0, 133.0, 300.0, 800.0, 1660.0, 6000.0]
    edges = {}
    for arm in range(6):
        p = entry[arm]
        edges[(0, arm)] = ([(arm + 1, p), (0, 1.0 - p)], 0.0)  # hub: arm i may enter room i
        # Room 1 keeps the agent (reward 50) under every arm but arm 5 (index 4).
        edges[(1, arm)] = ([(0, 1.0)], 0.0) if arm == 4 else ([(1, 1.0)], pay[0])
        for room in range(2, 7):
            if arm == room - 1:  # room i (i >= 2) pays r_i only under arm i
                edges[(room, arm)] = ([(room, 1.0)], pay[room - 1])
            else:
                edges[(room, arm)] = ([(0, 1.0)], 0.0)
    t, r = from_edges(7, 6, edges)
    sc = sixarms()
    assert (sc.n_states, sc.n_actions) == (7, 6)
    np.testing.assert_allclose(sc.dynamics, t, atol=1e-15)
    np.testing.assert_array_equal(sc.rewards, r)
    np.testing.assert_array_equal(sc.start, np.eye(7)[0])
    # The rich room is worth 6000 / (1 - gamma) once entered.
    v = optimal_values(sc, 0.95)
    assert v[6] == pytest.approx(6000 / 0.05)
    np.testing.assert_allclose(v, q_iteration(t, r, 0.95).max(1), rtol=1e-9)


def test_chain_is_dearden_friedman_russell_with_slip_point_two():
    a, b = 0, 1
    slip = 0.2
    edges = {}
    for s in range(5):
        fwd = min(s + 1, 4)
        r_a = 10.0 if s == 4 else 0.0  # a: forward, 10 only when staying at the end
        r_b = 2.0  # b: back to the start, 2
        edges[(s, a)] = ([(fwd, 1 - slip), (0, slip)], (1 - slip) * r_a + slip * r_b)
        edges[(s, b)] = ([(0, 1 - slip), (fwd, slip)], (1 - slip) * r_b + slip * r_a)
    t, r = from_edges(5, 2, edges)
    sc = chain()
    assert (sc.n_states, sc.n_actions) == (5, 2) and sc.actions.names == ("a", "b")
    np.testing.assert_allclose(sc.dynamics, t, atol=1e-15)
    np.testing.assert_allclose(sc.rewards, r, atol=1e-15)
    np.testing.assert_allclose(r[:, 0], [0.4, 0.4, 0.4, 0.4, 8.4])
    np.testing.assert_allclose(r[:, 1], [1.6, 1.6, 1.6, 1.6, 3.6])
    np.testing.assert_array_equal(sc.start, np.eye(5)[0])
    q = q_iteration(t, r, 0.99)
    assert list(q.argmax(1)) == [a] * 5  # at gamma 0.99 always "a" (the far reward) is optimal
    np.testing.assert_allclose(optimal_values(sc, 0.99), q.max(1), rtol=1e-9)
    t0 = chain(slip=0.0).dynamics
    assert np.all((t0 == 0) | (t0 == 1))


def test_benchmarks_are_registered_and_use_their_own_dynamics():
    for name in ("riverswim", "sixarms", "chain"):
        assert name in BUILTIN and builtin(name).is_mdp
    sc = chain()
    users = scenario_users(sc, None)
    assert isinstance(users, ScenarioUsers)
    with pytest.raises(ValidationError, match="own dynamics"):
        scenario_users(sc, NoisyUsers())
    with pytest.raises(ValidationError, match="rewards"):
        Scenario("x", StateSpace(("p",), (2,)), ActionSpace(("a",)), rewards=np.zeros((2, 1)))
    with pytest.raises(ValidationError, match="dynamics"):
        Scenario(
            "x",
            StateSpace(("p",), (2,)),
            ActionSpace(("a",)),
            rewards=np.zeros((2, 1)),
            dynamics=np.full((1, 2, 2), 0.7),
        )


def test_simulated_benchmark_users_follow_the_dynamics_and_earn_the_true_reward():
    sc = chain()
    # Uniformly random actions for 300 trials x 40 steps.
    setup = agent_setup(sc, EpsilonGreedyFamily(1.0), QMDPSolver(), Every(10))
    ep = run_episodes(setup, sc, 40, trial_seeds(0, 0, 300))
    assert np.all(ep.states[:, 0] == 0)  # every trial starts at the first state
    s, a, s2 = ep.states[:, :-1].ravel(), ep.actions.ravel(), ep.states[:, 1:].ravel()
    np.testing.assert_array_equal(ep.true_values.ravel(), sc.rewards[s, a])
    counts = np.zeros((2, 5, 5))
    np.add.at(counts, (a, s, s2), 1)
    seen = counts.sum(-1, keepdims=True)
    freq = counts / np.maximum(seen, 1)
    mask = seen[..., 0] > 200
    assert mask.sum() >= 6
    np.testing.assert_allclose(freq[mask], sc.dynamics[mask], atol=0.06)


def test_the_oracle_earns_the_exact_expected_reward_of_the_optimal_policy_on_chain():
    sc = chain()
    gamma, n, trials = 0.95, 30, 400
    setup = agent_setup(sc, OracleFamily(), QMDPSolver(), Every(1), discount=gamma)
    ep = run_episodes(setup, sc, n, trial_seeds(1, 0, trials))
    q = q_iteration(sc.dynamics, sc.rewards, gamma)
    pi = q.argmax(1)
    assert np.all(ep.actions == pi[ep.states[:, :-1]])  # the oracle acts optimally throughout
    # Expected reward at step i from the start: e0 P_pi^i r_pi, computed exactly.
    p_pi = sc.dynamics[pi, np.arange(5)]
    r_pi = sc.rewards[np.arange(5), pi]
    dist, want = np.eye(5)[0], []
    for _ in range(n):
        want.append(dist @ r_pi)
        dist = dist @ p_pi
    got = ep.true_values.mean(0)
    se = ep.true_values.std(0) / np.sqrt(trials)
    assert np.all(np.abs(got - np.array(want)) < 4.5 * se + 1e-9)
    assert abs(ep.true_values.sum(1).mean() - sum(want)) < 4 * ep.true_values.sum(1).std() / 20
