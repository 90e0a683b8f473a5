"""What one step costs in the service, without a network: in process and through the ASGI app.

A session of the full scenario (243 states x 8 actions, ISVR, no re-plan) in a fresh SQLite
store; 200 warm-up steps, then 5 rounds of 500 steps with random observations: the step
through :meth:`SessionService.step`, and the same through the HTTP app's middleware and the
step's fast path (:mod:`apomdp.http.fast_step`) called as ASGI, with no socket. Prints the best
and the median round, in ms per step. ``--src DIR`` measures another source tree (its
``src/`` is put first on the path), to compare a change without the load benchmark's noise.

Run:  python benchmarks/bench_step_cost.py
      python benchmarks/bench_step_cost.py --src /tmp/base    # (git worktree add /tmp/base REV)
"""

from __future__ import annotations

import argparse
import asyncio
import importlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

CONFIG = {"scenario": "full", "reward": "isvr", "replan_every": 0, "seed": 1}
ROUNDS, STEPS, WARM = 5, 500, 200


def _rounds(step: Any, observations: list[list[int]]) -> list[float]:
    for o in observations[:WARM]:
        step(o)
    out = []
    for r in range(ROUNDS):
        chunk = observations[WARM + r * STEPS : WARM + (r + 1) * STEPS]
        t0 = time.perf_counter()
        for o in chunk:
            step(o)
        out.append((time.perf_counter() - t0) / STEPS * 1e3)
    return sorted(out)


def _asgi_step(loop: asyncio.AbstractEventLoop, app: Any, body: bytes) -> None:
    scope = {
        "type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": "POST",
        "scheme": "http", "path": "/v1/sessions/x/step", "raw_path": b"/v1/sessions/x/step",
        "root_path": "", "query_string": b"", "server": ("127.0.0.1", 8000),
        "client": ("127.0.0.1", 5555),
        "headers": [(b"host", b"127.0.0.1:8000"), (b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode())],
    }  # fmt: skip
    sent: list[Any] = []
    given = False

    async def receive() -> dict[str, Any]:
        nonlocal given
        if not given:
            given = True
            return {"type": "http.request", "body": body, "more_body": False}
        await asyncio.sleep(3600)
        return {}

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    loop.run_until_complete(app(scope, receive, send))
    if sent[0]["status"] != 200:
        raise RuntimeError(sent)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--src", type=Path, default=None, help="the source tree to measure")
    args = ap.parse_args()
    if args.src is not None:
        sys.path.insert(0, str(args.src / "src"))
    apomdp = importlib.import_module("apomdp")
    from apomdp.server import SessionService, Store

    try:
        create_app = importlib.import_module("apomdp.http.app").create_app
    except ImportError:  # a tree from before the HTTP layer had its own package
        create_app = importlib.import_module("apomdp.server.app").create_app
    rng = np.random.default_rng(0)
    n = WARM + ROUNDS * STEPS
    observations = [[int(v) for v in rng.integers(1, 4, size=5)] for _ in range(n)]
    print(f"machine: {os.cpu_count()} cores; tree {Path(apomdp.__file__).parents[1]}")
    with tempfile.TemporaryDirectory() as d:
        service = SessionService(Store(os.path.join(d, "a.db")))
        service.restore()
        service.create(CONFIG, session_id="x")
        direct = _rounds(lambda o: service.step("x", o), observations)
        service.close()
        service = SessionService(Store(os.path.join(d, "b.db")))
        service.restore()
        service.create(CONFIG, session_id="x")
        app = create_app(service)
        bodies = {tuple(o): json.dumps({"observation": o}).encode() for o in observations}
        loop = asyncio.new_event_loop()
        through = _rounds(lambda o: _asgi_step(loop, app, bodies[tuple(o)]), observations)
        loop.close()
        service.close()
    for name, r in (("SessionService.step", direct), ("ASGI app (fast path)", through)):
        print(f"{name:22s} best {r[0]:.3f} ms, median {r[len(r) // 2]:.3f} ms per step")


if __name__ == "__main__":
    main()
