"""The HTTP routes, one router per resource: sessions, populations, the operator's actions on a
session, studies, and the health probe.

Each module declares an :class:`fastapi.APIRouter` of plain functions that receive the session
service by dependency injection (:data:`~apomdp.http.routes.deps.Service`);
:func:`~apomdp.http.app.create_app` includes them, behind the token's scheme but for the health
probe, in the order that fixes the schema's (``/openapi.json``).
"""

from __future__ import annotations

__all__ = ["health", "operator", "populations", "sessions", "studies"]
