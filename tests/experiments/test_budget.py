"""Memory budgets: estimates by hand, batches sized to fit, refusals before anything runs."""

from __future__ import annotations

import numpy as np
import pytest

from apomdp.agent.memory import agent_memory, human
from apomdp.agent.schedule import Every
from apomdp.cli.main import main
from apomdp.config import registry
from apomdp.errors import ValidationError
from apomdp.experiments.budget import batch_memory, results_bytes, trials_per_batch
from apomdp.experiments.condition import Condition
from apomdp.experiments.runner import LocalRunner
from apomdp.scenarios import reduced, scenario_from_mapping
from apomdp.simulation.setup import agent_setup
from apomdp.solvers.mdp import ValueIteration
from apomdp.solvers.qmdp import QMDPSolver

ISVR = registry.reward_family("isvr")


def test_agent_memory_by_hand():
    sc = reduced()  # 9 states, 3 actions: policy iteration under auto
    est = agent_memory(agent_setup(sc, ISVR, QMDPSolver(), Every(1)), batch=10, steps=100)
    sa = 27
    assert est.parts["learner"] == 10 * (3 * sa + 2 * 100) * 8  # totals, entropies, visits, cells
    assert est.parts["rewards"] == 10 * 3 * sa * 8
    assert est.parts["solver"] == 10 * (6 * sa + 3 * 81) * 8  # Q work + S x S policy matrices
    vi = agent_memory(agent_setup(sc, ISVR, QMDPSolver(ValueIteration()), Every(1)), batch=10)
    assert vi.parts["solver"] == 10 * 6 * sa * 8
    noisy = agent_setup(sc, ISVR, QMDPSolver(), Every(1), observation_accuracy=0.9)
    assert agent_memory(noisy).parts["belief"] == (3 * 9 * 9 + 3 * 81) * 8
    assert human(3 << 30) == "3.0 GiB" and human(512) == "512 B"


def test_batches_shrink_to_fit_and_give_the_same_numbers():
    cond = Condition(reduced(), ISVR, trials=30, iterations=25, seed=2)
    one = batch_memory(cond, 1).total
    budget = results_bytes(cond) + 7 * one + one // 2
    assert trials_per_batch(cond, budget) == 7  # the estimate is linear in the batch here
    assert trials_per_batch(cond, 1 << 30) == 30
    small = LocalRunner(1, memory=budget).run(cond)
    big = LocalRunner(1).run(cond)
    for key in ("top3_percent", "cumulative_reward", "final_entropy"):
        np.testing.assert_array_equal(small.metrics[key], big.metrics[key])


def test_what_cannot_fit_is_refused_naming_the_cause():
    cond = Condition(reduced(), ISVR, trials=10_000_000, iterations=10_000_000)
    with pytest.raises(ValidationError) as e:
        trials_per_batch(cond, 8 << 30)
    assert e.value.field == "trials" and "PiB" in e.value.message
    big = scenario_from_mapping(
        {"variables": {"x": 100, "y": 50}, "actions": [f"a{i}" for i in range(400)]}
    )
    with pytest.raises(ValidationError) as e:
        trials_per_batch(Condition(big, ISVR, trials=10, iterations=10), 64 << 20)
    assert e.value.field == "scenario" and "5000 states x 400 actions" in e.value.message


def test_the_command_line_refuses_before_anything_is_stored(tmp_path, capsys):
    spec = tmp_path / "huge.toml"
    spec.write_text("[[grid]]\ntrials = 10000000\niterations = 10000000\n")
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the results need about 17.1 PiB" in err
    assert not out.exists()
    assert main(["simulate", "--trials", "200", "--iterations", "50", "--max-memory", "64K"]) == 2
    assert "--trials: 200 trials x 50 iterations" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["simulate", "--max-memory", "lots"])
    assert "--max-memory: must be a size in bytes" in capsys.readouterr().err


def test_a_noisy_sensor_is_not_built_until_it_is_used():
    import tracemalloc

    big = scenario_from_mapping({"variables": {"x": 100, "y": 100}, "actions": ["a", "b"]})
    tracemalloc.start()
    try:
        cond = Condition(big, ISVR, trials=5, iterations=5, observation_accuracy=0.9)
        with pytest.raises(ValidationError, match="one trial needs about"):
            trials_per_batch(cond, 256 << 20)  # Z alone is 10^4 x 10^4 floats per action
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 32 << 20
