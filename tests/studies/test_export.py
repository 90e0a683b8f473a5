"""The study export: tidy tables whose every number is checked against its definition."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

from apomdp.studies.export import (
    PARTICIPANT_COLUMNS,
    STEP_HEAD,
    STEP_TAIL,
    StudyData,
    dense_ranks,
    write_export,
)
from apomdp.studies.instruments import GODSPEED


def _rows(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def test_dense_ranks_share_a_rank_between_equal_values():
    v = np.array([10.0, 30.0, 20.0, 30.0, 10.0])
    assert dense_ranks(v).tolist() == [3, 1, 2, 1, 3]


def test_the_steps_table_is_tidy_and_each_column_means_what_it_says(between_study):
    data, _ = between_study
    t = data.steps
    assert t.columns == (*STEP_HEAD, "satisfaction", "volume", "distance", *STEP_TAIL)
    rows = _rows(t.to_csv())  # read back as a lab would
    assert len(rows) == 6 * 12
    by_session: dict[str, list[dict[str, str]]] = {}
    for r in rows:
        by_session.setdefault(r["session"], []).append(r)
    assert sorted(by_session) == [f"ward.P0{k}.1" for k in range(1, 7)]
    for sid, steps in by_session.items():
        assert [int(r["step"]) for r in steps] == list(range(1, 13))
        running = 0.0
        for r in steps:
            sat = int(r["satisfaction"])
            assert float(r["value"]) == 10.0 * sat  # real: V = 10 * satisfaction
            assert int(r["value_rank"]) == 4 - sat  # three ranks, not 27
            assert r["top_valued"] == ("true" if sat == 3 else "false")
            running += float(r["reward"])
            assert float(r["cumulative_reward"]) == pytest.approx(running, abs=1e-9)
            assert float(r["reward"]) == pytest.approx(
                float(r["value_impact"]) + float(r["info_bonus"]), abs=1e-9
            )
            assert r["time_utc"].endswith("Z") and float(r["latency_ms"]) > 0
            assert r["excluded"] == ("true" if sid == "ward.P03.1" else "false")
            if r["condition"] == "svr":
                assert abs(float(r["info_bonus"])) < 1e-9  # SVR has no bonus
        assert steps[0]["top1_action"] and steps[0]["top1_value"]
    p02 = by_session["ward.P02.1"]
    assert [r["override"] for r in p02[:3]] == ["false", "true", "false"]
    assert p02[1]["action"] == "volume_up" and p02[1]["suggested_action"] != "volume_up"
    assert p02[0]["annotation"] == "participant laughed"
    assert p02[1]["annotation"] == "first note after step 2 | second note after step 2"
    assert all(r["annotation"] == "" for r in p02[2:])


def test_each_participant_row_is_its_sessions_steps_summed_up(between_study):
    data, _ = between_study
    steps = _rows(data.steps.to_csv())
    people = _rows(data.participants.to_csv())
    assert list(people[0])[: len(PARTICIPANT_COLUMNS)] == list(PARTICIPANT_COLUMNS)
    for p in people:
        mine = [r for r in steps if r["session"] == p["session"]]
        assert int(p["steps"]) == len(mine) == 12
        assert float(p["cumulative_reward"]) == pytest.approx(
            sum(float(r["reward"]) for r in mine), abs=1e-9
        )
        assert float(p["mean_value"]) == pytest.approx(np.mean([float(r["value"]) for r in mine]))
        top = np.mean([r["top_valued"] == "true" for r in mine])
        assert float(p["top_value_share"]) == pytest.approx(top)
        assert float(p["final_entropy"]) == float(mine[-1]["mean_entropy"])
        assert p["complete"] == "true"
        assert (p["excluded"], p["exclusion_reason"]) == (
            ("true", "did not understand the task") if p["participant"] == "P03" else ("false", "")
        )


def test_scale_scores_are_the_recoded_item_means(between_study):
    data, _ = between_study
    (sheet,) = [a for a in data.answers if a.participant == "P04"]
    row = next(r for r in data.participants.records() if r["participant"] == "P04")
    for scale, items in GODSPEED.scales:
        raw = [sheet.answers[i] for i in items]
        recoded = [6 - x if i in GODSPEED.reverse else x for i, x in zip(items, raw, strict=True)]
        assert row[f"godspeed_{scale}"] == pytest.approx(sum(recoded) / len(recoded))


def test_the_export_round_trips_through_json(between_study):
    data, _ = between_study
    again = StudyData.from_json(json.loads(json.dumps(data.to_json())))
    assert again.steps == data.steps and again.participants == data.participants
    assert again.answers == data.answers and again.spec == data.spec


def test_the_files_load_in_pandas_as_they_are(between_study, tmp_path: Path):
    pd = pytest.importorskip("pandas")  # in the test extra
    data, db = between_study
    written = write_export(data, tmp_path / "out", str(db))
    names = sorted(p.name for p in written)
    assert names == [
        "README.md", "answers_godspeed.csv", "participants.csv", "participants.parquet",
        "steps.csv", "steps.parquet", "study.toml",
    ]  # fmt: skip
    steps_csv = pd.read_csv(tmp_path / "out" / "steps.csv")
    steps_pq = pd.read_parquet(tmp_path / "out" / "steps.parquet")
    assert list(steps_csv.columns) == list(data.steps.columns) == list(steps_pq.columns)
    assert len(steps_csv) == len(steps_pq) == 72
    assert steps_csv["override"].dtype == bool and steps_pq["override"].dtype == bool
    assert steps_csv["satisfaction"].dtype.kind == "i" and steps_csv["reward"].dtype.kind == "f"
    np.testing.assert_allclose(steps_csv["reward"], steps_pq["reward"])
    people = pd.read_csv(tmp_path / "out" / "participants.csv")
    assert people.groupby("condition")["steps"].sum().to_dict() == {"isvr": 36, "svr": 36}
    assert (tmp_path / "out" / "study.toml").read_text() == data.spec.source
    answers = pd.read_csv(tmp_path / "out" / "answers_godspeed.csv")
    assert list(answers.columns) == ["participant", "order", *GODSPEED.items]


@pytest.mark.parametrize("what", ["export", "report"])
def test_a_study_export_or_report_replaces_only_its_own_files(between_study, tmp_path, what):
    from apomdp.studies.export import write_export
    from apomdp.studies.report import write_report

    data, db = between_study
    out = tmp_path / "out"
    mine = out / ("steps.csv" if what == "export" else "index.html")
    out.mkdir()
    mine.write_text("the user's own file")

    def write(force=False):
        if what == "export":
            return write_export(data, out, str(db), force=force)
        return write_report(data, out, str(db), seed=1, force=force)

    with pytest.raises(Exception, match="exists and was not written by apomdp"):
        write()
    assert sorted(p.name for p in out.iterdir()) == [mine.name]  # all or nothing
    write(force=True)
    assert mine.read_text() != "the user's own file"
    write()  # its own files now: replaced without --force
