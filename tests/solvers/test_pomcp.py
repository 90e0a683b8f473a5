"""POMCP: the compiled search, the Python search, beliefs, budgets, and Tiger's numbers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chisquare

from apomdp.errors import ValidationError
from apomdp.formats.pomdp_file import read_pomdp
from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.problem.generative import TabularGenerative
from apomdp.problem.model import TabularPOMDP
from apomdp.solvers import pomcp_kernels as K
from apomdp.solvers.pomcp import POMCP, BeliefDepletedError, horizon
from apomdp.solvers.pomcp_tree import CompiledSearch
from apomdp.solvers.qmdp import QMDPSolver
from tests.paths import BENCHMARKS

TIGER_FILE = BENCHMARKS / "Tiger.pomdp"
needs_tiger = pytest.mark.skipif(not TIGER_FILE.exists(), reason=f"{TIGER_FILE} missing")

#: APPL SARSOP's bounds on Tiger's optimal value at b0 (references.json).
TIGER_LOWER, TIGER_UPPER = 19.3711, 19.3721


@pytest.fixture(scope="module")
def tiger_file() -> TabularPOMDP:
    return read_pomdp(TIGER_FILE).model


@pytest.fixture(scope="module")
def tiger_qmdp(tiger_file: TabularPOMDP) -> AlphaVectorPolicy:
    return QMDPSolver().solve(tiger_file).policy


def table_leaf(values: list[float]) -> AlphaVectorPolicy:
    """A one-vector policy: its leaf value at state ``s`` is ``values[s]``."""
    return AlphaVectorPolicy(np.array([values], dtype=float), np.zeros(1, dtype=np.int64))


class PythonModel:
    """A user's model in plain Python (here: a tabular one, sampled through its Python step)."""

    def __init__(self, g: TabularGenerative) -> None:
        self.g = g
        self.n_actions = g.n_actions
        self.n_observations = g.n_observations
        self.discount = g.discount

    def sample_initial(self, rng: np.random.Generator) -> int:
        return self.g.sample_initial(rng)

    def step(self, state: int, action: int, rng: np.random.Generator) -> tuple[int, int, float]:
        return self.g.step(state, action, rng)


class PythonTiger:
    """Tiger written by hand as a user would (0 listen, 1 open-left, 2 open-right)."""

    n_actions, n_observations, discount = 3, 2, 0.95

    def sample_initial(self, rng: np.random.Generator) -> int:
        return int(rng.integers(2))

    def step(self, state: int, action: int, rng: np.random.Generator) -> tuple[int, int, float]:
        if action == 0:
            heard = state if rng.random() < 0.85 else 1 - state
            return state, heard, -1.0
        reward = -100.0 if action - 1 == state else 10.0
        return int(rng.integers(2)), int(rng.integers(2)), reward


def deterministic_model() -> TabularPOMDP:
    """3 states, 2 actions, 2 observations, every row one entry: no random number is drawn."""
    t = np.zeros((2, 3, 3))
    t[0] = np.eye(3)[[1, 2, 0]]  # action 0: s -> s + 1
    t[1] = np.eye(3)[[0, 0, 1]]  # action 1: s -> max(s - 1, 0)
    z = np.zeros((2, 3, 2))
    z[0, [0, 2], 0] = z[0, 1, 1] = 1.0
    z[1, :, 1] = 1.0
    r = np.array([[1.0, -0.5], [0.25, 2.0], [-1.0, 0.75]])
    return TabularPOMDP(t, r, z, 0.9)


# -------------------------------------------------------------------------------- the kernels


def test_the_kernels_sampler_follows_t_and_z():
    t = np.array([[[0.7, 0.3], [0.2, 0.8]], [[1.0, 0.0], [0.45, 0.55]]])
    z = np.array([[[0.6, 0.3, 0.1], [0.0, 0.25, 0.75]], [[0.5, 0.5, 0.0], [0.1, 0.1, 0.8]]])
    m = TabularPOMDP(t, np.zeros((2, 2)), z, 0.9)
    arrays = CompiledSearch(TabularGenerative.from_model(m), None).arrays
    n = 200_000
    for a in range(2):
        for s in range(2):
            nexts, obs = K.sample_steps(arrays, s, a, n, 11 + 2 * a + s)
            counts = np.bincount(nexts * 3 + obs, minlength=6).astype(float)
            expected = (m.transitions[a, s][:, None] * m.Z[a]).ravel()
            keep = expected > 0
            assert counts[~keep].sum() == 0
            assert chisquare(counts[keep], expected[keep] * n).pvalue > 1e-3
            sd = np.sqrt(n * expected * (1 - expected))
            assert np.all(np.abs(counts - n * expected) <= 4 * sd + 1)


