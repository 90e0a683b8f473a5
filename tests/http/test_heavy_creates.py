"""Health answers within a second while the server's threads are all inside solves (issue 33,
item 3): 45 costly creates at once (more than the 40 worker threads), each stopped by the
solve budget's time limit, against a real server."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx

#: About a second of value iteration on an idle core; 45 of them on 2 cores outlast the 3 s
#: budget, so the time limit stops each.
HEAVY = {
    "scenario": "full", "mdp_solver": "vi", "vi_tolerance": 1e-300,
    "vi_max_iterations": 20_000, "discount": 0.9999999999, "replan": "sync",
}  # fmt: skip


def test_health_answers_while_45_creates_solve(tmp_path, launch):
    server = launch(tmp_path / "s.db", extra=("--solve-budget", "3"))
    probes: list[float | None] = []
    done = threading.Event()

    def probe() -> None:
        with httpx.Client(base_url=server.url, timeout=5) as http:
            while not done.is_set():
                t0 = time.monotonic()
                try:
                    ok = http.get("/v1/health").status_code == 200
                except httpx.HTTPError:
                    ok = False
                probes.append(time.monotonic() - t0 if ok else None)
                time.sleep(0.1)

    prober = threading.Thread(target=probe, daemon=True)
    prober.start()
    with httpx.Client(base_url=server.url, timeout=60,
                      limits=httpx.Limits(max_connections=50)) as http:  # fmt: skip
        t0 = time.monotonic()
        with ThreadPoolExecutor(45) as pool:
            codes = list(pool.map(lambda _: http.post("/v1/sessions", json=HEAVY), range(45)))
        elapsed = time.monotonic() - t0
        done.set()
        prober.join()
        assert [r.status_code for r in codes] == [201] * 45
        assert elapsed < 20  # each solve stopped by the 3 s budget
        stopped = {http.get(f"/v1/sessions/{r.json()['id']}").json()["solve"]["stopped"]
                   for r in codes}  # fmt: skip
    assert stopped <= {"timeout", "max_iterations"} and "timeout" in stopped
    assert len(probes) >= 10 and None not in probes
    assert max(p for p in probes if p is not None) < 1.0
