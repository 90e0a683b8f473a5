"""The fleet of ``docs/deployment.md``: two real replicas on a real PostgreSQL server behind a
real nginx running ``docs/fleet/nginx.conf`` (issue 30). Robots know one URL, nginx's; one
replica is killed with SIGKILL mid-load: nothing lost, nothing learned twice, and its sessions
are served again within 5 s."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import httpx
import pytest

from tests.robots import Robots

psycopg = pytest.importorskip("psycopg")

ROOT = Path(__file__).resolve().parents[2]
CONF = ROOT / "docs" / "fleet" / "nginx.conf"


def _nginx() -> str:
    found = shutil.which("nginx") or ("/usr/sbin/nginx" if os.path.exists("/usr/sbin/nginx")
                                      else None)  # fmt: skip
    if found is None:
        if os.environ.get("APOMDP_REQUIRE_NGINX") == "1":
            pytest.fail("nginx is not installed")
        pytest.skip("nginx is not installed")
    return found


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_nginx(tmp: Path, upstreams: list[str], port: int) -> subprocess.Popen[bytes]:
    """nginx in the foreground on ``port``, with the documented configuration pointed at the
    replicas ``upstreams`` (``host:port``)."""
    text = CONF.read_text()
    for example, real in zip(("10.0.0.11:8000", "10.0.0.12:8000"), upstreams, strict=True):
        assert example in text
        text = text.replace(example, real)
    assert "listen 8080;" in text
    text = text.replace("listen 8080;", f"listen 127.0.0.1:{port};")
    (tmp / "apomdp.conf").write_text(text)
    for d in ("body", "proxy", "fastcgi", "uwsgi", "scgi"):
        (tmp / d).mkdir(exist_ok=True)
    (tmp / "nginx.conf").write_text(f"""
daemon off;
worker_processes 1;
pid {tmp}/nginx.pid;
error_log {tmp}/error.log warn;
{"user root;" if os.geteuid() == 0 else ""}
events {{ worker_connections 1024; }}
http {{
    access_log off;
    client_body_temp_path {tmp}/body;
    proxy_temp_path {tmp}/proxy;
    fastcgi_temp_path {tmp}/fastcgi;
    uwsgi_temp_path {tmp}/uwsgi;
    scgi_temp_path {tmp}/scgi;
    include {tmp}/apomdp.conf;
}}
""")
    proc = subprocess.Popen([_nginx(), "-c", str(tmp / "nginx.conf"), "-p", str(tmp)])
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/v1/health", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError("nginx did not start: " + (tmp / "error.log").read_text())


def test_the_deployment_page_shows_the_tested_configuration():
    page = (ROOT / "docs" / "deployment.md").read_text()
    assert CONF.read_text().strip() in page


def test_robots_behind_nginx_lose_nothing_when_a_replica_dies(pg_url, launch, tmp_path):
    _nginx()
    a = launch(pg_url, extra=("--lease-seconds", "1"))
    b = launch(pg_url, extra=("--lease-seconds", "1"))
    port = _port()
    proxy = start_nginx(tmp_path, [a.url.split("//")[1], b.url.split("//")[1]], port)
    robots = Robots(lambda i: f"http://127.0.0.1:{port}")  # nginx's URL only
    try:
        robots.start()
        # each session moves to the replica nginx hashes its id to (the create went to
        # either); the six ids may all hash to one replica: kill one that serves sessions
        deadline = time.monotonic() + 20.0
        owners: list[str] = []
        while len(owners) < 6 and time.monotonic() < deadline:
            time.sleep(0.5)
            with psycopg.connect(pg_url) as conn:
                owners = [r[0] for r in conn.execute("SELECT owner FROM session_leases")]
        assert len(owners) == 6
        serving = [s for s in (a, b) if any(f" pid {s.proc.pid} " in o for o in owners)]
        assert serving  # the leases are held by the replicas behind nginx
        serving[0].stop(signal.SIGKILL)
        time.sleep(4.0)
        robots.stop()
    finally:
        proxy.send_signal(signal.SIGQUIT)
        proxy.wait(10)
    robots.check_stored(pg_url)
