"""``apomdp store migrate`` and ``apomdp store copy`` (issue 30, item 1) as a user runs them:
a schema 3 file upgraded, SQLite copied into a real PostgreSQL, an occupied one refused in one
line."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from apomdp.service.sessions import SessionService
from apomdp.service.store import Store
from tests.conftest import ROOT
from tests.store_files import downgrade_to_schema_3

pytest.importorskip("psycopg")


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "apomdp.cli.main", "store", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, check=False)  # fmt: skip


def test_the_cli_copies_and_migrates(tmp_path, pg_url):
    src = tmp_path / "s.db"
    live = SessionService(Store(src))
    live.create({"scenario": "real", "replan": "sync", "seed": 1}, session_id="one")
    live.step("one", [1, 1, 1])
    live.close()
    downgrade_to_schema_3(src)
    out = _cli("migrate", str(src), "--json")
    assert out.returncode == 0 and json.loads(out.stdout)["schema_version"] == 5, out.stderr
    done = _cli("copy", str(src), pg_url, "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["tables"]["steps"]["rows"] == 1 and report["models_checked"] == 1
    again = _cli("copy", str(src), pg_url)
    assert again.returncode == 2
    assert again.stderr.strip().splitlines() == [again.stderr.strip()]  # one line
    assert again.stderr.startswith("apomdp store: error: db: postgresql://postgres@")
    assert "holds 1 sessions" in again.stderr and "Traceback" not in again.stderr


def test_a_missing_source_is_refused_and_nothing_is_created(tmp_path):
    for args in (("copy", str(tmp_path / "typo.db"), str(tmp_path / "new.db")),
                 ("migrate", str(tmp_path / "typo.db"))):  # fmt: skip
        out = _cli(*args)
        assert out.returncode == 2
        missing = tmp_path / "typo.db"
        assert out.stderr.strip() == f"apomdp store: error: db: no session database at {missing}"
    assert list(tmp_path.iterdir()) == []
