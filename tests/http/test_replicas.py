"""Two real replicas on one real PostgreSQL server, one killed with SIGKILL mid-load (issue 30):
every acknowledged step stored once, none twice, and every session served again within 5 s."""

from __future__ import annotations

import signal
import time

import pytest

from tests.robots import Robots

psycopg = pytest.importorskip("psycopg")


def test_a_replica_killed_mid_load_loses_nothing_and_its_sessions_move(pg_url, launch):
    a = launch(pg_url, extra=("--lease-seconds", "1"))
    b = launch(pg_url, extra=("--lease-seconds", "1"))
    robots = Robots(lambda i: [a.url, b.url] if i % 2 == 0 else [b.url, a.url])
    robots.start()
    time.sleep(2.0)
    a.stop(signal.SIGKILL)  # half the robots' replica dies without a word
    time.sleep(4.0)
    robots.stop()
    robots.check_stored(pg_url)
    with psycopg.connect(pg_url) as conn:
        owners = {str(o) for (o,) in conn.execute("SELECT DISTINCT owner FROM session_leases")}
    assert len(owners) == 1  # B holds them all now
