"""Static files the service ships: the API docs' and the dashboard's scripts, styles, icons.

One :class:`Asset` per file, served at its URL by :func:`install_assets` (read once, when the
app is built; none appears in the OpenAPI schema).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from fastapi import FastAPI
from fastapi.responses import Response


@dataclass(frozen=True)
class Asset:
    """One static file.

    Attributes
    ----------
    prefix
        The folder of URLs it is served under (``/static/docs``).
    name
        Its file name, also the last part of its URL.
    media_type
        Its ``Content-Type``.
    """

    prefix: str
    name: str
    media_type: str

    @property
    def url(self) -> str:
        """Its path on this server."""
        return f"{self.prefix}/{self.name}"


def install_assets(
    app: FastAPI,
    assets: Iterable[Asset],
    read: Callable[[Asset], bytes],
    headers: Mapping[str, str] | None = None,
) -> None:
    """Serve each of ``assets`` at its URL with the content ``read`` gives (read now, once)."""

    def add(asset: Asset) -> None:
        content = read(asset)

        @app.get(asset.url, include_in_schema=False)
        def serve_asset() -> Response:
            return Response(content, media_type=asset.media_type, headers=dict(headers or {}))

    for asset in assets:
        add(asset)
