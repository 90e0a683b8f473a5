"""Background WAL checkpoints of the session database, on real SQLite files."""

import os
import sqlite3
import time

import pytest

from apomdp.service import checkpointer
from apomdp.service.store import Store


def _fill(store: Store, steps: int, sessions: int = 4) -> None:
    for k in range(sessions):
        store.create_session(f"s{k}", {}, {}, 0.0)
    for i in range(steps):
        store.append_step(f"s{i % sessions}", i // sessions + 1, 1, 2, float(i))


def _main_file_grows(path, background: bool) -> bool:
    # 400 steps are ~500 log pages: under SQLite's own 1000-page checkpoint, so only the
    # background thread copies them into the database file while the store is open
    store = Store(path, background_checkpoints=background)
    before = os.path.getsize(path)
    _fill(store, 400)
    deadline = time.monotonic() + 1.5 * checkpointer.IDLE_SECONDS  # past one idle wake-up
    while time.monotonic() < deadline and os.path.getsize(path) == before:
        time.sleep(0.05)
    grew = os.path.getsize(path) > before
    store.close()
    return grew


def test_the_thread_copies_committed_steps_into_the_database_file(tmp_path):
    assert _main_file_grows(tmp_path / "bg.db", background=True)
    assert not _main_file_grows(tmp_path / "auto.db", background=False)


def test_the_log_stays_bounded_under_steps_that_never_pause(tmp_path):
    # a checkpoint running while commits keep coming cannot rewind the log by itself; the
    # writer's own checkpoint at 1000 pages must still do it, or the log grows without end
    # (20,000 steps left open would be ~80 MB; 1000 pages of 4 KiB are 4 MB)
    path = tmp_path / "s.db"
    store = Store(path)
    _fill(store, 20_000)
    assert store._checkpointer is not None and store._checkpointer.checkpoints > 0
    assert os.path.getsize(f"{path}-wal") < 8 * 2**20
    store.close()
    db = sqlite3.connect(path)
    assert db.execute("SELECT count(*) FROM steps").fetchone()[0] == 20_000
    assert db.execute("SELECT max(step) FROM steps WHERE session = 's3'").fetchone()[0] == 5000
    db.close()


def test_close_ends_the_thread_and_truncates_the_log(tmp_path):
    path = tmp_path / "s.db"
    store = Store(path)
    assert not store._checkpointer.running  # started by the first commit: none yet
    _fill(store, 300)
    assert store._checkpointer.running
    store.close()
    assert not store._checkpointer.running
    wal = path.with_name("s.db-wal")
    assert not wal.exists() or wal.stat().st_size == 0  # (SQLite deletes it at the last close)
    (s,) = [x for x in Store(path, background_checkpoints=False).load_all() if x.id == "s0"]
    assert [r.step for r in s.steps] == list(range(1, 76))


@pytest.mark.parametrize("durable", [False, True])
def test_the_thread_syncs_as_the_store_does(tmp_path, durable):
    store = Store(tmp_path / "s.db", durable=durable)
    _fill(store, 1)
    assert store._checkpointer is not None and store._checkpointer._db is not None
    level = store._checkpointer._db.execute("PRAGMA synchronous").fetchone()[0]
    assert level == (2 if durable else 1)  # FULL, NORMAL
    store.close()


def test_a_store_that_is_only_read_starts_no_thread(tmp_path):
    path = tmp_path / "s.db"
    store = Store(path)
    _fill(store, 10)
    store.close()
    reader = Store(path)
    assert len(reader.load_all()) == 4
    assert not reader._checkpointer.running
    reader.close()


def test_an_in_memory_store_has_no_thread():
    store = Store(":memory:")
    assert store._checkpointer is None
    store.close()
