"""``apomdp store copy`` / ``migrate`` (issue 30, item 1): SQLite to a real PostgreSQL and back,
every row and every learned model the same, an occupied destination refused."""

from __future__ import annotations

import pytest

from apomdp.service.errors import StoreError
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store
from apomdp.service.store_copy import copy_store, model_digests
from apomdp.service.store_postgres import PostgresStore
from apomdp.studies.instrument_defs import GODSPEED
from apomdp.studies.instruments import AnswerRow
from tests.store_files import ward_study

pytest.importorskip("psycopg")

STUDY = ward_study(3)


def _fill(svc: SessionService) -> list[str]:
    """Sessions of every kind of row: steps with keys, background plans, a population member
    with its prior, operator events, a study with answers."""
    plain = svc.create({"scenario": "real", "seed": 2, "replan": "sync"}, session_id="plain")
    bg = svc.create({"scenario": "reduced", "seed": 3}, session_id="bg")
    for i, o in enumerate(([1, 1, 1], [2, 1, 1], [2, 2, 1], [3, 3, 1])):
        svc.step(plain, o, key=f"p{i}")
    for o in ([1, 1], [2, 1], [2, 2], [1, 2], [3, 3]):
        svc.step(bg, o)
    svc.wait_idle(30)
    for k in range(2):
        sid = svc.create({"scenario": "reduced", "replan": "sync", "seed": 4 + k,
                          "population": "ward-3"}, session_id=f"pop{k}")  # fmt: skip
        for o in ([1, 1], [2, 1], [2, 2]):
            svc.step(sid, o)
    svc.session(plain).annotate("the user laughed")
    svc.studies.create(STUDY)
    (s,) = svc.studies.enrol("ward", "P01").sessions
    svc.step(s.id, [1, 1, 1])
    svc.studies.save_answers("ward", "godspeed", [AnswerRow("P01", 0, tuple(
        (item, 4) for item in GODSPEED.items))])  # fmt: skip
    return sorted(svc.store.session_ids())


def _service(store: Store) -> SessionService:
    return SessionService(store, planner_threads=1)


def test_sqlite_to_postgresql_and_back_keeps_every_row_and_model(tmp_path, pg_url):
    src_path = tmp_path / "src.db"
    live = SessionService(Store(src_path))
    ids = _fill(live)
    live.close()
    report = copy_store(Store(src_path), pg := PostgresStore(pg_url))
    pg.close()
    counts = {t.table: t.rows for t in report.tables}
    assert counts["sessions"] == len(ids) == 5 and counts["steps"] == 4 + 5 + 3 + 3 + 1
    assert counts["plans"] >= 1 and counts["prior_members"] >= 1 and counts["study_answers"] == 1
    assert counts["session_events"] >= 1 and report.sessions == 5
    back = tmp_path / "back.db"
    report_back = copy_store(PostgresStore(pg_url), Store(back))
    assert [(t.table, t.rows, t.digest) for t in report_back.tables] == [
        (t.table, t.rows, t.digest) for t in report.tables
    ]  # the very same rows came back
    stores = {"src": Store(src_path), "pg": PostgresStore(pg_url), "back": Store(back)}
    models = {name: model_digests(store, _service) for name, store in stores.items()}
    assert models["src"] == models["pg"] == models["back"] and len(models["src"]) == 5
    lite, pg_svc = SessionService(Store(src_path)), SessionService(PostgresStore(pg_url))
    try:
        for svc in (lite, pg_svc):
            svc.restore()
        assert pg_svc.step("plain", [1, 2, 3]) == lite.step("plain", [1, 2, 3])  # the next step
        assert pg_svc.step("plain", [3, 3, 1], key="p3").step == 4  # the keys came along
        assert pg_svc.studies.participant("ward", "P01").sessions[0].steps == 1
    finally:
        lite.close()
        pg_svc.close()


def test_an_occupied_destination_is_refused_and_left_alone(tmp_path):
    a, b = SessionService(Store(tmp_path / "a.db")), SessionService(Store(tmp_path / "b.db"))
    a.create({"scenario": "real"}, session_id="x")
    b.create({"scenario": "real"}, session_id="y")
    with pytest.raises(StoreError, match=r"holds 1 sessions and 0 studies; copy into an empty"):
        copy_store(a.store, b.store)
    assert b.store.session_ids() == ["y"]
    a.close()
    b.close()
