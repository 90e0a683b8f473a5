import math

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.policies.alpha_vectors import AlphaVectorPolicy
from apomdp.problem.model import TabularPOMDP, identity_observations
from apomdp.simulation.pomdp_rollout import (
    MAX_SEED,
    MAX_SIMULATION_CELLS,
    MAX_SIMULATION_WORK,
    RolloutResult,
    check_simulation,
    default_horizon,
    evaluate_policy,
)
from tests.models import tiger

G = 0.95  # Tiger's discount
LISTEN = AlphaVectorPolicy([[-20.0, -20.0]], [0])
# One vector per action, listening on top everywhere: still "always listen".
LISTEN_3 = AlphaVectorPolicy([[-20.0, -20.0], [-200.0, -200.0], [-200.0, -200.0]], [0, 1, 2])
OPEN_LEFT = AlphaVectorPolicy([[-100.0, 10.0]], [1])
# Listen at the uniform belief (-20 > -45); after one "left" the belief is (0.85, 0.15), where
# open-right scores 0.85 * 10 - 0.15 * 100 = -6.5 > -20 (symmetrically for "right"); opening
# resets the belief to uniform. So the policy alternates listen / open-the-other-door.
LISTEN_THEN_OPEN = AlphaVectorPolicy([[-20.0, -20.0], [-100.0, 10.0], [10.0, -100.0]], [0, 1, 2])


def truncated_geometric(rewards_by_parity: tuple[float, float], g: float, h: int) -> float:
    """``sum_{t < h} g^t r_t`` with ``r_t`` the even/odd entry of ``rewards_by_parity``."""
    return math.fsum(rewards_by_parity[t % 2] * g**t for t in range(h))


# ------------------------------------------------------------------------ default_horizon
def test_default_horizon_of_tiger_by_hand():
    # scale = max|R| / (1 - g) = 100 / 0.05 = 2000; log(1e-3 / 2000) / log(0.95) = 282.86...
    assert default_horizon(tiger()) == 283
    assert G**283 * 2000 < 1e-3 <= G**282 * 2000  # 9.92e-4 < 1e-3 <= 1.044e-3


def _constant_model(g: float, r_max: float) -> TabularPOMDP:
    return TabularPOMDP(
        np.broadcast_to(np.eye(2), (2, 2, 2)), np.array([[r_max, -0.5], [0.0, 0.25]]), discount=g
    )


@pytest.mark.parametrize(
    ("g", "r_max", "tol"),
    [(0.9, 1.0, 1e-3), (0.99, 5.0, 1e-2), (0.5, 3.0, 1e-6), (0.95, 100.0, 1e-1), (0.3, 2.0, 0.7)],
)
def test_default_horizon_is_the_first_step_with_the_tail_below_tolerance(g, r_max, tol):
    h = default_horizon(_constant_model(g, r_max), tol)
    scale = r_max / (1 - g)
    assert g**h * scale < tol
    assert h == 1 or g ** (h - 1) * scale >= tol


def test_default_horizon_edge_cases():
    assert default_horizon(_constant_model(0.0, 1.0)) == 1  # no future at all
    zero = TabularPOMDP(np.broadcast_to(np.eye(2), (1, 2, 2)), np.zeros((2, 1)))
    assert default_horizon(zero) == 1
    assert default_horizon(_constant_model(0.9, 1.0), tolerance=100.0) == 1  # tail < tol at once
    # 0.9999: log(1e-3 / 1e4) / log(0.9999) = 161,177 steps, capped
    assert default_horizon(_constant_model(0.9999, 1.0)) == 10_000
    with pytest.raises(ValidationError, match="discount"):
        default_horizon(_constant_model(1.0, 1.0))


def test_default_horizon_tail_is_strictly_below_tolerance_at_an_exact_power():
    # g = 0.5, max|R| = 1: scale = 2; tol = 2 * 0.5**10 gives exactly H = 10 and a tail == tol.
    m = TabularPOMDP(np.broadcast_to(np.eye(2), (1, 2, 2)), np.array([[1.0], [0.5]]), discount=0.5)
    h = default_horizon(m, 2 * 0.5**10)
    assert 0.5**h * 2 < 2 * 0.5**10


# ------------------------------------------------------------------------ exact values
@pytest.mark.parametrize("policy", [LISTEN, LISTEN_3], ids=["one-vector", "vector-per-action"])
def test_always_listen_is_exactly_minus_20(policy):
    res = evaluate_policy(tiger(), policy, runs=50, seed=3)
    assert res.horizon == 283 and res.runs == 50
    # Every run collects the same -1 per step: no noise at all.
    assert res.std == 0.0 and res.ci95 == 0.0
    assert res.mean == pytest.approx(-(1 - G**283) / (1 - G), rel=1e-13)
    # ... and the truncation at the default horizon costs less than its 1e-3 tolerance
    # (the tail here is 20 * 0.95^283 ~ 1e-5).
    assert abs(res.mean - (-20.0)) < 1e-3


