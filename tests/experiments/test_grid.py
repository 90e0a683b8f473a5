import dataclasses
import os

import numpy as np
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

from apomdp.config.spec import parse_spec
from apomdp.experiments.grid import (
    GridEntry,
    UnavailablePlanner,
    as_entries,
    condition_label,
    run_grid,
)
from apomdp.experiments.metrics import METRICS
from apomdp.experiments.results import ResultStore, condition_id
from apomdp.experiments.runner import LocalRunner
from apomdp.experiments.stored import read_manifest
from apomdp.report import build_report

SPEC = """
name = "tiny"
seed = 11
[[grid]]
name = "r"
reward = ["svr", "isvr", "msvr"]
replan_every = [1, 4]
trials = 6
iterations = 10

[[grid]]
name = "big"
scenario = "real"
reward = "isvr"
trials = 3
iterations = 7
"""


@pytest.fixture(scope="module")
def spec():
    return parse_spec(SPEC, "tiny.toml")


def run_into(path, spec, workers=1, **kw):
    with LocalRunner(workers=workers) as runner, ResultStore(path, {"spec": spec.info()}) as st:
        return run_grid(spec.entries, runner, st, **kw)


def file_ids(path, cid):
    out = {}
    for sub in ("data/steps", "data/trials"):
        p = path / sub / f"{cid}.parquet"
        st = p.stat()
        out[sub] = (st.st_ino, st.st_mtime_ns)
    st = (path / "data/conditions" / f"{cid}.json").stat()
    out["meta"] = (st.st_ino, st.st_mtime_ns)
    return out


def test_a_small_grid_runs_end_to_end_with_the_parquet_schema(tmp_path, spec):
    outcomes = run_into(tmp_path, spec)
    assert [o.kind for o in outcomes] == ["computed"] * 7
    manifest = read_manifest(tmp_path)
    assert [c["grid"] for c in manifest["conditions"]] == ["r"] * 6 + ["big"]
    for entry, c in zip(spec.entries, manifest["conditions"], strict=True):
        cid = condition_id(entry.condition)
        assert c["id"] == cid and c["status"] == "done" and c["label"] == entry.label
        steps = pq.read_table(tmp_path / c["files"]["steps"])
        n = entry.condition.trials * entry.condition.iterations
        assert steps.num_rows == n
        variables = list(entry.condition.scenario.space.variables)
        assert steps.column_names == [
            "condition_id",
            "trial",
            "iteration",
            "state",
            *(f"state_{v}" for v in variables),
            "action",
            "next_state",
            "reward",
            "true_impact",
            "true_value",
            "entropy",
            "rank",
        ]
        assert str(steps.schema.field("reward").type) == "double"
        assert str(steps.schema.field("state_satisfaction").type) == "int16"
        assert max(steps.column("trial").to_pylist()) == entry.condition.trials - 1
    # every per-trial file shares one schema: the folder reads as one dataset
    trials = ds.dataset(tmp_path / "data/trials", format="parquet").to_table()
    assert trials.num_rows == 6 * 6 + 3
    assert trials.column_names == ["condition_id", "trial", *METRICS]
    assert all(str(trials.schema.field(m).type) == "double" for m in METRICS)


def test_results_are_readable_by_pandas(tmp_path, spec):
    pd = pytest.importorskip("pandas")
    run_into(tmp_path, spec)
    frame = pd.read_parquet(tmp_path / "data/trials")
    assert len(frame) == 39 and frame["trial"].dtype == np.int32
    cid = condition_id(spec.conditions[0])
    steps = pd.read_parquet(tmp_path / "data/steps" / f"{cid}.parquet")
    assert len(steps) == 60 and steps["state_volume"].between(1, 3).all()
    assert steps["reward"].dtype == np.float64


