"""The API docs pages, ``/docs`` (Swagger UI) and ``/redoc`` (ReDoc), served offline.

FastAPI's own pages load their scripts, styles and favicon from a CDN, so they stay blank on a
robot without internet. Here the same pages (FastAPI's :func:`~fastapi.openapi.docs.
get_swagger_ui_html` and :func:`~fastapi.openapi.docs.get_redoc_html`) load them from this
server: the files ship in the ``fastapi-offline`` package (a dependency of the ``server`` extra)
and are served under ``/static/docs/``, one route per file. Swagger UI's online validator (an
outside request) is switched off and ReDoc's Google fonts left out.

The pages, their files and ``/openapi.json`` hold no session data and a browser cannot send a
bearer token to open them: they are :data:`PUBLIC_PATHS`, served without the token.

:class:`DocumentedApp` is FastAPI whose schema lists, for each operation, only the error
statuses it declares (FastAPI adds a 422 of its own to every operation with a parameter).
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse

from apomdp.errors import MissingExtraError
from apomdp.http.assets import Asset, install_assets

#: Where the files are served.
ASSET_PREFIX = "/static/docs"
OPENAPI_PATH = "/openapi.json"
SWAGGER_PATH = "/docs"
REDOC_PATH = "/redoc"


SWAGGER_JS = Asset(ASSET_PREFIX, "swagger-ui-bundle.js", "text/javascript; charset=utf-8")
SWAGGER_CSS = Asset(ASSET_PREFIX, "swagger-ui.css", "text/css; charset=utf-8")
REDOC_JS = Asset(ASSET_PREFIX, "redoc.standalone.js", "text/javascript; charset=utf-8")
FAVICON = Asset(ASSET_PREFIX, "favicon.png", "image/png")
ASSETS = (SWAGGER_JS, SWAGGER_CSS, REDOC_JS, FAVICON)

#: The paths served without the bearer token: the docs pages, their files and the schema.
PUBLIC_PATHS = frozenset({OPENAPI_PATH, SWAGGER_PATH, REDOC_PATH, *(a.url for a in ASSETS)})


def asset_dir() -> Path:
    """The folder of the installed ``fastapi-offline`` package's Swagger UI and ReDoc files.

    Raises
    ------
    MissingExtraError
        If ``fastapi-offline`` is not installed.
    """
    try:
        files = resources.files("fastapi_offline")
    except ModuleNotFoundError:
        raise MissingExtraError("fastapi_offline", "server", "the API docs pages") from None
    return Path(str(files / "static"))


def install_docs(app: FastAPI) -> None:
    """Add ``/docs``, ``/redoc`` and their files to ``app`` (created with ``docs_url=None``
    and ``redoc_url=None``); none of them appears in the schema."""
    folder = asset_dir()
    title = app.title
    install_assets(app, ASSETS, lambda asset: (folder / asset.name).read_bytes())

    @app.get(SWAGGER_PATH, include_in_schema=False)
    def swagger(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return get_swagger_ui_html(
            openapi_url=root + OPENAPI_PATH,
            title=f"{title} - Swagger UI",
            swagger_js_url=root + SWAGGER_JS.url,
            swagger_css_url=root + SWAGGER_CSS.url,
            swagger_favicon_url=root + FAVICON.url,
            swagger_ui_parameters={"validatorUrl": None},
        )

    @app.get(REDOC_PATH, include_in_schema=False)
    def redoc(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return get_redoc_html(
            openapi_url=root + OPENAPI_PATH,
            title=f"{title} - ReDoc",
            redoc_js_url=root + REDOC_JS.url,
            redoc_favicon_url=root + FAVICON.url,
            with_google_fonts=False,
        )


#: FastAPI's own validation-error schemas (its 422 body, unlike this service's one line).
_FASTAPI_422 = ("HTTPValidationError", "ValidationError")


def drop_default_validation_errors(schema: dict[str, Any]) -> dict[str, Any]:
    """``schema`` (changed in place) without the 422 responses FastAPI adds by itself.

    The operations that can answer 422 declare it with this service's error body; the others
    cannot (their only parameter is the path's session id, any string), so FastAPI's
    ``HTTPValidationError`` is neither answered nor documented.
    """
    ref = f"#/components/schemas/{_FASTAPI_422[0]}"
    for operations in schema.get("paths", {}).values():
        for operation in operations.values():
            responses = operation.get("responses", {})
            body = responses.get("422", {}).get("content", {}).get("application/json", {})
            if body.get("schema", {}).get("$ref") == ref:
                del responses["422"]
    schemas = schema.get("components", {}).get("schemas", {})
    if ref not in json.dumps(schema.get("paths", {})):
        for name in _FASTAPI_422:
            schemas.pop(name, None)
    return schema


class DocumentedApp(FastAPI):
    """FastAPI whose OpenAPI schema documents only the error statuses declared per operation."""

    def openapi(self) -> dict[str, Any]:
        """The schema, without FastAPI's own 422 responses (cached like FastAPI's)."""
        return drop_default_validation_errors(super().openapi())