def test_explicit_horizon():
    res = evaluate_policy(tiger(), LISTEN, runs=4, horizon=1)
    assert (res.mean, res.std, res.horizon) == (-1.0, 0.0, 1)
    res = evaluate_policy(tiger(), LISTEN, runs=4, horizon=3)
    assert res.mean == pytest.approx(-(1 + G + G**2), rel=1e-15)


def test_always_open_left_mean_and_std_against_the_iid_formula():
    # The state is uniform before every opening, so the rewards are iid -100 / +10 (p = 1/2):
    # mean -45 per step, variance 55^2. Over H steps: E = -45 (1 - g^H) / (1 - g) ~ -900 and
    # std = 55 sqrt((1 - g^2H) / (1 - g^2)) ~ 176.14.
    h = 283
    exact_mean = -45 * (1 - G**h) / (1 - G)
    exact_std = 55 * math.sqrt((1 - G ** (2 * h)) / (1 - G**2))
    res = evaluate_policy(tiger(), OPEN_LEFT, runs=4000, seed=11)
    assert abs(res.mean - exact_mean) <= res.ci95
    assert res.std == pytest.approx(exact_std, rel=0.05)  # sample-std error ~ 1 / sqrt(2n) ~ 1 %
    assert res.ci95 == pytest.approx(1.959964 * res.std / math.sqrt(4000), rel=1e-12)


def test_listen_then_open_matches_the_hand_computed_two_step_cycle():
    # Listen (-1), then open the door away from the heard tiger: right with p = 0.85, so the
    # opening is worth 0.85 * 10 - 0.15 * 100 = -6.5; then the tiger resets and it repeats:
    # V = (-1 - 0.95 * 6.5) / (1 - 0.95^2) = -73.5897...
    v_inf = (-1 - G * 6.5) / (1 - G**2)
    assert v_inf == pytest.approx(-73.58974358974, abs=1e-10)
    v_trunc = truncated_geometric((-1.0, -6.5), G, 283)
    assert abs(v_trunc - v_inf) < 1e-3
    res = evaluate_policy(tiger(), LISTEN_THEN_OPEN, runs=3000, seed=5)
    assert abs(res.mean - v_trunc) <= res.ci95
    assert 2.0 < res.ci95 < 5.0  # std ~ 86: 1.96 * 86 / sqrt(3000) ~ 3.1


def _random_mdp(seed: int, n_s: int = 5, n_a: int = 3, g: float = 0.9):
    """A fully observable POMDP, a deterministic policy ``pi`` and its alpha-vector form."""
    rng = np.random.default_rng(seed)
    t = rng.dirichlet(np.ones(n_s) * 0.5, size=(n_a, n_s))
    r = rng.uniform(-1, 1, size=(n_s, n_a))
    b0 = rng.dirichlet(np.ones(n_s))
    m = TabularPOMDP(t, r, identity_observations(n_s, n_a), g, b0)
    pi = rng.integers(0, n_a, size=n_s)
    # Vector a is the indicator of {s : pi(s) = a}: at a one-hot belief e_s it picks pi(s).
    alphas = (pi[None, :] == np.arange(n_a)[:, None]).astype(float)
    return m, pi, AlphaVectorPolicy(alphas, np.arange(n_a))


def _exact_mdp_value(m: TabularPOMDP, pi: np.ndarray, a0: int, horizon: int | None) -> float:
    """Value at b0 of "a0 first, then pi(s)" (the belief is one-hot after one step), by numpy:
    the linear system (I - g P_pi) V = r_pi, or ``horizon - 1`` backups of it when truncated."""
    n_s, g = m.n_states, m.discount
    p_pi = m.transitions[pi, np.arange(n_s)]  # P_pi[s, s'] = T[pi(s), s, s']
    r_pi = m.rewards[np.arange(n_s), pi]
    if horizon is None:
        v = np.linalg.solve(np.eye(n_s) - g * p_pi, r_pi)
    else:
        v = np.zeros(n_s)
        for _ in range(horizon - 1):
            v = r_pi + g * p_pi @ v
    return float(m.b0 @ (m.rewards[:, a0] + g * m.transitions[a0] @ v))


def test_fully_observable_mdp_matches_the_linear_system():
    m, pi, pol = _random_mdp(seed=1)
    a0 = int(np.argmax([m.b0[pi == a].sum() for a in range(m.n_actions)]))
    assert int(pol.action(m.b0)) == a0
    h = default_horizon(m)
    exact = _exact_mdp_value(m, pi, a0, None)
    truncated = _exact_mdp_value(m, pi, a0, h)
    assert abs(truncated - exact) < 1e-3  # the default horizon's promise
    res = evaluate_policy(m, pol, runs=4000, seed=2)
    assert res.horizon == h
    assert abs(res.mean - truncated) <= res.ci95


