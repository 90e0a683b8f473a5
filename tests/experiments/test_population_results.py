"""Conditions with a population prior: their waves are stored and read back, labels name them."""

import json

import pytest

from apomdp.config.spec import parse_spec
from apomdp.experiments.grid import condition_params, run_grid
from apomdp.experiments.results import ResultStore, condition_id, labelled, population_prior_label
from apomdp.experiments.runner import LocalRunner
from apomdp.experiments.stored import load_run

SPEC = """
name = "waves-tiny"
seed = 4
[[grid]]
name = "pop"
users = "population"
types = 2
population_prior = ["none", "pooled", "mixture"]
wave = 5
trials = 10
iterations = 12
"""


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    path = tmp_path_factory.mktemp("waves")
    spec = parse_spec(SPEC, "waves.toml")
    results = {}

    class Keep(ResultStore):
        def save(self, entry, result):
            results[condition_id(entry.condition)] = result
            super().save(entry, result)

    with LocalRunner(1) as runner, Keep(path, {"spec": spec.info()}) as store:
        run_grid(spec.entries, runner, store)
    return path, spec, results


def test_the_waves_round_trip_through_the_condition_json(stored):
    path, _, results = stored
    run = load_run(path)
    none, pooled, mixture = run.conditions
    assert none.waves == ()  # the flat prior: no waves, no key
    assert "waves" not in json.loads((path / "data/conditions" / f"{none.id}.json").read_text())
    for c, kind in ((pooled, "pooled"), (mixture, "mixture")):
        meta = json.loads((path / "data/conditions" / f"{c.id}.json").read_text())
        assert meta["waves"] == [dict(w) for w in results[c.id].waves]
        assert c.waves == tuple(results[c.id].waves)
        assert [w["wave"] for w in c.waves] == [0, 1]
        assert [w["first_trial"] for w in c.waves] == [0, 5]
        assert c.waves[0]["prior"] is None  # the first wave learns from the flat prior
        prior = c.waves[1]["prior"]
        assert prior["kind"] == kind and prior["users"] == 5
        assert len(prior["weights"]) == prior["types"]
        assert sum(prior["weights"]) == pytest.approx(1.0)
    assert pooled.waves[1]["prior"]["types"] == 1
    assert 1 <= mixture.waves[1]["prior"]["types"] <= 5


def test_results_stored_without_waves_read_back_as_having_none(stored, tmp_path):
    import shutil

    path, spec, _ = stored
    old = tmp_path / "old"
    shutil.copytree(path, old)
    for f in (old / "data/conditions").glob("*.json"):
        meta = json.loads(f.read_text())
        meta.pop("waves", None)
        f.write_text(json.dumps(meta))
    run = load_run(old)
    assert all(c.complete and c.waves == () for c in run.conditions)
    with ResultStore(old) as store:  # still complete: a rerun would skip them
        assert all(store.is_complete(e) for e in spec.entries)


def test_stored_labels_name_the_population_prior(stored):
    path, spec, _ = stored
    run = load_run(path)
    base = "reduced QMDP ISVR t_c=1 n=12 population(types=2, type_noise=0.1) seed=4"
    assert [c.label for c in run.conditions] == [
        base,
        f"{base} prior=pooled(wave=5)",
        f"{base} prior=mixture(wave=5)",
    ]
    assert [e.label for e in spec.entries] == [c.label for c in run.conditions]
    params = condition_params(spec.conditions[2])
    assert params["population_prior"] == {"kind": "mixture", "wave": 5}
    assert population_prior_label(params) == "prior=mixture(wave=5)"
    assert population_prior_label(condition_params(spec.conditions[0])) == ""
    # idempotent, and a label that already names the prior is kept
    assert labelled(run.conditions[2].label, params) == run.conditions[2].label
    assert labelled("x prior=mixture", params) == "x prior=mixture"
    assert labelled("reduced QMDP ISVR t_c=1 n=100", {"reward": "isvr"}) == (
        "reduced QMDP ISVR t_c=1 n=100"
    )
