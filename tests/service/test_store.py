import json
import sqlite3

import pytest

from apomdp.service.store import SCHEMA_VERSION, Store, StoreError, default_db_path


def test_wal_schema_and_round_trip(tmp_path):
    path = tmp_path / "sub" / "s.db"
    st = Store(path)
    assert st.journal_mode == "wal"
    st.create_session("a", {"scenario": "real"}, {"functions": [[1.0]], "weights": [1.0]}, 1.5)
    st.append_step("a", 1, 4, 0, 10.0)
    st.append_step("a", 2, 13, 2, 11.0)
    st.log_plan("a", 1, 2, 2)
    st.close()
    st = Store(path)
    (s,) = st.load_all()
    assert s.id == "a" and s.config == {"scenario": "real"} and s.created == 1.5
    assert [(r.step, r.state, r.action) for r in s.steps] == [(1, 4, 0), (2, 13, 2)]
    assert [(p.seq, p.snapshot, p.installed) for p in s.plans] == [(1, 2, 2)]
    assert st.load("missing") is None
    st.close()
    st.close()  # idempotent


def test_each_step_is_committed_when_append_returns(tmp_path):
    path = tmp_path / "s.db"
    st = Store(path)
    st.create_session("a", {}, {}, 0.0)
    st.append_step("a", 1, 0, 0, 0.0)
    other = sqlite3.connect(path)  # another connection sees it without any close/flush
    assert other.execute("SELECT count(*) FROM steps").fetchone()[0] == 1
    other.close()
    st.close()


def test_duplicate_step_or_unknown_session_is_a_store_error(tmp_path):
    st = Store(tmp_path / "s.db")
    st.create_session("a", {}, {}, 0.0)
    st.append_step("a", 1, 0, 0, 0.0)
    with pytest.raises(StoreError, match="record the step"):
        st.append_step("a", 1, 0, 0, 0.0)
    with pytest.raises(StoreError):
        st.append_step("ghost", 1, 0, 0, 0.0)  # foreign key
    assert len(st.load("a").steps) == 1
    st.close()


def test_delete_removes_everything_and_stays_deleted(tmp_path):
    path = tmp_path / "s.db"
    st = Store(path)
    for sid in ("a", "b"):
        st.create_session(sid, {}, {}, 0.0)
        st.append_step(sid, 1, 0, 0, 0.0)
        st.log_plan(sid, 1, 1, 1)
    assert st.delete_session("a") is True
    assert st.delete_session("a") is False
    st.close()
    st = Store(path)
    assert st.session_ids() == ["b"]
    db = sqlite3.connect(path)
    assert db.execute("SELECT count(*) FROM steps WHERE session='a'").fetchone()[0] == 0
    assert db.execute("SELECT count(*) FROM plans WHERE session='a'").fetchone()[0] == 0
    db.close()
    st.close()


def test_newer_schema_and_garbage_files_are_refused(tmp_path):
    path = tmp_path / "new.db"
    db = sqlite3.connect(path)
    db.execute(f"PRAGMA user_version={SCHEMA_VERSION + 1}")
    db.close()
    with pytest.raises(StoreError, match="schema version"):
        Store(path)
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"this is not a database" * 100)
    with pytest.raises(StoreError, match="not a usable session database"):
        Store(junk)


def test_default_path_is_in_the_user_data_dir(monkeypatch, tmp_path):
    import platformdirs

    monkeypatch.setattr(platformdirs, "user_data_dir", lambda name: str(tmp_path / name))
    assert default_db_path() == tmp_path / "apomdp" / "sessions.sqlite3"


#: The session database of schema version 2 (apomdp before user studies), as it created it.
SCHEMA_2 = """
CREATE TABLE sessions (id TEXT PRIMARY KEY, config TEXT NOT NULL, vals TEXT NOT NULL,
                       created REAL NOT NULL);
CREATE TABLE steps (session TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
                    step INTEGER NOT NULL, state INTEGER NOT NULL, action INTEGER NOT NULL,
                    at REAL NOT NULL, PRIMARY KEY (session, step)) WITHOUT ROWID;
CREATE TABLE plans (session TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
                    seq INTEGER NOT NULL, snapshot INTEGER NOT NULL, installed INTEGER NOT NULL,
                    PRIMARY KEY (session, seq)) WITHOUT ROWID;
CREATE TABLE memberships (session TEXT PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
                          population TEXT NOT NULL, kind TEXT NOT NULL, n_states INTEGER NOT NULL,
                          n_actions INTEGER NOT NULL, seed INTEGER, prior TEXT) WITHOUT ROWID;
CREATE INDEX memberships_population ON memberships (population);
CREATE TABLE prior_members (session TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
                            seq INTEGER NOT NULL, member TEXT NOT NULL, steps INTEGER NOT NULL,
                            PRIMARY KEY (session, seq)) WITHOUT ROWID;
PRAGMA user_version=2;
"""


def test_a_session_stored_by_schema_2_restores_exactly_and_gains_the_new_tables(tmp_path):
    from apomdp.service.sessions import SessionService

    config = {"scenario": "real", "reward": "isvr", "replan_every": 2, "replan": "sync", "seed": 3}
    live = SessionService(Store(tmp_path / "live.db"))
    sid = live.create(config, session_id="old")
    for obs in ([1, 1, 1], [2, 1, 1], [2, 2, 1], [3, 2, 1], [1, 3, 3]):
        live.step(sid, obs)
    stored = live.store.load(sid)
    want = (live.get(sid).policy_digest, live.model(sid).cells, live.step(sid, [2, 2, 2]).action)
    live.close()
    assert stored is not None
    db = sqlite3.connect(tmp_path / "v2.db")
    db.executescript(SCHEMA_2)
    db.execute(
        "INSERT INTO sessions VALUES (?, ?, ?, ?)",
        (sid, json.dumps(stored.config), json.dumps(stored.values), stored.created),
    )
    db.executemany(
        "INSERT INTO steps VALUES (?, ?, ?, ?, ?)",
        [(sid, r.step, r.state, r.action, r.at) for r in stored.steps],
    )
    db.commit()
    db.close()
    again = SessionService(Store(tmp_path / "v2.db"))
    try:
        assert again.restore() == 1 and again.restore_errors == {}
        got = again.get(sid)
        assert (got.policy_digest, again.model(sid).cells) == want[:2]
        assert got.replay_mismatches == 0 and got.explanation is not None
        assert again.step(sid, [2, 2, 2]).action == want[2]
        rows = again.store.load(sid).steps  # type: ignore[union-attr]
        assert [r.detail is None for r in rows] == [True] * 5 + [False]
    finally:
        again.close()
    db = sqlite3.connect(tmp_path / "v2.db")
    assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 5
    tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    assert {"session_events", "studies", "study_participants", "study_sessions"} <= tables
    db.close()
