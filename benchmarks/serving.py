"""A real ``apomdp serve`` for the service benchmarks: started, probed, stopped.

``start`` runs ``python -m apomdp.server`` from a source tree (this checkout, or another one to
compare with) on a free port with a fresh database, and returns once it has restored;
``probe_health`` times one ``GET /v1/health`` on a fresh connection; ``percentiles`` prints
latencies the way every benchmark here does.
"""

from __future__ import annotations

import os
import re
import resource
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def start(
    src: Path, db: Path, args: Sequence[str] = (), fds: int | None = None
) -> tuple[subprocess.Popen[str], str]:
    """A server from the tree ``src`` on database ``db`` (``fds``: its descriptor limit) and
    its URL, once it is ready; its standard error is drained in the background."""
    env = {**os.environ, "PYTHONPATH": str(src / "src")}
    env.pop("APOMDP_TOKEN", None)

    def limit() -> None:
        if fds:
            resource.setrlimit(resource.RLIMIT_NOFILE, (fds, resource.getrlimit(7)[1]))

    proc = subprocess.Popen(
        [sys.executable, "-m", "apomdp.server", "--port", "0", "--db", str(db), *args],
        env=env, stderr=subprocess.PIPE, text=True, preexec_fn=limit,
    )  # fmt: skip
    assert proc.stderr is not None
    url = ""
    for line in proc.stderr:
        m = re.search(r"listening on (http://\S+) ", line)
        url = m.group(1) if m else url
        if "ready:" in line:
            threading.Thread(target=proc.stderr.read, daemon=True).start()
            return proc, url
    raise RuntimeError("the server did not start")


def host_port(url: str) -> tuple[str, int]:
    """``("127.0.0.1", 8000)`` of ``"http://127.0.0.1:8000"``."""
    host, port = url.removeprefix("http://").rsplit(":", 1)
    return host, int(port)


def probe_health(host: str, port: int, timeout: float = 2.0) -> float | None:
    """Seconds one health probe on a fresh connection took (``None``: it failed or was not a
    200 within ``timeout``)."""
    t0 = time.perf_counter()
    try:
        with socket.create_connection((host, port), timeout=timeout) as s:
            s.sendall(b"GET /v1/health HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n")
            reply = s.recv(256)
    except OSError:
        return None
    return time.perf_counter() - t0 if reply.startswith(b"HTTP/1.1 200") else None


def percentiles(seconds: Sequence[float]) -> str:
    """``"p50 1.2 ms, p99 3.4 ms, max 5.6 ms"`` of latencies in seconds."""
    if not seconds:
        return "no samples"
    t = sorted(seconds)

    def p(q: float) -> float:
        return t[min(len(t) - 1, int(q * len(t)))] * 1e3

    return f"p50 {p(0.5):.1f} ms, p99 {p(0.99):.1f} ms, max {t[-1] * 1e3:.1f} ms"


def stop(proc: subprocess.Popen[str], wait: float = 30.0) -> float | None:
    """SIGTERM ``proc``; seconds until it exited (``None``: killed after ``wait``)."""
    t0 = time.monotonic()
    proc.terminate()
    try:
        proc.wait(wait)
        return time.monotonic() - t0
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None
