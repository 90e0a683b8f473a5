"""Nothing lost, nothing learned twice, across a database restart and a killed replica (issue 30).

Starts a throwaway PostgreSQL cluster (``tests/postgres.py``: ``initdb`` into a temporary folder,
a free port) and ``--replicas`` services ``python -m apomdp.server --store URL``, each on a
fixed port. ``--clients`` threads each create a session (``full``) and step it with
:class:`apomdp.client.Client` (an ``Idempotency-Key`` on every step, resent after no answer to
the next replica's URL; client ``i`` starts at replica ``i mod replicas``) for ``--seconds``,
pausing ``--pause`` seconds between steps (0: back to back). Meanwhile, in ``--rounds`` rounds,
the PostgreSQL server is restarted (``pg_ctl restart -m fast``), then one replica (in turn) is
killed with SIGKILL and started again on its port. At the end it prints, over all sessions, the
steps acknowledged to the clients, the steps stored, how many acknowledged steps are missing
from the store (lost), how many stored steps were stored twice or never acknowledged (learned
twice), the retries the clients made, the longest a client waited for one step and how many
waits exceeded 5 s (a session not served again within 5 s).

Run:  python benchmarks/bench_failover.py [--replicas 2] [--clients 16] [--rounds 5]
      [--seconds 40] [--pause 0.05]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

from serving import ROOT, probe_health

sys.path.insert(0, str(ROOT))


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


T0 = time.monotonic()
LOG = Path(tempfile.gettempdir()) / "apomdp-bench-failover.log"


def _serve(url: str, port: int) -> subprocess.Popen[str]:
    """The service on ``port`` with its store at ``url`` (its log appended to :data:`LOG`)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    cmd = [sys.executable, "-m", "apomdp.server", "--store", url, "--port", str(port)]
    with LOG.open("a") as log:
        return subprocess.Popen(cmd, env=env, stderr=log, stdout=log, text=True)


def _load(bases: list[str], n: int, seconds: float, events: Callable[[], None],
          pause: float) -> tuple[dict[str, list[int]], list[float], int]:  # fmt: skip
    """``n`` clients stepping for ``seconds`` while ``events`` runs: the steps each session had
    acknowledged, every step's wait, and the retries."""
    from apomdp.client import Client, ConnectionFailed

    acked: dict[str, list[int]] = {}
    waits: list[float] = []
    retried = [0]
    done = threading.Event()
    ready = threading.Barrier(n + 1)

    def client(i: int) -> None:
        urls = bases[i % len(bases) :] + bases[: i % len(bases)]
        with Client(urls, retries=200, backoff=0.05, timeout=10) as c:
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
                if waits[-1] > 4:  # (when, to read beside the rounds' times)
                    print(f"  client {i}: one step took {waits[-1]:.2f} s, answered at "
                          f"{time.monotonic() - T0:.1f} s", flush=True)  # fmt: skip
                acked[sid].append(r.step)
                k += 1
                if pause:
                    time.sleep(pause)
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
    ap.add_argument("--replicas", type=int, default=2)
    ap.add_argument("--pause", type=float, default=0.0)
    args = ap.parse_args()
    import psycopg
    from tests.postgres import start_postgres

    print(f"machine: {os.cpu_count()} cores; the replicas' logs: {LOG}")
    LOG.write_text("")
    cluster = start_postgres()
    pg = next(cluster)
    try:
        url = pg.new_database()
        ports = [_port() for _ in range(args.replicas)]
        servers = [_serve(url, port) for port in ports]
        deadline = time.monotonic() + 60
        while any(probe_health("127.0.0.1", p) is None for p in ports):  # all replicas up
            if time.monotonic() > deadline:
                raise SystemExit(f"the replicas did not start; see {LOG}")
            time.sleep(0.2)
        gap = args.seconds / (2 * args.rounds + 1)

        def events() -> None:
            for r in range(args.rounds):
                time.sleep(gap)
                pg.ctl("restart", "-m", "fast")
                print(f"round {r + 1}: PostgreSQL restarted at {time.monotonic() - T0:.1f} s",
                      flush=True)  # fmt: skip
                time.sleep(gap)
                k = r % len(servers)
                servers[k].send_signal(signal.SIGKILL)
                servers[k].wait()
                servers[k] = _serve(url, ports[k])
                print(f"round {r + 1}: replica {k + 1} of {len(servers)} killed (SIGKILL) at "
                      f"{time.monotonic() - T0:.1f} s and started again", flush=True)  # fmt: skip

        try:
            bases = [f"http://127.0.0.1:{port}" for port in ports]
            acked, waits, retried = _load(bases, args.clients, args.seconds, events, args.pause)
        finally:
            for server in servers:
                server.terminate()
            for server in servers:
                server.wait(30)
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
    print(f"{args.replicas} replicas, {args.clients} clients, {args.rounds} rounds: "
          f"{n_acked} steps acknowledged, "
          f"{n_stored} stored; lost {lost}; learned twice or never acknowledged {twice}; "
          f"sessions whose acknowledged steps are not 1..n: {holes}")  # fmt: skip
    late = sum(w > 5.0 for w in waits)
    print(
        f"client retries {retried}; longest wait for one step {max(waits):.2f} s; "
        f"waits over 5 s: {late}"
    )


if __name__ == "__main__":
    main()
