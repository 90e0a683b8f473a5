"""The service under hostile and careless use: oversized sessions, damaged databases, restores
and heavy sessions (issue 11)."""

from __future__ import annotations

import json
import socket
import sqlite3
import subprocess
import sys
import threading
import time
import tracemalloc

import httpx
import pytest
from fastapi.testclient import TestClient

from apomdp.errors import ValidationError
from apomdp.http.app import create_app
from apomdp.http.serving import serve
from apomdp.service import sessions as service_module
from apomdp.service.errors import Unavailable
from apomdp.service.session import Session
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store, StoreError
from tests.conftest import ROOT

#: The issue's request: 20,000 actions over a 200 x 100 state space, a 189 KB body that asked
#: for tens of GB; refused by the scenario's own size limits (16,384 states, 1,000 actions).
HUGE = {
    "variables": {"x": 200, "y": 100},
    "actions": [f"act{i}" for i in range(20_000)],
    "values": "x + y",
}
#: Within the scenario limits (16,384 states, 600 actions) but ~0.9 GiB as a session.
WIDE = {
    "variables": {"x": 128, "y": 128},
    "actions": [f"act{i}" for i in range(600)],
    "values": "x + y",
}


def _peak(fn):
    tracemalloc.start()
    try:
        try:
            fn()
        except ValidationError as e:
            return e, tracemalloc.get_traced_memory()[1]
        raise AssertionError("not refused")
    finally:
        tracemalloc.stop()


def test_an_oversized_session_is_refused_before_anything_is_allocated(make):
    svc = make()
    e, peak = _peak(lambda: svc.create({"scenario": HUGE, "replan": "sync"}))
    assert e.field == "scenario.variables" and "more than 16,384 states" in e.message
    assert peak < 64 << 20, f"allocated {peak / 2**20:.0f} MiB before refusing"
    e, peak = _peak(lambda: svc.create({"scenario": WIDE, "replan": "sync"}))
    assert e.field == "scenario"
    assert "16384 states x 600 actions, solver qmdp) needs about 900.0 MiB" in e.message
    assert "this service allows 128.0 MiB per session (--max-session-bytes)" in e.message
    assert peak < 64 << 20, f"allocated {peak / 2**20:.0f} MiB before refusing"
    assert svc.store.session_ids() == []
    # the same over HTTP, one-line 422s; a service with a larger limit accepts smaller ones
    http = TestClient(create_app(svc), base_url="http://localhost")
    r = http.post("/v1/sessions", json={"scenario": HUGE})
    assert r.status_code == 422 and r.json()["detail"].startswith("scenario.variables: the")
    r = http.post("/v1/sessions", json={"scenario": WIDE})
    assert r.status_code == 422 and r.json()["detail"].startswith("scenario: a session of")
    roomy = make("roomy.db", max_session_bytes=4 << 30)
    sid = roomy.create({"scenario": {**WIDE, "actions": WIDE["actions"][:40]}, "replan": "sync"})
    assert roomy.step(sid, [1, 1]).step == 1


def test_serve_takes_the_session_limit_from_the_command_line(launch, tmp_path):
    srv = launch(tmp_path / "s.db", extra=("--max-session-bytes", "64K"))
    r = httpx.post(f"{srv.url}/v1/sessions", json={"scenario": "full"}, timeout=30)
    assert r.status_code == 422 and "allows 64.0 KiB per session" in r.json()["detail"]
    ok = httpx.post(f"{srv.url}/v1/sessions", json={"scenario": "real"}, timeout=30)
    assert ok.status_code == 201


def _seed_db(path, n=3):
    svc = SessionService(Store(path))
    ids = [svc.create({"scenario": "real", "replan": "sync"}) for _ in range(n)]
    for sid in ids:
        svc.step(sid, [1, 2, 3])
    svc.close()
    return ids


def test_an_unreadable_session_is_skipped_and_the_others_are_served(tmp_path):
    db = tmp_path / "s.db"
    ids = _seed_db(db)
    con = sqlite3.connect(db)
    con.execute("UPDATE sessions SET config = '{not json' WHERE id = ?", (ids[0],))
    con.execute("UPDATE sessions SET config = '[1, 2]' WHERE id = ?", (ids[1],))
    con.commit()
    con.close()
    svc = SessionService(Store(db))
    assert svc.restore() == 1
    assert set(svc.restore_errors) == {ids[0], ids[1]}
    assert "corrupt record" in svc.restore_errors[ids[0]]
    assert svc.step(ids[2], [1, 1, 1]).step == 2  # the good one carries on
    svc.close()


