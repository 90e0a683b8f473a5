import json
import os
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

from apomdp.config.spec import parse_spec
from apomdp.errors import ValidationError
from apomdp.experiments.grid import GridEntry, condition_params, run_grid
from apomdp.experiments.metrics import METRICS
from apomdp.experiments.results import ResultStore, condition_id
from apomdp.experiments.runner import LocalRunner
from apomdp.experiments.stored import load_run, read_manifest

SPEC = """
name = "tiny"
[[grid]]
scenario = ["reduced", "real"]
reward = ["svr", "msvr"]
trials = 6
iterations = 10
seed = 5
"""


@pytest.fixture(scope="module")
def spec():
    return parse_spec(SPEC, "tiny.toml")


@pytest.fixture(scope="module")
def results(spec):
    with LocalRunner(workers=1) as r:
        return [r.run(c) for c in spec.conditions]


def test_condition_id_is_a_stable_hash_of_the_parameters(spec):
    a = condition_id(spec.conditions[0])
    assert len(a) == 12 and int(a, 16) >= 0
    assert a == condition_id(parse_spec(SPEC, "other-name.toml").conditions[0])
    ids = {condition_id(c) for c in spec.conditions}
    assert len(ids) == 4
    assert condition_id(spec.with_trials(7).conditions[0]) != a


def test_save_writes_parquet_with_the_documented_schema(tmp_path, spec, results):
    store = ResultStore(tmp_path)
    entry = GridEntry(spec.conditions[2], "g")  # real scenario, 27 states, svr
    res = results[2]
    store.save(entry, res)
    cid = condition_id(entry.condition)
    steps = pq.read_table(store.steps_path(cid))
    assert steps.num_rows == 6 * 10
    schema = {f.name: str(f.type) for f in steps.schema}
    assert schema == {
        "condition_id": "string",
        "trial": "int32",
        "iteration": "int32",
        "state": "int32",
        "state_satisfaction": "int16",
        "state_volume": "int16",
        "state_distance": "int16",
        "action": "int16",
        "next_state": "int32",
        "reward": "double",
        "true_impact": "double",
        "true_value": "double",
        "entropy": "double",
        "rank": "int32",
    }
    cols = steps.to_pydict()
    assert set(cols["condition_id"]) == {cid}
    assert cols["trial"][:11] == [0] * 10 + [1]
    assert cols["iteration"][:11] == [*range(10), 0]
    assert cols["state"] == res.states[:, :-1].reshape(-1).tolist()
    assert cols["next_state"] == res.states[:, 1:].reshape(-1).tolist()
    space = entry.condition.scenario.space
    levels = space.levels_of(np.asarray(cols["state"]))
    assert cols["state_distance"] == levels[:, 2].tolist()
    assert np.array_equal(np.asarray(cols["reward"]), res.rewards.reshape(-1))
    assert np.array_equal(np.asarray(cols["rank"]), res.ranks.reshape(-1))
    trials = pq.read_table(store.trials_path(cid))
    assert trials.column_names == ["condition_id", "trial", *METRICS]
    # a new metric is appended: the columns stored before it keep their place
    first = ("cumulative_reward", "top3_percent", "final_entropy", "true_impact", "mean_value")
    assert trials.column_names[2:] == [*first, "trial_seconds", "top_value_percent"]
    assert trials.num_rows == 6
    for m in METRICS:
        assert np.array_equal(trials.column(m).to_numpy(), res.metrics[m])
    meta = json.loads(store.meta_path(cid).read_text())
    assert meta["id"] == cid and meta["params"] == condition_params(entry.condition)
    assert meta["files"]["steps"]["rows"] == 60
    assert meta["scenario"]["variables"] == {"satisfaction": 3, "volume": 3, "distance": 3}
    leftovers = [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]
    assert leftovers == []


