"""Factored transition models: products of per-variable factors, learned from samples."""

import math

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.learning.counts import TransitionCounts
from apomdp.learning.dirichlet import dirichlet_information_gain
from apomdp.learning.factored import FactoredCounts, FactoredTransitions, parents_from_names
from apomdp.problem.spaces import StateSpace
from apomdp.scenarios import builtin
from tests.operator_checks import check_operator_against_dense

SPACE = StateSpace(("a", "b", "c"), (3, 3, 3))  # 27 states
N_ACTIONS = 2


def true_factors(seed=0):
    rng = np.random.default_rng(seed)
    return [rng.dirichlet(np.full(3, 0.7), size=(N_ACTIONS, 3)) for _ in range(3)]


def flat_product(space, factors):
    """``T[a, s, s'] = prod_v F_v[a, l_v(s), l_v(s')]``, built state by state."""
    grid = space.grid() - 1
    n = space.n_states
    t = np.ones((factors[0].shape[0], n, n))
    for s in range(n):
        for s2 in range(n):
            for v, f in enumerate(factors):
                t[:, s, s2] *= f[:, grid[s, v], grid[s2, v]]
    return t


def draw(t, n, seed):
    rng = np.random.default_rng(seed)
    a_n, s_n, _ = t.shape
    s, a = rng.integers(0, s_n, n), rng.integers(0, a_n, n)
    cdf = np.cumsum(t[a, s], axis=-1)
    s2 = np.minimum((cdf < rng.random(n)[:, None]).sum(-1), s_n - 1)
    return s, a, s2


def tv_error(model, t):
    """Mean total-variation distance over the rows ``(s, a)``."""
    return 0.5 * np.abs(model.dense() - t).sum(-1).mean()


def test_factored_transitions_are_the_product_of_their_factors():
    f = true_factors()
    op = FactoredTransitions(SPACE, f)
    t = flat_product(SPACE, f)
    np.testing.assert_allclose(op.dense(), t, atol=1e-15)
    np.testing.assert_allclose(op.dense().sum(-1), 1.0)
    check_operator_against_dense(op, np.random.default_rng(1))
    # The entropy of a product is the sum of the factor entropies.
    h = sum(-(fv * np.log2(fv)).sum(-1)[:, (SPACE.grid() - 1)[:, v]] for v, fv in enumerate(f))
    np.testing.assert_allclose(op.entropy(), h.T, atol=1e-12)
    with pytest.raises(ValidationError, match="distributions"):
        FactoredTransitions(SPACE, [f[0] * 2, f[1], f[2]])
    with pytest.raises(ValidationError, match="tables"):
        FactoredTransitions(SPACE, f[:2])


def test_factored_learns_an_independent_user_from_far_fewer_samples():
    t = flat_product(SPACE, true_factors())
    err = {}
    for n in (100, 300, 1000, 3000, 10_000, 30_000):
        s, a, s2 = draw(t, n, seed=n)
        fac = FactoredCounts(SPACE, N_ACTIONS)
        flat = TransitionCounts(SPACE.n_states, N_ACTIONS)
        fac.record(s, a, s2)
        flat.record(s, a, s2)
        err[n] = (tv_error(fac, t), tv_error(flat, t))
    for n in (100, 300, 1000, 3000):
        fac_e, flat_e = err[n]
        assert fac_e < 0.5 * flat_e, (n, err[n])
        assert fac_e < err[10 * n][1], (n, err)  # factored at n beats flat at 10 n
    # Both learn the same distribution: the errors shrink towards zero.
    assert err[30_000][0] < 0.03 and err[30_000][1] < 0.1
    assert err[30_000][1] < err[1000][1] / 4


