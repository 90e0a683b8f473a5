"""The dashboard's pages and files, and the history endpoint it polls (in-process; the
browser itself is driven in test_ui.py)."""

from __future__ import annotations

import re
from urllib.parse import urljoin, urlsplit

import pytest
from fastapi.testclient import TestClient

from apomdp.http.app import create_app
from apomdp.http.dashboard import ASSETS, PUBLIC_PATHS, read_file
from apomdp.http.guard import RequestGuard

TOKEN = "ui-t0ken"
BASE = "http://localhost"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
UNAUTHORIZED = {"detail": "authorization: missing or invalid bearer token"}
_REFS = re.compile(r"""\b(?:src|href)\s*=\s*["']([^"']*)["']""")


@pytest.fixture
def http(service):
    return TestClient(create_app(service), base_url=BASE)


@pytest.fixture
def guarded(service):
    return TestClient(create_app(service, token=TOKEN), base_url=BASE)


def new_session(http, headers=None, **body):
    r = http.post(
        "/v1/sessions", json={"scenario": "real", "replan": "sync", **body}, headers=headers
    )
    assert r.status_code == 201, r.text
    return r.json()["id"]


# ------------------------------------------------------------------ the pages
@pytest.mark.parametrize("page", ["/ui", "/ui/sessions/0f3c9a"])
def test_the_pages_load_only_files_of_this_server(http, page):
    r = http.get(page)
    assert r.status_code == 200 and r.headers["content-type"] == "text/html; charset=utf-8"
    assert "http://" not in r.text and "https://" not in r.text
    refs = _REFS.findall(r.text)
    assert set(refs) == {"data:,", "/ui", "/static/ui/dashboard.css", "/static/ui/dashboard.js"}
    for ref in refs:
        if ref.startswith("data:"):
            continue
        target = urlsplit(urljoin(f"{BASE}{page}", ref))
        assert (target.scheme, target.netloc) == ("http", "localhost"), ref
        assert http.get(target.path).status_code == 200, ref


def test_the_files_are_the_shipped_ones_and_hold_no_outside_address(http):
    for asset in ASSETS:
        r = http.get(asset.url)
        assert r.status_code == 200 and r.headers["content-type"] == asset.media_type
        assert r.content == read_file(asset.name)
        # only the SVG namespace, which is a name and never fetched
        outside = set(re.findall(rb"https?://[^\s\"')]+", r.content))
        assert outside <= {b"http://www.w3.org/2000/svg"}, outside
    assert len(read_file("dashboard.js")) > 10_000 and len(read_file("dashboard.css")) > 2_000


def test_the_pages_forbid_inline_scripts_and_other_origins(http):
    for path in ("/ui", "/ui/sessions/x", *(a.url for a in ASSETS)):
        h = http.get(path).headers
        csp = h["content-security-policy"]
        assert "default-src 'none'" in csp and "script-src 'self'" in csp, path
        assert "connect-src 'self'" in csp and "frame-ancestors 'none'" in csp, path
        assert h["x-content-type-options"] == "nosniff", path
    for page in ("index.html", "session.html"):
        html = read_file(page).decode()
        assert "<script>" not in html and "style=" not in html
        assert re.search(r"\son[a-z]+\s*=", html) is None  # no inline event handler


def test_the_page_shell_is_the_same_for_any_session_and_holds_no_data(guarded, service):
    sid = new_session(guarded, AUTH)
    service.step(sid, [1, 2, 2])
    known = guarded.get(f"/ui/sessions/{sid}")
    unknown = guarded.get("/ui/sessions/nope")
    assert known.status_code == unknown.status_code == 200
    assert known.text == unknown.text and sid not in known.text
    assert (
        guarded.get("/ui").text
        == TestClient(create_app(service), base_url="http://localhost").get("/ui").text
    )


def test_the_root_path_prefixes_every_address(service):
    http = TestClient(create_app(service), base_url=BASE, root_path="/robot")
    html = http.get("/robot/ui/sessions/x").text
    assert 'data-root="/robot"' in html
    assert set(_REFS.findall(html)) == {
        "data:,", "/robot/ui", "/robot/static/ui/dashboard.css", "/robot/static/ui/dashboard.js"
    }  # fmt: skip


def test_with_a_token_only_the_shell_is_public(guarded):
    for path in PUBLIC_PATHS:
        assert guarded.get(path).status_code == 200, path
    assert guarded.get("/ui/sessions/abc").status_code == 200
    for path in (
        "/v1/sessions/abc/history",
        "/ui/sessions/",  # no session id
        "/ui/sessions/abc/history",  # more than one segment after the prefix
        "/ui/sessionsx",
        "/static/ui/other.js",
        "/ui/x",
    ):
        r = guarded.get(path)
        assert r.status_code == 401 and r.json() == UNAUTHORIZED, path


def test_public_prefixes_allow_exactly_one_more_segment():
    guard = RequestGuard(
        app=None,  # type: ignore[arg-type]
        token="t",
        max_body=10,
        public=frozenset({"/ui"}),
        public_prefixes=("/ui/sessions/",),
    )

    def public(path, root=""):
        return guard._is_public({"path": path, "root_path": root})

    assert public("/ui") and public("/ui/sessions/a") and public("/r/ui/sessions/a", "/r")
    assert not public("/ui/sessions/") and not public("/ui/sessions/a/b")
    assert not public("/ui/sessions") and not public("/v1/sessions/a")


