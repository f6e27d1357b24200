"""Links to the web client that a teacher can share: the map for a sender, the grid to watch."""

from __future__ import annotations

from urllib.parse import urlencode

DEFAULT_HUB_URL = "http://127.0.0.1:8765"


def base_url(hub_url: str) -> str:
    """``hub_url`` as an http(s) base without a trailing slash (ws:// becomes http://)."""
    url = hub_url.rstrip("/")
    for ws, http in (("ws://", "http://"), ("wss://", "https://")):
        if url.startswith(ws):
            url = http + url[len(ws):]
    if not url.startswith(("http://", "https://")):
        raise ValueError(f"hub URL must start with http://, https://, ws:// or wss://: {hub_url}")
    return url


def map_url(hub_url: str, room: str, name: str, token: str | None = None) -> str:
    """The emotion map, joining ``room`` as ``name`` at once."""
    query = {"room": room, "name": name} | ({"token": token} if token else {})
    return f"{base_url(hub_url)}/?{urlencode(query)}"


def grid_url(hub_url: str, room: str, token: str | None = None) -> str:
    """The class grid of ``room``."""
    query = {"room": room} | ({"token": token} if token else {})
    return f"{base_url(hub_url)}/view?{urlencode(query)}"


def join_url(hub_url: str, room: str, name: str, role: str, token: str) -> str:
    """The link for a token's role: a sender gets the map, a viewer or host the grid."""
    if role == "sender":
        return map_url(hub_url, room, name, token)
    return grid_url(hub_url, room, token)
