"""Serving the app: the exposure check, the listening socket, uvicorn until a signal.

``apomdp serve`` refuses a non-loopback address without a token (:func:`check_exposure`), binds
before it restores sessions (:func:`bind`, so a taken port fails at once) and runs uvicorn on
that socket (:func:`serve`), returning normally on SIGINT/SIGTERM so that the caller can close
the service (:func:`close_within`, bounded) and end the process (:func:`end_process`): within
about :data:`GRACE_SECONDS` + :data:`CLOSE_SECONDS` of the signal, whatever runs.
"""

from __future__ import annotations

import contextlib
import ipaddress
import logging
import os
import signal
import socket
import sys
import threading
from typing import NoReturn

from fastapi import FastAPI

from apomdp.errors import ValidationError
from apomdp.service.sessions import SessionService


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (``localhost``, ``127.0.0.0/8``, ``::1``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_exposure(host: str, token: str | None) -> None:
    """Refuse to serve on a non-loopback address without a token.

    Raises
    ------
    ValidationError
        Naming ``host``.
    """
    if not token and not is_loopback(host):
        raise ValidationError(
            "host",
            f"refusing to serve on {host} (not a loopback address) without a token; "
            "pass --token or --token-file, or set APOMDP_TOKEN",
        )


def bind(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port`` (``port`` 0 picks a free one).

    Raises
    ------
    ValidationError
        If the address cannot be bound.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # proto=IPPROTO_TCP matters: asyncio only sets TCP_NODELAY on accepted sockets whose proto
    # says TCP, and without it Nagle's algorithm adds ~40 ms to every reply.
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(2048)  # a burst of connections queues rather than being refused
    except OSError as e:
        sock.close()
        raise ValidationError(
            "port", f"cannot listen on {host}:{port}: {e.strerror or e}"
        ) from None
    return sock


#: Seconds requests in flight get to finish once a stop is asked for (SIGTERM, Ctrl-C).
GRACE_SECONDS = 2
#: Seconds the service then gets to wind down (re-plans, the store) before the process ends.
CLOSE_SECONDS = 2.0


def close_within(service: SessionService, seconds: float = CLOSE_SECONDS) -> bool:
    """Close ``service`` (:meth:`SessionService.close`), waiting at most ``seconds``: a solve
    still running is abandoned, not waited for. Whether it closed in time.

    Nothing acknowledged is lost by not waiting: every step is committed before its reply, and
    a re-plan not installed is solved again after a restart.
    """
    done = threading.Event()

    def close() -> None:
        service.close(timeout=seconds / 2)
        done.set()

    threading.Thread(target=close, name="apomdp-close", daemon=True).start()
    return done.wait(seconds)


def end_process(code: int) -> NoReturn:
    """End this process now with ``code`` (streams and logs flushed), even if a thread is
    still inside a solve that cannot be interrupted: the way ``serve`` stops within seconds of
    SIGTERM whatever it is doing."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)


def serve(app: FastAPI, sock: socket.socket, log_level: str = "warning") -> None:
    """Run ``app`` with uvicorn on a bound socket until SIGINT/SIGTERM, then return.

    Slow and idle clients are bounded (:mod:`apomdp.http.slow_clients`): a request has 10 s for
    its headers and 30 s for its body, an idle kept-alive connection 5 s, and the connections
    at once stay below the file-descriptor limit (raised to what the system allows).

    uvicorn re-raises the signal that stopped it once it has shut down; a no-op handler is
    installed meanwhile so that this returns normally and the caller can close the service
    (drain background re-plans, checkpoint the store) and exit with status 0.
    """
    import uvicorn

    from apomdp.http.slow_clients import DeadlineProtocol, connection_limit

    config = uvicorn.Config(
        app,
        log_level=log_level,
        access_log=False,
        lifespan="off",
        timeout_graceful_shutdown=GRACE_SECONDS,
        http=DeadlineProtocol,  # a request that trickles in is closed (slow_clients)
        timeout_keep_alive=5,
        limit_concurrency=connection_limit(),
    )
    server = uvicorn.Server(config)
    if threading.current_thread() is not threading.main_thread():
        server.run(sockets=[sock])
        return
    saved = {sig: signal.signal(sig, _ignore) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.run(sockets=[sock])
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def _ignore(signum: int, frame: object) -> None:
    """A signal handler that does nothing (see :func:`serve`)."""