def test_the_python_search_builds_the_kernels_tree():
    # A deterministic model, one particle and a table leaf: no randomness is left, so the
    # compiled kernel (hand-inlined rules) and the Python search (the helpers) must build
    # the same tree, node for node, before and after a re-root.
    g = TabularGenerative.from_model(deterministic_model())
    leaf = table_leaf([1.5, -2.0, 0.5])
    trees = []
    for model in (g, PythonModel(g)):
        p = POMCP(model, c=1.3, simulations=400, rollout=leaf, seed=0, batch=64)
        p.reset(particles=[1])
        first = p.plan()
        grown = p.n_nodes
        # from state 1: action 0 reaches state 2 (observation 0), action 1 state 0 (1)
        p.update(first.action, 0 if first.action == 0 else 1)
        second = p.plan()
        t = p.tree.arrays
        n = p.n_nodes
        trees.append((first, second, (grown, n), t.node_visits[:n].copy(), t.parent[:n].copy(),
                      t.visits[:n].copy(), t.values[:n].copy(), p.belief))  # fmt: skip
    (f1, s1, n1, *arrays1), (f2, s2, n2, *arrays2) = trees
    assert n1 == n2 and n1[0] > 100  # (the best path reaches the horizon: fewer than 401)
    assert f1.action == f2.action and np.array_equal(f1.visits, f2.visits)
    np.testing.assert_allclose(f1.values, f2.values, rtol=1e-12)
    assert np.array_equal(s1.visits, s2.visits)
    for x, y in zip(arrays1, arrays2, strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-12)


def test_the_horizon_is_max_depth_or_where_gamma_to_the_depth_falls_below_eps():
    assert horizon(0.95, 1e-2, None) == 90  # 0.95^89 = 0.0104 >= 0.01 > 0.95^90 = 0.0099
    assert horizon(0.95, 1e-2, 10) == 10
    assert horizon(0.0, 1e-2, None) == 1
    assert horizon(1.0, 1e-2, 7) == 7
    with pytest.raises(ValidationError, match=r"^max_depth: is required when the discount is 1"):
        horizon(1.0, 1e-2, None)


def test_a_return_is_backed_up_exactly():
    # one step of horizon: Q(root, a) is the mean immediate reward of the particles
    m = deterministic_model()
    p = POMCP(m, c=0.0, simulations=50, max_depth=1, seed=3)
    p.reset(particles=[0, 1])
    d = p.plan()
    assert d.visits.sum() == 50
    # action 0: R(0, 0) = 1 or R(1, 0) = 0.25; action 1: -0.5 or 2.0, by the particle drawn
    assert 0.25 <= d.values[0] <= 1.0 and -0.5 <= d.values[1] <= 2.0
    assert p.n_nodes == 1 + 3  # children (a=0, o=0), (a=0, o=1), (a=1, o=1)


# -------------------------------------------------------------------------------- Tiger


@needs_tiger
def test_tiger_first_decision_is_listen(tiger_file, tiger_qmdp):
    listen = tiger_file.action_names.index("listen")
    for rollout in ("random", tiger_qmdp):
        for seed in range(4):
            d = POMCP(tiger_file, simulations=2000, rollout=rollout, seed=seed).plan()
            assert d.action == listen
            assert d.visits[listen] > 0.8 * 2000
            assert d.simulations == 2000 and d.visits.sum() == 2000