def test_a_database_missing_a_table_is_refused_not_recreated(tmp_path, capsys):
    db = tmp_path / "s.db"
    _seed_db(db)
    con = sqlite3.connect(db)
    con.execute("DROP TABLE steps")
    con.commit()
    con.close()
    with pytest.raises(StoreError, match="has no table 'steps'"):
        Store(db)
    out = subprocess.run(
        [sys.executable, "-m", "apomdp.cli.main", "serve", "--port", "0", "--db", str(db)],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "has no table 'steps'" in out.stderr
    con = sqlite3.connect(db)  # and nothing was re-created behind our back
    tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    con.close()
    assert "steps" not in tables
    Store(tmp_path / "new.db").close()  # a new database is created as before


def test_requests_during_a_restore_get_503_not_a_hang(tmp_path, monkeypatch):
    db = tmp_path / "s.db"
    ids = _seed_db(db, n=2)
    svc = SessionService(Store(db))
    gate = threading.Event()
    started = threading.Event()
    build = service_module.restore_session

    def slow_build(*args, **kwargs):
        started.set()
        gate.wait(10)
        return build(*args, **kwargs)

    monkeypatch.setattr(service_module, "restore_session", slow_build)
    worker = threading.Thread(target=svc.restore)
    worker.start()
    assert started.wait(10)
    http = TestClient(create_app(svc), base_url="http://localhost")
    for method, path, body in [
        ("GET", "/v1/health", None),
        ("GET", "/v1/sessions", None),
        ("POST", "/v1/sessions", {"scenario": "real"}),
        ("POST", f"/v1/sessions/{ids[0]}/step", {"observation": [1, 1, 1]}),
    ]:
        t0 = time.perf_counter()
        r = http.request(method, path, json=body)
        assert time.perf_counter() - t0 < 1.0
        assert r.status_code == 503 and r.headers["retry-after"] == "1", (path, r.text)
        if path == "/v1/health":  # the probe says nothing about sessions, not even how many
            assert r.json() == {"detail": "service: restoring stored sessions; retry shortly"}
        else:
            assert r.json()["detail"].startswith("service: restoring sessions (0 of 2)")
    with pytest.raises(Unavailable):
        svc.get(ids[1])
    gate.set()
    worker.join(10)
    assert http.get("/v1/health").json() == {"status": "ok"}
    assert (
        http.post(f"/v1/sessions/{ids[0]}/step", json={"observation": [1, 1, 1]}).json()["step"]
        == 2
    )
    svc.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_one_heavy_session_does_not_stall_the_others(tmp_path, monkeypatch):
    svc = SessionService(Store(tmp_path / "s.db"))
    heavy = svc.create({"scenario": "real"})  # background re-planning
    light = svc.create({"scenario": "real"})
    step = Session.step

    def slow_step(self, observation, key=None, wait=True):
        if self.id == heavy:
            time.sleep(0.4)  # a big model's step (CPU-bound work would block the same way)
        return step(self, observation, key, wait)

    monkeypatch.setattr(Session, "step", slow_step)
    sock = socket.socket()
    sock.bind(("127.0.0.1", _free_port()))
    sock.listen(64)
    url = f"http://127.0.0.1:{sock.getsockname()[1]}"
    threading.Thread(target=serve, args=(create_app(svc), sock), daemon=True).start()
    with httpx.Client(base_url=url, timeout=10) as c:
        for _ in range(100):
            try:
                c.get("/v1/health")
                break
            except httpx.TransportError:
                time.sleep(0.05)
        stop = threading.Event()

        def hammer() -> None:
            with httpx.Client(base_url=url, timeout=10) as h:
                while not stop.is_set():
                    h.post(f"/v1/sessions/{heavy}/step", json={"observation": [1, 1, 1]})

        hammering = threading.Thread(target=hammer, daemon=True)
        hammering.start()
        time.sleep(0.1)
        lat = []
        for _ in range(8):
            t0 = time.perf_counter()
            assert c.get("/v1/health").status_code == 200
            assert c.post(f"/v1/sessions/{light}/step", json={"observation": [2, 2, 2]}).is_success
            lat.append(time.perf_counter() - t0)
        stop.set()
        hammering.join(10)
    svc.close()
    lat.sort()
    assert lat[len(lat) // 2] < 0.2, lat  # the heavy step takes 0.4 s; others need not wait


def test_the_service_error_bodies_are_strict_json(tmp_path):
    http = TestClient(
        create_app(SessionService(Store(tmp_path / "s.db"))), base_url="http://localhost"
    )
    r = http.post("/v1/sessions", json={"scenario": "real", "discount": 1.5})
    json.loads(r.text, parse_constant=lambda c: pytest.fail(f"non-standard JSON {c}"))
    assert r.status_code == 422
