"""Health of the service while slow and idle clients hold its sockets (issue 33, item 4).

Starts ``python -m apomdp.server`` (this checkout, or the tree ``--src``) on a free port with a
fresh database and, optionally, the file-descriptor limit of a default Linux login
(``--server-fds 1024``). Opens ``--sockets`` connections that never finish a request — a third
silent, a third with half a request line, a third with whole headers announcing a body that
never comes — then probes ``GET /v1/health`` on fresh connections, one every 0.1 s for
``--seconds``, and prints how many probes failed, their latency percentiles, and how many of
the slow sockets the server had closed by the end.

Run:  python benchmarks/bench_slow_clients.py [--sockets 1100] [--seconds 16]
      python benchmarks/bench_slow_clients.py --server-fds 1024 --src /tmp/base
"""

from __future__ import annotations

import argparse
import os
import resource
import socket
import tempfile
import time
from pathlib import Path

from serving import ROOT, host_port, percentiles, probe_health, start, stop

HALF = [
    b"",
    b"GET /v1/health HTTP/1.1\r\nHost: loc",
    b"POST /v1/sessions HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
    b"Content-Length: 1000\r\n\r\n{",
]


def _closed(s: socket.socket) -> bool:
    s.setblocking(False)
    try:
        return s.recv(1) == b""
    except BlockingIOError:
        return False
    except OSError:
        return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sockets", type=int, default=1100)
    ap.add_argument("--seconds", type=float, default=16.0)
    ap.add_argument("--server-fds", type=int, default=None, help="the server's fd soft limit")
    ap.add_argument("--src", type=Path, default=ROOT, help="the source tree to serve")
    args = ap.parse_args()
    _soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    resource.setrlimit(resource.RLIMIT_NOFILE, (min(hard, args.sockets + 1024), hard))
    print(
        f"machine: {os.cpu_count()} cores; server from {args.src}; "
        f"its fd limit {args.server_fds or 'inherited'}"
    )
    with tempfile.TemporaryDirectory() as d:
        proc, url = start(args.src, Path(d) / "s.db", fds=args.server_fds)
        host, port = host_port(url)
        try:
            slow: list[socket.socket] = []
            for i in range(args.sockets):
                try:
                    s = socket.create_connection((host, port), timeout=2.0)
                except OSError:
                    break
                if HALF[i % 3]:
                    s.sendall(HALF[i % 3])
                slow.append(s)
            times: list[float] = []
            failed = 0
            end = time.monotonic() + args.seconds
            while time.monotonic() < end:
                t = probe_health(host, port)
                if t is None:
                    failed += 1
                else:
                    times.append(t)
                time.sleep(0.1)
            closed = sum(_closed(s) for s in slow)
            for s in slow:
                s.close()
        finally:
            stop(proc)
    n = failed + len(times)
    print(f"{len(slow)} slow sockets open; {n} health probes over {args.seconds:g} s")
    print(f"failed: {failed} of {n}")
    print(f"latency: {percentiles(times)}")
    print(f"slow sockets closed by the server by the end: {closed} of {len(slow)}")


if __name__ == "__main__":
    main()
