"""Several replicas on one PostgreSQL database (issue 30, item 2): each session has one writer
at a time (its lease, fenced by generation), moves between live replicas on request, is taken
over from a dead one once its lease expires, and is never written by two."""

from __future__ import annotations

import threading
import time

import pytest

from apomdp.service.errors import LeaseLost, StoreError, Unavailable
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store
from apomdp.service.store_postgres import PostgresStore

psycopg = pytest.importorskip("psycopg")

LEASE = 0.6
CONFIG = {"scenario": "real", "reward": "isvr", "replan_every": 2, "replan": "sync", "seed": 3}
OBS = ([1, 1, 1], [2, 1, 1], [2, 2, 1], [3, 2, 1], [1, 3, 3], [2, 2, 2], [3, 3, 3], [1, 2, 3])


def _replica(url: str) -> SessionService:
    return SessionService(PostgresStore(url, lease_seconds=LEASE))


def _lease(url: str, sid: str) -> tuple[str, int]:
    with psycopg.connect(url) as c:
        row = c.execute(
            "SELECT owner, generation FROM session_leases WHERE session = %s", (sid,)
        ).fetchone()
    return str(row[0]), int(row[1])


def _reference(tmp_path, n: int) -> tuple[list[object], str, object]:
    """The same steps by one service alone (SQLite)."""
    one = SessionService(Store(tmp_path / "one.db"))
    try:
        sid = one.create(CONFIG, session_id="alice")
        replies = [one.step(sid, o) for o in OBS[:n]]
        return replies, one.get(sid).policy_digest, one.model(sid).cells
    finally:
        one.close()


def test_a_session_moves_between_live_replicas_and_learns_every_step_once(tmp_path, pg_url):
    a, b = _replica(pg_url), _replica(pg_url)
    try:
        a.create(CONFIG, session_id="alice")
        replies = [a.step("alice", o) for o in OBS[:3]]
        assert _lease(pg_url, "alice") == (a.leases.owner, 1)
        t0 = time.perf_counter()
        replies.append(b.step("alice", OBS[3]))  # B asks, A hands it over at once
        moved = time.perf_counter() - t0
        assert replies[-1].step == 4 and moved < LEASE  # (not a wait for the lease to expire)
        assert [s.id for s in a.list()] == [] and [s.id for s in b.list()] == ["alice"]
        assert _lease(pg_url, "alice") == (b.leases.owner, 2)
        assert a.leases.counts["handed_over"] == 1
        replies += [a.step("alice", o) for o in OBS[4:6]]  # and back
        assert _lease(pg_url, "alice") == (a.leases.owner, 3)
        got = a.get("alice")
        assert got.steps == 6 and got.replay_mismatches == 0
        ref, digest, cells = _reference(tmp_path, 6)
        assert replies == ref  # the replies a single service gives
        assert got.policy_digest == digest and a.model("alice").cells == cells
    finally:
        a.close()
        b.close()


def test_a_dead_replicas_session_is_taken_over_once_its_lease_expires(pg_url):
    a, b = _replica(pg_url), _replica(pg_url)
    try:
        a.create(CONFIG, session_id="alice")
        for o in OBS[:2]:
            a.step("alice", o)
        assert a.leases is not None and a.leases._thread is not None
        a.leases._stop.set()  # A stops renewing (as if its process hung) and answers nothing
        a.leases._thread.join()
        t0 = time.perf_counter()
        assert b.step("alice", OBS[2]).step == 3
        waited = time.perf_counter() - t0
        assert LEASE * 0.3 < waited < LEASE * 1.5 + 0.5
        # A, back from its pause, still believes it holds the session: its write is fenced
        with pytest.raises(LeaseLost, match="alice is served by another replica now; retry"):
            a.step("alice", OBS[3])
        assert a.leases.generation("alice") is None
        assert b.store.load("alice").steps[-1].step == 3  # nothing of A's was written
        assert b.step("alice", OBS[3]).step == 4  # and B goes on
    finally:
        a.close()
        b.close()


def test_a_fenced_write_leaves_the_model_as_it_was(pg_url):
    a, b = _replica(pg_url), _replica(pg_url)
    try:
        a.create(CONFIG, session_id="alice")
        a.step("alice", OBS[0])
        before = a.session("alice").model().cells
        with psycopg.connect(pg_url, autocommit=True) as c:  # A's lease expires unseen
            c.execute("UPDATE session_leases SET expires = 0 WHERE session = 'alice'")
        assert b.leases.try_acquire("alice") == 2
        s = a._sessions["alice"]
        with pytest.raises(LeaseLost):
            s.step(OBS[1])
        assert s.steps == 1 and s.model().cells == before
        with pytest.raises(LeaseLost):
            a.store.log_plan("alice", 1, 1, 1)
        assert a.store.load("alice").plans == ()
    finally:
        a.close()
        b.close()


