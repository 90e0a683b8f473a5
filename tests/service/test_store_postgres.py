"""The PostgreSQL store (issue 30, item 1) against a real PostgreSQL server: the same sessions,
steps, keys, plans, studies and answers as SQLite, the same restore, and one-line refusals."""

from __future__ import annotations

import pytest

from apomdp.service.errors import StoreError
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store
from apomdp.service.store_postgres import PostgresStore, postgres_schema, redacted
from apomdp.studies.instrument_defs import GODSPEED
from apomdp.studies.instruments import AnswerRow
from tests.store_files import ward_study

psycopg = pytest.importorskip("psycopg")

CONFIG = {"scenario": "real", "reward": "isvr", "replan_every": 2, "replan": "sync", "seed": 3}
OBS = ([1, 1, 1], [2, 1, 1], [2, 2, 1], [3, 2, 1], [1, 3, 3], [2, 2, 2])
STUDY = ward_study(2)


def _run(service: SessionService) -> tuple[object, ...]:
    sid = service.create(CONFIG, session_id="alice")
    replies = [service.step(sid, o, key=f"k{i}") for i, o in enumerate(OBS)]
    return tuple(replies), service.get(sid).policy_digest, service.model(sid).cells


def test_a_session_on_postgresql_is_the_session_on_sqlite(tmp_path, pg_url):
    lite = SessionService(Store(tmp_path / "s.db"))
    pg = SessionService(PostgresStore(pg_url))
    try:
        assert _run(pg) == _run(lite)
        assert pg.step("alice", OBS[-1], key="k5") == lite.step("alice", OBS[-1], key="k5")
        assert pg.get("alice").steps == len(OBS)
    finally:
        lite.close()
        pg.close()
    again = SessionService(PostgresStore(pg_url))  # a restart on the same database
    try:
        assert again.restore() == 1 and again.restore_errors == {}
        got = again.get("alice")
        assert got.steps == len(OBS) and got.replay_mismatches == 0
        assert again.step("alice", OBS[2], key="k2").step == 3  # the key survived
        assert again.step("alice", [3, 3, 3]).step == len(OBS) + 1
        again.delete("alice")
        assert again.store.session_ids() == []
    finally:
        again.close()


def test_studies_and_answers_on_postgresql(pg_url):
    svc = SessionService(PostgresStore(pg_url))
    try:
        svc.studies.create(STUDY)
        (s,) = svc.studies.enrol("ward", "P01").sessions
        svc.step(s.id, [1, 1, 1])
        rows = [AnswerRow("P01", 0, tuple((item, 3) for item in GODSPEED.items))]
        assert svc.studies.save_answers("ward", "godspeed", rows) == 0
        assert svc.studies.save_answers("ward", "godspeed", rows) == 1  # replaced, not doubled
    finally:
        svc.close()
    again = SessionService(PostgresStore(pg_url))
    try:
        assert again.restore() == 1
        assert again.studies.names() == ["ward"]
        assert again.studies.participant("ward", "P01").sessions[0].steps == 1
    finally:
        again.close()


def test_the_schema_is_versioned_and_a_newer_one_refused(pg_url):
    PostgresStore(pg_url).close()
    with psycopg.connect(pg_url, autocommit=True) as c:
        assert c.execute("SELECT version FROM apomdp_schema").fetchone()[0] == 5
        assert c.execute("SELECT count(*) FROM session_leases").fetchone()[0] == 0
        c.execute("UPDATE apomdp_schema SET version = 99")
    with pytest.raises(StoreError, match=r"has schema version 99; this apomdp reads up to 5$"):
        PostgresStore(pg_url)
    assert any("CREATE TABLE IF NOT EXISTS steps" in s for s in postgres_schema())


def test_a_database_of_someone_elses_tables_is_refused(pg_url):
    with psycopg.connect(pg_url, autocommit=True) as c:
        c.execute("CREATE TABLE sessions (id TEXT)")
    with pytest.raises(StoreError, match=r"holds tables named like apomdp's \(sessions\)"):
        PostgresStore(pg_url)


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("postgresql://postgres@127.0.0.1:9/x", r"^db: cannot connect to postgresql://"),
        ("postgresql://u:secret@127.0.0.1:9/x", r"^db: cannot connect to postgresql://u:\*\*\*@"),
    ],
)
def test_an_unreachable_server_is_one_line_without_the_password(url, message):
    with pytest.raises(StoreError, match=message) as e:
        PostgresStore(url, timeout=1)
    assert "\n" not in str(e.value) and "secret" not in str(e.value)


def test_a_missing_database_is_one_line(postgres):
    with pytest.raises(StoreError, match=r'^db: cannot connect to .*database "nope" does not'):
        PostgresStore(postgres.url("nope"))


def test_a_second_service_on_one_database_is_a_replica(pg_url):
    first = SessionService(PostgresStore(pg_url))
    try:
        second = SessionService(PostgresStore(pg_url))  # (tests/service/test_leases.py)
        sid = first.create({"scenario": "real"})
        assert second.step(sid, [1, 1, 1]).step == 1
        second.close()
    finally:
        first.close()


def test_stopped_writes_and_redacted_urls(pg_url):
    svc = SessionService(PostgresStore(pg_url))
    try:
        sid = svc.create({"scenario": "real"})
        svc.stop_writes()
        with pytest.raises(StoreError, match="the service is shutting down"):
            svc.store.append_step(sid, 1, 0, 0, 0.0)
        assert svc.store.session_ids() == [sid]
    finally:
        svc.close()
    assert redacted("postgresql://a:b@h:5/d") == "postgresql://a:***@h:5/d"
    assert redacted("postgresql://a@h/d") == "postgresql://a@h/d"


def test_serve_on_postgresql_keeps_every_step_across_a_kill(pg_url, launch):
    import signal

    import httpx

    server = launch(pg_url)
    with httpx.Client(base_url=server.url, timeout=30) as http:
        sid = http.post("/v1/sessions", json={**CONFIG, "id": "bob"}).json()["id"]
        url = f"/v1/sessions/{sid}/step"
        replies = [
            http.post(url, json={"observation": o}, headers={"Idempotency-Key": f"k{i}"}).json()
            for i, o in enumerate(OBS)
        ]
    server.stop(signal.SIGKILL)
    again = launch(pg_url)  # the lock died with the process: a new server takes the database
    with httpx.Client(base_url=again.url, timeout=30) as http:
        assert http.get(f"/v1/sessions/{sid}").json()["steps"] == len(OBS)
        retry = http.post(f"/v1/sessions/{sid}/step", json={"observation": OBS[-1]},
                          headers={"Idempotency-Key": f"k{len(OBS) - 1}"})  # fmt: skip
        assert retry.json() == replies[-1]
        assert http.get(f"/v1/sessions/{sid}").json()["steps"] == len(OBS)
    assert "postgresql://postgres@127.0.0.1" in "".join(again.stderr)


def test_sql_reaches_psycopg_with_its_placeholders():
    from apomdp.service.store_postgres import _psycopg_sql

    assert _psycopg_sql("SELECT a FROM t WHERE b = ? AND c LIKE 'x%'", True) == (
        "SELECT a FROM t WHERE b = %s AND c LIKE 'x%%'"
    )
    assert _psycopg_sql("SELECT 'x%'", False) == "SELECT 'x%'"  # no parameters: as written
    assert _psycopg_sql("BEGIN IMMEDIATE", False) == "BEGIN"
    assert _psycopg_sql("BEGIN", False) == "BEGIN ISOLATION LEVEL REPEATABLE READ"
