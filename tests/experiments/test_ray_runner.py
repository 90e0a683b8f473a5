import re
import sys

import numpy as np
import pytest

from apomdp.config.spec import parse_spec
from apomdp.experiments.grid import run_grid
from apomdp.experiments.results import ResultStore
from apomdp.experiments.runner import LocalRunner
from apomdp.report import build_report

SPEC = """
name = "ray-tiny"
seed = 3
[[grid]]
reward = ["isvr", "msvr"]
replan_every = 1
trials = 9
iterations = 12
"""


@pytest.fixture(scope="module")
def ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def same(a, b):
    for name in ("states", "actions", "rewards", "entropy", "ranks", "impacts", "values"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for k in a.metrics:
        if k != "trial_seconds":
            assert np.array_equal(a.metrics[k], b.metrics[k]), k


@pytest.mark.ray
def test_ray_results_equal_local_results(ray, tmp_path):
    from apomdp.experiments.ray_runner import RayRunner

    spec = parse_spec(SPEC, "ray.toml")
    calls = []
    with RayRunner(max_chunk=4) as remote:
        assert remote.parallelism == 2
        far = [remote.run(c, lambda d, t: calls.append((d, t))) for c in spec.conditions]
    assert ray.is_initialized()  # a cluster it did not start is left running
    with LocalRunner(workers=1) as local:
        near = [local.run(c) for c in spec.conditions]
    for a, b in zip(far, near, strict=True):
        same(a, b)
    assert calls[-1] == (9 * 12, 9 * 12)
    assert all(0 <= d <= t for d, t in calls)

    # whole grids through the store give byte-identical tables
    for name, runner in (("ray", RayRunner()), ("local", LocalRunner(workers=1))):
        with runner, ResultStore(tmp_path / name, {"spec": spec.info()}) as store:
            run_grid(spec.entries, runner, store)
    a = build_report(tmp_path / "ray", figures=False).table1_csv.read_bytes()
    b = build_report(tmp_path / "local", figures=False).table1_csv.read_bytes()
    assert a == b


@pytest.mark.ray
def test_ray_runner_needs_a_context(ray):
    from apomdp.errors import ValidationError
    from apomdp.experiments.ray_runner import RayRunner

    spec = parse_spec(SPEC, "ray.toml")
    with pytest.raises(ValidationError, match="use RayRunner as a context manager"):
        RayRunner().run(spec.conditions[0])
    with pytest.raises(ValidationError, match="workers: must be >= 1"):
        RayRunner(workers=0)


def test_a_missing_ray_is_a_clear_error(monkeypatch):
    from apomdp.errors import MissingExtraError
    from apomdp.experiments.ray_runner import RayRunner

    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(MissingExtraError, match=re.escape("pip install 'apomdp[ray]'")):
        RayRunner().__enter__()


POPULATION_SPEC = """
name = "ray-population"
seed = 5
[[grid]]
users = "population"
types = 2
population_prior = ["pooled", "mixture"]
wave = 4
trials = 10
iterations = 12
"""


@pytest.mark.ray
def test_ray_runs_waves_like_the_local_runner(ray):
    from apomdp.experiments.ray_runner import RayRunner

    spec = parse_spec(POPULATION_SPEC, "ray-population.toml")
    calls = []
    with RayRunner(max_chunk=3) as remote:
        far = [remote.run(c, lambda d, t: calls.append((d, t))) for c in spec.conditions]
    with LocalRunner(workers=1) as local:
        near = [local.run(c) for c in spec.conditions]
    for a, b in zip(far, near, strict=True):
        same(a, b)
        assert a.waves == b.waves and len(a.waves) == 3
        assert a.waves[1]["prior"]["users"] == 4
    assert calls[-1] == (10 * 12, 10 * 12)
    assert all(0 <= d <= t for d, t in calls)