def test_is_complete_checks_parameters_and_file_integrity(tmp_path, spec, results):
    store = ResultStore(tmp_path)
    entry = GridEntry(spec.conditions[0])
    assert not store.is_complete(entry)
    store.save(entry, results[0])
    assert store.is_complete(entry)
    assert not store.is_complete(GridEntry(spec.conditions[1]))
    cid = condition_id(entry.condition)
    path = store.trials_path(cid)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    assert not store.is_complete(entry)
    store.save(entry, results[0])
    assert store.is_complete(entry)
    meta = json.loads(store.meta_path(cid).read_text())
    meta["params"]["trials"] = 99
    store.meta_path(cid).write_text(json.dumps(meta))
    assert not store.is_complete(entry)
    store.meta_path(cid).write_text("{not json")
    assert not store.is_complete(entry)


def test_manifest_and_loading_round_trip(tmp_path, spec, results):
    info = {"spec": spec.info(), "run": {"backend": "local", "workers": 1}}
    with LocalRunner(workers=1) as runner, ResultStore(tmp_path, info) as store:
        run_grid(spec.entries, runner, store)
    m = read_manifest(tmp_path)
    assert m["format"] == "apomdp-results/1"
    assert m["spec"]["name"] == "tiny" and m["spec"]["seed"] == 5
    assert m["run"]["complete"] is True and m["run"]["backend"] == "local"
    assert {"apomdp", "numpy", "python", "pyarrow"} <= set(m["versions"])
    assert m["machine"]["cores"] == os.cpu_count()
    assert [c["status"] for c in m["conditions"]] == ["done"] * 4
    run = load_run(tmp_path)
    assert [c.id for c in run] == [condition_id(c) for c in spec.conditions]
    for stored, res, entry in zip(run, results, spec.entries, strict=True):
        assert stored.complete and stored.label == entry.label
        assert stored.wall_seconds is not None and stored.wall_seconds > 0
        got = stored.metrics()
        for k in METRICS:
            if k != "trial_seconds":
                assert np.array_equal(got[k], res.metrics[k]), k
        s = stored.series()
        assert np.array_equal(s.rewards, res.rewards)
        assert np.array_equal(s.entropy, res.entropy)
        assert np.array_equal(s.ranks, res.ranks)
    with ResultStore(tmp_path):  # the run released its lock
        pass


_HOLD = """
import sys, time
from apomdp.experiments.results import ResultStore
with ResultStore(sys.argv[1]):
    print("held", flush=True)
    time.sleep(60)
"""


def test_a_locked_directory_refuses_a_second_run(tmp_path):
    def pid_in_lock() -> int:
        return int((tmp_path / ".lock").read_text().split()[0])

    with ResultStore(tmp_path):
        assert pid_in_lock() == os.getpid()
        with pytest.raises(
            ValidationError, match=rf"is in use by another run \(pid {os.getpid()}: "
        ):
            ResultStore(tmp_path).__enter__()
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(tmp_path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        with pytest.raises(ValidationError) as e:
            ResultStore(tmp_path).__enter__()
        assert e.value.message == (
            f"{tmp_path} is in use by another run (pid {holder.pid}: python {tmp_path})"
        )
    finally:
        holder.kill()
        holder.wait()
    # a killed run leaves its lock file, with its pid, but no lock: the next run goes ahead
    assert pid_in_lock() == holder.pid
    (tmp_path / ".x.parquet.123-abcd.tmp").write_bytes(b"half")  # a killed write's leftover
    with ResultStore(tmp_path):
        assert pid_in_lock() == os.getpid()
    assert not (tmp_path / ".x.parquet.123-abcd.tmp").exists()


def test_reading_a_directory_without_manifest_is_a_clear_error(tmp_path):
    with pytest.raises(ValidationError, match=r"has no manifest\.json: not a results directory"):
        load_run(tmp_path)


def test_a_missing_pyarrow_is_a_clear_error(tmp_path, monkeypatch, spec, results):
    from apomdp.errors import MissingExtraError

    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    with pytest.raises(MissingExtraError) as info:
        ResultStore(tmp_path).save(GridEntry(spec.conditions[0]), results[0])
    assert str(info.value) == (
        "storing results as Parquet needs pyarrow, which is not installed: "
        "pip install 'apomdp[report]'"
    )
    assert isinstance(info.value, ImportError)