def test_parents_capture_dependent_variables_and_self_parents_do_not():
    space = StateSpace(("x", "y"), (2, 3))
    rng = np.random.default_rng(4)
    fx = rng.dirichlet(np.full(2, 0.5), size=(2, 6))  # x' depends on (x, y): 6 configurations
    fy = rng.dirichlet(np.full(3, 0.5), size=(2, 3))  # y' depends on y
    truth = FactoredTransitions(space, [fx, fy], parents=((0, 1), (1,)))
    grid = space.grid() - 1
    t = np.ones((2, 6, 6))
    for s in range(6):
        for s2 in range(6):
            t[:, s, s2] = (
                fx[:, grid[s, 0] * 3 + grid[s, 1], grid[s2, 0]] * fy[:, grid[s, 1], grid[s2, 1]]
            )
    np.testing.assert_allclose(truth.dense(), t, atol=1e-15)
    s, a, s2 = draw(t, 20_000, seed=5)
    right = FactoredCounts(space, 2, parents=((0, 1), (1,)))
    wrong = FactoredCounts(space, 2)
    right.record(s, a, s2)
    wrong.record(s, a, s2)
    assert tv_error(right, t) < 0.03 < 0.1 < tv_error(wrong, t)
    assert parents_from_names(space, {"x": ["y", "x"]}) == ((0, 1), (1,))
    with pytest.raises(ValidationError):
        parents_from_names(space, {"z": ["x"]})
    with pytest.raises(ValidationError, match="parents"):
        FactoredCounts(space, 2, parents=((0, 5), (1,)))


def test_cells_of_the_full_scenario_are_a_few_hundred_instead_of_half_a_million():
    full = builtin("full")
    assert (full.n_states, full.n_actions) == (243, 8)
    assert full.space.levels == (3, 3, 3, 3, 3)
    fac = FactoredCounts(full.space, full.n_actions)
    assert fac.n_cells == 5 * 8 * 3 * 3 == 360
    flat = TransitionCounts(full.n_states, full.n_actions)
    assert flat.counts().size == 243 * 8 * 243 == 472_392
    assert sum(n.size for n in fac.factor_counts()) == 360


def test_visits_information_gain_and_tables_by_hand():
    space = StateSpace(("x", "y"), (2, 2))  # flat index = 2 * (x - 1) + (y - 1)
    c = FactoredCounts(space, 1, prior=0.5)
    # (x, y): (1,1) -> (2,1), (1,2) -> (1,1), (1,1) -> (2,2)
    c.record([0, 1, 0], [0, 0, 0], [2, 0, 3])
    nx, ny = c.factor_counts()
    np.testing.assert_array_equal(nx[0], [[1, 2], [0, 0]])  # x = 1: next x = 1 once, 2 twice
    np.testing.assert_array_equal(ny[0], [[1, 1], [1, 0]])  # y = 1: next y 1, 2; y = 2: 1
    # n(s, a) = the smallest count among the factor rows predicting s.
    np.testing.assert_allclose(c.visits()[:, 0], [min(3, 2), min(3, 1), 0, 0])
    tab_x, tab_y = c.factors()
    np.testing.assert_allclose(tab_x[0, 0], [(0.5 + 1) / 4, (0.5 + 2) / 4])
    np.testing.assert_allclose(tab_y[0, 1], [(0.5 + 1) / 2, 0.5 / 2])
    p = c.dense()[0, 1]  # s = (1, 2): x' ~ tab_x[x=1], y' ~ tab_y[y=2]
    np.testing.assert_allclose(p, np.outer(tab_x[0, 0], tab_y[0, 1]).ravel())
    ig = c.information_gain()
    want = dirichlet_information_gain(0.5 + nx[0, 0]) + dirichlet_information_gain(0.5 + ny[0, 1])
    assert ig[1, 0] == pytest.approx(float(want))
    assert c.n_samples == 3
    assert c.mean_entropy() == pytest.approx(float(c.entropy().mean()))


def test_factored_operator_is_consistent_with_its_dense_tensor_in_a_batch():
    rng = np.random.default_rng(8)
    space = StateSpace(("x", "y", "z"), (2, 3, 2))
    c = FactoredCounts(space, 3, parents=((0, 2), (1,), (0, 1, 2)), batch=3, prior=0.1)
    n = 80
    c.record(
        rng.integers(0, 12, n),
        rng.integers(0, 3, n),
        rng.integers(0, 12, n),
        trial=rng.integers(0, 3, n),
    )
    check_operator_against_dense(c, rng)
    np.testing.assert_allclose(c.dense().sum(-1), 1.0)
    sub = c.subset(np.array([2, 0]))
    np.testing.assert_allclose(sub.dense(), c.dense()[[2, 0]])
    snap = c.copy()
    c.record([0], [0], [1], trial=[1])
    assert snap.n_samples[1] == c.n_samples[1] - 1


def gens(k):
    return [np.random.default_rng([k, i]) for i in range(2)]


