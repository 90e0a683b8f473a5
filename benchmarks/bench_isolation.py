"""Does one heavy session slow every request? (issue 11, item 7)

Starts ``python -m apomdp.server`` on a free port with a fresh SQLite store, creates one heavy
session (a custom scenario of 32 x 32 = 1,024 states and 20 actions, ISVR, background
re-planning: each step updates the counts and rewards of a large model and re-plans) and one light
session (``reduced``), then measures ``GET /v1/health`` and a light-session step, first idle,
then while a client steps the heavy session as fast as the server answers. Prints the latency
percentiles of both phases.

Run:  python benchmarks/bench_isolation.py [--requests 200] [--levels X Y] [--actions N]
      [--server-arg=OPTION ...]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

from bench_server import start_server

HEAVY = {
    "variables": {"x": 32, "y": 32},
    "actions": [f"act{i}" for i in range(20)],
    "values": "x + y",
}


def measure(c: httpx.Client, light: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Milliseconds of ``n`` health checks and ``n`` light-session steps."""
    health, steps = [], []
    rng = np.random.default_rng(0)
    for _ in range(n):
        t0 = time.perf_counter()
        assert c.get("/v1/health").status_code == 200
        health.append(time.perf_counter() - t0)
        obs = [int(v) for v in rng.integers(1, 4, size=2)]
        t0 = time.perf_counter()
        assert c.post(f"/v1/sessions/{light}/step", json={"observation": obs}).is_success
        steps.append(time.perf_counter() - t0)
    return np.asarray(health) * 1e3, np.asarray(steps) * 1e3


def line(name: str, ms: np.ndarray) -> str:
    p50, p95, p99 = np.percentile(ms, [50, 95, 99])
    return f"  {name:22s} p50 {p50:8.2f} ms   p95 {p95:8.2f} ms   p99 {p99:8.2f} ms"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--requests", type=int, default=200, help="requests per measurement")
    ap.add_argument("--server-arg", action="append", default=[], help="extra server option")
    ap.add_argument("--levels", type=int, nargs=2, default=(32, 32), help="heavy levels x y")
    ap.add_argument("--actions", type=int, default=20, help="heavy session's actions")
    args = ap.parse_args()
    x, y = args.levels
    HEAVY["variables"] = {"x": x, "y": y}
    HEAVY["actions"] = [f"act{i}" for i in range(args.actions)]
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; heavy session {x * y:,} states x {args.actions} actions "
        "(background re-planning)"
    )
    tmp = tempfile.TemporaryDirectory()
    proc, url = start_server(Path(tmp.name) / "iso.sqlite3", args.server_arg)
    try:
        with httpx.Client(base_url=url, timeout=120) as c:
            heavy = c.post("/v1/sessions", json={"scenario": HEAVY, "seed": 0})
            assert heavy.status_code == 201, heavy.text
            hid = heavy.json()["id"]
            light = c.post("/v1/sessions", json={"scenario": "reduced", "seed": 0}).json()["id"]
            health, steps = measure(c, light, args.requests)
            print("idle:")
            print(line("GET /v1/health", health))
            print(line("light session step", steps))
            stop = threading.Event()
            heavy_steps = [0]

            def hammer() -> None:
                rng = np.random.default_rng(1)
                with httpx.Client(base_url=url, timeout=120) as h:
                    while not stop.is_set():
                        obs = [int(rng.integers(1, x + 1)), int(rng.integers(1, y + 1))]
                        h.post(f"/v1/sessions/{hid}/step", json={"observation": obs})
                        heavy_steps[0] += 1

            t = threading.Thread(target=hammer, daemon=True)
            t.start()
            time.sleep(1.0)
            t0 = time.perf_counter()
            health, steps = measure(c, light, args.requests)
            secs = time.perf_counter() - t0
            stop.set()
            t.join(120)
            print(f"while the heavy session is stepped ({heavy_steps[0] / secs:.1f} steps/s):")
            print(line("GET /v1/health", health))
            print(line("light session step", steps))
    finally:
        proc.terminate()
        proc.wait(30)
        tmp.cleanup()


if __name__ == "__main__":
    main()
