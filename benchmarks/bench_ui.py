"""Does the live dashboard cost the step path anything? (issue 14, part 3)

Starts ``python -m apomdp.server`` on a free port with a fresh SQLite store, and runs
``--clients`` threads x ``--steps`` steps (bench_server's thread client, one session per
client, random observations, ``full`` scenario, ISVR, t_c = 1, background re-planning), in
two conditions, alternated over ``--rounds`` rounds:

- ``without``: nothing else talks to the server;
- ``with``: a dashboard poller does what open dashboard pages do: once a second
  ``GET /v1/sessions`` (the list page: one request, the list has every row's figures) and, per
  session, ``GET /v1/sessions/{id}/history?since=K`` (the session page, only the new steps),
  and ``GET /v1/sessions/{id}/model`` every 2 s (the heatmap).

Prints the step latency p50/p99 (at the clients) of both conditions, pooled over the rounds and
per round, what the poller did, the cost of one history append (the only work the history adds
to a step) and the machine's core count.

Run:  python benchmarks/bench_ui.py [--clients 16] [--steps 200] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_server import run_httpx, start_server


class Poller(threading.Thread):
    """What open dashboard pages request, once a second per session (model every 2 s)."""

    def __init__(self, url: str, period: float = 1.0, model_every: int = 2) -> None:
        super().__init__(daemon=True)
        self.http = httpx.Client(base_url=url, timeout=30)
        self.period = period
        self.model_every = model_every
        self.stop = threading.Event()
        self.since: dict[str, int] = {}
        self.requests = 0
        self.records = 0
        self.latency: list[float] = []

    def get(self, path: str) -> dict:
        t0 = time.perf_counter()
        r = self.http.get(path)
        self.latency.append(time.perf_counter() - t0)
        self.requests += 1
        r.raise_for_status()
        return r.json()

    def run(self) -> None:
        tick = 0
        while not self.stop.is_set():
            start = time.perf_counter()
            for s in self.get("/v1/sessions")["sessions"]:
                sid = s["id"]
                h = self.get(f"/v1/sessions/{sid}/history?since={self.since.get(sid, 0)}")
                if h["records"]:
                    self.since[sid] = h["records"][-1]["step"]
                    self.records += len(h["records"])
                if tick % self.model_every == 0:
                    self.get(f"/v1/sessions/{sid}/model")
            tick += 1
            self.stop.wait(max(0.0, self.period - (time.perf_counter() - start)))
        self.http.close()


def one_run(url: str, config: dict[str, object], clients: int, steps: int, poll: bool) -> dict:
    poller = Poller(url) if poll else None
    if poller is not None:
        poller.start()
    try:
        res = run_httpx(url, config, clients, steps)
    finally:
        if poller is not None:
            poller.stop.set()
            poller.join(30)
    with httpx.Client(base_url=url, timeout=30) as c:
        for sid in res["sessions"]:
            c.delete(f"/v1/sessions/{sid}")
    lat = np.concatenate([np.asarray(x) for x in res["lat"]]) * 1e3
    out = {"lat": lat, "wall": res["wall"]}
    if poller is not None:
        out["poll_requests"] = poller.requests
        out["poll_records"] = poller.records
        out["poll_lat"] = np.asarray(poller.latency) * 1e3
    return out


def append_cost(n: int = 200_000) -> float:
    """Nanoseconds per :meth:`StepHistory.append` (what the history adds to a step)."""
    from apomdp.service.history import StepHistory

    h = StepHistory(limit=n)
    t0 = time.perf_counter()
    for k in range(n):
        h.append(1.7e9, k % 243, k % 8, 1.5, 2.5, k)
    return (time.perf_counter() - t0) / n * 1e9


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--clients", type=int, default=16, help="client threads (default 16)")
    ap.add_argument("--steps", type=int, default=200, help="steps per client (default 200)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of both conditions (default 3)")
    ap.add_argument("--scenario", default="full", help="scenario (default full)")
    args = ap.parse_args()
    config: dict[str, object] = {
        "scenario": args.scenario,
        "reward": "isvr",
        "replan_every": 1,
        "replan": "background",
        "seed": 0,
    }
    print(
        f"machine: {platform.machine()}, cores (os.cpu_count) {os.cpu_count()}, usable "
        f"{len(os.sched_getaffinity(0))}, Python {platform.python_version()}, load average "
        f"{os.getloadavg()[0]:.2f}"
    )
    print(
        f"{args.clients} client threads x {args.steps} steps, scenario {args.scenario}, ISVR, "
        f"t_c = 1, background re-planning; {args.rounds} rounds of each condition, alternated"
    )
    tmp = tempfile.TemporaryDirectory()
    proc, url = start_server(Path(tmp.name) / "bench.sqlite3", [])
    runs: dict[str, list[dict]] = {"without": [], "with": []}
    try:
        one_run(url, config, args.clients, 20, poll=False)  # warm up (imports, JIT, caches)
        for r in range(args.rounds):
            order = ("without", "with") if r % 2 == 0 else ("with", "without")
            for cond in order:
                runs[cond].append(
                    one_run(url, config, args.clients, args.steps, poll=cond == "with")
                )
    finally:
        proc.terminate()
        proc.wait(30)
        tmp.cleanup()
    print(f"{'dashboard poller':<18}{'steps':>7}{'p50 ms':>9}{'p99 ms':>9}   per round p50/p99")
    for cond in ("without", "with"):
        lat = np.concatenate([x["lat"] for x in runs[cond]])
        p50, p99 = np.percentile(lat, [50, 99])
        per = "  ".join(
            f"{np.percentile(x['lat'], 50):.2f}/{np.percentile(x['lat'], 99):.2f}"
            for x in runs[cond]
        )
        print(f"{cond:<18}{lat.size:>7}{p50:>9.2f}{p99:>9.2f}   {per}")
    polled = runs["with"]
    reqs = sum(x["poll_requests"] for x in polled)
    wall = sum(x["wall"] for x in polled)
    plat = np.concatenate([x["poll_lat"] for x in polled])
    print(
        f"poller: {reqs} requests in {wall:.1f} s ({reqs / wall:.0f}/s), "
        f"{sum(x['poll_records'] for x in polled)} history records read; its request latency "
        f"p50 {np.percentile(plat, 50):.2f} ms, p99 {np.percentile(plat, 99):.2f} ms"
    )
    print(f"history append on the step path: {append_cost():.0f} ns per step")


if __name__ == "__main__":
    main()