def test_factored_posterior_samples_are_valid_and_seeded():
    c = FactoredCounts(SPACE, N_ACTIONS, batch=2)
    s, a, s2 = draw(flat_product(SPACE, true_factors()), 50, seed=1)
    c.record(s, a, s2, trial=np.arange(50) % 2)
    one = c.posterior_sample(0.5, gens(1))
    for tab in one.factors():
        assert np.all(tab >= 0)
        np.testing.assert_allclose(tab.sum(-1), 1.0)
    np.testing.assert_allclose(one.dense().sum(-1), 1.0)
    again = c.posterior_sample(0.5, gens(1))
    for x, y in zip(one.factors(), again.factors(), strict=True):
        np.testing.assert_array_equal(x, y)
    other = c.posterior_sample(0.5, gens(2))
    assert (
        max(np.abs(x - y).max() for x, y in zip(one.factors(), other.factors(), strict=True)) > 0.01
    )
    # The mean of many samples is the posterior mean of every factor row.
    g = [np.random.default_rng(3), np.random.default_rng(4)]
    draws = [c.posterior_sample(0.5, g).factors()[1] for _ in range(2000)]
    n1 = c.factor_counts()[1]
    mean = (0.5 + n1) / (1.5 + n1.sum(-1, keepdims=True))
    np.testing.assert_allclose(np.mean(draws, axis=0), mean, atol=0.03)
    with pytest.raises(ValidationError, match="generators"):
        c.posterior_sample(0.5, gens(1)[:1])