def test_interrupted_run_resumes_without_recomputing_and_matches(tmp_path, spec):
    whole = tmp_path / "whole"
    run_into(whole, spec)

    cut = tmp_path / "cut"
    seen = []

    def stop_after_first(outcome):
        seen.append(outcome)
        if len(seen) == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_into(cut, spec, on_outcome=stop_after_first)
    first = condition_id(spec.conditions[0])
    second = condition_id(spec.conditions[1])
    assert (cut / "data/conditions" / f"{first}.json").exists()
    assert not (cut / "data/conditions" / f"{second}.json").exists()
    manifest = read_manifest(cut)
    assert manifest["run"]["complete"] is False
    assert [c["status"] for c in manifest["conditions"]] == ["done"] + ["pending"] * 6
    before = file_ids(cut, first)

    outcomes = run_into(cut, spec)
    assert [o.kind for o in outcomes] == ["stored"] + ["computed"] * 6
    assert file_ids(cut, first) == before  # not rewritten: same inode and mtime
    assert read_manifest(cut)["run"]["complete"] is True
    for c in spec.conditions:
        cid = condition_id(c)
        for sub in ("data/steps", "data/trials"):
            a = pq.read_table(whole / sub / f"{cid}.parquet").drop_columns(
                ["trial_seconds"] if sub == "data/trials" else []
            )
            b = pq.read_table(cut / sub / f"{cid}.parquet").drop_columns(
                ["trial_seconds"] if sub == "data/trials" else []
            )
            assert a.equals(b), (cid, sub)


def test_interruption_inside_a_condition_leaves_no_partial_files(tmp_path, spec):
    def bars(label):
        def update(done, total):
            if label == spec.entries[2].label and done > 0:
                raise KeyboardInterrupt

        return update

    with pytest.raises(KeyboardInterrupt):
        run_into(tmp_path, spec, bars=bars)
    done = sorted(p.stem for p in (tmp_path / "data/conditions").glob("*.json"))
    assert done == sorted(condition_id(c) for c in spec.conditions[:2])
    steps = sorted(p.stem for p in (tmp_path / "data/steps").glob("*.parquet"))
    assert steps == done
    assert [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")] == []
    outcomes = run_into(tmp_path, spec)
    assert [o.kind for o in outcomes] == ["stored"] * 2 + ["computed"] * 5


def test_unavailable_and_skipped_conditions_are_recorded_not_run(tmp_path, spec):
    base = spec.conditions[0]
    gone = dataclasses.replace(base, planner=UnavailablePlanner("sarsop", "not built yet"))
    entries = [
        GridEntry(base, "g"),
        GridEntry(gone, "g"),
        GridEntry(spec.conditions[1], "g", skip="not selected"),
    ]
    with LocalRunner(1) as runner, ResultStore(tmp_path) as store:
        outcomes = run_grid(entries, runner, store)
    assert [o.kind for o in outcomes] == ["computed", "unavailable", "skipped"]
    statuses = [c["status"] for c in read_manifest(tmp_path)["conditions"]]
    assert statuses == ["done", "unavailable: not built yet", "skipped: not selected"]
    assert len(list((tmp_path / "data/conditions").glob("*.json"))) == 1
    # a skipped condition whose results are stored still counts as done
    with LocalRunner(1) as runner, ResultStore(tmp_path) as store:
        again = run_grid([GridEntry(base, "g", skip="not selected")], runner, store)
    assert [o.kind for o in again] == ["stored"]


def test_duplicates_run_once_and_labels_name_the_condition(spec):
    entries = as_entries([*spec.conditions, spec.conditions[0]])
    assert len(entries) == 7
    assert condition_label(spec.conditions[2]) == "reduced QMDP ISVR t_c=1 n=10 seed=11"


def test_table1_csv_is_byte_identical_for_one_or_two_workers(tmp_path, spec):
    one, two = tmp_path / "one", tmp_path / "two"
    run_into(one, spec, workers=1)
    run_into(two, spec, workers=2)
    a = build_report(one, figures=False)
    b = build_report(two, figures=False)
    assert a.table1_csv.read_bytes() == b.table1_csv.read_bytes()
    assert a.table1_md.read_bytes() == b.table1_md.read_bytes()
    assert len(a.table1_csv.read_text().splitlines()) == 1 + 7
    assert os.path.getsize(a.timings_csv) > 0
