"""Peak memory of a session request per byte of its body (issue 33, item 5).

Sends hostile but well-formed ``POST /v1/sessions`` bodies of about 1 MiB (the default body
limit) through the service's ASGI app in this process — a 500,000-term linear value form, a long
expression, 17,000 value functions, 87,000 unknown keys, deeply nested lists, a long string, a
long list of numbers — and prints, for each, the reply and the peak of Python allocations
(``tracemalloc``) during the request as a multiple of the body's size. What remains is JSON
decoding itself (a ``[1]`` of 3 bytes is a 56-byte list).

Run:  python benchmarks/bench_body_memory.py
"""

from __future__ import annotations

import json
import os
import tempfile
import tracemalloc

from fastapi.testclient import TestClient

from apomdp.http.app import create_app
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store

MB = 1 << 20

BODIES = {
    "linear form": {"scenario": "real", "values": "1+" * (MB // 2 - 40) + "1"},
    "expression": {"scenario": "real", "values": "+satisfaction" * (MB // 14 - 10)},
    "value functions": {
        "scenario": "real",
        "values": {"functions": [[1] * 27] * (MB // 60), "weights": [1] * (MB // 60)},
    },
    "unknown keys": {"scenario": "real", **{f"k{i}": 1 for i in range(MB // 12)}},
    "nested lists": {"scenario": "real", "params": [[[[[[[[[[1]]]]]]]]]] * (MB // 30)},
    "long string": {"scenario": "x" * (MB - 50)},
    "numbers": {"scenario": "real", "spawn_key": [1] * (MB // 2 - 30)},
}


def main() -> None:
    print(f"machine: {os.cpu_count()} cores; body limit {MB:,} bytes")
    with tempfile.TemporaryDirectory() as d:
        service = SessionService(Store(os.path.join(d, "s.db")))
        http = TestClient(create_app(service), base_url="http://localhost")
        http.post("/v1/sessions", json={"scenario": "real"})  # imports and caches warm
        worst = 0.0
        for name, body in BODIES.items():
            raw = json.dumps(body, separators=(",", ":")).encode()
            tracemalloc.start()
            r = http.post("/v1/sessions", content=raw, headers={"Content-Type": "application/json"})
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            worst = max(worst, peak / len(raw))
            detail = r.json().get("detail", "")[:70]
            print(
                f"{name:16s} {len(raw) / MB:5.2f} MiB -> {r.status_code}  peak {peak / MB:6.1f} "
                f"MiB = {peak / len(raw):5.1f} x the body  {detail}"
            )
        print(f"worst: {worst:.1f} x the body")
        service.close()


if __name__ == "__main__":
    main()