@pytest.mark.parametrize("mode", ["pair", "global"])
def test_factored_forgetting_one_is_no_forgetting(mode):
    s, a, s2 = draw(flat_product(SPACE, true_factors()), 30, seed=2)
    plain = FactoredCounts(SPACE, N_ACTIONS)
    same = FactoredCounts(SPACE, N_ACTIONS, forgetting=1.0, forgetting_mode=mode)
    for i in range(30):
        plain.record(s[i], a[i], s2[i])
        same.record(s[i], a[i], s2[i])
    for x, y in zip(plain.factor_counts(), same.factor_counts(), strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(plain.dense(), same.dense())


def test_factored_forgetting_and_window_by_hand():
    space = StateSpace(("x", "y"), (2, 2))
    pair = FactoredCounts(space, 1, forgetting=0.5, forgetting_mode="pair")
    glob = FactoredCounts(space, 1, forgetting=0.5, forgetting_mode="global")
    for c in (pair, glob):
        c.record(0, 0, 2)  # (1,1) -> (2,1)
        c.record(3, 0, 0)  # (2,2) -> (1,1): other factor rows of both variables
        c.record(0, 0, 3)  # (1,1) -> (2,2)
    nx, ny = pair.factor_counts()
    np.testing.assert_allclose(nx[0], [[0, 1.5], [1, 0]])  # row x=1 decayed once before +1
    np.testing.assert_allclose(ny[0], [[0.5, 1], [1, 0]])
    gx, gy = glob.factor_counts()
    np.testing.assert_allclose(gx[0], [[0, 1.25], [0.5, 0]])  # everything decays every step
    np.testing.assert_allclose(gy[0], [[0.25, 1], [0.5, 0]])
    assert glob.n_samples == pytest.approx(1.75)
    w = 2
    win = FactoredCounts(space, 1, window=w)
    seq = [(0, 2), (3, 0), (0, 3), (1, 1), (2, 0)]
    for t, (s, s2) in enumerate(seq):
        win.record(s, 0, s2)
        ref = FactoredCounts(space, 1)
        for s_, s2_ in seq[max(0, t + 1 - w) : t + 1]:
            ref.record(s_, 0, s2_)
        for x, y in zip(win.factor_counts(), ref.factor_counts(), strict=True):
            np.testing.assert_allclose(x, y, atol=1e-12)
        assert win.n_samples == min(t + 1, w)


def test_factored_counts_validate():
    with pytest.raises(ValidationError, match="forgetting"):
        FactoredCounts(SPACE, 2, forgetting=0.0)
    with pytest.raises(ValidationError, match="forgetting_mode"):
        FactoredCounts(SPACE, 2, forgetting_mode="row")
    with pytest.raises(ValidationError, match="window"):
        FactoredCounts(SPACE, 2, window=0)
    c = FactoredCounts(SPACE, 2)
    with pytest.raises(ValidationError, match="next_state"):
        c.record(0, 0, 27)
    with pytest.raises(ValidationError, match="weight"):
        c.record(0, 0, 1, weight=-1.0)
    assert math.isclose(float(c.mean_entropy()), 3 * math.log2(3))


# --- Effects: rows of variables an action keeps are known -------------------------------------
EFFECT_SPACE = StateSpace(("x", "y"), (3, 2))  # flat s = 2*x + y (0-based levels)


def test_effects_pin_the_rows_of_the_variables_an_action_keeps():
    # Action 0 changes x only, action 1 both, action 2 nothing; x's parents are (x, y).
    fc = FactoredCounts(
        EFFECT_SPACE, 3, parents=((0, 1), (1,)), prior=1.0, effects=((0,), (1, 0), ())
    )
    assert fc.effects == ((0,), (0, 1), ())
    fc.record([0, 5, 3], [0, 1, 2], [2, 0, 3])  # (x=0,y=0) a0 -> (1,0); (2,1) a1 -> (0,0)
    fx, fy = fc.factors()
    # y under a0 and a2, x under a2: all mass on the current level, whatever was counted.
    np.testing.assert_array_equal(fy[0], [[1, 0], [0, 1]])
    np.testing.assert_array_equal(fy[2], [[1, 0], [0, 1]])
    # x's configuration is 2*x + y: its level is c // 2.
    np.testing.assert_array_equal(fx[2], np.eye(3)[[0, 0, 1, 1, 2, 2]])
    # Learned rows are the Dirichlet means: x under a0 at (0, 0) saw level 1 once.
    np.testing.assert_allclose(fx[0, 0], [1 / 4, 2 / 4, 1 / 4])
    np.testing.assert_allclose(fx[0, 1], [1 / 3] * 3)
    np.testing.assert_allclose(fy[1, 1], [2 / 3, 1 / 3])  # y=1 under a1 went to 0
    # do_nothing is the identity and has nothing left to learn.
    np.testing.assert_array_equal(fc.dense()[2], np.eye(6))
    h = fc.entropy()
    np.testing.assert_array_equal(h[:, 2], 0.0)
    # Under a0, only x is uncertain: entropy of x's row (y's row is known).
    np.testing.assert_allclose(h[0, 0], -(2 * 0.25 * np.log2(0.25) + 0.5 * np.log2(0.5)))
    v = fc.visits()
    assert np.all(np.isinf(v[:, 2]))
    np.testing.assert_array_equal(v[:, 0], [1, 0, 0, 0, 0, 0])  # x's row counts only
    np.testing.assert_array_equal(v[:, 1], [0, 0, 0, 0, 0, 1])  # min over x's and y's rows
    ig = fc.information_gain()
    np.testing.assert_array_equal(ig[:, 2], 0.0)
    gx = dirichlet_information_gain(np.array([[1.0, 2.0, 1.0]]))[0]
    assert ig[0, 0] == pytest.approx(gx)
    sample = fc.posterior_sample(1.0, [np.random.default_rng(0)])
    np.testing.assert_array_equal(sample.dense()[2], np.eye(6))
    np.testing.assert_array_equal(sample.factors()[1][0], [[1, 0], [0, 1]])
    copy = fc.copy()
    np.testing.assert_array_equal(copy.dense(), fc.dense())
    assert copy.effects == fc.effects


def test_without_effects_the_learner_is_unchanged():
    a = FactoredCounts(EFFECT_SPACE, 3, parents=((0, 1), (1,)))
    b = FactoredCounts(EFFECT_SPACE, 3, parents=((0, 1), (1,)), effects=((0, 1),) * 3)
    for fc in (a, b):
        fc.record([0, 5, 3], [0, 1, 2], [2, 0, 3])
    assert a.effects is None
    np.testing.assert_array_equal(a.dense(), b.dense())
    np.testing.assert_array_equal(a.visits(), b.visits())
    np.testing.assert_array_equal(a.information_gain(), b.information_gain())


@pytest.mark.parametrize(
    ("parents", "effects", "field", "needle"),
    [
        (None, ((0,), ()), "effects", "need one entry per action (3), got 2"),
        (None, ((0,), (), (2,)), "effects[2]", "variable indices must be in 0..1"),
        (((0,), (0,)), ((0,), (), ()), "effects[0]", "keeps variable 1, which is not among"),
    ],
)
def test_effects_are_checked(parents, effects, field, needle):
    with pytest.raises(ValidationError) as e:
        FactoredCounts(EFFECT_SPACE, 3, parents=parents, effects=effects)
    assert e.value.field == field and needle in e.value.message
