"""Fixtures shared by every test package: real server processes (``python -m apomdp.server``) on
free loopback ports, and in-process session services on fresh stores."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import sqlite3
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from apomdp.service.sessions import SessionService
from apomdp.service.store import Store
from tests.postgres import PostgresServer, start_postgres

ROOT = Path(__file__).resolve().parents[1]
_LISTENING = re.compile(r"listening on (http://\S+) ")
_READY = re.compile(r"apomdp serve: ready: ")


@dataclass
class ServerProcess:
    """A running ``python -m apomdp.server`` with its URL and collected stderr."""

    proc: subprocess.Popen[str]
    url: str
    db: Path
    token: str | None
    stderr: list[str] = field(default_factory=list)

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 20.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        return self.proc.wait(timeout)


def start_server(
    db: Path | str, token: str | None = None, extra: tuple[str, ...] = (), timeout: float = 30.0
) -> ServerProcess:
    """Start a server on a free port and wait until it has restored its sessions."""
    where = ["--store", str(db)] if str(db).startswith("postgresql://") else ["--db", str(db)]
    cmd = [sys.executable, "-m", "apomdp.server", "--port", "0", *where, *extra]
    if token:
        cmd += ["--token", token]
    env = {k: v for k, v in os.environ.items() if k != "APOMDP_TOKEN"}
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    lines: list[str] = []
    found: list[str] = []
    ready = threading.Event()

    def drain() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append(line)
            m = _LISTENING.search(line)
            if m and not found:
                found.append(m.group(1))
            if _READY.search(line):
                ready.set()
        ready.set()

    threading.Thread(target=drain, daemon=True).start()
    if not ready.wait(timeout) or not found:
        proc.kill()
        raise RuntimeError("server did not start:\n" + "".join(lines))
    return ServerProcess(proc, found[0], db, token, lines)


@pytest.fixture
def servers() -> Iterator[list[ServerProcess]]:
    """A list to register started servers in; all are killed at teardown."""
    started: list[ServerProcess] = []
    yield started
    for s in started:
        if s.proc.poll() is None:
            s.proc.kill()
            s.proc.wait(10)


@pytest.fixture
def launch(servers: list[ServerProcess]):  # type: ignore[no-untyped-def]
    """``launch(db, token=None, extra=())`` starts a server that is cleaned up afterwards."""

    def go(db: Path, token: str | None = None, extra: tuple[str, ...] = ()) -> ServerProcess:
        s = start_server(db, token, extra)
        servers.append(s)
        return s

    return go


@pytest.fixture
def make(tmp_path: Path):  # type: ignore[no-untyped-def]
    """``make(name, **kw)``: a :class:`SessionService` on a fresh store, closed at teardown."""
    made: list[SessionService] = []

    def go(name: str = "s.db", **kw: Any) -> SessionService:
        svc = SessionService(Store(tmp_path / name), **kw)
        made.append(svc)
        return svc

    yield go
    for svc in made:
        with contextlib.suppress(Exception):
            svc.close(timeout=5)


def copy_db(src_path: Path, dst_path: Path) -> None:
    """A consistent copy of a live SQLite database (the backup API)."""
    src, dst = sqlite3.connect(src_path), sqlite3.connect(dst_path)
    src.backup(dst)
    src.close()
    dst.close()


@pytest.fixture
def service(tmp_path: Path) -> Iterator[SessionService]:
    """An in-process session service on a fresh SQLite file (closed after the test)."""
    svc = SessionService(Store(tmp_path / "s.db"))
    yield svc
    svc.close(timeout=5)


@pytest.fixture(scope="session")
def postgres() -> Iterator[PostgresServer]:
    """A real PostgreSQL server for the whole run (see :mod:`tests.postgres`)."""
    yield from start_postgres()


@pytest.fixture
def pg_url(postgres: PostgresServer) -> str:
    """The URL of a fresh, empty PostgreSQL database."""
    return postgres.new_database()