def test_confidence_interval_covers_the_exact_value_about_95_percent_of_the_time():
    # 20 seeds at 95 % coverage: P(fewer than 15 covered) ~ 3e-4 for a correct interval, while
    # an interval too narrow by sqrt(n) or a biased mean would cover almost never.
    m, pi, pol = _random_mdp(seed=4)
    a0 = int(pol.action(m.b0))
    exact = _exact_mdp_value(m, pi, a0, default_horizon(m))
    covered = 0
    for seed in range(20):
        res = evaluate_policy(m, pol, runs=400, seed=seed)
        covered += abs(res.mean - exact) <= res.ci95
    assert covered >= 15


# ------------------------------------------------------------------------ seeds and CI
def test_same_seed_same_result_different_seed_different_result():
    a = evaluate_policy(tiger(), LISTEN_THEN_OPEN, runs=200, seed=9)
    b = evaluate_policy(tiger(), LISTEN_THEN_OPEN, runs=200, seed=9)
    c = evaluate_policy(tiger(), LISTEN_THEN_OPEN, runs=200, seed=10)
    assert isinstance(a, RolloutResult)
    assert a == b
    assert a.mean != c.mean and a.std != c.std


def test_ci_shrinks_as_one_over_sqrt_runs():
    small = evaluate_policy(tiger(), OPEN_LEFT, runs=500, seed=1)
    large = evaluate_policy(tiger(), OPEN_LEFT, runs=8000, seed=2)
    # 16x the runs: a 4x narrower interval, up to the sampling error of the two stds (~3 %).
    assert small.ci95 / large.ci95 == pytest.approx(4.0, rel=0.1)
    for res in (small, large):
        assert res.ci95 == pytest.approx(1.959964 * res.std / math.sqrt(res.runs), rel=1e-12)


# ------------------------------------------------------------------------ validation
def test_bad_arguments():
    with pytest.raises(ValidationError, match="simulate: needs at least 2 runs, got 1"):
        evaluate_policy(tiger(), LISTEN, runs=1)
    with pytest.raises(ValidationError, match="policy: has 3 states, the model 2"):
        evaluate_policy(tiger(), AlphaVectorPolicy([[0.0, 0.0, 0.0]], [0]), runs=10)
    undiscounted = TabularPOMDP(np.broadcast_to(np.eye(2), (1, 2, 2)), np.ones((2, 1)), None, 1.0)
    with pytest.raises(ValidationError, match="discount"):
        evaluate_policy(undiscounted, AlphaVectorPolicy([[0.0, 0.0]], [0]), runs=10)


# ------------------------------------------------------------------------ limits
def test_evaluations_over_the_work_limit_are_refused_before_any_allocation():
    runs = MAX_SIMULATION_WORK // (283 * 2) + 1
    with pytest.raises(ValidationError, match=r"^simulate: .* over the limit of 2e\+09: at most"):
        evaluate_policy(tiger(), LISTEN, 10**13)
    with pytest.raises(ValidationError, match="belief updates, over the limit"):
        evaluate_policy(tiger(), LISTEN, runs)
    assert check_simulation(tiger(), runs - 1) == 283


def test_evaluations_over_the_memory_limit_are_refused():
    runs = MAX_SIMULATION_CELLS // 4 + 1
    with pytest.raises(ValidationError, match=r"cells, over the memory limit of 1.68e\+07"):
        evaluate_policy(tiger(), LISTEN, runs, horizon=1)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"runs": 1}, "simulate: needs at least 2 runs, got 1"),
        ({"runs": True}, "simulate: needs at least 2 runs, got True"),
        ({"runs": 2.5}, "simulate: needs at least 2 runs, got 2.5"),
        ({"runs": 2, "seed": -1}, "seed: must be an integer in 0.."),
        ({"runs": 2, "seed": MAX_SEED + 1}, "seed: must be an integer in 0.."),
        ({"runs": 2, "horizon": 0}, "horizon: must be an integer >= 1, got 0"),
    ],
)
def test_evaluation_arguments_are_checked(kwargs, needle):
    with pytest.raises(ValidationError, match=needle.replace("(", r"\(")):
        evaluate_policy(tiger(), LISTEN, **kwargs)


def test_statistics_of_huge_returns_do_not_overflow(recwarn):
    # returns of +-1.7e308 (finite value bound): the squares of the returns would overflow
    big = 8.9e306
    m = TabularPOMDP(
        np.broadcast_to(np.eye(2), (1, 2, 2)), np.array([[big], [-big]]), discount=0.95
    )
    res = evaluate_policy(m, AlphaVectorPolicy([[0.0, 0.0]], [0]), 40, seed=1, horizon=50)
    assert math.isfinite(res.mean) and math.isfinite(res.std) and res.std > 1e307
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
