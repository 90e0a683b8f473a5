"""A small study run through the session service, for the export, analysis and report tests."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from apomdp.service.sessions import SessionService
from apomdp.service.store import Store
from apomdp.studies.export import StudyData, study_data
from apomdp.studies.instruments import GODSPEED

BETWEEN = """
name = "ward"
scenario = "real"
seed = 5
[design]
kind = "between"
participants = 6
block_size = 2
[session]
steps = 12
[conditions.isvr]
reward = "isvr"
[conditions.svr]
reward = "svr"
[questionnaires.godspeed]
instrument = "godspeed"
"""
WITHIN = """
name = "cross"
scenario = "real"
seed = 6
[design]
kind = "within"
participants = 4
[session]
steps = 10
[conditions.isvr]
reward = "isvr"
[conditions.svr]
reward = "svr"
[questionnaires.comfort]
items = ["calm", "tense"]
reverse = ["tense"]
range = [1, 7]
[questionnaires.comfort.scales]
comfort = ["calm", "tense"]
"""


def play(service: SessionService, session: str, seed: int) -> None:
    """A scripted participant: a fixed random reaction per (state, action), until complete."""
    rng = np.random.default_rng(seed)
    table = rng.integers(1, 4, size=(27, 5, 3))
    state = [int(x) for x in rng.integers(1, 4, size=3)]
    while True:
        r = service.step(session, state)
        if r.complete:
            return
        flat = (state[0] - 1) * 9 + (state[1] - 1) * 3 + (state[2] - 1)
        state = [int(x) for x in table[flat, r.action]]


def godspeed_csv(rows: dict[str, list[int]]) -> str:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["participant", *GODSPEED.items])
    for pid, answers in rows.items():
        w.writerow([pid, *answers])
    return out.getvalue()


@pytest.fixture(scope="module")
def between_study(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[StudyData, Path]]:
    """Six participants between subjects; P02 overridden once and annotated, P03 excluded,
    every participant's Godspeed answers imported."""
    db = tmp_path_factory.mktemp("between") / "s.db"
    svc = SessionService(Store(db))
    try:
        svc.studies.create(BETWEEN)
        answers: dict[str, list[int]] = {}
        for k in range(1, 7):
            pid = f"P{k:02d}"
            p = svc.studies.enrol("ward", pid)
            sid = p.sessions[0].id
            if pid == "P02":
                svc.step(sid, [1, 1, 1])
                svc.session(sid).annotate("participant laughed")
                svc.session(sid).set_override("volume_up")
                svc.step(sid, [2, 1, 1])
                svc.session(sid).annotate("first note after step 2")
                svc.session(sid).annotate("second note after step 2")
            play(svc, sid, seed=k)
            if pid == "P03":
                svc.session(sid).exclude("did not understand the task")
            rng = np.random.default_rng(k)
            answers[pid] = [int(x) for x in rng.integers(1, 6, size=len(GODSPEED.items))]
        from apomdp.studies.instruments import read_answers_csv

        q = svc.studies.spec("ward").questionnaire("godspeed")
        rows = read_answers_csv(godspeed_csv(answers), q.instrument, "answers.csv", False)
        svc.studies.save_answers("ward", "godspeed", rows)
        data = study_data(svc.store, "ward")
    finally:
        svc.close()
    yield data, db


@pytest.fixture(scope="module")
def within_study(tmp_path_factory: pytest.TempPathFactory) -> Iterator[StudyData]:
    """Four participants within subjects, each in both conditions (the Latin square's order),
    with a two-item questionnaire after every session."""
    db = tmp_path_factory.mktemp("within") / "s.db"
    svc = SessionService(Store(db))
    try:
        svc.studies.create(WITHIN)
        sheets = ["participant,order,calm,tense"]
        for k in range(1, 5):
            pid = f"P{k:02d}"
            p = svc.studies.enrol("cross", pid)
            for s in p.sessions:
                play(svc, s.id, seed=10 * k + s.position)
                sheets.append(f"{pid},{s.position},{1 + (k + s.position) % 7},{1 + k % 7}")
        from apomdp.studies.instruments import read_answers_csv

        q = svc.studies.spec("cross").questionnaire("comfort")
        rows = read_answers_csv("\n".join(sheets), q.instrument, "comfort.csv", True)
        svc.studies.save_answers("cross", "comfort", rows)
        data = study_data(svc.store, "cross")
    finally:
        svc.close()
    yield data
