"""DNS rebinding: a service without a token answers only its own names (issue 33, item 1)."""

from __future__ import annotations

import httpx
import pytest
from fastapi.testclient import TestClient

from apomdp.errors import ValidationError
from apomdp.http.app import create_app
from apomdp.http.hosts import (
    LOOPBACK_NAMES,
    allowed_hosts,
    check_allowed_host,
    host_name,
    is_allowed,
)

TOKEN = "s3cret-token"
EVIL = {"Host": "evil.test:8000", "Origin": "http://evil.test:8000"}


@pytest.mark.parametrize(
    ("header", "name"),
    [
        (b"localhost", "localhost"),
        (b"LocalHost:8000", "localhost"),
        (b"localhost.:80", "localhost"),
        (b"127.0.0.1:65535", "127.0.0.1"),
        (b"[::1]", "::1"),
        (b"[::1]:8000", "::1"),
        (b"robot-7.lab.example", "robot-7.lab.example"),
        (b"evil.test:8000", "evil.test"),
        (b"", None),
        (b"localhost:80:80", None),
        (b"localhost:http", None),
        (b"[::1", None),
        (b"[evil.test]:80", None),
        (b"::1", None),  # an IPv6 host must be bracketed
        (b"ev il.test", None),
        (b"-evil.test", None),
        (b"\xc3\xa9vil.test", None),
        (b"localhost@evil.test", None),
    ],
)
def test_host_headers_are_parsed_strictly(header, name):
    assert host_name(header) == name


def test_only_own_names_and_loopback_addresses_are_answered():
    hosts = allowed_hosts(None)
    assert hosts == LOOPBACK_NAMES == {"localhost", "127.0.0.1", "::1"}
    for name in ("localhost", "127.0.0.1", "127.8.9.10", "::1"):
        assert is_allowed(name, hosts), name
    for name in ("evil.test", "localhost.evil.test", "10.0.0.5", "192.168.1.2", None):
        assert not is_allowed(name, hosts), name
    assert allowed_hosts(TOKEN) is None  # a token: a page cannot know it, any Host goes
    assert allowed_hosts(TOKEN, ["Robot.Lab."]) == LOOPBACK_NAMES | {"robot.lab"}
    assert check_allowed_host("[FE80::1]") == "fe80::1"
    for bad in ("", "evil test", "http://evil.test", "evil.test:80", "a" * 300):
        with pytest.raises(ValidationError, match="--allowed-host: must be a host name or an IP"):
            check_allowed_host(bad)


def _client(service, base: str = "http://localhost", **kw) -> TestClient:
    return TestClient(create_app(service, **kw), base_url=base)


def test_a_rebound_name_gets_400_and_changes_nothing(service):
    evil = _client(service, "http://evil.test:8000")
    for method, path, body in [
        ("GET", "/v1/sessions", None),
        ("POST", "/v1/sessions", {"scenario": "reduced"}),
        ("GET", "/health", None),
        ("GET", "/ui", None),
        ("GET", "/openapi.json", None),
    ]:
        r = evil.request(method, path, json=body, headers={"Origin": "http://evil.test:8000"})
        assert r.status_code == 400, (method, path)
        assert r.json() == {
            "detail": "host: 'evil.test:8000' is not a name of this server (it answers "
            "127.0.0.1, [::1], localhost; more with --allowed-host)"
        }
    assert service.list() == []
    local = _client(service)
    sid = local.post("/v1/sessions", json={"scenario": "reduced"}).json()["id"]
    for path in (f"/v1/sessions/{sid}/step", f"/v1/sessions/{sid}"):  # the fast path too
        r = evil.post(path, json={"observation": [1, 1]})
        assert r.status_code == 400
    r = evil.delete(f"/v1/sessions/{sid}")
    assert r.status_code == 400 and service.get(sid).steps == 0
    for base in ("http://127.0.0.1:8000", "http://[::1]:8000", "http://127.0.0.2"):
        assert _client(service, base).get(f"/v1/sessions/{sid}").status_code == 200, base


def test_allowed_hosts_extend_the_names_and_a_token_lifts_the_check(service):
    lab = _client(service, "http://robot.lab:8000", allowed_hosts=["robot.lab"])
    assert lab.get("/v1/sessions").status_code == 200
    assert (
        _client(service, "http://other.lab", allowed_hosts=["robot.lab"])
        .get("/v1/sessions")
        .status_code
        == 400
    )
    auth = {"Authorization": f"Bearer {TOKEN}"}
    tokened = _client(service, "http://10.0.0.5:8000", token=TOKEN)
    assert tokened.get("/v1/sessions", headers=auth).status_code == 200
    named = _client(service, "http://10.0.0.5:8000", token=TOKEN, allowed_hosts=["robot.lab"])
    r = named.get("/v1/sessions", headers=auth)
    assert r.status_code == 400 and "more with --allowed-host" in r.json()["detail"]


def test_a_real_server_refuses_a_rebound_request(tmp_path, launch):
    server = launch(tmp_path / "s.db")
    port = server.url.rsplit(":", 1)[1]
    with httpx.Client(base_url=server.url, timeout=10) as http:
        r = http.post("/v1/sessions", json={"scenario": "reduced"}, headers=EVIL)
        assert r.status_code == 400 and r.json()["detail"].startswith("host: 'evil.test:8000'")
        assert http.get("/v1/sessions", headers=EVIL).status_code == 400
        assert http.get("/v1/sessions").json()["sessions"] == []  # Host: 127.0.0.1:<port>
        assert (
            http.get("/v1/sessions", headers={"Host": f"localhost:{port}"}).json()["sessions"] == []
        )
    allowed = launch(tmp_path / "t.db", extra=("--allowed-host", "robot.lab"))
    with httpx.Client(base_url=allowed.url, timeout=10) as http:
        assert http.get("/v1/sessions", headers={"Host": "robot.lab"}).json()["sessions"] == []
        assert http.get("/v1/sessions", headers=EVIL).status_code == 400
