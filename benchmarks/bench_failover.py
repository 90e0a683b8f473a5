"""Nothing lost, nothing learned twice, across a database restart and a killed service (issue 30).

Starts a throwaway PostgreSQL cluster (``tests/postgres.py``: ``initdb`` into a temporary folder,
a free port) and ``python -m apomdp.server --store URL`` on a fixed port. ``--clients`` threads
each create a session (``full``) and step it with :class:`apomdp.client.Client` (an
``Idempotency-Key`` on every step, resent after no answer) for ``--seconds``. Meanwhile, in
``--rounds`` rounds, the PostgreSQL server is restarted (``pg_ctl restart -m fast``), then the
service is killed with SIGKILL and started again on the same port. At the end it prints, over
all sessions, the steps acknowledged to the clients, the steps stored, how many acknowledged
steps are missing from the store (lost), how many stored steps were stored twice or never
acknowledged (learned twice), the retries the clients made and the longest a client waited for
one step.

Run:  python benchmarks/bench_failover.py [--clients 16] [--rounds 5] [--seconds 40]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable

from serving import ROOT

sys.path.insert(0, str(ROOT))


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _serve(url: str, port: int) -> subprocess.Popen[str]:
    """The service on ``port`` with its store at ``url`` (its output discarded)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    cmd = [sys.executable, "-m", "apomdp.server", "--store", url, "--port", str(port)]
    return subprocess.Popen(cmd, env=env, stderr=subprocess.DEVNULL, text=True)


def _load(base: str, n: int, seconds: float, events: Callable[[], None]) -> tuple[
        dict[str, list[int]], list[float], int]:  # fmt: skip
    """``n`` clients stepping for ``seconds`` while ``events`` runs: the steps each session had
    acknowledged, every step's wait, and the retries."""
    from apomdp.client import Client, ConnectionFailed

    acked: dict[str, list[int]] = {}
    waits: list[float] = []
    retried = [0]
    done = threading.Event()
    ready = threading.Barrier(n + 1)

    def client(i: int) -> None:
        with Client(base, retries=200, backoff=0.05, timeout=10) as c:
            while True:
                try:
                    sid = c.create_session("full", seed=i, id=f"robot{i}")
                    break
                except ConnectionFailed:  # the service is still starting
                    time.sleep(0.2)
            acked[sid] = []
            ready.wait()
            k = 0
            while not done.is_set():
                t0 = time.monotonic()
                r = c.step(sid, [1 + k % 3, 1 + (k // 3) % 3, 1, 1, 1])
                waits.append(time.monotonic() - t0)
                acked[sid].append(r.step)
                k += 1
            retried[0] += c.retried

    threads = [threading.Thread(target=client, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    ready.wait()
    t_end = time.monotonic() + seconds
    events()
    time.sleep(max(0.0, t_end - time.monotonic()))
    done.set()
    for t in threads:
        t.join(120)
    return acked, waits, retried[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clients", type=int, default=16)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=40.0)
    args = ap.parse_args()
    import psycopg
    from tests.postgres import start_postgres

    print(f"machine: {os.cpu_count()} cores")
    cluster = start_postgres()
    pg = next(cluster)
    try:
        url, port = pg.new_database(), _port()
        server = [_serve(url, port)]
        gap = args.seconds / (2 * args.rounds + 1)

        def events() -> None:
            for r in range(args.rounds):
                time.sleep(gap)
                pg.ctl("restart", "-m", "fast")
                print(f"round {r + 1}: PostgreSQL restarted", flush=True)
                time.sleep(gap)
                server[0].send_signal(signal.SIGKILL)
                server[0].wait()
                server[0] = _serve(url, port)
                print(f"round {r + 1}: service killed (SIGKILL) and started again", flush=True)

        try:
            acked, waits, retried = _load(f"http://127.0.0.1:{port}", args.clients,
                                          args.seconds, events)  # fmt: skip
        finally:
            server[0].terminate()
            server[0].wait(30)
        with psycopg.connect(url) as conn:
            stored = {
                sid: [int(s) for (s,) in conn.execute(
                    "SELECT step FROM steps WHERE session = %s ORDER BY step", (sid,))]
                for sid in acked
            }  # fmt: skip
    finally:
        with contextlib.suppress(StopIteration):
            next(cluster)
    n_acked = sum(len(v) for v in acked.values())
    n_stored = sum(len(v) for v in stored.values())
    lost = sum(len(set(acked[s]) - set(stored[s])) for s in acked)
    twice = sum(len(stored[s]) - len(set(acked[s])) for s in acked)
    holes = sum(acked[s] != list(range(1, len(acked[s]) + 1)) for s in acked)
    print(f"{args.clients} clients, {args.rounds} rounds: {n_acked} steps acknowledged, "
          f"{n_stored} stored; lost {lost}; learned twice or never acknowledged {twice}; "
          f"sessions whose acknowledged steps are not 1..n: {holes}")  # fmt: skip
    print(f"client retries {retried}; longest wait for one step {max(waits):.2f} s")


if __name__ == "__main__":
    main()
