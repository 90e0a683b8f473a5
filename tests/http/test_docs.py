"""The docs pages (/docs, /redoc) work offline: every file they load comes from this server."""

import re
from urllib.parse import urljoin, urlsplit

import pytest
from fastapi.testclient import TestClient

from apomdp.http.app import PUBLIC_PATHS, create_app
from apomdp.http.docs import ASSETS, asset_dir
from apomdp.service.sessions import SessionService
from apomdp.service.store import Store

TOKEN = "d0cs-token"
BASE = "http://localhost"

# src="..", href="..", spec-url="..", url(..) and the Swagger UI's `url: '...'` option
_REFS = re.compile(
    r"""(?:\b(?:src|href|spec-url)\s*=\s*["']([^"']*)["'])"""
    r"""|(?:url\(\s*["']?([^"')]*)["']?\s*\))"""
    r"""|(?:\burl\s*:\s*["']([^"']*)["'])"""
)


def references(html: str) -> list[str]:
    """Every URL a page names."""
    return [next(g for g in m.groups() if g is not None) for m in _REFS.finditer(html)]


@pytest.fixture(params=[None, TOKEN], ids=["open", "token"])
def http(request, tmp_path):
    svc = SessionService(Store(tmp_path / "s.db"))
    yield TestClient(create_app(svc, token=request.param), base_url=BASE)
    svc.close(timeout=5)


MIN_SIZE = {"text/javascript": 100_000, "text/css": 10_000, "image/png": 100}


@pytest.mark.parametrize(
    ("page", "expected"),
    [
        (
            "/docs",
            {"/openapi.json", "/static/docs/swagger-ui-bundle.js", "/static/docs/swagger-ui.css",
             "/static/docs/favicon.png"},
        ),
        (
            "/redoc",
            {"/openapi.json", "/static/docs/redoc.standalone.js", "/static/docs/favicon.png"},
        ),
    ],
)  # fmt: skip
def test_the_docs_pages_load_nothing_from_another_host(http, page, expected):
    r = http.get(page)  # no token, even on a server that has one
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    html = r.text
    assert "http://" not in html and "https://" not in html, html
    refs = references(html)
    assert set(refs) == expected, refs
    for ref in refs:
        assert not ref.startswith("//"), ref
        target = urlsplit(urljoin(f"{BASE}{page}", ref))
        assert (target.scheme, target.netloc) == ("http", "localhost"), ref
        asset = http.get(target.path)
        assert asset.status_code == 200, ref
        if ref == "/openapi.json":
            assert asset.json()["info"]["title"] == "apomdp policy service"
            continue
        kind = asset.headers["content-type"].split(";")[0]
        assert kind in MIN_SIZE, (ref, kind)
        assert len(asset.content) >= MIN_SIZE[kind], (ref, len(asset.content))


def test_the_assets_are_the_installed_files(http):
    for asset in ASSETS:
        r = http.get(asset.url)
        assert r.status_code == 200
        assert r.content == (asset_dir() / asset.name).read_bytes(), asset.name
        assert r.headers["content-type"] == asset.media_type
    # nothing else of the package's folder (or beside it) is served
    assert http.get("/static/docs/../static/docs/favicon.png").status_code in (401, 404)
    assert http.get("/static/docs/LICENSE").status_code in (401, 404)


def test_the_swagger_page_uses_no_online_validator(http):
    html = http.get("/docs").text
    assert '"validatorUrl": null' in html


def test_only_the_docs_the_schema_health_and_the_dashboard_shell_skip_the_token(tmp_path):
    svc = SessionService(Store(tmp_path / "s.db"))
    http = TestClient(create_app(svc, token=TOKEN), base_url="http://localhost")
    assert set(PUBLIC_PATHS) == {
        "/v1/health", "/openapi.json", "/docs", "/redoc", "/static/docs/swagger-ui-bundle.js",
        "/static/docs/swagger-ui.css", "/static/docs/redoc.standalone.js",
        "/static/docs/favicon.png", "/ui", "/static/ui/dashboard.js", "/static/ui/dashboard.css",
        "/ui/studies",
    }  # fmt: skip
    for path in PUBLIC_PATHS:
        assert http.get(path).status_code == 200, path
    assert http.get("/ui/studies/ward").status_code == 200  # a study page: the same shell
    for path in ("/v1/sessions", "/v1/sessions/x", "/v1/sessions/x/model", "/docs/x", "/static/",
                 "/v1/studies", "/v1/studies/ward", "/v1/studies/ward/export",
                 "/v1/sessions/x/events"):  # fmt: skip
        r = http.get(path)
        assert r.status_code == 401 and r.json() == {
            "detail": "authorization: missing or invalid bearer token"
        }, path
    assert http.post("/v1/health").status_code == 405  # public paths are GET-only
    svc.close()


def test_the_schema_declares_the_token_only_when_there_is_one(tmp_path):
    svc = SessionService(Store(tmp_path / "s.db"))
    with_token = (
        TestClient(create_app(svc, token=TOKEN), base_url="http://localhost")
        .get("/openapi.json")
        .json()
    )
    without = TestClient(create_app(svc), base_url="http://localhost").get("/openapi.json").json()
    assert with_token["components"]["securitySchemes"] == {
        "bearer": {
            "type": "http",
            "scheme": "bearer",
            "description": "the server's token (apomdp serve --token)",
        }
    }
    for path, ops in with_token["paths"].items():
        for op in ops.values():
            expected = None if path == "/v1/health" else [{"bearer": []}]
            assert op.get("security") == expected, (path, op["operationId"])
    assert "securitySchemes" not in without["components"]
    assert all("security" not in op for ops in without["paths"].values() for op in ops.values())
    svc.close()
