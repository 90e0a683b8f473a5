"""SIGTERM stops the server within seconds whatever it is doing (issue 33, item 3), and loses
nothing acknowledged."""

from __future__ import annotations

import signal
import threading
import time

import httpx

from apomdp.service.sessions import SessionService
from apomdp.service.store import Store

#: In range, and about ten minutes of value iteration on the full scenario.
RUINOUS = {
    "scenario": "full",
    "mdp_solver": "vi",
    "vi_tolerance": 1e-300,
    "vi_max_iterations": 10_000_000,
    "discount": 0.9999999999,
    "replan": "sync",
}


def test_sigterm_ends_the_server_within_5_s_during_a_long_solve(tmp_path, launch):
    db = tmp_path / "s.db"
    server = launch(db)
    with httpx.Client(base_url=server.url, timeout=30) as http:
        sid = http.post("/v1/sessions", json={"scenario": "reduced", "replan": "sync"}).json()
        http.post(f"/v1/sessions/{sid['id']}/step", json={"observation": [1, 1]})
        threading.Thread(
            target=lambda: httpx.post(f"{server.url}/v1/sessions", json=RUINOUS, timeout=60),
            daemon=True,
        ).start()
        time.sleep(2.0)  # the solve is running on a worker thread
        t0 = time.monotonic()
        health = http.get("/v1/health")
        assert health.status_code == 200 and time.monotonic() - t0 < 1.0
    t0 = time.monotonic()
    assert server.stop(signal.SIGTERM, timeout=10) == 0
    assert time.monotonic() - t0 < 5.0
    again = SessionService(Store(db))  # nothing acknowledged was lost
    try:
        assert again.restore() == 1
        assert again.get(sid["id"]).steps == 1
    finally:
        again.close()