@needs_tiger
def test_tiger_opens_the_door_away_from_the_tiger_after_hearing_it(tiger_file, tiger_qmdp):
    """Two hears on one side leave ``b = 0.97``, where the exact values are open-the-other-door
    25.08 and listen 24.38 (value iteration over the count of hears): a 0.7 gap that a
    Monte-Carlo estimate does not always resolve (seeds vary), while three hears (27.80 vs
    25.41) and the wrong door (-78) are clear. Over 20 runs (10 seeds, each side): the
    first two decisions are always listen, no run ever opens the tiger's door, after two
    hears 15 of 20 open the other door (at least 12 asserted), after three all 20."""
    names = tiger_file.action_names
    listen, open_left, open_right = (names.index(n) for n in ("listen", "open-left", "open-right"))
    hear = {o: tiger_file.observation_names.index(o) for o in ("obs-left", "obs-right")}
    after = {1: [], 2: [], 3: []}
    first = []
    for seed in range(10):
        for side, away in (("obs-left", open_right), ("obs-right", open_left)):
            p = POMCP(tiger_file, c=20.0, simulations=10_000, rollout=tiger_qmdp, seed=seed)
            first.append(p.plan().action)
            for k in (1, 2, 3):
                p.update(listen, hear[side])
                after[k].append((p.plan().action, away))
    assert first == [listen] * 20
    assert [a for a, _ in after[1]] == [listen] * 20
    assert all(a in (listen, away) for k in after for a, away in after[k])  # never the tiger
    assert sum(a == away for a, away in after[2]) >= 12
    assert all(a == away for a, away in after[3])


@needs_tiger
def test_tiger_mean_discounted_return_reaches_the_optimum(tiger_file, tiger_qmdp):
    """200 episodes of 60 steps, 2,000 simulations per decision, the QMDP leaf, ``c = 40``.

    The reference: the optimal value ``V*(b0)`` is in APPL's ``[19.3711, 19.3721]``; an
    episode cut at 60 steps loses ``gamma^60 E[V*(b_60)]``, and ``V*`` lies between its
    minimum ``V*(b0)`` and its value at a known state, ``10 + gamma V*(b0) = 28.40``, so the
    optimal 60-step return is in ``[19.3711 - 0.95^60 * 28.41, 19.3721 - 0.95^60 * 19.3711] =
    [18.06, 18.48]``. The test asserts that the 95 % confidence interval of the mean return
    meets that interval, and that it is narrow enough (half-width < 4) to mean something.
    Measured: 17.60 +- 2.36. With other settings (same seeds): ``c = 20``: 15.97 +- 2.97;
    ``c = 30``: 14.89 +- 3.32; ``c = 110`` (the reward range, the default): about 12; random
    rollouts do far worse on Tiger (their returns swing by hundreds).
    """
    steps, episodes, gamma = 60, 200, tiger_file.discount
    g = TabularGenerative.from_model(tiger_file)
    p = POMCP(g, c=40.0, simulations=2000, rollout=tiger_qmdp, seed=123)
    env = np.random.default_rng(7)
    returns = np.empty(episodes)
    for e in range(episodes):
        p.reset()
        s = g.sample_initial(env)
        total, weight = 0.0, 1.0
        for _ in range(steps):
            a = p.plan().action
            s, o, r = g.step(s, a, env)
            total += weight * r
            weight *= gamma
            p.update(a, o)
        returns[e] = total
    mean = returns.mean()
    half = 1.96 * returns.std(ddof=1) / np.sqrt(episodes)
    tail = gamma**steps
    ref_lo = TIGER_LOWER - tail * (10 + gamma * TIGER_UPPER)
    ref_hi = TIGER_UPPER - tail * TIGER_LOWER
    assert 18.0 < ref_lo < ref_hi < 18.5
    assert half < 4.0
    assert mean - half <= ref_hi and mean + half >= ref_lo, (mean, half, ref_lo, ref_hi)
    assert p.belief_updates.from_search + p.belief_updates.rejection == episodes * steps


# -------------------------------------------------------------------------------- seeds, pools


@needs_tiger
def test_the_same_seed_gives_the_same_decisions_and_another_seed_others(tiger_file):
    def run(seed: int, **kw: int) -> list[tuple[int, list[int], list[float]]]:
        p = POMCP(tiger_file, simulations=500, seed=seed, **kw)
        out = []
        for o in (0, 0, 1):
            d = p.plan()
            out.append((d.action, d.visits.tolist(), d.values.tolist()))
            p.update(0, o)
        out.append((-1, np.sort(p.belief).tolist(), []))
        return out

    assert run(5) == run(5)
    assert run(5) != run(6)


