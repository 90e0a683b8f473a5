"""Users in waves with a population prior (experiments/waves)."""

import numpy as np
import pytest

from apomdp.errors import ValidationError
from apomdp.experiments import runner as runner_module
from apomdp.experiments.condition import Condition
from apomdp.experiments.oracle import oracle_condition, regret_curves
from apomdp.experiments.runner import LocalRunner, run_condition
from apomdp.experiments.waves import prior_generator, wave_bounds, wave_metrics
from apomdp.learning.learners import Learning
from apomdp.priors.population import fit_population_prior, user_counts
from apomdp.rewards.state_value import StateValueFamily
from apomdp.scenarios import reduced
from apomdp.simulation.population import PopulationUsers

ISVR = StateValueFamily("isvr", 1, 1.0)


def cond(**kw):
    base = dict(
        scenario=reduced(),
        reward=ISVR,
        trials=30,
        iterations=25,
        seed=7,
        users=PopulationUsers(types=2, type_noise=0.1, population_seed=7),
        population_prior="mixture",
        wave=10,
    )
    base.update(kw)
    return Condition(**base)


def same(a, b):
    for name in ("states", "actions", "rewards", "entropy", "values", "weights"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_wave_bounds():
    assert wave_bounds(30, 10) == [(0, 10), (10, 20), (20, 30)]
    assert wave_bounds(25, 10) == [(0, 10), (10, 20), (20, 25)]
    assert wave_bounds(5, 50) == [(0, 5)]
    with pytest.raises(ValidationError):
        wave_bounds(5, 0)


@pytest.mark.parametrize("kind", ["pooled", "mixture"])
def test_waves_do_not_depend_on_workers_or_chunks(kind, monkeypatch):
    c = cond(population_prior=kind)
    one = run_condition(c, workers=1)
    monkeypatch.setattr(runner_module, "small_job", lambda _c: False)  # use the pool
    with LocalRunner(workers=2, max_chunk=3) as r:
        two = r.run(c)
    same(one, two)
    assert one.waves == two.waves


def test_first_wave_is_the_flat_prior_and_later_waves_use_the_earlier_users():
    c = cond()
    res = run_condition(c)
    flat = run_condition(cond(population_prior="none", trials=10))
    # wave 0: the same users as the paper's learner, bit for bit
    for name in ("states", "actions", "rewards", "entropy"):
        assert np.array_equal(getattr(res, name)[:10], getattr(flat, name)), name
    assert res.waves[0]["prior"] is None
    # wave 1's prior: an independent fit on wave 0's users' transitions
    n = user_counts(res.states[:10], res.actions[:10], 9, 3)
    fit = fit_population_prior("mixture", n, prior_generator(7, 1), prior=c.prior)
    assert fit is not None
    assert res.waves[1]["prior"] == fit.describe()
    assert res.waves[2]["prior"]["users"] == 20
    # and it changes what the agents do
    other = run_condition(cond(population_prior="none"))
    assert not np.array_equal(res.actions[10:], other.actions[10:])


def test_user_counts_by_hand():
    states = np.array([[0, 1, 1], [2, 2, 0]])
    actions = np.array([[1, 0], [0, 0]])
    n = user_counts(states, actions, 3, 2)
    want = np.zeros((2, 2, 3, 3))
    want[0, 1, 0, 1] = want[0, 0, 1, 1] = 1
    want[1, 0, 2, 2] = want[1, 0, 2, 0] = 1
    np.testing.assert_array_equal(n, want)


def test_wave_metrics_by_hand():
    c = cond()
    res = run_condition(c)
    orc = run_condition(oracle_condition(c))
    waves = wave_metrics(res, orc)
    assert [w["users"] for w in waves] == [10, 10, 10]
    t3 = res.metrics["top3_percent"]
    o3 = orc.metrics["top3_percent"]
    reg = regret_curves(res.true_values, orc.true_values)[:, -1]
    for w, a in zip(waves, (0, 10, 20), strict=True):
        assert w["first_trial"] == a
        assert w["top3_percent"] == pytest.approx(t3[a : a + 10].mean())
        assert w["oracle_top3_percent"] == pytest.approx(o3[a : a + 10].mean())
        assert w["top3_ratio"] == pytest.approx(t3[a : a + 10].mean() / o3[a : a + 10].mean())
        assert w["regret"] == pytest.approx(reg[a : a + 10].mean())
        assert w["mean_value"] == pytest.approx(res.metrics["mean_value"][a : a + 10].mean())
    assert "oracle_top3_percent" not in wave_metrics(res)[0]
    with pytest.raises(ValidationError):
        wave_metrics(run_condition(cond(population_prior="none", trials=5)))


def test_oracle_of_a_population_condition_has_no_prior():
    assert oracle_condition(cond()).population_prior == "none"


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"population_prior": "types"}, "population_prior"),
        ({"wave": 0}, "wave"),
        ({"learning": Learning(window=5)}, "population_prior"),
        ({"learning": Learning(forgetting=0.9)}, "population_prior"),
        ({"observation_accuracy": 0.9}, "population_prior"),
    ],
)
def test_condition_refuses_what_a_population_prior_cannot_do(kw, field):
    with pytest.raises(ValidationError) as e:
        cond(**kw)
    assert e.value.field == field


def test_a_factored_learner_gets_a_factored_prior(monkeypatch):
    c = cond(learning=Learning(factored=True), trials=20)
    one = run_condition(c, workers=1)
    assert one.waves[1]["prior"]["factored"] is True
    monkeypatch.setattr(runner_module, "small_job", lambda _c: False)
    with LocalRunner(workers=2, max_chunk=4) as r:
        same(one, r.run(c))


def test_the_fits_between_waves_count_towards_the_memory_budget():
    from apomdp.experiments.budget import prior_fit_bytes
    from apomdp.priors.population import FIT_COPIES
    from apomdp.scenarios import full

    c = cond(scenario=full(), trials=1000, iterations=3)
    assert prior_fit_bytes(c) == 1000 * 8 * 243 * 243 * 8 * FIT_COPIES
    assert prior_fit_bytes(cond(population_prior="none")) == 0
    factored = cond(scenario=full(), trials=1000, iterations=3, learning=Learning(factored=True))
    assert prior_fit_bytes(factored) == 1000 * 360 * 8 * FIT_COPIES
    with pytest.raises(ValidationError) as e:
        LocalRunner(workers=1, memory=2 << 30).check(c)
    assert e.value.field == "population_prior" and "--factored" in str(e.value)
    assert LocalRunner(workers=1, memory=2 << 30).check(factored) >= 1
