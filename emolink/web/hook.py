"""The hub's HTTP hook: a plain GET (no websocket upgrade) gets the static web app."""

from __future__ import annotations

from collections.abc import Sequence

from websockets.datastructures import Headers
from websockets.http11 import Request, Response

from .static import respond


def is_upgrade(request: Request) -> bool:
    """Whether ``request`` asks for a websocket (``Upgrade: websocket``)."""
    return any(v.strip().lower() == "websocket"
               for value in request.headers.get_all("Upgrade") for v in value.split(","))


def serve_static(request: Request, model: bytes | None = None, *,
                 embed_origins: Sequence[str] | None = None) -> Response | None:
    """The static response for a non-upgrade request; None for a websocket handshake.
    ``embed_origins``: who may frame /embed/map and /embed/grid (``--embed-origins``)."""
    if is_upgrade(request):
        return None
    r = respond(request.path, request.headers.get("If-None-Match"), model,
                tuple(embed_origins or ()))
    headers = Headers(list(r.headers))
    headers["Connection"] = "close"
    return Response(r.status, r.reason, headers, r.body)
