"""SIGTERM stops the server within seconds whatever it is doing (issue 33, item 3), loses
nothing acknowledged, and tells a request it cuts short "503 shutting down" (never a 500), not
recording it afterwards."""

from __future__ import annotations

import signal
import threading
import time

import httpx
import pytest

from apomdp.service.errors import Unavailable
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store, StoreError

#: In range, and about ten minutes of value iteration on the full scenario (refused by the
#: default solve budget; admitted here by a huge one, so that the server is inside the solve).
RUINOUS = {
    "scenario": "full",
    "mdp_solver": "vi",
    "vi_tolerance": 1e-300,
    "vi_max_iterations": 10_000_000,
    "discount": 0.9999999999,
    "replan": "sync",
}
HUGE_BUDGET = ("--solve-budget", "1000000")


def test_sigterm_ends_the_server_within_5_s_during_a_long_solve(tmp_path, launch):
    db = tmp_path / "s.db"
    server = launch(db, extra=HUGE_BUDGET)
    answers: list[httpx.Response] = []
    with httpx.Client(base_url=server.url, timeout=30) as http:
        sid = http.post("/v1/sessions", json={"scenario": "reduced", "replan": "sync"}).json()
        http.post(f"/v1/sessions/{sid['id']}/step", json={"observation": [1, 1]})
        body = {**RUINOUS, "id": "long"}

        def create() -> None:
            answers.append(httpx.post(f"{server.url}/v1/sessions", json=body, timeout=60))

        threading.Thread(target=create, daemon=True).start()
        time.sleep(2.0)  # the solve is running on a worker thread
        t0 = time.monotonic()
        health = http.get("/v1/health")
        assert health.status_code == 200 and time.monotonic() - t0 < 1.0
    t0 = time.monotonic()
    assert server.stop(signal.SIGTERM, timeout=10) == 0
    assert time.monotonic() - t0 < 5.0
    # the create cut short was told so, with a retry hint, and is not recorded
    deadline = time.monotonic() + 5
    while not answers and time.monotonic() < deadline:
        time.sleep(0.05)
    assert answers and answers[0].status_code == 503
    assert answers[0].json() == {"detail": "service: shutting down"}
    assert answers[0].headers["retry-after"] == "5"
    again = SessionService(Store(db))  # nothing acknowledged was lost
    try:
        assert again.restore() == 1
        assert again.get(sid["id"]).steps == 1
        assert "long" not in again.store.session_ids()
    finally:
        again.close()


def test_a_stopped_store_refuses_writes_but_reads(tmp_path):
    svc = SessionService(Store(tmp_path / "s.db"))
    try:
        sid = svc.create({"scenario": "reduced", "replan": "sync"})
        svc.step(sid, [1, 1])
        svc.stop_writes()
        assert svc.store.session_ids() == [sid]  # reads still work
        with pytest.raises(StoreError, match=r"^db: cannot record the step: the service is "
                           r"shutting down$"):  # fmt: skip
            svc.store.append_step(sid, 2, 0, 0, 0.0)
        with pytest.raises(Unavailable, match="shutting down"):
            svc.step(sid, [1, 2])
        stored = svc.store.load(sid)
        assert stored is not None and [s.step for s in stored.steps] == [1]
    finally:
        svc.close(timeout=5)