def test_two_replicas_racing_on_one_session_never_both_write_it(pg_url):
    """Four robots' worth of threads on each of two replicas step one session, each step
    retried with its key at the other replica when refused (as the client does)."""
    a, b = _replica(pg_url), _replica(pg_url)
    errors: list[BaseException] = []
    acked: dict[str, int] = {}
    lock = threading.Lock()
    try:
        a.create(CONFIG, session_id="alice")

        def robot(k: int) -> None:
            first, other = (a, b) if k % 2 else (b, a)
            for i in range(12):
                key = f"r{k}-{i}"
                for attempt in range(40):
                    svc = first if attempt % 2 == 0 else other
                    try:
                        r = svc.step("alice", OBS[(k + i) % len(OBS)], key=key)
                    except Unavailable:
                        continue
                    except BaseException as e:  # anything else is a failure of the test
                        with lock:
                            errors.append(e)
                        return
                    with lock:
                        acked[key] = r.step
                    break

        threads = [threading.Thread(target=robot, args=(k,)) for k in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert errors == []
        stored = a.store.load("alice")
        assert stored is not None
        assert [s.step for s in stored.steps] == list(range(1, len(stored.steps) + 1))
        assert {s.key: s.step for s in stored.steps} == acked  # each acked step once, as told
        assert len(acked) == 8 * 12
        ats = [s.at for s in stored.steps]
        assert ats == sorted(ats)
        moves = a.leases.counts["acquired"] + b.leases.counts["acquired"]
        assert moves >= 2  # it did move between them
    finally:
        a.close()
        b.close()
    again = _replica(pg_url)  # the log replays as one writer's
    try:
        assert again.restore() == 1
        assert again.get("alice").replay_mismatches == 0
    finally:
        again.close()


def test_a_replica_restores_only_the_sessions_no_live_replica_holds(pg_url):
    a = _replica(pg_url)
    try:
        for sid in ("alice", "bob"):
            a.create(CONFIG, session_id=sid)
            a.step(sid, OBS[0])
        b = _replica(pg_url)
        try:
            assert b.restore() == 0 and b.restore_errors == {}
            a.close()  # a graceful stop gives its leases up
            c = _replica(pg_url)
            try:
                assert c.restore() == 2 and sorted(s.id for s in c.list()) == ["alice", "bob"]
                assert c.step("bob", OBS[1]).step == 2
            finally:
                c.close()
        finally:
            b.close()
    finally:
        a.close()


def test_a_population_spans_the_replicas(pg_url):
    a, b = _replica(pg_url), _replica(pg_url)
    cfg = {**CONFIG, "population": "ward"}
    try:
        a.create(cfg, session_id="p1")
        for o in OBS:
            a.step("p1", o)
        b.create(cfg, session_id="p2")  # its prior is fit from A's session
        got = b.get("p2").population
        assert got is not None and got.members == 1 and got.member_steps == len(OBS)
        assert b.population("ward").sessions == (("p1", len(OBS)), ("p2", 0))
    finally:
        a.close()
        b.close()


def test_unknown_sessions_and_tools_on_a_served_database(pg_url):
    a = _replica(pg_url)
    try:
        with pytest.raises(Exception, match="no session 'ghost'"):
            a.step("ghost", OBS[0])
        tool = PostgresStore(pg_url)  # e.g. `apomdp store copy` while a replica runs
        with pytest.raises(StoreError, match=r"is in use by another apomdp service \(apomdp pid"):
            tool.claim()
        tool.close()
    finally:
        a.close()
    tool = PostgresStore(pg_url)
    tool.claim()
    try:
        with pytest.raises(StoreError, match="in use by a tool that must be its one writer"):
            _replica(pg_url)
    finally:
        tool.close()


def test_a_study_runs_across_replicas(pg_url):
    from apomdp.service.errors import Conflict
    from tests.service.test_studies import BETWEEN

    a, b = _replica(pg_url), _replica(pg_url)
    try:
        a.studies.create(BETWEEN)
        (s1,) = a.studies.enrol("ward", "P01").sessions
        a.step(s1.id, [1, 1, 1])
        p2 = b.studies.enrol("ward", "P02")  # B reads A's study back: the next slot
        assert (p2.slot, p2.seq) == (1, 1)
        with pytest.raises(Conflict, match="P01 is enrolled in ward already"):
            b.studies.enrol("ward", "P01")
        view = b.studies.get("ward")  # B shows A's session from the store, leaving it at A
        assert [p.participant for p in view.participants] == ["P01", "P02"]
        assert view.participants[0].sessions[0].steps == 1
        assert view.participants[0].sessions[0].state == "running"
        assert b.served(s1.id) is None and a.served(s1.id) is not None
        b.studies.close("ward")
        time.sleep(1.1)  # (A reads the studies back at most once a second)
        with pytest.raises(Conflict, match="ward is closed"):
            a.step(s1.id, [2, 1, 1])
        with pytest.raises(Conflict, match="ward is closed: no more participants"):
            a.studies.enrol("ward", "P03")
    finally:
        a.close()
        b.close()


def test_an_enrolment_racing_another_replicas_is_refused_whole(pg_url):
    from apomdp.service.errors import Conflict
    from apomdp.service.studies import _check_unchanged
    from tests.service.test_studies import BETWEEN

    a = _replica(pg_url)
    try:
        a.studies.create(BETWEEN)
        a.studies.enrol("ward", "P01")
        refused = pytest.raises(Conflict, match="another replica enrolled a participant in ward")
        with refused, a.store.transaction("enrol") as db:  # (prepared when P01 was not in)
            _check_unchanged(db, "ward", "P02", 0)
            db.execute("DELETE FROM study_participants")  # (never reached)
        assert [p.participant for p in a.studies.get("ward").participants] == ["P01"]
    finally:
        a.close()


def test_replicas_starting_together_on_a_new_database_all_start(pg_url):
    stores: list[object] = []
    errors: list[BaseException] = []

    def start() -> None:
        try:
            stores.append(PostgresStore(pg_url))
        except BaseException as e:
            errors.append(e)

    threads = [threading.Thread(target=start) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and len(stores) == 4  # (they raced in CREATE TABLE before)
    for s in stores:
        s.close()  # type: ignore[attr-defined]
