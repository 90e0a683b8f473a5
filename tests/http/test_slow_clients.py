"""Slow and idle clients: a request that trickles in is closed; the fd limit is raised
(issue 33, item 4). The server is the real uvicorn with the service's protocol."""

from __future__ import annotations

import resource
import socket
import threading
import time

import httpx
import pytest

from apomdp.http import slow_clients
from apomdp.http.app import create_app
from apomdp.http.serving import bind, serve
from apomdp.http.slow_clients import RESERVED_FDS, connection_limit


@pytest.fixture
def server(service, monkeypatch):
    monkeypatch.setattr(slow_clients, "HEADER_SECONDS", 0.6)
    monkeypatch.setattr(slow_clients, "BODY_SECONDS", 0.6)
    sock = bind("127.0.0.1", 0)
    port = sock.getsockname()[1]
    threading.Thread(target=serve, args=(create_app(service), sock), daemon=True).start()
    for _ in range(100):
        try:
            httpx.get(f"http://127.0.0.1:{port}/v1/health", timeout=2)
            break
        except httpx.TransportError:
            time.sleep(0.05)
    return port


def _response(s: socket.socket) -> bytes:
    """One whole response (headers and a Content-Length body) read from ``s``."""
    buf = b""
    while b"\r\n\r\n" not in buf:
        buf += s.recv(1024)
    head, _, body = buf.partition(b"\r\n\r\n")
    length = int(
        next(h for h in head.split(b"\r\n") if h.lower().startswith(b"content-length")).split(b":")[
            1
        ]
    )
    while len(body) < length:
        body += s.recv(1024)
    return head


def _closed_within(s: socket.socket, seconds: float) -> bool:
    s.settimeout(seconds)
    try:
        return s.recv(1024) == b""
    except TimeoutError:
        return False
    except OSError:
        return True


def test_requests_that_trickle_in_are_closed_and_others_served(server):
    port = server
    silent = socket.create_connection(("127.0.0.1", port))
    half_line = socket.create_connection(("127.0.0.1", port))
    half_line.sendall(b"GET /v1/health HTTP/1.1\r\nHost: loc")
    no_body = socket.create_connection(("127.0.0.1", port))
    no_body.sendall(
        b"POST /v1/sessions HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
        b"Content-Length: 100\r\n\r\n{"
    )
    t0 = time.monotonic()
    # a slow but timely client: its headers in two parts, well within the deadline
    timely = socket.create_connection(("127.0.0.1", port))
    timely.sendall(b"GET /v1/health HTTP/1.1\r\n")
    time.sleep(0.2)
    timely.sendall(b"Host: localhost\r\nConnection: close\r\n\r\n")
    assert _response(timely).startswith(b"HTTP/1.1 200")
    for s in (silent, half_line, no_body):
        assert _closed_within(s, 3.0)
    assert time.monotonic() - t0 < 3.0
    assert httpx.get(f"http://127.0.0.1:{port}/v1/health", timeout=2).status_code == 200
    for s in (silent, half_line, no_body, timely):
        s.close()


def test_a_kept_alive_connection_gets_a_new_deadline_per_request(server):
    port = server
    with socket.create_connection(("127.0.0.1", port)) as s:
        for _ in range(3):  # each whole request answered, the connection kept
            s.sendall(b"GET /v1/health HTTP/1.1\r\nHost: localhost\r\n\r\n")
            assert _response(s).startswith(b"HTTP/1.1 200")
            time.sleep(0.3)
        s.sendall(b"GET /v1/health HTTP/1.1\r\nHo")  # then one that stalls
        assert _closed_within(s, 3.0)


def test_the_fd_limit_is_raised_and_connections_bounded_below_it():
    before = resource.getrlimit(resource.RLIMIT_NOFILE)
    try:
        resource.setrlimit(resource.RLIMIT_NOFILE, (256, before[1]))
        limit = connection_limit()
        soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
        assert soft == min(hard, slow_clients.WANTED_FDS) > 256
        assert limit == soft - RESERVED_FDS
    finally:
        resource.setrlimit(resource.RLIMIT_NOFILE, before)
