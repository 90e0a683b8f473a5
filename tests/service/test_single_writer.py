"""One service per session database: a second one (in this process or another) is refused."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from apomdp.formats.locks import command_line
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store, StoreError
from tests.conftest import ROOT


def _in_use(db, holder: str) -> str:
    return (
        f"db: {db} is in use by another apomdp service ({holder}); stop it first, or give "
        "this one another --db"
    )


def test_a_second_service_on_the_same_database_is_refused_and_changes_nothing(tmp_path):
    db = tmp_path / "s.db"
    first = SessionService(Store(db))
    sid = first.create({"scenario": "reduced"})
    first.step(sid, [1, 1])
    other = Store(db)
    with pytest.raises(StoreError) as e:
        SessionService(other)
    assert str(e.value) == _in_use(db, f"pid {os.getpid()}: {command_line()}")
    assert [r.state for r in other.load(sid).steps] == [0]  # still readable, nothing written
    other.close()
    first.close()
    again = SessionService(Store(db))  # the lock went with the first service's store
    assert again.restore() == 1
    again.close()


def test_the_same_store_may_serve_twice_and_memory_needs_no_lock(tmp_path):
    store = Store(tmp_path / "s.db")
    store.claim()
    store.claim()  # idempotent
    store.close()
    a, b = SessionService(Store(":memory:")), SessionService(Store(":memory:"))
    a.close()
    b.close()


def _serve(db) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "apomdp.server", "--port", "0", "--db", str(db)]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=60)


def test_a_second_serve_on_a_database_exits_2_with_one_line(tmp_path, launch):
    db = tmp_path / "s.db"
    server = launch(db)
    second = _serve(db)
    assert second.returncode == 2
    holder = f"pid {server.proc.pid}: python -m apomdp.server --port 0 --db {db}"
    assert second.stderr == f"apomdp serve: error: {_in_use(db, holder)}\n"
    server.stop(signal.SIGKILL)  # a crashed server leaves no stale lock behind
    launch(db)