@needs_tiger
def test_a_tiny_pool_grows_and_gives_the_same_result_as_a_large_one(tiger_file):
    def run(nodes: int) -> tuple[list[object], POMCP]:
        p = POMCP(tiger_file, simulations=3000, seed=9, initial_nodes=nodes, batch=100)
        out: list[object] = []
        for o in (0, 1, 1):
            d = p.plan()
            out += [d.action, d.visits.tolist(), d.values.tolist(), p.n_nodes]
            most[nodes] = max(most.get(nodes, 0), p.n_nodes)
            p.update(0, o)
            out.append(p.belief.tolist())
        return out, p

    most: dict[int, int] = {}
    small, p_small = run(1)
    large, p_large = run(100_000)
    assert small == large
    assert p_small.tree.growths > 0
    cap = p_small.capacity  # doubled from 1
    assert cap >= most[1] > 3000 and cap & (cap - 1) == 0
    assert p_large.tree.growths == 0 and p_large.capacity == 100_000


@needs_tiger
def test_the_tree_is_reused_after_an_update(tiger_file):
    p = POMCP(tiger_file, simulations=2000, seed=1)
    p.plan()
    child = p.tree.child(0, 0)
    visits_before = int(p.tree.arrays.node_visits[child])
    before = p.n_nodes
    p.update(0, 0)
    assert 1 < p.n_nodes < before
    assert int(p.tree.arrays.visits[0].sum()) == visits_before  # the child's statistics
    # the particles are the states that reached the child: the tiger heard on the left is
    # mostly on the left (0.85 of the uniform prior's mass)
    assert abs(np.mean(p.belief == 0) - 0.85) < 0.05
    q = POMCP(tiger_file, simulations=2000, seed=1, reuse_tree=False)
    q.plan()
    q.update(0, 0)
    assert q.n_nodes == 1 and q.belief.size == p.belief.size


@needs_tiger
def test_a_time_budget_stops_in_time(tiger_file):
    p = POMCP(tiger_file, seconds=0.05, seed=0)
    p.plan()  # compiled and warm
    d = p.plan()
    assert 0.05 <= d.seconds < 0.5
    assert d.simulations > 100 and d.visits.sum() >= d.simulations


def test_an_untried_action_has_no_value():
    p = POMCP(deterministic_model(), simulations=1, seed=0)
    d = p.plan()
    assert d.visits.tolist() == [1, 0] and np.isnan(d.values[1]) and d.action == 0


# -------------------------------------------------------------------------------- beliefs


@needs_tiger
def test_deprived_particles_are_reinvigorated_by_rejection(tiger_file):
    # Five particles, all tiger-left; three simulations (each action once); then the
    # unlikely 'hear right' (0.15): the search left at most one state in that child.
    p = POMCP(tiger_file, simulations=3, particles=5, min_particles=5, seed=4)
    p.reset(particles=[0, 0, 0, 0, 0])
    p.plan()
    kind = p.update(0, 1)
    assert kind == "rejection"
    assert p.belief.size == 5 and np.all(p.belief == 0)  # listening does not move the tiger
    counts = p.belief_updates
    assert (counts.from_search, counts.rejection, counts.exact) == (0, 1, 0)
    assert 4 <= counts.particles_added <= 5 and counts.tries >= counts.particles_added


def rare_model(p_rare: float) -> TabularPOMDP:
    """2 states that stay put, 1 action, observation 1 seen with ``p_rare`` in state 0."""
    z = np.array([[[1 - p_rare, p_rare], [0.5, 0.5]]])
    return TabularPOMDP(np.eye(2)[None], np.zeros((2, 1)), z, 0.9)


def test_when_rejection_finds_nothing_the_exact_update_is_used():
    p = POMCP(rare_model(1e-4), c=1.0, simulations=5, particles=50, min_particles=3,
              max_tries=10, seed=0)  # fmt: skip
    p.reset(particles=[0] * 50)
    p.plan()
    assert p.update(0, 1) == "exact"
    assert p.belief.size == 50 and np.all(p.belief == 0)  # the posterior of [1, 0] is [1, 0]
    c = p.belief_updates
    assert (c.from_search, c.rejection, c.exact, c.particles_added, c.tries) == (0, 1, 1, 0, 10)


