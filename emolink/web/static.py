"""Request path -> static response for the browser client: pure, no I/O after import.

Every file of ``emolink/web/static`` whose name matches ``ASSET_NAME`` is read once into memory;
a request is answered by a dictionary lookup, never by opening a path built from the request, so
nothing outside that folder can be served (``..``, encoded slashes, absolute paths, NUL bytes all
miss the dictionary and get 404).

Routes::

    /            index.html  (join form, then the emotion map)
    /view        view.html   (the class grid)
    /embed/map   embed-map.html   (the map for another site's <iframe>)
    /embed/grid  embed-grid.html  (the grid, likewise)
    /app/NAME    a file of the web folder (JS, CSS): the module ``/app/emolink.js`` is here
    /model       the hub's weights file (every room on a hub runs the hub's model)

Caching: every response carries a strong ``ETag`` (SHA-256 of the body) and ``Cache-Control:
no-cache``, so browsers revalidate and get ``304 Not Modified`` for unchanged files; 404s are
``no-store``. Every response carries the Content-Security-Policy ``CSP``; the embed pages may be
framed by the origins the operator lists (``--embed-origins``: CSP ``frame-ancestors``), by
nobody when none are listed. Scripts and the weights file are also readable from other origins
(``Access-Control-Allow-Origin: *``): they are public, and another site's page imports the module
from the hub.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from importlib import resources
from urllib.parse import unquote, urlsplit

ASSET_PREFIX = "/app/"
ROUTES = {"/": "index.html", "/view": "view.html", "/embed/map": "embed-map.html",
          "/embed/grid": "embed-grid.html"}
EMBED_PAGES = frozenset({"embed-map.html", "embed-grid.html"})
MODEL_PATH = "/model"
ASSET_NAME = re.compile(r"[a-z0-9][a-z0-9_-]*\.(?:html|js|css|txt)\Z")
CONTENT_TYPES = {
    "html": "text/html; charset=utf-8",
    "js": "text/javascript; charset=utf-8",
    "css": "text/css; charset=utf-8",
    "txt": "text/plain; charset=utf-8",
}
MODEL_TYPE = "application/octet-stream"
MAX_TARGET_CHARS = 4096          # longer request targets are refused (a token is <= 1024 bytes)

# Scripts and styles only from this origin (no inline code), websockets back to it, images only
# as data: URLs, and the page may not be framed. The token travels in the page URL, so no
# Referer ever leaves the page.
CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
       "connect-src 'self'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'")
Headers = tuple[tuple[str, str], ...]
SECURITY_HEADERS: Headers = (
    ("Content-Security-Policy", CSP),
    ("X-Content-Type-Options", "nosniff"),
    ("Referrer-Policy", "no-referrer"),
    ("X-Frame-Options", "DENY"),
)
CROSS_ORIGIN: Headers = (("Access-Control-Allow-Origin", "*"),)
# What may stand in a frame-ancestors source list (the hub's options check the form of each
# origin at start; this keeps anything else out of the header).
CSP_SOURCE = re.compile(r"[A-Za-z0-9:/.*\[\]-]+\Z")


def embed_headers(origins: tuple[str, ...]) -> Headers:
    """The security headers of an embed page that ``origins`` may frame (none: nobody)."""
    for origin in origins:
        if not CSP_SOURCE.match(origin) or origin.startswith("'"):
            raise ValueError(f"not an origin for frame-ancestors: {origin!r}")
    if not origins:
        return SECURITY_HEADERS
    csp = CSP.replace("frame-ancestors 'none'", "frame-ancestors " + " ".join(origins))
    # X-Frame-Options has no allowlist; browsers that know frame-ancestors ignore it anyway.
    return (("Content-Security-Policy", csp),) + tuple(
        h for h in SECURITY_HEADERS if h[0] not in ("Content-Security-Policy", "X-Frame-Options"))


@dataclass(frozen=True)
class StaticResponse:
    """An HTTP response: status code, reason, headers in order, body bytes."""

    status: int
    reason: str
    headers: tuple[tuple[str, str], ...]
    body: bytes

    def header(self, name: str) -> str | None:
        """The first header called ``name`` (case-insensitive), or None."""
        for k, v in self.headers:
            if k.lower() == name.lower():
                return v
        return None


def load_site() -> dict[str, bytes]:
    """Every servable file of the web folder, by name."""
    folder = resources.files("emolink.web").joinpath("static")
    return {f.name: f.read_bytes() for f in folder.iterdir()
            if f.is_file() and ASSET_NAME.match(f.name)}


SITE = load_site()


def etag(body: bytes) -> str:
    return '"' + hashlib.sha256(body).hexdigest()[:32] + '"'


def _ok(body: bytes, content_type: str, if_none_match: str | None,
        security: Headers = SECURITY_HEADERS) -> StaticResponse:
    tag = etag(body)
    common = (("ETag", tag), ("Cache-Control", "no-cache")) + security
    if if_none_match is not None and tag in (t.strip() for t in if_none_match.split(",")):
        return StaticResponse(304, "Not Modified", common + (("Content-Length", "0"),), b"")
    return StaticResponse(200, "OK", (("Content-Type", content_type),
                                      ("Content-Length", str(len(body)))) + common, body)


def not_found() -> StaticResponse:
    body = b"not found\n"
    return StaticResponse(404, "Not Found", (
        ("Content-Type", "text/plain; charset=utf-8"), ("Content-Length", str(len(body))),
        ("Cache-Control", "no-store")) + SECURITY_HEADERS, body)


def file_for(target: str) -> str | None:
    """The web folder file a request target names, or None. Query strings are ignored."""
    if len(target) > MAX_TARGET_CHARS or not target.startswith("/"):
        return None
    try:
        path = unquote(urlsplit(target).path, errors="strict")
    except (ValueError, UnicodeDecodeError):    # bad %-escapes or a malformed target
        return None
    if path in ROUTES:
        return ROUTES[path]
    if path.startswith(ASSET_PREFIX):
        name = path[len(ASSET_PREFIX):]
        if ASSET_NAME.match(name) and name in SITE:
            return name
    return None


def respond(target: str, if_none_match: str | None = None,
            model: bytes | None = None, embed_origins: tuple[str, ...] = ()) -> StaticResponse:
    """The response to ``GET target`` (a request target such as ``/view?room=r``).

    ``model`` is the hub's weights file, served at ``/model``; ``if_none_match`` the request's
    ``If-None-Match`` header; ``embed_origins`` the origins that may frame the embed pages.
    """
    if model is not None and target.split("?", 1)[0] == MODEL_PATH:
        return _ok(model, MODEL_TYPE, if_none_match, SECURITY_HEADERS + CROSS_ORIGIN)
    name = file_for(target)
    if name is None:
        return not_found()
    kind = name.rsplit(".", 1)[1]
    security = SECURITY_HEADERS
    if name in EMBED_PAGES:
        security = embed_headers(embed_origins)
    elif kind == "js":
        security = SECURITY_HEADERS + CROSS_ORIGIN
    return _ok(SITE[name], CONTENT_TYPES[kind], if_none_match, security)
