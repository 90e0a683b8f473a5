"""A real PostgreSQL server for the tests: Debian's ``postgresql`` package, ``initdb`` into a
temporary folder and started on a free port by a session-scoped fixture, one fresh database per
test. Skipped where no PostgreSQL is installed, unless ``APOMDP_REQUIRE_POSTGRES=1`` (CI), which
turns the skip into a failure."""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest


def _bin(name: str) -> str | None:
    """A PostgreSQL program: on the PATH, or in Debian's ``/usr/lib/postgresql/N/bin``."""
    found = shutil.which(name)
    if found:
        return found
    for d in sorted(glob.glob("/usr/lib/postgresql/*/bin"), reverse=True):
        if os.access(os.path.join(d, name), os.X_OK):
            return os.path.join(d, name)
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class PostgresServer:
    """A running cluster: its data folder, port and how to run its programs."""

    data: Path
    port: int
    as_user: list[str]
    pg_ctl: str

    @property
    def admin_url(self) -> str:
        """The URL of its ``postgres`` database (trust authentication on loopback)."""
        return f"postgresql://postgres@127.0.0.1:{self.port}/postgres"

    def url(self, database: str) -> str:
        """The URL of one of its databases."""
        return f"postgresql://postgres@127.0.0.1:{self.port}/{database}"

    def new_database(self) -> str:
        """A fresh empty database's URL."""
        import psycopg

        name = "t_" + uuid.uuid4().hex[:12]
        with psycopg.connect(self.admin_url, autocommit=True) as c:
            c.execute(f"CREATE DATABASE {name}")
        return self.url(name)

    def ctl(self, *args: str) -> None:
        """Run ``pg_ctl`` on the cluster (``stop``, ``start``, ``restart``)."""
        opts = f"-p {self.port} -k {self.data} -c listen_addresses=127.0.0.1 -c fsync=on"
        cmd = [*self.as_user, self.pg_ctl, "-D", str(self.data), "-o", opts, "-w", "-s",
               "-l", str(self.data / "server.log"), *args]  # fmt: skip
        subprocess.run(cmd, check=True, capture_output=True, timeout=60)


def start_postgres() -> Iterator[PostgresServer]:
    """Start a throwaway cluster (yielded), and stop and delete it afterwards."""
    initdb, pg_ctl = _bin("initdb"), _bin("pg_ctl")
    if initdb is None or pg_ctl is None:
        if os.environ.get("APOMDP_REQUIRE_POSTGRES") == "1":
            pytest.fail("PostgreSQL (initdb, pg_ctl) is not installed")
        pytest.skip("PostgreSQL (initdb, pg_ctl) is not installed")
    try:
        import psycopg  # noqa: F401
    except ImportError:
        pytest.skip("psycopg is not installed (pip install -e '.[postgresql]')")
    root = Path(tempfile.mkdtemp(prefix="apomdp-pg-"))
    data = root / "data"
    as_user: list[str] = []
    if os.geteuid() == 0:  # initdb refuses root: run the cluster as Debian's postgres user
        as_user = ["runuser", "-u", "postgres", "--"]
        shutil.chown(root, "postgres")
        os.chmod(root, 0o755)
    subprocess.run([*as_user, initdb, "-D", str(data), "-U", "postgres", "--auth=trust",
                    "-E", "UTF8", "--no-sync"], check=True, capture_output=True,
                   timeout=120)  # fmt: skip
    server = PostgresServer(data, _free_port(), as_user, pg_ctl)
    server.ctl("start")
    try:
        yield server
    finally:
        try:
            server.ctl("stop", "-m", "immediate")
        finally:
            shutil.rmtree(root, ignore_errors=True)