def test_an_impossible_observation_is_an_error_not_an_empty_belief():
    p = POMCP(rare_model(0.0), c=1.0, simulations=5, seed=0)
    p.reset(particles=[0] * 10)
    p.plan()
    with pytest.raises(BeliefDepletedError, match=r"^observation: 1 has probability 0"):
        p.update(0, 1)
    assert isinstance(BeliefDepletedError("x", "y"), ValidationError)
    g = TabularGenerative.from_model(rare_model(0.0))
    q = POMCP(PythonModel(g), c=1.0, simulations=5, seed=0, max_tries=20)
    q.reset(particles=[0] * 10)
    q.plan()
    with pytest.raises(BeliefDepletedError, match=r"no particle reached observation 1 .* 20"):
        q.update(0, 1)


# -------------------------------------------------------------------------------- Python path


def test_a_users_python_model_is_searched_by_the_slow_path():
    m = PythonTiger()
    leaf = table_leaf([200.0, 200.0])  # QMDP's value of Tiger's states
    p = POMCP(m, c=110.0, simulations=1000, rollout=leaf, seed=0)
    assert type(p.search).__name__ == "PythonSearch"
    d = p.plan()
    assert d.action == 0 and d.visits[0] > 700
    p.update(0, 0)
    assert 0.75 < np.mean(p.belief == 0) < 0.95  # hears left: the tiger is mostly left
    # random rollouts too (through the model's own step)
    r = POMCP(m, c=110.0, simulations=300, max_depth=20, seed=0).plan()
    assert r.visits.sum() == 300 and r.action == 0


# -------------------------------------------------------------------------------- bad input


def test_bad_input_names_the_field_and_the_range():
    m = deterministic_model()
    cases = [
        (dict(c=-1.0), r"^c: must be a finite number >= 0, got -1.0"),
        (dict(simulations=0), r"^simulations: must be an integer >= 1, got 0"),
        (dict(simulations=-5), r"^simulations: must be an integer >= 1, got -5"),
        (dict(seconds=0), r"^seconds: must be a number > 0, got 0"),
        (dict(seconds=-0.5), r"^seconds: must be a number > 0, got -0.5"),
        (dict(max_depth=0), r"^max_depth: must be an integer >= 1, got 0"),
        (dict(eps=1.5), r"^eps: must be in \(0, 1\), got 1.5"),
        (dict(particles=0), r"^particles: must be an integer >= 1"),
        (dict(rollout="greedy"), r"^rollout: must be 'random' or an AlphaVectorPolicy"),
        (dict(rollout=table_leaf([0.0, 1.0])), r"^rollout: the policy has 2 states, the model 3"),
    ]
    for kwargs, message in cases:
        with pytest.raises(ValidationError, match=message):
            POMCP(m, **kwargs)
    p = POMCP(m, simulations=10, seed=0)
    p.plan()
    with pytest.raises(ValidationError, match=r"^action: must be an integer in 0..1, got 2"):
        p.update(2, 0)
    with pytest.raises(ValidationError, match=r"^action: must be an integer in 0..1, got -1"):
        p.update(-1, 0)
    with pytest.raises(ValidationError, match=r"^observation: must be an integer in 0..1, got 5"):
        p.update(0, 5)
    with pytest.raises(ValidationError, match=r"^particles: states must be in 0..2"):
        p.reset(particles=[0, 3])
    with pytest.raises(ValidationError, match=r"^belief: must be a distribution over 3 states"):
        p.reset([0.5, 0.5])
    with pytest.raises(ValidationError, match=r"^c: must be given for a model without a reward"):
        POMCP(PythonTiger())


def test_a_sparse_model_is_searched_as_its_dense_twin():
    """A SparsePOMDP (read sparse) becomes the same generative model, rows in the same order:
    the same decisions, visits and values for the same seed."""
    path = BENCHMARKS / "RockSample_4_4.pomdp"
    if not path.exists():
        pytest.skip("benchmark folder missing")
    dense, sparse = read_pomdp(path).model, read_pomdp(path, sparse=True).model
    a, b = TabularGenerative.from_model(dense), TabularGenerative.from_model(sparse)
    for name in ("t_indptr", "t_states", "t_probs", "t_cumulative", "z_indptr", "z_obs",
                 "z_probs", "z_cumulative", "rewards", "initial_belief"):  # fmt: skip
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    runs = []
    for model in (dense, sparse):
        planner = POMCP(model, simulations=500, seed=11, c=20)
        d = planner.plan()
        planner.update(d.action, 0)
        again = planner.plan().visits.tolist()
        runs.append((d.action, d.visits.tolist(), d.values.tolist(), again))
    assert runs[0] == runs[1]
