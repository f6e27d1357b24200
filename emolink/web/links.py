"""Links to the web client that a teacher can share: the map for a sender, the grid to watch.

``lang`` (a catalog's language, emolink.i18n) adds ``lang=`` to a link: its pages open in that
language unless the reader has chosen another on the page.
"""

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


def _query(query: dict[str, str], token: str | None, lang: str | None) -> str:
    return urlencode(query | ({"token": token} if token else {}) | ({"lang": lang} if lang else {}))


def map_url(hub_url: str, room: str, name: str, token: str | None = None,
            lang: str | None = None) -> str:
    """The emotion map, joining ``room`` as ``name`` at once."""
    return f"{base_url(hub_url)}/?{_query({'room': room, 'name': name}, token, lang)}"


def grid_url(hub_url: str, room: str, token: str | None = None, lang: str | None = None) -> str:
    """The class grid of ``room``."""
    return f"{base_url(hub_url)}/view?{_query({'room': room}, token, lang)}"


def join_url(hub_url: str, room: str, name: str, role: str, token: str,
             lang: str | None = None) -> str:
    """The link for a token's role: a sender gets the map, a viewer the grid, a host (the
    teacher) the grid with the mood overview."""
    if role == "sender":
        return map_url(hub_url, room, name, token, lang)
    if role == "host":
        return teacher_url(hub_url, room, token, lang)
    return grid_url(hub_url, room, token, lang)


def class_url(hub_url: str, room: str, token: str, lang: str | None = None) -> str:
    """A class link: the join page with the room filled in and a class token, so each student
    types only a name."""
    return f"{base_url(hub_url)}/?{_query({'room': room}, token, lang)}"


def teacher_url(hub_url: str, room: str, token: str | None = None,
                lang: str | None = None) -> str:
    """The teacher's grid with the mood overview open."""
    return f"{base_url(hub_url)}/view?{_query({'room': room, 'mood': '1'}, token, lang)}"


def reachable_host(host: str) -> str:
    """The address others use for a hub bound to ``host``: for 0.0.0.0 (or ::), this machine's
    address on its default route (a UDP socket is connected, nothing is sent), else ``host``."""
    import socket

    if host not in ("0.0.0.0", "::", ""):
        return host
    family = socket.AF_INET6 if host == "::" else socket.AF_INET
    probe = "2001:db8::1" if family == socket.AF_INET6 else "192.0.2.1"   # documentation nets
    try:
        with socket.socket(family, socket.SOCK_DGRAM) as s:
            s.connect((probe, 9))
            return str(s.getsockname()[0])
    except OSError:
        return "127.0.0.1"


def hub_base(host: str, port: int, tls: bool = False) -> str:
    """``http(s)://HOST:PORT`` of a hub bound to ``host`` and ``port`` (IPv6 in brackets)."""
    addr = reachable_host(host)
    if ":" in addr:
        addr = f"[{addr}]"
    return f"{'https' if tls else 'http'}://{addr}:{port}"


def start_lines(host: str, port: int, private: bool, tls: bool = False,
                room: str = "CODE") -> list[str]:
    """What ``emolink hub`` prints at start: where students join and where the teacher
    watches, on the hub's own address and port; each command as it runs (a test runs them)."""
    base = hub_base(host, port, tls)
    if private:
        return [f"students: {base}/ with a class link: emolink token --room {room} --class 30 "
                f"--link --hub-url {base}",
                f"  (or one link each: emolink token --room {room} --roster names.txt "
                f"--hub-url {base})",
                f"teacher:  emolink token --room {room} --name teacher --role host --link "
                f"--hub-url {base}",
                "  (first: export EMOLINK_CLASS_LENGTH=2h, so every link lasts the class)"]
    return [f"students: {base}/  (type the room code {room} and a name)",
            f"teacher:  {teacher_url(base, room)}"]