# ---------------------------------------------------------------- the history
def test_history_reports_the_steps_after_since(http):
    sid = new_session(http, seed=5)
    replies = [
        http.post(f"/v1/sessions/{sid}/step", json={"observation": o}).json()
        for o in ([1, 2, 2], [2, 2, 2], [3, 1, 1])
    ]
    r = http.get(f"/v1/sessions/{sid}/history", params={"since": 1})
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    body = r.json()
    info = http.get(f"/v1/sessions/{sid}").json()
    assert {k: body[k] for k in ("id", "scenario", "reward", "steps", "first")} == {
        "id": sid, "scenario": "real", "reward": "isvr", "steps": 3, "first": 1
    }  # fmt: skip
    assert body["actions"] == info["actions"]
    assert body["policy_version"] == info["policy_version"]
    assert body["mean_entropy"] == info["mean_entropy"]
    assert body["top3_share"] == info["top3_share"]
    assert body["variables"] == [
        {"name": "satisfaction", "levels": 3, "labels": None},
        {"name": "volume", "levels": 3, "labels": None},
        {"name": "distance", "levels": 3, "labels": None},
    ]
    records = body["records"]
    assert [r["step"] for r in records] == [2, 3]
    assert [r["observation"] for r in records] == [[2, 2, 2], [3, 1, 1]]
    assert [r["value"] for r in records] == [20.0, 30.0]  # real: V = 10 * satisfaction
    for rec, reply in zip(records, replies[1:], strict=True):
        for key in ("step", "action", "action_name", "reward", "mean_entropy", "policy_version"):
            assert rec[key] == reply[key], key
        assert rec["at"] > 1.7e9
    assert set(records[0]) == set(body["records"][0]) == {
        "step", "at", "observation", "action", "action_name", "reward", "mean_entropy",
        "policy_version", "value", "override",
    }  # fmt: skip
    assert not any(r["override"] for r in records)
    every = http.get(f"/v1/sessions/{sid}/history").json()["records"]
    assert [r["step"] for r in every] == [1, 2, 3] and every[1:] == records
    assert http.get(f"/v1/sessions/{sid}/history?since=3").json()["records"] == []
    assert http.get(f"/v1/sessions/{sid}/history?since=0&limit=1").json()["records"] == every[:1]
    only = http.get(f"/v1/sessions/{sid}/history?limit=0").json()
    assert only["records"] == [] and only["steps"] == 3


@pytest.mark.parametrize(
    ("query", "detail"),
    [
        ("since=-1", "since: must be >= 0, got -1"),
        ("since=ten", "since: must be an integer, got ten"),
        ("since=1.5", "since: must be an integer, got 1.5"),
        ("limit=100000", "limit: must be <= 50000, got 100000"),
        ("limit=-3", "limit: must be >= 0, got -3"),
    ],
)
def test_bad_history_queries_are_one_line_422(http, query, detail):
    sid = new_session(http)
    r = http.get(f"/v1/sessions/{sid}/history?{query}")
    assert r.status_code == 422 and r.json() == {"detail": detail}


def test_the_documented_history_errors_are_real_answers(http, guarded):
    spec = http.get("/openapi.json").json()
    op = spec["paths"]["/v1/sessions/{session_id}/history"]["get"]
    assert op["operationId"] == "getHistory" and op["tags"] == ["sessions"]
    assert op["responses"]["200"]["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/HistoryResponse"
    }
    examples = {
        status: {
            e["value"]["detail"] for e in r["content"]["application/json"]["examples"].values()
        }
        for status, r in op["responses"].items()
        if int(status) >= 400
    }
    sid = new_session(http)
    answers = {
        http.get(f"/v1/sessions/{sid}/history?{q}").json()["detail"]
        for q in ("since=-1", "limit=100000", "since=ten")
    }
    assert answers == examples["422"]
    assert http.get("/v1/sessions/0f3c9a/history").json() == {"detail": next(iter(examples["404"]))}
    assert guarded.get(f"/v1/sessions/{sid}/history").json()["detail"] in examples["401"]
    link = spec["paths"]["/v1/sessions"]["post"]["responses"]["201"]["links"]["history"]
    assert link == {"operationId": "getHistory", "parameters": {"session_id": "$response.body#/id"}}


def test_history_needs_the_token(guarded):
    sid = new_session(guarded, AUTH)
    guarded.post(f"/v1/sessions/{sid}/step", json={"observation": [1, 1, 1]}, headers=AUTH)
    for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": TOKEN}):
        r = guarded.get(f"/v1/sessions/{sid}/history", headers=headers)
        assert r.status_code == 401 and r.json() == UNAUTHORIZED
    # a browser's request (with an Origin) is a GET: no body, so nothing else is asked of it
    r = guarded.get(f"/v1/sessions/{sid}/history", headers={**AUTH, "Origin": "http://localhost"})
    assert r.status_code == 200 and r.json()["steps"] == 1


def test_history_of_an_unknown_session_is_404(http):
    r = http.get("/v1/sessions/nope/history")
    assert r.status_code == 404 and r.json() == {"detail": "session: no session 'nope'"}
