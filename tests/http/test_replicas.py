"""Two real replicas on one real PostgreSQL server, one killed with SIGKILL mid-load (issue 30):
every acknowledged step stored once, none twice, and every session served again within 5 s."""

from __future__ import annotations

import signal
import threading
import time

import pytest

from apomdp.client import Client

psycopg = pytest.importorskip("psycopg")


def test_a_replica_killed_mid_load_loses_nothing_and_its_sessions_move(pg_url, launch):
    a = launch(pg_url, extra=("--lease-seconds", "1"))
    b = launch(pg_url, extra=("--lease-seconds", "1"))
    acked: dict[str, list[int]] = {}
    waits: list[float] = []
    errors: list[BaseException] = []
    done = threading.Event()
    created = threading.Barrier(7)

    def robot(i: int) -> None:
        urls = [a.url, b.url] if i % 2 == 0 else [b.url, a.url]
        try:
            with Client(urls, retries=100, backoff=0.05, timeout=10) as c:
                sid = c.create_session("full", seed=i, id=f"robot{i}")
                acked[sid] = []
                created.wait()
                k = 0
                while not done.is_set():
                    t0 = time.monotonic()
                    r = c.step(sid, [1 + k % 3, 1 + (k // 3) % 3, 1, 1, 1])
                    waits.append(time.monotonic() - t0)
                    acked[sid].append(r.step)
                    k += 1
                    time.sleep(0.02)
        except BaseException as e:
            errors.append(e)

    threads = [threading.Thread(target=robot, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    created.wait()
    time.sleep(2.0)
    a.stop(signal.SIGKILL)  # half the robots' replica dies without a word
    time.sleep(4.0)
    done.set()
    for t in threads:
        t.join(30)
    assert errors == []
    with psycopg.connect(pg_url) as conn:
        stored = {
            sid: [int(s) for (s,) in conn.execute(
                "SELECT step FROM steps WHERE session = %s ORDER BY step", (sid,))]
            for sid in acked
        }  # fmt: skip
        owners = {str(o) for (o,) in conn.execute("SELECT DISTINCT owner FROM session_leases")}
    for sid, steps in acked.items():
        assert steps == list(range(1, len(steps) + 1))  # each acknowledged once, in order
        assert stored[sid] == steps  # stored exactly as acknowledged: none lost, none twice
        assert len(steps) > 20
    assert max(waits) < 5.0  # the dead replica's sessions were served again within 5 s
    assert len(owners) == 1  # B holds them all now
